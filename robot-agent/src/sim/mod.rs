//! The simulated robot.
//!
//! The simulated world is shared by the robots of a process ([`SimWorld`]),
//! so a robot taking over a job sees what is already on the shelf.
//!
//! Two ways to fill a slot:
//! - [`SimulatedRobot::with_motion`] (the demo's): the whole pipeline on a
//!   simulated shelf scene per shelf location. The head camera's cloud goes
//!   through perception, the next empty slots come from what is seen, and
//!   the program's demonstrated actions are shifted to the slot, planned
//!   (IK, collision-free paths, trajectories) and executed by the
//!   simulated Fetch ([`fetch`]).
//! - [`SimulatedRobot::new`]: the walking skeleton's shortcut, which puts
//!   the item straight at its slot with no perception and no arm. It is
//!   kept for the fleet tests, which are about coordination and run
//!   thousands of items.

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
    /// The physical scenes of robots that move their arm.
    scenes: Arc<Mutex<HashMap<ShelfKey, scene::Scene>>>,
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

    fn scenes(&self) -> std::sync::MutexGuard<'_, HashMap<ShelfKey, scene::Scene>> {
        self.scenes.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Shoppers take every item off a shelf location.
    pub fn empty_shelf(&self, job: &RestockJob) {
        self.shelves().remove(&shelf_key(job));
        self.scenes().remove(&shelf_key(job));
    }
}

fn shelf_key(job: &RestockJob) -> ShelfKey {
    (job.store.clone(), job.shelf.aisle, job.shelf.bay, job.shelf.board)
}

/// The demo's tin-can arrangement: rows to the board's depth, three
/// columns, stacks of two, all touching (30 cans on a standard board). The
/// coordinator's demo teaches it; a test here fills it with the arm.
pub fn demo_tin_cans() -> protocol::Arrangement {
    protocol::Arrangement { rows: protocol::Rows::FillDepth, columns: 3, stacks: 2, ..protocol::Arrangement::default() }
}

/// A robot that places items at their slots after a fixed time per item.
pub struct SimulatedRobot {
    /// Simulated duration of one pick-and-place.
    pub time_per_item: Duration,
    world: SimWorld,
    motion: Option<Motion>,
}

/// The planning state of a robot that moves its arm.
struct Motion {
    ik: crate::motion::ik::IkSolver,
    rng: rand_chacha::ChaCha8Rng,
    frames: u64,
}

impl SimulatedRobot {
    /// A robot in `world` that puts items straight at their slots.
    pub fn new(time_per_item: Duration, world: SimWorld) -> Self {
        SimulatedRobot { time_per_item, world, motion: None }
    }

    /// A robot in `world` that perceives the shelf and places each item
    /// with the Fetch arm, reporting every `time_per_item` (the demo's
    /// pace; the motion's own simulated duration is logged). `seed` makes
    /// its choices reproducible.
    pub fn with_motion(time_per_item: Duration, world: SimWorld, seed: u64) -> Self {
        let motion = Motion { ik: crate::motion::execute::execution_ik(seed), rng: crate::motion::execute::rng(seed), frames: seed.wrapping_mul(1_000_003) };
        SimulatedRobot { time_per_item, world, motion: Some(motion) }
    }

    /// A robot with a world of its own.
    pub fn standalone(time_per_item: Duration) -> Self {
        Self::new(time_per_item, SimWorld::new())
    }

    pub fn world(&self) -> &SimWorld {
        &self.world
    }
}

/// Perceives the job's shelf with the head camera from in front of the
/// goal's slots.
fn look(fetch: &fetch::SimulatedFetch, program: &ShelfProgram, slots: &[Slot], frame: u64) -> Result<Vec<crate::motion::execute::Seen>, ExecError> {
    crate::motion::execute::perceive_board(fetch, &program.product, crate::motion::execute::slots_centre(slots), frame).map_err(|e| ExecError::Layout(e.to_string()))
}

impl SimulatedRobot {
    /// The robot at the job's shelf, in front of the goal's middle.
    fn at_shelf(&self, job: &RestockJob, program: &ShelfProgram, slots: &[Slot]) -> fetch::SimulatedFetch {
        let scene = self.world.scenes().remove(&shelf_key(job)).unwrap_or_else(|| crate::motion::execute::execution_scene(&job.shelf.geometry));
        let mut fetch = fetch::SimulatedFetch::new(scene, program.product.clone());
        crate::motion::execute::stand_to_perceive(&mut fetch.scene.unit, slots);
        fetch
    }

