//! The robot's parts as the planner and the executor see them: one trait
//! per part, as ros_control and MoveIt expose a robot (trajectory
//! controller, gripper, torso, head, camera, base), plus the planning
//! scene the arm's paths are checked against, and the power system the
//! runtime reads the battery from.
//!
//! The executor ([`crate::fetch_executor::FetchExecutor`]) drives a robot
//! only through these traits. The simulator implements every one of them
//! (`crate::sim::SimulatedFetch`); a real Fetch's ROS drivers are another
//! implementation. [`FetchDevices`] names the bundle.

use std::time::Duration;

use nalgebra::{Isometry3, Point3};
use protocol::{GripperState, ShelfLocation, StoreId};
use thiserror::Error;

use crate::motion::kinematics::ArmJoints;
use crate::motion::trajectory::JointTrajectory;
use crate::perception::cloud::OrganizedCloud;
use crate::solids::Solid;

/// Why a device did not do what it was asked.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DeviceError {
    #[error("{0}")]
    Rejected(String),
    #[error("the arm hit something at t = {time_s:.2} s: {what}")]
    Collision { time_s: f64, what: String },
    #[error("nothing between the fingers to grasp")]
    NothingToGrasp,
    #[error("the {device} did not answer within {after:?}")]
    Timeout { device: &'static str, after: Duration },
    #[error("the {device} is unavailable: {why}")]
    Unavailable { device: &'static str, why: String },
}

/// The arm's trajectory controller.
pub trait ArmDriver {
    /// The arm's joint angles now.
    fn joints(&self) -> ArmJoints;
    /// Follows `trajectory` from the current joints; returns seconds taken.
    fn follow(&mut self, trajectory: &JointTrajectory) -> Result<f64, DeviceError>;
}

/// The parallel gripper.
pub trait GripperDriver {
    /// The last commanded state.
    fn gripper_state(&self) -> GripperState;
    /// Whether the closed gripper holds something (its fingers stopped on
    /// an item rather than closing fully: a stalled gripper command).
    fn holding(&self) -> bool;
    /// Opens or closes the gripper; returns seconds taken.
    fn gripper(&mut self, state: GripperState) -> Result<f64, DeviceError>;
}

/// The torso's lift joint (the arm and head ride on it).
pub trait TorsoDriver {
    /// The lift now (m).
    fn torso_lift(&self) -> f64;
    /// Moves the lift; returns seconds taken.
    fn set_torso(&mut self, lift_m: f64) -> Result<f64, DeviceError>;
}

/// The pan/tilt head carrying the depth camera.
pub trait HeadDriver {
    /// Points the depth camera at `target` (in `base_link`); returns
    /// seconds taken.
    fn look_at(&mut self, target: Point3<f64>) -> Result<f64, DeviceError>;
}

/// One depth frame: the organized cloud in the camera's optical frame, and
/// the camera pose in `base_link` when it was taken.
pub struct Frame {
    pub cloud: OrganizedCloud,
    pub camera_in_base: Isometry3<f64>,
}

/// The head's depth camera.
pub trait DepthCamera {
    /// The next frame.
    fn capture(&mut self) -> Result<Frame, DeviceError>;
}

/// A shelf location of a store, as the base navigates to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    pub store: StoreId,
    pub shelf: ShelfLocation,
}

impl Site {
    /// Whether `other` is the same board (its geometry aside).
    pub fn same_board(&self, other: &Site) -> bool {
        self.store == other.store && self.shelf.aisle == other.shelf.aisle && self.shelf.bay == other.shelf.bay && self.shelf.board == other.shelf.board
    }
}

/// Where the base stands in front of a shelf location, facing it squarely:
/// the board's front edge `distance_m` ahead of `base_link`, and the
/// board's middle `lateral_m` to the robot's left.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stance {
    pub lateral_m: f64,
    pub distance_m: f64,
}

/// The mobile base.
pub trait BaseDriver {
    /// Drives to `stance` in front of `site`; returns seconds taken.
    fn drive_to(&mut self, site: &Site, stance: Stance) -> Result<f64, DeviceError>;
    /// The site the robot stands at, if any.
    fn site(&self) -> Option<&Site>;
    /// Where it stands there.
    fn stance(&self) -> Stance;
    /// The site's board frame (the protocol's shelf frame) in `base_link`,
    /// as localization gives it.
    fn board_frame(&self) -> Isometry3<f64>;
}

/// What the arm's paths are checked against: the robot's planning scene.
#[derive(Clone)]
pub struct Obstacles {
    /// The boards and objects, in `base_link`.
    pub solids: Vec<Solid>,
    /// How many objects there are (a new object takes the next index).
    pub objects: usize,
    /// The objects that give way to a soft pack pressed into them
    /// (interleaved bags): their indices.
    pub soft: Vec<usize>,
}

/// The robot's model of what surrounds the arm, from its depth sensing.
pub trait Occupancy {
    fn obstacles(&self) -> Obstacles;
}

/// The robot's battery and its dock, as its power system reports them.
/// The runtime reads it on its state timer, apart from the executor's
/// thread, so an arm motion of seconds never delays the robot's state.
pub trait PowerSystem: Send + Sync {
    /// State of charge now, 0..1.
    fn charge(&self) -> f32;
    /// On the dock, charging: the robot takes no job until it leaves.
    fn charging(&self) -> bool;
    /// Goes to the dock and charges; the robot leaves it when full.
    fn dock(&self);
}

/// Every part the Fetch executor drives.
pub trait FetchDevices: ArmDriver + GripperDriver + TorsoDriver + HeadDriver + DepthCamera + BaseDriver + Occupancy + Send + 'static {}

impl<T> FetchDevices for T where T: ArmDriver + GripperDriver + TorsoDriver + HeadDriver + DepthCamera + BaseDriver + Occupancy + Send + 'static {}
