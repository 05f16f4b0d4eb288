//! Sent by the coordinator to one robot, on the robot's `command` key.

use crate::ids::JobId;
use crate::job::RestockJob;
use crate::validate::{Validate, ValidationError};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum Command {
    /// Run `job`; reports carry `attempt`. `assigned_at_us` is when the
    /// coordinator decided (µs since the epoch), for latency monitoring.
    Assign {
        job: RestockJob,
        attempt: u32,
        assigned_at_us: u64,
    },
    /// Stop `job` cleanly after the current item.
    Cancel {
        job: JobId,
        attempt: u32,
    },
    /// Finish the current item, then take no new work.
    Pause,
    Resume,
    /// Drive to the dock and charge until full; no work meanwhile.
    Charge,
}

/// A teaching session's step, sent as a query to the robot's `teach`
/// key: the robot hosts the session (it perceives the demonstrations).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum TeachRequest {
    /// Opens session `session` for `product` on a shelf of `shelf`.
    Start {
        session: u64,
        product: crate::Product,
        shelf: crate::ShelfGeometry,
    },
    Step {
        session: u64,
        step: crate::teach::TeachStep,
    },
    /// The current view, unchanged.
    View {
        session: u64,
    },
    Close {
        session: u64,
    },
    /// The robot perceives the shelf in front of it and every product it
    /// sees becomes a demonstration of `session` (paper Sec. III-F, reuse);
    /// a full shelf's counts become specifications too.
    Perceive {
        session: u64,
        stocking: crate::teach::Stocking,
    },
    /// Confirms the session's most likely arrangement once the robot has
    /// checked every slot with its kinematics: refused
    /// ([`super::robot_to_coordinator::TeachReply::Unreachable`]) when a
    /// slot is out of reach, unless `accept_partial`. (`Step` with
    /// `TeachStep::Confirm` is this with `accept_partial: false`.)
    Confirm {
        session: u64,
        accept_partial: bool,
    },
    /// Adds one of the shape library's actions to the program the session
    /// will confirm (e.g. a place from the top for the back rows).
    AddAction {
        session: u64,
        action: crate::reach::LibraryAction,
    },
}

impl Validate for TeachRequest {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            TeachRequest::Start { product, shelf, .. } => {
                product.validate()?;
                shelf.validate()
            }
            TeachRequest::Step { step, .. } => step.validate(),
            TeachRequest::View { .. }
            | TeachRequest::Close { .. }
            | TeachRequest::Perceive { .. }
            | TeachRequest::Confirm { .. }
            | TeachRequest::AddAction { .. } => Ok(()),
        }
    }
}

impl Validate for Command {
    fn validate(&self) -> Result<(), ValidationError> {
        match self {
            Command::Assign { job, .. } => job.validate(),
            Command::Cancel { job, .. } => job.validate(),
            Command::Pause | Command::Resume | Command::Charge => Ok(()),
        }
    }
}
