//! Robot state as published by each agent.

use serde::{Deserialize, Serialize};

use crate::ids::{JobId, RobotId, StoreId};
use crate::job::MAX_QUANTITY;
use crate::program::Primitive;
use crate::validate::{in_range, Validate, ValidationError};
use crate::TimestampMs;

/// What a robot is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum RobotStatus {
    Idle,
    Working,
    Paused,
    Charging,
    Fault,
    /// Set by the coordinator when the robot's liveliness token is gone; an
    /// agent never reports it.
    Offline,
}

impl RobotStatus {
    pub fn name(self) -> &'static str {
        match self {
            RobotStatus::Idle => "idle",
            RobotStatus::Working => "working",
            RobotStatus::Paused => "paused",
            RobotStatus::Charging => "charging",
            RobotStatus::Fault => "fault",
            RobotStatus::Offline => "offline",
        }
    }
}

/// Items placed out of the job's total.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Progress {
    pub placed: u16,
    pub total: u16,
}

impl Validate for Progress {
    fn validate(&self) -> Result<(), ValidationError> {
        in_range("progress.total", self.total.into(), 0.0, MAX_QUANTITY.into())?;
        in_range("progress.placed", self.placed.into(), 0.0, self.total.into())
    }
}

/// What a robot can do, so jobs only go to robots that can run them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct Capabilities {
    /// Widest opening of the gripper, metres: a product is graspable if its
    /// narrower horizontal side fits.
    pub max_grasp_m: f32,
    /// The manipulation primitives the robot's driver executes.
    pub primitives: Vec<Primitive>,
}

impl Capabilities {
    /// A Fetch: two prismatic fingers of 0–5 cm each (10 cm opening), and
    /// every primitive of Table II.
    pub fn fetch() -> Self {
        Capabilities {
            max_grasp_m: 0.10,
            primitives: vec![Primitive::Pick, Primitive::PlaceFront, Primitive::PlaceTop, Primitive::PushLeft, Primitive::PushLeftFront],
        }
    }

    /// Whether this robot can run a program for `product` whose actions
    /// use `needed` primitives; `Err` says why not.
    pub fn can_run(&self, product: &crate::Product, needed: &[Primitive]) -> Result<(), String> {
        let narrow = product.width_m.min(product.depth_m);
        if narrow > f64::from(self.max_grasp_m) + 1e-9 {
            return Err(format!("{} ({:.0} mm) is wider than the gripper opens ({:.0} mm)", product.name, narrow * 1000.0, self.max_grasp_m * 1000.0));
        }
        if let Some(p) = needed.iter().find(|p| !self.primitives.contains(p)) {
            return Err(format!("needs {p:?}, which the robot cannot do"));
        }
        Ok(())
    }
}

impl Validate for Capabilities {
    fn validate(&self) -> Result<(), ValidationError> {
        in_range("capabilities.max_grasp_m", self.max_grasp_m.into(), 0.0, 1.0)?;
        crate::validate::bounded_len("capabilities.primitives", self.primitives.len(), 16)
    }
}

/// A robot's self-reported state. `seq` grows with every report so that a
/// late, reordered report never overwrites a newer one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RobotState {
    pub robot: RobotId,
    pub store: StoreId,
    pub status: RobotStatus,
    /// State of charge, 0 to 1.
    pub battery: f32,
    pub current_job: Option<(JobId, u32)>,
    pub progress: Progress,
    pub seq: u64,
    pub at_ms: TimestampMs,
    /// The aisle the robot is in (for travel order).
    pub aisle: u16,
    pub capabilities: Capabilities,
}

impl Validate for RobotState {
    fn validate(&self) -> Result<(), ValidationError> {
        self.robot.validate()?;
        self.store.validate()?;
        in_range("robot.battery", self.battery.into(), 0.0, 1.0)?;
        if let Some((job, _)) = &self.current_job {
            job.validate()?;
        }
        self.capabilities.validate()?;
        self.progress.validate()
    }
}
