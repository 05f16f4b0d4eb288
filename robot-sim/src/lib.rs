//! The simulator: one implementation of the robot's device traits, and the
//! simulated shelves they act on. Nothing on the robot's pipeline
//! (`robot-agent`) depends on it, and the compiler holds that: it is a
//! crate above the pipeline, which it uses for the arm's shapes and the
//! camera's frame type.
//!
//! - [`world`]: [`SimWorld`], the shelves of the simulated stores, shared
//!   by the robots of a process.
//! - [`saved_world`]: those shelves in a file, so a restarted demo finds
//!   them as it left them.
//! - [`scene`]: one shelf location's unit, boards and products as solids.
//! - [`camera`]: the head depth camera, by ray casting.
//! - [`paint`]: the colours the camera sees (labels, package, shelf).
//! - [`clutter`]: the floor, neighbouring bays, a cart and a foreign item.
//! - [`handles`]: mugs, jugs and bottles with handles.
//! - [`sensor`]: what the depth sensor does to the true depth (clean or
//!   structured light).
//! - [`body`]: [`SimulatedFetch`], every device trait over the scene.
//! - [`battery`]: [`SimBattery`], the battery drained by driving and by
//!   items, charged on the dock: the robot's power system.
//! - [`push`]: how released items are pushed and separated.
//! - [`physics`]: the rigid-body world (rapier3d) of the second fidelity.
//! - [`shoppers`]: shoppers taking items, and the truth audits are
//!   measured against.
//! - [`shortcut`]: [`ShortcutRobot`], an executor that puts items straight at
//!   their slots, for the fleet tests.
//!
//! [`SimulatedRobot`] is what the demo runs: the robot's own
//! [`FetchExecutor`] over a [`SimulatedFetch`], whose tote a simulated
//! clerk loads with the job's product.

pub mod battery;
pub mod body;
pub mod camera;
pub mod clutter;
pub mod handles;
pub mod paint;
pub mod physics;
pub mod push;
pub mod saved_world;
pub mod scene;
pub mod sensor;
pub mod shared_world;
pub mod shoppers;
pub mod shortcut;
pub mod world;

use std::time::Duration;

use protocol::messages::robot_to_coordinator::AuditFindings;
use protocol::{RestockJob, ShelfProgram, Slot};

pub use battery::SimBattery;
pub use body::SimulatedFetch;
pub use shared_world::{SharedWorld, SharedWorldRobot};
pub use shoppers::{StoreTally, Taken};
pub use shortcut::ShortcutRobot;
pub use world::SimWorld;

use robot_agent::executor::{ExecError, JobExecutor, Step};
use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};

/// The demo's tin-can arrangement: rows to the board's depth, three
/// columns, stacks of two, all touching (30 cans on a standard board). The
/// demo teaches it; a test here fills it with the arm.
pub fn demo_tin_cans() -> protocol::Arrangement {
    protocol::Arrangement { rows: protocol::Rows::FillDepth, columns: 3, stacks: 2, ..protocol::Arrangement::default() }
}

/// How faithfully the simulator moves what the robot lets go of or
/// touches.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// Released items go straight onto the board; pushes slide them by
    /// the gripper's step ([`body`], [`push`]).
    #[default]
    Kinematic,
    /// A rigid-body world ([`physics`]): items fall, settle, tip and slide.
    Physics,
}

impl Fidelity {
    /// The fidelity a `--physics` flag asks for.
    pub fn physics_if(physics: bool) -> Self {
        if physics {
            Fidelity::Physics
        } else {
            Fidelity::Kinematic
        }
    }
}

/// A simulated Fetch running the robot's executor.
pub struct SimulatedRobot {
    executor: FetchExecutor<SimulatedFetch>,
    /// The demo's pace: wall time each step takes at the least, so the
    /// dashboard has something to watch (the motion's own simulated time
    /// is logged). Taken here: the runtime paces nothing.
    time_per_item: Duration,
    /// Drained as the base drives and the arm handles items.
    battery: SimBattery,
}

