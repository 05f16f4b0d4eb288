//! The central coordinator of shelf-fleet.
//!
//! It keeps shelf programs, restocking jobs and robot records in a sled
//! store, runs a Zenoh router that robot agents connect to, answers program
//! and job requests, assigns each queued job to an idle robot of the job's
//! store, follows robots through their liveliness tokens, and persists every
//! state change before acknowledging it.
//!
//! The demo fleet (this coordinator with simulated robots) lives in the
//! `fleet-demo` crate: the coordinator does not depend on the robot's code.
//!
//! Layout:
//! - [`config`]: configuration (commented default file) and Zenoh setup.
//! - [`fleet`]: the decisions (intake, dispatch, progress, retries, lost
//!   robots, restart reconciliation, taught programs), free of I/O.
//! - [`server`]: the Zenoh event loop around [`fleet::Fleet`]; [`server::run`]
//!   with graceful shutdown and [`server::start`] for embedding.
//! - [`http`]: the HTTP API, its OpenAPI document, the event stream and the
//!   dashboard (`fn app(state) -> Router`).
//! - [`security`]: the fleet's CA, enrolment and revocation, the link's
//!   access control, API tokens and the audit log.
//! - [`teach`]: teaching sessions opened from the dashboard, forwarded to
//!   the robots that host them.
//! - [`client`]: a typed API client for operator tools (the CLI).
//! - [`bundle`]: self-contained JSON bundles of programs (export/import).
//! - [`chain`]: what the sites of a store chain share (the library, the
//!   prior) and how it merges after an outage, free of I/O.
//! - [`error`]: the crate's error type.
//!
//! The load benchmarks (`coordinator bench-fleet`, `bench-http`) are the
//! binary's, in `src/bin/bench/`: an application of this library.

pub mod bundle;
pub mod chain;
pub mod client;
pub mod config;
pub mod error;
pub mod fleet;
pub mod http;
pub mod security;
pub mod server;
pub mod teach;

pub use config::CoordinatorConfig;
pub use error::CoordinatorError;
pub use server::{run, start, CoordinatorHandle};
