//! The Fetch over ROS 1: robot-agent's device traits implemented on
//! the robot's standard controllers and sensors, and the simulated Fetch
//! served as a ROS node with the same interfaces, so the whole robot can
//! run through a real ROS master with no Fetch at hand.
//!
//! - [`msgs`]: Rust types of the vendored message definitions (`ros-msgs/`).
//! - [`names`]: the Fetch's action namespaces, topics, frames and joints.
//! - [`action`]: actionlib's protocol: a client and a one-goal server.
//! - [`cloud`]: `PointCloud2` to and from the pipeline's organized cloud.
//! - [`tf`]: a TF buffer, and poses to and from messages.
//! - [`scene`]: the planning scene as MoveIt's `PlanningSceneWorld`.
//! - [`master`]: the master's liveness check.
//! - [`heard`]: the robot's state as the driver's node hears it.
//! - [`driver`]: [`driver::RosFetch`], every device trait over ROS.
//! - [`fetch_sim`]: the simulator's Fetch as a ROS node (feature
//!   `sim-node`, the only part that uses `robot-sim`).

pub mod action;
pub mod cloud;
pub mod driver;
#[cfg(feature = "sim-node")]
pub mod fetch_sim;
mod heard;
pub mod master;
pub mod msgs;
pub mod names;
pub mod scene;
pub mod tf;
pub mod time;

use std::time::Duration;

use thiserror::Error;

pub use driver::{RosConfig, RosFetch};

/// What went wrong talking to ROS.
#[derive(Debug, Clone, Error)]
pub enum RosError {
    #[error("ROS: {0}")]
    Node(String),
    #[error("{what} (after {after:?})")]
    Timeout { what: String, after: Duration },
}
