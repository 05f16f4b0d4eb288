//! The per-robot agent of shelf-fleet.
//!
//! Each Fetch robot runs one agent. It announces itself with a Zenoh
//! liveliness token, publishes its state periodically, takes restocking jobs
//! from the coordinator, fetches the job's shelf program, executes it and
//! reports progress per placed item.
//!
//! Layout:
//! - [`agent`]: the runtime ([`agent::run`]) and its configuration.
//! - [`executor`]: the [`executor::JobExecutor`] trait between the runtime
//!   and whatever moves items (the simulator here, a real driver later).
//! - [`inference`]: goal inference (paper Sec. III-B to III-D), the teaching
//!   session, and the teaching-strategy evaluation (Sec. IV-A/B).
//! - [`fetch`]: the Fetch robot's kinematic facts (head chain, depth camera).
//! - [`perception`]: shelf surfaces and objects from a depth cloud; PCD files.
//! - [`motion`]: the Fetch arm's kinematics, IK, collision checks and
//!   trajectories; the landmark-relative actions and their execution;
//!   `bench-ik` and `bench-tasks`.
//! - [`tasks`]: the eight benchmark tasks of the paper's Table II.
//! - [`sim`]: the simulated robots of the tests and the demo, the simulated
//!   shelf scene, head depth camera and Fetch arm.
//! - [`teaching`]: the robot's teaching sessions, served on its `teach` key.
//! - [`transport`]: Zenoh session configuration and the request/reply
//!   client for the coordinator's API.
//! - [`process`]: the shared `main` of the binaries (clean error exits).
//! - [`error`]: the crate's error type.

pub mod agent;
pub mod error;
pub mod executor;
pub mod fetch;
pub mod inference;
pub mod motion;
pub mod perception;
pub mod process;
pub mod sim;
pub mod tasks;
pub mod teaching;
pub mod transport;

pub use agent::{run, AgentConfig, AgentSummary};
pub use error::AgentError;
