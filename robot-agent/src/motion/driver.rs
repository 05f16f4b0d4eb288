//! The boundary between planning and the robot: a driver follows joint
//! trajectories and moves the gripper. The simulated Fetch
//! ([`crate::sim::fetch::SimulatedFetch`]) is one implementation; a real
//! one sends the same trajectories to the arm's `FollowJointTrajectory`
//! controller and the gripper command to its gripper action.

use protocol::GripperState;
use thiserror::Error;

use super::kinematics::ArmJoints;
use super::trajectory::JointTrajectory;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum DriverError {
    #[error("trajectory rejected: {0}")]
    Rejected(String),
    #[error("the arm hit something at t = {time_s:.2} s: {what}")]
    Collision { time_s: f64, what: String },
    #[error("nothing between the fingers to grasp")]
    NothingToGrasp,
}

pub trait ArmDriver {
    /// The arm's joint angles now.
    fn joints(&self) -> ArmJoints;
    /// The torso lift now (m).
    fn torso_lift(&self) -> f64;
    /// Moves the torso (held during the arm's motions); returns seconds.
    fn set_torso(&mut self, lift_m: f64) -> Result<f64, DriverError>;
    /// Follows `trajectory` from the current joints; returns seconds taken.
    fn follow(&mut self, trajectory: &JointTrajectory) -> Result<f64, DriverError>;
    /// The gripper's last commanded state.
    fn gripper_state(&self) -> GripperState;
    /// Whether the closed gripper holds something (its fingers stopped on
    /// an item rather than closing fully).
    fn holding(&self) -> bool;
    /// Opens or closes the gripper; returns seconds taken.
    fn gripper(&mut self, state: GripperState) -> Result<f64, DriverError>;
}
