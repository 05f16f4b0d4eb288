//! The simulated robot.
//!
//! The simulated world is shared by the robots of a process ([`SimWorld`]),
//! so a robot taking over a job sees what is already on the shelf.
//!
//! WALKING-SKELETON SHORTCUT: this simulator places each item directly at
//! its goal slot (computed from the program's arrangement, the product and
//! the job's shelf geometry) with no perception and no arm motion. The
//! perception and motion issues replace `place` with the real pipeline
//! (simulated depth camera → perception → goal inference → landmark-relative
//! actions → Fetch IK and trajectories); the runtime and protocol stay.

pub mod camera;
pub mod fetch;
pub mod scene;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use protocol::{Quantity, RestockJob, ShelfProgram, Slot, StoreId};

use crate::executor::{ExecError, JobExecutor};

/// Items on one shelf location, keyed by grid index.
type ShelfContents = HashMap<(u8, u8, u8), Slot>;
/// A shelf location: store, aisle, bay, board.
type ShelfKey = (StoreId, u16, u16, u8);

/// The physical shelves of the simulated stores. Robots of one store that
/// share a world see each other's work, as real robots in one store would:
/// a robot taking over a job fills only the slots still empty.
#[derive(Clone, Default)]
pub struct SimWorld {
    shelves: Arc<Mutex<HashMap<ShelfKey, ShelfContents>>>,
}

impl SimWorld {
    pub fn new() -> Self {
        Self::default()
    }

    fn shelves(&self) -> std::sync::MutexGuard<'_, HashMap<ShelfKey, ShelfContents>> {
        self.shelves.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Items on the job's shelf location.
    pub fn placed(&self, job: &RestockJob) -> usize {
        self.shelves().get(&shelf_key(job)).map_or(0, HashMap::len)
    }

    /// Shoppers take every item off a shelf location.
    pub fn empty_shelf(&self, job: &RestockJob) {
        self.shelves().remove(&shelf_key(job));
    }
}

fn shelf_key(job: &RestockJob) -> ShelfKey {
    (job.store.clone(), job.shelf.aisle, job.shelf.bay, job.shelf.board)
}

/// A robot that places items at their slots after a fixed time per item.
pub struct SimulatedRobot {
    /// Simulated duration of one pick-and-place.
    pub time_per_item: Duration,
    world: SimWorld,
}

impl SimulatedRobot {
    /// A robot in `world`.
    pub fn new(time_per_item: Duration, world: SimWorld) -> Self {
        SimulatedRobot { time_per_item, world }
    }

    /// A robot with a world of its own.
    pub fn standalone(time_per_item: Duration) -> Self {
        Self::new(time_per_item, SimWorld::new())
    }

    pub fn world(&self) -> &SimWorld {
        &self.world
    }
}

impl JobExecutor for SimulatedRobot {
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        let slots = program.goal.slots(&program.product, &job.shelf.geometry).map_err(|e| ExecError::Layout(e.to_string()))?;
        // "Perceive" the shelf: only empty slots are planned, in fill order.
        let shelves = self.world.shelves();
        let contents = shelves.get(&shelf_key(job));
        let empty = slots.into_iter().filter(|s| contents.is_none_or(|c| !c.contains_key(&(s.row, s.column, s.stack))));
        Ok(match job.quantity {
            Quantity::Fill => empty.collect(),
            Quantity::Items(n) => empty.take(usize::from(n)).collect(),
        })
    }

    fn place(&mut self, job: &RestockJob, _program: &ShelfProgram, slot: &Slot) -> Result<Duration, ExecError> {
        let mut shelves = self.world.shelves();
        let contents = shelves.entry(shelf_key(job)).or_default();
        let at = |stack| (slot.row, slot.column, stack);
        if contents.contains_key(&at(slot.stack)) {
            return Err(ExecError::Unreachable { row: slot.row, column: slot.column, stack: slot.stack, reason: "slot already occupied".into() });
        }
        if slot.stack > 0 && !contents.contains_key(&at(slot.stack - 1)) {
            return Err(ExecError::Unreachable { row: slot.row, column: slot.column, stack: slot.stack, reason: "nothing below to stack on".into() });
        }
        contents.insert(at(slot.stack), *slot);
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
        let mut robot = SimulatedRobot::standalone(Duration::ZERO);
        let (job, program) = (job(Quantity::Fill), program());
        let slots = robot.plan(&job, &program).unwrap();
        assert_eq!(slots.len(), 12);
        for slot in &slots {
            robot.place(&job, &program, slot).unwrap();
        }
        assert_eq!(robot.world().placed(&job), 12);
        assert!(robot.plan(&job, &program).unwrap().is_empty(), "a full shelf needs nothing");
    }

    #[test]
    fn quantity_caps_the_plan() {
        let mut robot = SimulatedRobot::standalone(Duration::ZERO);
        assert_eq!(robot.plan(&job(Quantity::Items(5)), &program()).unwrap().len(), 5);
        assert_eq!(robot.plan(&job(Quantity::Items(99)), &program()).unwrap().len(), 12);
    }

    #[test]
    fn a_second_robot_fills_only_what_the_first_left_empty() {
        let world = SimWorld::new();
        let (job, program) = (job(Quantity::Fill), program());
        let mut first = SimulatedRobot::new(Duration::ZERO, world.clone());
        for slot in first.plan(&job, &program).unwrap().iter().take(5) {
            first.place(&job, &program, slot).unwrap();
        }
        let mut second = SimulatedRobot::new(Duration::ZERO, world.clone());
        let rest = second.plan(&job, &program).unwrap();
        assert_eq!(rest.len(), 7);
        for slot in &rest {
            second.place(&job, &program, slot).unwrap();
        }
        assert_eq!(world.placed(&job), 12);
        assert!(first.place(&job, &program, &rest[0]).is_err(), "occupied slot refilled");
    }
}
