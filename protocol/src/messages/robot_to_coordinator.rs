//! Published by a robot agent.

use crate::ids::{JobId, RobotId};
use crate::job::MAX_REASON_LEN;
use crate::robot::RobotState;
use crate::validate::{in_range, text, Validate, ValidationError};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum RobotMessage {
    /// Periodic state, on the robot's `state` key.
    State(RobotState),
    /// A job event, on the robot's `event` key.
    Job(JobReport),
}

/// Grid index of a goal slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct SlotIndex {
    pub row: u8,
    pub column: u8,
    pub stack: u8,
}

/// What happened to a job. `placed`/`total` count items of this job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum JobEvent {
    Started {
        total: u16,
    },
    Placed {
        slot: SlotIndex,
        placed: u16,
        total: u16,
    },
    Completed {
        placed: u16,
    },
    Failed {
        reason: String,
        placed: u16,
    },
    /// The robot stopped the job because the coordinator cancelled it.
    Cancelled {
        placed: u16,
    },
    /// An audit's finding: the goal slots the robot saw empty (agents
    /// before [`JobEvent::Inspected`]).
    Audited {
        empty: Vec<SlotIndex>,
    },
    /// An audit's findings, compared with the goal; after a fill, the
    /// final look's.
    Inspected(AuditFindings),
    /// A goal slot the fill left unfilled, and why (filled by someone
    /// else, no action reaches it, still empty after the retries).
    Skipped {
        slot: SlotIndex,
        reason: String,
    },
    /// After a fill's final look: how many of the slots placed it saw
    /// filled on their slot.
    Verified {
        verified: u16,
    },
}

/// What an audit saw of a shelf, compared with its program's goal.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AuditFindings {
    /// Goal slots seen empty: missing items.
    pub empty: Vec<SlotIndex>,
    /// Goal slots the camera could not see into (behind taller items):
    /// neither filled nor missing.
    pub hidden: Vec<SlotIndex>,
    /// Goal slots whose item stands off the slot by more than a third of
    /// its footprint (still within it): to be straightened, not refilled.
    pub off_slot: Vec<SlotIndex>,
    /// Objects on the board that are not the program's product.
    pub foreign: u16,
    /// Goal slots whose item stands on its slot with its label turned
    /// away from the way the program placed it (by more than 45°, or seen
    /// side-on): to be turned, not refilled.
    pub label_turned: Vec<SlotIndex>,
}

impl Validate for AuditFindings {
    fn validate(&self) -> Result<(), ValidationError> {
        let max = usize::from(crate::job::MAX_QUANTITY);
        crate::validate::bounded_len("report.empty", self.empty.len(), max)?;
        crate::validate::bounded_len("report.hidden", self.hidden.len(), max)?;
        crate::validate::bounded_len("report.off_slot", self.off_slot.len(), max)?;
        crate::validate::bounded_len("report.label_turned", self.label_turned.len(), max)
    }
}

/// A job event from one attempt. `seq` is the robot's event counter for
/// the attempt, so duplicates and reordering are detectable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct JobReport {
    pub robot: RobotId,
    pub job: JobId,
    pub attempt: u32,
    pub seq: u32,
    pub event: JobEvent,
}

/// Why a teaching step was refused, so the dashboard can tell a bad
/// step (400) from a lost session (404) and a busy robot (409).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum TeachErrorKind {
    /// The step is invalid or would rule out every arrangement.
    Refused,
    /// No such session on this robot (expired, closed or never started).
    NoSession,
    /// The robot holds as many sessions as it will.
    Busy,
}

/// A robot's answer to a [`super::coordinator_to_robot::TeachRequest`],
/// the reply of its `teach` queryable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum TeachReply {
    View(crate::teach::TeachView),
    /// The session's goal is confirmed: the view, the actions this robot
    /// performs it with (the shape library's for the product and goal,
    /// and those the teacher added), and the check of its slots.
    Confirmed {
        view: crate::teach::TeachView,
        actions: Vec<crate::program::Action>,
        reach: crate::reach::ReachReport,
    },
    Closed,
    Error {
        kind: TeachErrorKind,
        message: String,
    },
    /// Not confirmed: `reach` names the slots no action reaches. The
    /// teacher adds an action, changes the arrangement, or confirms it
    /// as partial.
    Unreachable {
        view: crate::teach::TeachView,
        reach: crate::reach::ReachReport,
    },
}

impl Validate for TeachReply {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            TeachReply::View(view) => view.validate(),
            TeachReply::Confirmed { view, actions, reach } => {
                reach.validate()?;
                view.validate()?;
                if view.confirmed.is_none() {
                    return Err(ValidationError::Invalid { field: "teach.view", reason: "a confirmation without a goal".into() });
                }
                crate::validate::bounded_len("teach.actions", actions.len(), crate::program::MAX_ACTIONS)?;
                actions.validate()
            }
            TeachReply::Closed => Ok(()),
            TeachReply::Unreachable { view, reach } => {
                view.validate()?;
                reach.validate()
            }
            TeachReply::Error { message, .. } => text("teach.message", message, MAX_REASON_LEN),
        }
    }
}

impl Validate for RobotMessage {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            RobotMessage::State(state) => state.validate(),
            RobotMessage::Job(report) => report.validate(),
        }
    }
}

impl Validate for JobReport {
    fn validate(&self) -> Result<(), ValidationError> {
        self.robot.validate()?;
        self.job.validate()?;
        if self.attempt == 0 {
            return Err(ValidationError::OutOfRange { field: "report.attempt", value: 0.0, min: 1.0, max: f64::from(u32::MAX) });
        }
        let max = f64::from(crate::job::MAX_QUANTITY);
        match &self.event {
            JobEvent::Started { total } => in_range("report.total", (*total).into(), 0.0, max),
            JobEvent::Placed { placed, total, .. } => {
                in_range("report.total", (*total).into(), 1.0, max)?;
                in_range("report.placed", (*placed).into(), 1.0, (*total).into())
            }
            JobEvent::Completed { placed } | JobEvent::Cancelled { placed } => in_range("report.placed", (*placed).into(), 0.0, max),
            JobEvent::Failed { reason, placed } => {
                text("report.reason", reason, MAX_REASON_LEN)?;
                in_range("report.placed", (*placed).into(), 0.0, max)
            }
            JobEvent::Audited { empty } => crate::validate::bounded_len("report.empty", empty.len(), crate::job::MAX_QUANTITY.into()),
            JobEvent::Inspected(findings) => findings.validate(),
            JobEvent::Skipped { reason, .. } => text("report.reason", reason, MAX_REASON_LEN),
            JobEvent::Verified { verified } => in_range("report.verified", (*verified).into(), 0.0, max),
        }
    }
}
