//! The walking skeleton's shortcut robot: it puts each item straight at its
//! slot after a fixed time, with no perception and no arm. The fleet tests
//! use it: they are about coordination and move thousands of items.

use std::collections::HashMap;
use std::time::Duration;

use protocol::{Quantity, RestockJob, ShelfProgram, Slot};

use super::world::SimWorld;
use robot_agent::executor::{Check, ExecError, JobExecutor, Step};

pub struct ShortcutRobot {
    /// Simulated duration of one pick-and-place.
    pub time_per_item: Duration,
    world: SimWorld,
}

impl ShortcutRobot {
    pub fn new(time_per_item: Duration, world: SimWorld) -> Self {
        ShortcutRobot { time_per_item, world }
    }

    /// A robot with a world of its own.
    pub fn standalone(time_per_item: Duration) -> Self {
        Self::new(time_per_item, SimWorld::new())
    }

    pub fn world(&self) -> &SimWorld {
        &self.world
    }
}

fn key(job: &RestockJob) -> super::world::ShelfKey {
    (job.store.clone(), job.shelf.aisle, job.shelf.bay, job.shelf.board)
}

impl JobExecutor for ShortcutRobot {
    /// "Perceives" the shelf: only empty slots are planned, in fill order.
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        let slots = program.goal.slots(&program.product, &job.shelf.geometry).map_err(|e| ExecError::Layout(e.to_string()))?;
        let shelves = self.world.shelves();
        let contents = shelves.get(&key(job));
        let empty = slots.into_iter().filter(|s| contents.is_none_or(|c| !c.contains_key(&(s.row, s.column, s.stack))));
        Ok(match job.quantity {
            Quantity::Fill | Quantity::Audit => empty.collect(),
            Quantity::Items(n) => empty.take(usize::from(n)).collect(),
        })
    }

    /// Puts an item straight at `todo[0]`, unless something already stands
    /// there, then takes its time per item (on the executor's thread): the
    /// check and the placement come right after the runtime's fencing
    /// check, as a real arm's release ends its motion.
    fn place_next(&mut self, job: &RestockJob, _program: &ShelfProgram, todo: &[Slot]) -> Result<Step, ExecError> {
        let Some(slot) = todo.first().copied() else { return Err(ExecError::Layout("nothing left to place".into())) };
        let mut shelves = self.world.shelves();
        let contents: &mut HashMap<_, _> = shelves.entry(key(job)).or_default();
        let at = |stack| (slot.row, slot.column, stack);
        if contents.contains_key(&at(slot.stack)) {
            return Ok(Step::FilledMeanwhile { slot });
        }
        if slot.stack > 0 && !contents.contains_key(&at(slot.stack - 1)) {
            return Err(ExecError::Unreachable { row: slot.row, column: slot.column, stack: slot.stack, reason: "nothing below to stack on".into() });
        }
        contents.insert(at(slot.stack), slot);
        drop(shelves);
        std::thread::sleep(self.time_per_item);
        Ok(Step::Placed { slot, action: "shortcut".into(), check: Check::OnSlot })
    }
}
