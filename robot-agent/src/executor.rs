//! The boundary between the agent runtime and whatever moves items.
//!
//! The runtime asks an executor to plan a job (which goal slots to fill, in
//! order) and then to place one item at a time, reporting after each. The
//! Fetch executor ([`crate::fetch_executor::FetchExecutor`]) is the one a
//! robot runs, over whatever devices it has (the simulator's or a real
//! robot's); the simulator also offers a shortcut executor for tests that
//! are about coordination and move thousands of items.

use std::time::Duration;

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
}

pub trait JobExecutor: Send + 'static {
    /// The slots this job fills, in execution order.
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError>;

    /// Places one item at `slot`. Returns how long it took (simulated or
    /// real) so the runtime can pace itself like the robot would.
    fn place(&mut self, job: &RestockJob, program: &ShelfProgram, slot: &Slot) -> Result<Duration, ExecError>;

    /// The products of `product` on the shelf in front of the robot, in
    /// that board's shelf frame (teaching from a stocked shelf). By default
    /// the robot has no camera to do it with.
    fn perceive_shelf(&mut self, product: &Product) -> Result<Vec<Placement>, ExecError> {
        let _ = product;
        Err(ExecError::Device("this robot cannot perceive a shelf for teaching".into()))
    }

    /// Looks at the job's shelf and compares it with the goal (an audit:
    /// no arm motion). By default the empty slots are the plan's.
    fn audit(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<AuditFindings, ExecError> {
        let empty = self.plan(job, program)?.iter().map(|s| SlotIndex { row: s.row, column: s.column, stack: s.stack }).collect();
        Ok(AuditFindings { empty, ..AuditFindings::default() })
    }
}
