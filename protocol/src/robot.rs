//! Robot state as published by each agent.

use serde::{Deserialize, Serialize};

use crate::ids::{JobId, RobotId, StoreId};
use crate::job::MAX_QUANTITY;
use crate::validate::{in_range, Validate, ValidationError};
use crate::TimestampMs;

/// What a robot is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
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

/// A robot's self-reported state. `seq` grows with every report so that a
/// late, reordered report never overwrites a newer one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
}

impl Validate for RobotState {
    fn validate(&self) -> Result<(), ValidationError> {
        self.robot.validate()?;
        self.store.validate()?;
        in_range("robot.battery", self.battery.into(), 0.0, 1.0)?;
        if let Some((job, _)) = &self.current_job {
            job.validate()?;
        }
        self.progress.validate()
    }
}
