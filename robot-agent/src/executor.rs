//! The boundary between the agent runtime and whatever moves items.
//!
//! The runtime asks an executor to plan a job (which goal slots to fill, in
//! order) and then runs the one fill loop every path shares (a fleet job,
//! Table II, teaching from a shelf): [`JobExecutor::place_next`] looks,
//! takes the first slot of what is left that is still empty, places an
//! item there and looks again; the runtime retries within a bound, skips
//! slots that something else filled or that no action reaches, and ends
//! with one final look ([`JobExecutor::audit`]). The executor runs on a
//! blocking thread of its own, so a motion of seconds never stalls the
//! runtime's state and commands. The
//! Fetch executor ([`crate::fetch_executor::FetchExecutor`]) is the one a
//! robot runs, over whatever devices it has (the simulator's or a real
//! robot's); the simulator also offers a shortcut executor for tests that
//! are about coordination and move thousands of items.

use protocol::messages::robot_to_coordinator::{AuditFindings, SlotIndex};
use protocol::teach::Placement;
use protocol::{Product, RestockJob, ShelfProgram, Slot};
use thiserror::Error;

/// Why a job could not be carried out. The message is sent to the
/// coordinator as the failure reason, so it names the slot and the cause.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ExecError {
    #[error("cannot lay out the goal on this shelf: {0}")]
    Layout(String),
    #[error("slot (row {row}, column {column}, stack {stack}) unreachable: {reason}")]
    Unreachable { row: u8, column: u8, stack: u8, reason: String },
    #[error("pick station empty")]
    NoStock,
    #[error("cannot see the shelf: {0}")]
    Perception(String),
    #[error("robot: {0}")]
    Device(String),
    /// The robot's own software failed (a panic in the executor): the
    /// attempt fails, the robot stays available.
    #[error("robot software fault: {0}")]
    Fault(String),
}

/// How the look after a placement saw its slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// The item stands on its slot within tolerance: verified.
    OnSlot,
    /// Something stands there, off the slot by more than the tolerance
    /// (the audit reports it; placing again would not help).
    Off,
    /// The slot is still seen empty (the item fell or slid away): the
    /// runtime places again, within its bound.
    Empty,
    /// The camera cannot see into the slot (behind taller items): placed,
    /// not verified.
    Hidden,
}

/// What one step of the fill loop did.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// An item placed at `slot` with `action`, and how the look after it
    /// saw the slot.
    Placed { slot: Slot, action: String, check: Check },
    /// The first slot left was seen filled before the robot got to it
    /// (another robot, a clerk): skipped, not fatal.
    FilledMeanwhile { slot: Slot },
}

pub trait JobExecutor: Send + 'static {
    /// The slots this job fills, in execution order.
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError>;

    /// One step of the fill loop on `todo` (never empty; the goal's
    /// filling order): look, and if `todo[0]` is seen filled say so;
    /// otherwise place an item there and look again. Simulated robots
    /// take their simulated time here (the runtime paces nothing).
    fn place_next(&mut self, job: &RestockJob, program: &ShelfProgram, todo: &[Slot]) -> Result<Step, ExecError>;

    /// The products of `product` on the shelf in front of the robot, in
    /// that board's shelf frame (teaching from a stocked shelf). By default
    /// the robot has no camera to do it with.
    fn perceive_shelf(&mut self, product: &Product) -> Result<Vec<Placement>, ExecError> {
        let _ = product;
        Err(ExecError::Device("this robot cannot perceive a shelf for teaching".into()))
    }

    /// The robot's kinematic model, to check a taught goal's slots when it
    /// is confirmed ([`crate::reach`]). By default the robot has none and
    /// reaches every slot unchecked (a simulated robot without an arm).
    fn reach_model(&self) -> Option<crate::reach::ReachModel> {
        None
    }

    /// The robot's battery, read by the runtime's state timer. By default
    /// none: a robot whose driver reports no battery is reported full and
    /// is never sent to charge.
    fn power(&self) -> Option<std::sync::Arc<dyn crate::devices::PowerSystem>> {
        None
    }

    /// Looks at the job's shelf and compares it with the goal (an audit:
    /// no arm motion). By default the empty slots are the plan's.
    fn audit(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<AuditFindings, ExecError> {
        let empty = self.plan(job, program)?.iter().map(|s| SlotIndex { row: s.row, column: s.column, stack: s.stack }).collect();
        Ok(AuditFindings { empty, ..AuditFindings::default() })
    }
}