    fn plan_by_perception(&mut self, job: &RestockJob, program: &ShelfProgram, slots: Vec<Slot>) -> Result<Vec<Slot>, ExecError> {
        let fetch = self.at_shelf(job, program, &slots);
        let frame = self.motion.as_mut().map_or(0, |m| {
            m.frames += 1;
            m.frames
        });
        let seen = look(&fetch, program, &slots, frame);
        self.world.scenes().insert(shelf_key(job), fetch.scene);
        let seen = seen?;
        Ok(slots.into_iter().filter(|s| crate::motion::execute::seen_at(&seen, s, &program.product).is_none()).collect())
    }

    fn place_by_motion(&mut self, job: &RestockJob, program: &ShelfProgram, slot: &Slot) -> Result<(), ExecError> {
        use crate::motion::driver::ArmDriver;
        use crate::motion::execute::{place_one, seen_at, stand_for_slot, torso_for_board, PlaceContext};
        let slots = program.goal.slots(&program.product, &job.shelf.geometry).map_err(|e| ExecError::Layout(e.to_string()))?;
        let mut fetch = self.at_shelf(job, program, &slots);
        let motion = self.motion.as_mut().expect("a motion robot");
        motion.frames += 1;
        let unreachable = |reason: String| ExecError::Unreachable { row: slot.row, column: slot.column, stack: slot.stack, reason };
        let result = (|| {
            let seen = look(&fetch, program, &slots, motion.frames)?;
            if seen_at(&seen, slot, &program.product).is_some() {
                return Err(unreachable("slot already occupied".into()));
            }
            fetch.set_torso(torso_for_board(fetch.scene.unit.board_tops_m[0], &program.product, program.goal.stacks)).map_err(|e| unreachable(e.to_string()))?;
            stand_for_slot(&mut fetch.scene.unit, slot);
            let context = PlaceContext { actions: &program.actions, product: &program.product, slots: &slots, seen: &seen };
            let (action, seconds) = place_one(&mut fetch, &mut motion.ik, &mut motion.rng, &context, slot).map_err(|e| unreachable(e.to_string()))?;
            tracing::debug!(row = slot.row, column = slot.column, stack = slot.stack, action, seconds, "placed by the arm");
            Ok(())
        })();
        self.world.scenes().insert(shelf_key(job), fetch.scene);
        result
    }
}

impl JobExecutor for SimulatedRobot {
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        let slots = program.goal.slots(&program.product, &job.shelf.geometry).map_err(|e| ExecError::Layout(e.to_string()))?;
        if self.motion.is_some() {
            let empty = self.plan_by_perception(job, program, slots)?;
            return Ok(match job.quantity {
                Quantity::Fill => empty,
                Quantity::Items(n) => empty.into_iter().take(usize::from(n)).collect(),
            });
        }
        // "Perceive" the shelf: only empty slots are planned, in fill order.
        let shelves = self.world.shelves();
        let contents = shelves.get(&shelf_key(job));
        let empty = slots.into_iter().filter(|s| contents.is_none_or(|c| !c.contains_key(&(s.row, s.column, s.stack))));
        Ok(match job.quantity {
            Quantity::Fill => empty.collect(),
            Quantity::Items(n) => empty.take(usize::from(n)).collect(),
        })
    }

    fn place(&mut self, job: &RestockJob, program: &ShelfProgram, slot: &Slot) -> Result<Duration, ExecError> {
        if self.motion.is_some() {
            self.place_by_motion(job, program, slot)?;
            self.world.shelves().entry(shelf_key(job)).or_default().insert((slot.row, slot.column, slot.stack), *slot);
            return Ok(self.time_per_item);
        }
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

    /// The demo's robots: perception, the program's actions and the arm,
    /// through the executor interface, until the plan is empty.
    #[test]
    fn a_robot_with_an_arm_fills_the_demo_program() {
        let mut program = program();
        program.goal = crate::sim::demo_tin_cans();
        program.actions = crate::motion::actions::standard_actions(&program.product, &program.goal, false, true, false);
        let job = job(Quantity::Fill);
        let mut robot = SimulatedRobot::with_motion(Duration::ZERO, SimWorld::new(), 1);
        let slots = robot.plan(&job, &program).unwrap();
        assert_eq!(slots.len(), 30);
        for slot in &slots {
            robot.place(&job, &program, slot).unwrap_or_else(|e| panic!("{e}"));
        }
        let left = robot.plan(&job, &program).unwrap();
        let truth: Vec<_> = robot.world.scenes().values().flat_map(|s| s.objects.iter().map(|o| (o.x, o.y, o.stack))).collect();
        assert!(left.is_empty(), "perception sees the shelf full: {left:?}; the scene holds {truth:?}");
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