impl SimulatedRobot {
    /// A robot in `world` that perceives the shelf and places each item
    /// with the arm, reporting every `time_per_item` (the demo's pace; the
    /// motion's own simulated duration is logged). `seed` makes its
    /// choices and its camera's noise reproducible.
    pub fn new(time_per_item: Duration, world: SimWorld, seed: u64) -> Self {
        let mut body = SimulatedFetch::new(world, protocol::Product::new("empty tote", protocol::Shape::Box, 0.05, 0.05, 0.05).expect("a valid product"));
        body.next_frame_seed = seed.wrapping_mul(1_000_003).wrapping_add(1);
        let config = FetchConfig { ik_seed: seed, choice_seed: seed, ..FetchConfig::default() };
        let battery = SimBattery::new(protocol::EnergyModel::default(), 1.0, 0);
        SimulatedRobot { executor: FetchExecutor::new(body, config), time_per_item, battery }
    }

    /// The same robot with a battery of `model` charged to `charge`.
    pub fn with_battery(mut self, model: protocol::EnergyModel, charge: f32) -> Self {
        self.battery = SimBattery::new(model, charge, 0);
        self
    }

    pub fn battery(&self) -> &SimBattery {
        &self.battery
    }

    pub fn body(&self) -> &SimulatedFetch {
        self.executor.devices()
    }

    /// The same robot, releasing and pushing in the rigid-body world
    /// (`Fidelity::Physics`) or kinematically.
    pub fn with_fidelity(mut self, fidelity: Fidelity) -> Self {
        self.executor.devices_mut().physics = fidelity == Fidelity::Physics;
        self
    }

    /// The body, to change its sensor model or stock.
    pub fn body_mut(&mut self) -> &mut SimulatedFetch {
        self.executor.devices_mut()
    }

    pub fn world(&self) -> &SimWorld {
        self.executor.devices().world()
    }
}

