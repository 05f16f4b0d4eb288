//! The per-robot agent of shelf-fleet.
//!
//! Each Fetch robot runs one agent. It announces itself with a Zenoh
//! liveliness token, publishes its state periodically, takes restocking jobs
//! from the coordinator, fetches the job's shelf program, executes it
//! through the robot's devices and reports progress per placed item. It
//! also hosts the teaching sessions opened from the dashboard.
//!
//! Layout:
//! - [`runtime`]: the agent's event loop ([`runtime::run`]) and its
//!   configuration; jobs and report delivery.
//! - [`executor`]: the [`executor::JobExecutor`] trait between the runtime
//!   and whatever moves items.
//! - [`fill`]: the fill loop's bookkeeping (retries, skipped slots,
//!   verification), shared by the runtime and the benchmarks.
//! - [`fetch_executor`]: the Fetch's executor over its devices: perceive,
//!   next empty slot, landmarks, plan, execute.
//! - [`devices`]: one trait per part of the robot (arm, gripper, torso,
//!   head, depth camera, base) and the planning scene.
//! - [`fetch`]: the Fetch robot's kinematic facts (head chain, depth camera,
//!   tote).
//! - [`motion`]: the arm's kinematics, IK, collision checks, planning and
//!   trajectories; the landmark-relative actions and demonstrations.
//! - [`perception`]: shelf surfaces and objects from a depth cloud; PCD files.
//! - [`solids`]: the world as shapes, for collision checks and ray casts.
//! - [`teaching`]: the robot's teaching sessions, served on its `teach` key.
//! - [`shelf_inference`]: a program's goal from a stocked shelf (every
//!   perceived product a demonstration).
//! - [`error`]: the crate's error type.
//!
//! What runs beside it, each a crate of its own that depends on this one
//! (never the other way, so the compiler holds the line):
//! - `robot-sim`: the simulator, one implementation of the device traits;
//! - `robot-ros`: the Fetch's ROS 1 drivers, another implementation;
//! - `robot-cli`: the `robot-agent` binary, which picks the devices;
//! - `evaluation`: the benchmarks (Table II, perception, IK) and figures.

pub mod devices;
pub mod error;
pub mod executor;
pub mod fetch;
pub mod fetch_executor;
pub mod fill;
pub mod motion;
pub mod perception;
pub mod reach;
pub mod runtime;
pub mod shelf_inference;
pub mod solids;
pub mod teaching;

pub use error::AgentError;
pub use runtime::{run, AgentConfig, AgentSummary};
