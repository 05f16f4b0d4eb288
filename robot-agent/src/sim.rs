//! The simulated robot.
//!
//! WALKING-SKELETON SHORTCUT: this simulator places each item directly at
//! its goal slot (computed from the program's arrangement, the product and
//! the job's shelf geometry) with no perception and no arm motion. The
//! perception and motion issues replace `place` with the real pipeline
//! (simulated depth camera → perception → goal inference → landmark-relative
//! actions → Fetch IK and trajectories); the runtime and protocol stay.

use std::collections::HashMap;
use std::time::Duration;

use protocol::{Quantity, RestockJob, ShelfProgram, Slot};

use crate::executor::{ExecError, JobExecutor};

/// Items on one simulated shelf location, keyed by grid index.
type ShelfContents = HashMap<(u8, u8, u8), Slot>;

/// A robot that places items at their slots after a fixed time per item.
pub struct SimulatedRobot {
    /// Simulated duration of one pick-and-place.
    pub time_per_item: Duration,
    /// What the robot has placed, per (aisle, bay, board).
    shelves: HashMap<(u16, u16, u8), ShelfContents>,
}

impl SimulatedRobot {
    pub fn new(time_per_item: Duration) -> Self {
        SimulatedRobot { time_per_item, shelves: HashMap::new() }
    }

    /// Items currently on a shelf location.
    pub fn placed(&self, job: &RestockJob) -> usize {
        self.shelves.get(&shelf_key(job)).map_or(0, HashMap::len)
    }
}

fn shelf_key(job: &RestockJob) -> (u16, u16, u8) {
    (job.shelf.aisle, job.shelf.bay, job.shelf.board)
}

impl JobExecutor for SimulatedRobot {
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        let slots = program.goal.slots(&program.product, &job.shelf.geometry).map_err(|e| ExecError::Layout(e.to_string()))?;
        // Shoppers emptied the shelf since the last visit: every job starts
        // from an empty shelf location in this simulator.
        self.shelves.remove(&shelf_key(job));
        let wanted = match job.quantity {
            Quantity::Fill => slots.len(),
            Quantity::Items(n) => usize::from(n).min(slots.len()),
        };
        Ok(slots.into_iter().take(wanted).collect())
    }

    fn place(&mut self, job: &RestockJob, _program: &ShelfProgram, slot: &Slot) -> Result<Duration, ExecError> {
        let contents = self.shelves.entry(shelf_key(job)).or_default();
        if slot.stack > 0 && !contents.contains_key(&(slot.row, slot.column, slot.stack - 1)) {
            return Err(ExecError::Unreachable {
                row: slot.row,
                column: slot.column,
                stack: slot.stack,
                reason: "nothing below to stack on".into(),
            });
        }
        contents.insert((slot.row, slot.column, slot.stack), *slot);
        Ok(self.time_per_item)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::*;

    fn job(quantity: Quantity) -> RestockJob {
        RestockJob {
            id: JobId::new("j").unwrap(),
            store: StoreId::new("s").unwrap(),
            shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: ShelfGeometry::default() },
            program: ProgramRef { id: ProgramId::new("p").unwrap(), version: 1 },
            quantity,
            priority: 1,
            created_ms: 0,
            not_before_ms: None,
            deadline_ms: None,
        }
    }

    fn program() -> ShelfProgram {
        ShelfProgram {
            id: ProgramId::new("p").unwrap(),
            version: 1,
            product: Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap(),
            goal: Arrangement { rows: Rows::Count(2), columns: 3, stacks: 2, ..Arrangement::default() },
            actions: vec![],
            provenance: Provenance { robot: RobotId::new("r").unwrap(), store: StoreId::new("s").unwrap(), taught_at_ms: 0, parent_version: None },
        }
    }

    #[test]
    fn fills_every_slot_bottom_up() {
        let mut robot = SimulatedRobot::new(Duration::ZERO);
        let (job, program) = (job(Quantity::Fill), program());
        let slots = robot.plan(&job, &program).unwrap();
        assert_eq!(slots.len(), 12);
        for slot in &slots {
            robot.place(&job, &program, slot).unwrap();
        }
        assert_eq!(robot.placed(&job), 12);
    }

    #[test]
    fn quantity_caps_the_plan() {
        let mut robot = SimulatedRobot::new(Duration::ZERO);
        assert_eq!(robot.plan(&job(Quantity::Items(5)), &program()).unwrap().len(), 5);
        assert_eq!(robot.plan(&job(Quantity::Items(99)), &program()).unwrap().len(), 12);
    }
}