impl JobExecutor for SimulatedRobot {
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        // The clerk fills the tote with the job's product.
        self.executor.devices_mut().stock = program.product.clone();
        self.battery.drive_to(job.shelf.aisle);
        self.executor.plan(job, program)
    }

    fn power(&self) -> Option<std::sync::Arc<dyn robot_agent::devices::PowerSystem>> {
        Some(std::sync::Arc::new(self.battery.clone()))
    }

    fn perceive_shelf(&mut self, product: &protocol::Product) -> Result<Vec<protocol::teach::Placement>, ExecError> {
        self.executor.perceive_shelf(product)
    }

    fn reach_model(&self) -> Option<robot_agent::reach::ReachModel> {
        self.executor.reach_model()
    }

    /// The robot's own audit, scored against the simulator's truth.
    fn audit(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<AuditFindings, ExecError> {
        self.executor.devices_mut().stock = program.product.clone();
        self.battery.drive_to(job.shelf.aisle);
        let before = self.world().audit_truth(job, program);
        let findings = self.executor.audit(job, program)?;
        if let Some(before) = before {
            self.world().record_audit(job, program, before, &findings);
        }
        Ok(findings)
    }

    fn place_next(&mut self, job: &RestockJob, program: &ShelfProgram, todo: &[Slot]) -> Result<Step, ExecError> {
        let started = std::time::Instant::now();
        self.executor.devices_mut().stock = program.product.clone();
        let step = self.executor.place_next(job, program, todo);
        if matches!(step, Ok(Step::Placed { .. })) {
            self.battery.item();
        }
        std::thread::sleep(self.time_per_item.saturating_sub(started.elapsed()));
        step
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::*;
    use robot_agent::fill::FillLoop;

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

    /// The fill loop every path runs, to the end; a fault fails the test.
    fn fill<E: JobExecutor>(robot: &mut E, job: &RestockJob, program: &ShelfProgram, slots: Vec<Slot>) -> FillLoop {
        let mut fill = FillLoop::new(slots);
        while !fill.is_done() {
            fill.on_step(robot.place_next(job, program, fill.todo())).unwrap_or_else(|e| panic!("{} at aisle {}: {e}", program.product.name, job.shelf.aisle));
        }
        fill
    }

    #[test]
    fn fills_every_slot_bottom_up() {
        let mut robot = ShortcutRobot::standalone(Duration::ZERO);
        let (job, program) = (job(Quantity::Fill), program());
        let slots = robot.plan(&job, &program).unwrap();
        assert_eq!(slots.len(), 12);
        let filled = fill(&mut robot, &job, &program, slots);
        assert_eq!((filled.placed, filled.skipped.len()), (12, 0));
        assert_eq!(robot.world().placed(&job), 12);
        assert!(robot.plan(&job, &program).unwrap().is_empty(), "a full shelf needs nothing");
    }

    /// The demo's robots: perception, the program's actions and the arm,
    /// through the executor interface, until the plan is empty.
    #[test]
    fn a_robot_with_an_arm_fills_the_demo_program() {
        let mut program = program();
        program.goal = demo_tin_cans();
        program.actions = robot_agent::motion::actions::standard_actions(&program.product, &program.goal, false, true, false);
        let job = job(Quantity::Fill);
        let mut robot = SimulatedRobot::new(Duration::ZERO, SimWorld::new(), 1);
        let slots = robot.plan(&job, &program).unwrap();
        assert_eq!(slots.len(), 30);
        let filled = fill(&mut robot, &job, &program, slots);
        assert!(filled.skipped.is_empty(), "{:?}", filled.skipped);
        assert_eq!(filled.on_slot.len(), 30, "each item verified by the look after it");
        let left = robot.plan(&job, &program).unwrap();
        let truth: Vec<_> = robot.body().scene().objects.iter().map(|o| (o.x, o.y, o.stack)).collect();
        assert!(left.is_empty(), "perception sees the shelf full: {left:?}; the scene holds {truth:?}");
        assert_eq!(robot.world().placed(&job), 30);
    }

    /// The arm left out over a stocked shelf backs out before it tucks:
    /// the straight joint path to the tucked pose sweeps the forearm
    /// through the boxes (the demo's jobs failed there).
    #[test]
    fn a_robot_moves_on_from_a_stocked_shelf_of_boxes() {
        let world = SimWorld::new();
        let mut robot = SimulatedRobot::new(Duration::ZERO, world, 3);
        let mut boxes = program();
        boxes.product = Product::new("cereal box", Shape::Box, 0.19, 0.07, 0.28).unwrap();
        boxes.goal = Arrangement { rows: Rows::Count(1), columns: 3, column_gap: Gap(0.01), label: LabelOrientation::Front, ..Arrangement::default() };
        boxes.actions = robot_agent::motion::actions::taught_goal_actions(&boxes.product, &boxes.goal);
        let mut cans = program();
        cans.goal = demo_tin_cans();
        cans.actions = robot_agent::motion::actions::taught_goal_actions(&cans.product, &cans.goal);
        let at_aisle = |aisle: u16, quantity: Quantity| {
            let mut job = job(quantity);
            job.shelf.aisle = aisle;
            job
        };
        let jobs = [(at_aisle(1, Quantity::Fill), &cans), (at_aisle(2, Quantity::Fill), &boxes), (at_aisle(3, Quantity::Items(2)), &cans)];
        for (job, program) in &jobs {
            let slots = robot.plan(job, program).unwrap();
            let filled = fill(&mut robot, job, program, slots);
            assert!(filled.skipped.is_empty(), "{} at aisle {}: {:?}", program.product.name, job.shelf.aisle, filled.skipped);
        }
        let placed: Vec<usize> = jobs.iter().map(|(job, _)| robot.world().placed(job)).collect();
        assert_eq!(placed, [30, 3, 2]);
    }

    #[test]
    fn quantity_caps_the_plan() {
        let mut robot = ShortcutRobot::standalone(Duration::ZERO);
        assert_eq!(robot.plan(&job(Quantity::Items(5)), &program()).unwrap().len(), 5);
        assert_eq!(robot.plan(&job(Quantity::Items(99)), &program()).unwrap().len(), 12);
    }

    #[test]
    fn a_second_robot_fills_only_what_the_first_left_empty() {
        let world = SimWorld::new();
        let (job, program) = (job(Quantity::Fill), program());
        let mut first = ShortcutRobot::new(Duration::ZERO, world.clone());
        let planned = first.plan(&job, &program).unwrap();
        fill(&mut first, &job, &program, planned[..5].to_vec());
        let mut second = ShortcutRobot::new(Duration::ZERO, world.clone());
        let rest = second.plan(&job, &program).unwrap();
        assert_eq!(rest.len(), 7);
        fill(&mut second, &job, &program, rest.clone());
        assert_eq!(world.placed(&job), 12);
        // The first robot's plan still holds the slots the second filled:
        // each is skipped, none refilled.
        let stale = fill(&mut first, &job, &program, planned[5..].to_vec());
        assert_eq!((stale.placed, stale.skipped.len()), (0, 7));
        assert!(matches!(first.place_next(&job, &program, &rest[..1]), Ok(Step::FilledMeanwhile { .. })));
        assert_eq!(world.placed(&job), 12);
    }
}
