//! The demo fleet: a coordinator, simulated Fetch robots in two stores,
//! sample shelf programs and a batch of restocking jobs, all in one process
//! on localhost. It is the one place that sees both the coordinator and the
//! robot agent: each agent has its own Zenoh client session to the
//! coordinator's router, exactly as a separate robot would, and runs the
//! robot's own executor over the simulator's devices.
//!
//! - [`chain`]: the chain demo: headquarters and stores, each its own
//!   coordinator, linked over WAN links it cuts and heals.
//! - [`chain_bench`]: `bench-chain`, the chain measured.
//! - [`programs`]: the sample programs and how a kept data folder reuses
//!   them.
//! - [`run`]: [`run::run_demo`], the demo from start to its JSON summary.
//! - [`shoppers`]: shoppers emptying the shelves, and the audit round
//!   that finds it.
//! - [`wan`]: a WAN link the demo controls (a counting TCP proxy it can
//!   cut and heal) between a store's chain router and headquarters'.
//! - [`world_file`]: the simulated stores kept in the data folder, so a
//!   restart continues from the shelves it left.
//! - [`error`]: the demo's error type, [`DemoError`].

pub mod chain;
pub mod chain_bench;
pub mod error;
pub mod programs;
pub mod run;
pub mod shoppers;
pub mod wan;
pub mod world_file;

pub use chain::{run_chain_demo, ChainDemoOptions, ChainReport};
pub use error::DemoError;
pub use programs::{ensure_program, refreshed_sample, sample_programs, STORES};
pub use run::{run_demo, DemoOptions, DemoReport};
