//! `robot-agent bench-tasks`: the eight tasks of Table II, each taught in
//! code the way a user teaches through the teaching session (the first
//! items demonstrated by hand, the grid specified, confirm) and given the
//! demonstrated actions a user would show, then executed to completion by
//! the simulated Fetch through perception, inference, actions and motion.
//!
//! A run succeeds when the perceived final arrangement matches the goal:
//! every slot filled (centres within 1 cm, on the right stack level),
//! nothing else on the board, and no collision. Under physics
//! (`--physics`) the world's truth decides as well: after settling, every
//! item within 1 cm and 10° of its slot and tilted under 5°, nothing
//! dropped and no neighbour moved over 1 cm; a final look that sees an
//! item just over 1 cm off while the truth holds is counted beside the
//! successes (`perceived_off_slot`), not as a failure.

use std::collections::BTreeMap;
use std::sync::Arc;

use goal_inference::prior::{Prior, PriorParams};
use goal_inference::session::TeachingSession;
use goal_inference::space::HypothesisSpace;
use protocol::teach::{GapClass, Parameter, Placement, RowClass, Value};
use protocol::{Action, Arrangement, Landmark, Primitive, Product, Rows, ShelfGeometry, ShelfLocation, ShelfProgram, Slot, StoreId};
use serde::Serialize;

use super::fleet_path::FleetPath;
use super::task_outcome::{check_final, check_settled, FailureKind, RunFailure};
use super::tasks::{table_ii, task_shelf, BenchmarkTask};
use robot_agent::devices::{BaseDriver, FetchDevices, Site};
use robot_agent::executor::ExecError;
use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};
use robot_agent::fill::{FillLoop, SkipReason};
use robot_agent::motion::actions::standard_actions;
use robot_agent::motion::demonstration::{assign, landmark_sites, record, DemonstrationError, Shown};
use robot_agent::motion::execute::{execution_ik, resolve, slot_at, stance_for_slot, PlaceContext};
use robot_agent::motion::ik::IkSolver;
use robot_sim::clutter::add_clutter;
use robot_sim::scene::{execution_scene, Scene};
use robot_sim::sensor::SensorModel;
use robot_sim::{Fidelity, SimulatedFetch};

#[derive(Debug, Clone, Serialize)]
pub struct TaskReport {
    pub id: u8,
    pub runs: usize,
    pub successes: usize,
    pub objects: usize,
    pub max_position_error_m: f64,
    pub collisions: usize,
    pub mean_seconds_simulated: f64,
    /// Wall-clock seconds per item placed, over the successful runs.
    pub wall_s_per_item: f64,
    /// How often each demonstrated action was chosen, over the successful
    /// runs (an action the arm could not be guided through is absent).
    pub actions_used: BTreeMap<String, usize>,
    /// Placements made again at a slot already worked on (the shelf, as
    /// perceived, still showed it empty or its item off), over every run.
    pub retries: usize,
    /// Slots placed and slots the final look verified, over the
    /// successful runs.
    pub placed: usize,
    pub verified: usize,
    /// The failed runs by why they failed.
    pub failures: BTreeMap<FailureKind, usize>,
    /// Under physics: successful runs (every item placed, by the world's
    /// truth) whose final look saw an item more than 1 cm off its slot.
    pub perceived_off_slot: usize,
    /// The first failure's reason, if any run failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_failure: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TasksBenchReport {
    /// `fleet`: every run a job through the coordinator and an agent.
    pub path: BenchPath,
    pub sensor: SensorModel,
    pub driver: BenchDriver,
    pub fidelity: Fidelity,
    pub tasks: Vec<TaskReport>,
}

/// What the user's hand does for `task`'s actions (see
/// [`standard_actions`]): the poses relative to the landmarks the user has
/// in mind.
pub fn shown_actions(task: &BenchmarkTask, goal: &Arrangement) -> Vec<Action> {
    let nest = task.primitives.contains(&Primitive::PushLeftFront);
    standard_actions(&task.product, goal, task.primitives.contains(&Primitive::PlaceTop), nest || task.primitives.contains(&Primitive::PushLeft), nest)
}

/// The shelf location the benchmark works at.
pub fn bench_site() -> Site {
    Site { store: StoreId::new("bench").expect("a valid id"), shelf: ShelfLocation { aisle: 1, bay: 1, board: 1, geometry: task_shelf() } }
}

/// A simulated Fetch at the bench site in front of `scene`, its camera's
/// next frame drawn from `frame_seed`, running the robot's executor.
pub fn bench_executor(scene: Scene, product: &Product, frame_seed: u64, config: FetchConfig) -> FetchExecutor<SimulatedFetch> {
    bench_executor_with(scene, product, frame_seed, config, SensorModel::Clean, &[])
}

/// The same, seen by `sensor` (and, for the realistic one, in a cluttered
/// store; `slots` keep the foreign item clear of the goal).
pub fn bench_executor_with(
    scene: Scene,
    product: &Product,
    frame_seed: u64,
    config: FetchConfig,
    sensor: SensorModel,
    slots: &[Slot],
) -> FetchExecutor<SimulatedFetch> {
    FetchExecutor::new(bench_body(scene, product, frame_seed, sensor, slots), config)
}

/// The simulated Fetch of [`bench_executor_with`].
pub fn bench_body(scene: Scene, product: &Product, frame_seed: u64, sensor: SensorModel, slots: &[Slot]) -> SimulatedFetch {
    bench_body_of(scene, product, frame_seed, sensor, slots, Fidelity::Kinematic)
}

/// [`bench_body`] at a given fidelity.
pub fn bench_body_of(mut scene: Scene, product: &Product, frame_seed: u64, sensor: SensorModel, slots: &[Slot], fidelity: Fidelity) -> SimulatedFetch {
    if sensor.cluttered() {
        add_clutter(&mut scene, product, slots);
    }
    let mut body = SimulatedFetch::at(scene, bench_site(), product.clone());
    body.noise = sensor.noise();
    body.next_frame_seed = frame_seed;
    body.physics = fidelity == Fidelity::Physics;
    body
}

/// How the bench's executor reaches the simulated Fetch.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub enum BenchDriver {
    /// The simulator's devices in this process.
    InProcess,
    /// Through the ROS drivers, the Fetch served on this ROS master.
    Ros(String),
}

/// Which loop a run goes through.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BenchPath {
    /// The product's path: a job through a coordinator and a robot agent
    /// (the runtime and executor a robot runs), over loopback Zenoh.
    #[default]
    Fleet,
    /// The executor's fill loop called directly, beside the fleet (the
    /// previous measurement, for comparison; the ROS driver runs here).
    Direct,
}

/// What filling the goal did: how often each action was chosen, and how
/// many placements were at a slot already worked on.
#[derive(Debug, Default)]
struct Filled {
    actions_used: BTreeMap<String, usize>,
    retries: usize,
}

/// Fills the goal with the fill loop every path runs
/// ([`robot_agent::fill::FillLoop`] over
/// [`FetchExecutor::place_next_at`], as a fleet job does): look, place at
/// the next slot left, look again; a slot still seen empty is placed
/// again within the loop's bound. A slot the loop skips fails the run
/// with the skip's reason (on Table II's empty shelf nothing else fills
/// a slot, and every slot must be reached).
fn fill_all<D: FetchDevices>(robot: &mut FetchExecutor<D>, program: &ShelfProgram, slots: &[Slot]) -> Result<Filled, RunFailure> {
    let site = bench_site();
    let mut fill = FillLoop::new(slots.to_vec());
    while !fill.is_done() {
        let step = robot.place_next_at(&site, program, slots, fill.todo());
        fill.on_step(step).map_err(|e| RunFailure::of_exec(&e).with_retries(usize::from(fill.retries)))?;
    }
    let retries = usize::from(fill.retries);
    if let Some((slot, reason)) = fill.skipped.first() {
        let error = match reason {
            SkipReason::Unreachable(why) => ExecError::Unreachable { row: slot.row, column: slot.column, stack: slot.stack, reason: why.clone() },
            other => ExecError::Unreachable { row: slot.row, column: slot.column, stack: slot.stack, reason: other.to_string() },
        };
        return Err(RunFailure::of_exec(&error).with_retries(retries));
    }
    Ok(Filled { actions_used: fill.actions_used, retries })
}

/// The actions a user demonstrates for `task` toward `goal` (its `slots`):
/// each shown once with the simulated arm, kinesthetically, at the first
/// slot where its landmarks are on the shelf (the slots before it filled).
/// The saved poses are assigned to their nearest landmarks by the
/// heuristic, and the steps the user meant for another landmark (the
/// pushes, relative to the left neighbour) are reassigned, as on the
/// teaching page.
pub fn demonstrated_actions(task: &BenchmarkTask, goal: &Arrangement, slots: &[Slot], seed: u64) -> Result<Vec<Action>, String> {
    let mut ik = execution_ik(seed ^ 0xde30);
    let mut actions = Vec::new();
    for shown in shown_actions(task, goal) {
        if let Some(action) = demonstrate(task, goal, slots, seed, &mut ik, &shown)? {
            actions.push(action);
        }
    }
    if actions.is_empty() {
        return Err(format!("task {}: no action could be demonstrated", task.id));
    }
    Ok(actions)
}

/// Shows `shown` where the arm reaches: the first slot with its landmarks
/// on the shelf, or the next such one; stepping aside, like the executor,
/// when the arm cannot reach from where the robot stands. `None` when the
/// arm cannot be guided through it anywhere (the user could not show it,
/// so it is not part of the program).
fn demonstrate(task: &BenchmarkTask, goal: &Arrangement, slots: &[Slot], seed: u64, ik: &mut IkSolver, shown: &Action) -> Result<Option<Action>, String> {
    let product = &task.product;
    let has_landmarks = |k: usize| {
        shown.steps.iter().all(|step| match step.landmark {
            Landmark::PlacedObject { row, column, stack } => slot_at(&slots[..k], &slots[k], (row, column, stack)).is_some(),
            _ => true,
        })
    };
    let site = bench_site();
    for k in (0..slots.len()).filter(|&k| has_landmarks(k)) {
        let mut scene = execution_scene(&task_shelf());
        for s in &slots[..k] {
            scene.place(product, 0, s.x, s.y, s.theta);
        }
        let mut robot = bench_executor(scene, product, seed.wrapping_add(k as u64), FetchConfig::default());
        let seen = robot.look_from_front(&site, product, slots).map_err(|e| e.to_string())?;
        robot.torso_to_work(product, goal.stacks).map_err(|e| e.to_string())?;
        robot.go_to(&site, stance_for_slot(site.shelf.geometry.width_m, &slots[k]), product).map_err(|e| e.to_string())?;
        let stance = robot.devices().stance();
        let context = PlaceContext { actions: std::slice::from_ref(shown), product, slots, seen: &seen };
        let mut demo = Err(DemonstrationError::Unreachable(format!("no slot has the landmarks of {}", shown.name)));
        for offset in [0.0, 0.08, -0.08] {
            let step = robot_agent::devices::Stance { lateral_m: stance.lateral_m + offset, ..stance };
            robot.devices_mut().drive_to(&site, step).map_err(|e| e.to_string())?;
            let frames = robot.landmark_frames();
            let Some(poses) = resolve(shown, &slots[k], &context, &frames) else { break };
            let pick = robot.config().pick_station;
            demo = record(robot.devices_mut(), ik, pick, &Shown { name: &shown.name, primitives: &shown.primitives, poses: &poses }, product);
            if !matches!(demo, Err(DemonstrationError::Unreachable(_))) {
                break;
            }
        }
        if matches!(demo, Err(DemonstrationError::Unreachable(_))) {
            continue;
        }
        let demo = demo.map_err(|e| format!("{}: {e}", shown.name))?;
        let sites = landmark_sites(&slots[k], &context, &robot.landmark_frames());
        let by_heuristic = assign(&demo, &sites, &[]).map_err(|e| format!("{}: {e}", shown.name))?;
        let reassigned: Vec<(usize, Landmark)> = by_heuristic
            .steps
            .iter()
            .zip(&shown.steps)
            .enumerate()
            .filter(|(_, (got, meant))| got.landmark != meant.landmark)
            .map(|(i, (_, meant))| (i, meant.landmark))
            .collect();
        tracing::debug!(task = task.id, action = shown.name, slot = k, reassigned = reassigned.len(), "demonstrated");
        return assign(&demo, &sites, &reassigned).map(Some).map_err(|e| format!("{}: {e}", shown.name));
    }
    tracing::warn!(task = task.id, action = shown.name, "the action cannot be demonstrated; left out");
    Ok(None)
}

/// A shelf as deep as `goal`'s rows need, so "rows to depth" (the
/// paper's n = 2) holds exactly the Table II row count.
pub fn teaching_shelf(task: &BenchmarkTask) -> ShelfGeometry {
    let base = task_shelf();
    let slots = task.goal.slots(&task.product, &base).expect("Table II fits");
    let depth = slots.iter().map(|s| s.y).fold(0.0, f64::max) + task.product.depth_m / 2.0 + 0.0005;
    ShelfGeometry { depth_m: depth.min(base.depth_m), ..base }
}

/// Teaches `task` through a teaching session: the first items placed by
/// hand at their goal positions, then the grid specified, then confirm.
pub fn teach(task: &BenchmarkTask) -> Result<(Arrangement, ShelfGeometry), String> {
    let shelf = teaching_shelf(task);
    let space = Arc::new(HypothesisSpace::new(true));
    let prior = Arc::new(Prior::table_i(&space, PriorParams::default()));
    let mut session = TeachingSession::new(space, prior, task.product.clone(), shelf).map_err(|e| e.to_string())?;
    let slots = task.goal.slots(&task.product, &shelf).map_err(|e| e.to_string())?;
    // The user shows the first item, its neighbour in the next row and in
    // the next column, and one stacked on it: enough to see each gap.
    let first = slots[0];
    let shown: Vec<&Slot> = std::iter::once(&first)
        // (In staggered layouts the next row's item is offset; the user
        // specifies the rows instead.)
        .chain(slots.iter().find(|s| task.goal.layout == protocol::Layout::Grid && s.row != first.row && s.column == first.column && s.stack == 0))
        .chain(slots.iter().find(|s| s.column != first.column && s.row == first.row && s.stack == 0))
        .chain(slots.iter().find(|s| s.stack == 1 && s.row == first.row && s.column == first.column))
        .collect();
    for s in shown {
        session.demonstrate(Placement { x: s.x, y: s.y, theta: s.theta, stack: s.stack }).map_err(|e| e.to_string())?;
    }
    let g = &task.goal;
    let rows = match g.rows {
        Rows::Count(1) => RowClass::One,
        _ => RowClass::Fill,
    };
    let gap = |d: f32| if d.abs() < 0.002 { GapClass::Touching } else { GapClass::Spaced };
    let specs = [
        (Parameter::Rows, Value::Rows(rows)),
        (Parameter::Columns, Value::Count(g.columns)),
        (Parameter::Stacks, Value::Count(g.stacks)),
        (Parameter::Layout, Value::Layout(g.layout)),
        (Parameter::RowGap, Value::Gap(gap(g.row_gap.0))),
        (Parameter::ColumnGap, Value::Gap(gap(g.column_gap.0))),
    ];
    for (parameter, value) in specs {
        // A parameter the demonstrations already fixed may refuse a
        // redundant specification; the ranking keeps what it had then.
        let _ = session.specify(parameter, value);
    }
    let goal = session.confirm().map_err(|e| e.to_string())?;
    Ok((goal, shelf))
}

/// A successful run.
#[derive(Debug, Clone)]
pub struct TaskRun {
    pub objects: usize,
    /// The largest distance of a perceived item from its slot.
    pub max_error_m: f64,
    pub seconds_simulated: f64,
    /// Wall-clock seconds of the execution (teaching and demonstration
    /// aside).
    pub wall_s: f64,
    /// How often each demonstrated action was chosen.
    pub actions_used: BTreeMap<String, usize>,
    /// Placements at a slot already worked on.
    pub retries: usize,
    /// Slots placed, and those the run's own final look verified (the
    /// fleet path's job reports both; the direct loop counts its own).
    pub placed: usize,
    pub verified: usize,
    /// Under physics: the items were placed, but the final look saw one
    /// more than 1 cm off its slot (why).
    pub perceived_off: Option<String>,
}

/// The program a benchmark run executes.
fn bench_program(task: &BenchmarkTask, goal: Arrangement, actions: Vec<Action>) -> ShelfProgram {
    let site = bench_site();
    ShelfProgram {
        id: protocol::ProgramId::new(format!("table-ii-{}", task.id)).expect("a valid id"),
        version: 1,
        product: task.product.clone(),
        goal,
        actions,
        provenance: protocol::Provenance {
            robot: protocol::RobotId::new("bench").expect("a valid id"),
            store: site.store,
            taught_at_ms: 0,
            parent_version: None,
        },
    }
}

/// One run: teach, demonstrate the actions, execute to completion, check.
pub fn run_task(task: &BenchmarkTask, seed: u64, sensor: SensorModel) -> Result<TaskRun, RunFailure> {
    run_task_on(task, seed, sensor, &BenchDriver::InProcess, Fidelity::Kinematic)
}

/// [`run_task`], the execution through `driver`, in the direct loop.
pub fn run_task_on(task: &BenchmarkTask, seed: u64, sensor: SensorModel, driver: &BenchDriver, fidelity: Fidelity) -> Result<TaskRun, RunFailure> {
    run_task_via(task, seed, sensor, driver, fidelity, None)
}

/// [`run_task_on`], as a job through `fleet` when given (the in-process
/// driver only).
pub fn run_task_via(
    task: &BenchmarkTask,
    seed: u64,
    sensor: SensorModel,
    driver: &BenchDriver,
    fidelity: Fidelity,
    fleet: Option<&mut FleetPath>,
) -> Result<TaskRun, RunFailure> {
    let teaching = |e: String| RunFailure::new(FailureKind::Teaching, e);
    let (goal, shelf) = teach(task).map_err(teaching)?;
    let slots = goal.slots(&task.product, &shelf).map_err(|e| teaching(e.to_string()))?;
    let truth = task.goal.slots(&task.product, &shelf).map_err(|e| teaching(e.to_string()))?;
    if slots.len() != truth.len() || slots.iter().zip(&truth).any(|(a, b)| (a.x - b.x).hypot(a.y - b.y) > 0.005 || a.stack != b.stack) {
        return Err(teaching(format!("taught {goal}, not the task's goal {}", task.goal)));
    }
    let program = bench_program(task, goal, demonstrated_actions(task, &goal, &slots, seed).map_err(teaching)?);
    let frames_from = seed.wrapping_mul(31);
    let config = FetchConfig { ik_seed: seed, choice_seed: seed ^ 0xac7, ..FetchConfig::default() };
    let body = bench_body_of(execution_scene(&task_shelf()), &task.product, frames_from, sensor, &truth, fidelity);
    let site = bench_site();
    let started = std::time::Instant::now();
    let look = |e: robot_agent::executor::ExecError| RunFailure::of_exec(&e);
    let mut counted = None;
    let (filled, seen, body) = match driver {
        BenchDriver::InProcess if fleet.is_some() => {
            let fleet = fleet.expect("checked");
            let robot = Arc::new(std::sync::Mutex::new(FetchExecutor::new(body, config)));
            let done = fleet.run_job(&program, shelf, robot.clone())?;
            let mut robot = Arc::try_unwrap(robot).ok().expect("the agent has stopped").into_inner().unwrap_or_else(|p| p.into_inner());
            let retries = usize::try_from(done.placements).unwrap_or(usize::MAX).saturating_sub(usize::from(done.record.progress.placed));
            if !matches!(done.record.state, protocol::JobState::Completed { .. }) {
                return Err(super::fleet_path::failure_of(&done.record).with_retries(retries));
            }
            if let Some(skipped) = done.record.outcome.skipped.first() {
                let reason = format!("row {}, column {}, stack {} skipped: {}", skipped.slot.row, skipped.slot.column, skipped.slot.stack, skipped.reason);
                return Err(RunFailure::new(FailureKind::Unreachable, reason).with_retries(retries));
            }
            counted = Some((usize::from(done.record.progress.placed), done.record.outcome.verified.map_or(0, usize::from), done.wall_s));
            robot.devices_mut().next_frame_seed = frames_from.wrapping_add(999);
            let seen = robot.look_from_front(&site, &task.product, &slots).map_err(look)?;
            (Filled { actions_used: done.actions_used, retries }, seen, robot.into_devices())
        }
        BenchDriver::InProcess => {
            let mut robot = FetchExecutor::new(body, config);
            let filled = fill_all(&mut robot, &program, &slots)?;
            robot.devices_mut().next_frame_seed = frames_from.wrapping_add(999);
            let seen = robot.look_from_front(&site, &task.product, &slots).map_err(look)?;
            (filled, seen, robot.into_devices())
        }
        #[cfg(not(feature = "ros"))]
        BenchDriver::Ros(_) => return Err(RunFailure::new(FailureKind::Device, "this build has no ROS drivers (feature `ros`)")),
        #[cfg(feature = "ros")]
        BenchDriver::Ros(master) => super::tasks_ros::over_ros(master, body, config, |robot| {
            let filled = fill_all(robot, &program, &slots)?;
            let seen = robot.look_from_front(&site, &task.product, &slots).map_err(look)?;
            Ok((filled, seen))
        })
        .map(|((filled, seen), body)| (filled, seen, body))?,
    };
    let (placed, verified, wall_s) = counted.unwrap_or((slots.len(), slots.len(), started.elapsed().as_secs_f64()));
    let body = &body;
    let retries = filled.retries;
    if !body.collisions.is_empty() {
        return Err(RunFailure::new(FailureKind::Collision, format!("collisions: {}", body.collisions.join("; "))).with_retries(retries));
    }
    let look = check_final(&seen, &slots, &task.product, &body.scene()).map_err(|f| f.with_retries(retries));
    // Under physics the world's truth says whether the items were placed
    // (the criterion), and a look that sees one over 1 cm off is
    // reported beside it. Without physics the scene is exact, and the look
    // decides.
    if fidelity == Fidelity::Physics {
        let disturbed = (body.disturbed, body.first_disturbed.as_deref());
        check_settled(&body.scene(), &slots, &task.product, body.dropped, disturbed).map_err(|f| f.with_retries(retries))?;
    }
    let look = look?;
    let perceived_off = match (fidelity, look.off_slot) {
        (_, None) => None,
        (Fidelity::Physics, Some(off)) => Some(off.reason),
        (Fidelity::Kinematic, Some(off)) => return Err(off.with_retries(retries)),
    };
    let worst = look.worst_m;
    Ok(TaskRun {
        objects: slots.len(),
        max_error_m: worst,
        seconds_simulated: body.simulated_s,
        wall_s,
        actions_used: filled.actions_used,
        retries,
        placed,
        verified,
        perceived_off,
    })
}

pub fn run(
    runs: usize,
    seed: u64,
    only: Option<u8>,
    sensor: SensorModel,
    driver: &BenchDriver,
    fidelity: Fidelity,
    path: BenchPath,
) -> Result<TasksBenchReport, String> {
    let path = if *driver == BenchDriver::InProcess { path } else { BenchPath::Direct };
    let mut fleet = if path == BenchPath::Fleet { Some(FleetPath::start()?) } else { None };
    let mut tasks = Vec::new();
    for task in table_ii().into_iter().filter(|t| only.is_none_or(|id| id == t.id)) {
        let mut report = TaskReport {
            id: task.id,
            runs,
            successes: 0,
            objects: 0,
            max_position_error_m: 0.0,
            collisions: 0,
            mean_seconds_simulated: 0.0,
            wall_s_per_item: 0.0,
            actions_used: BTreeMap::new(),
            retries: 0,
            placed: 0,
            verified: 0,
            failures: BTreeMap::new(),
            perceived_off_slot: 0,
            first_failure: None,
        };
        let (mut seconds, mut wall, mut items) = (0.0, 0.0, 0);
        for r in 0..runs {
            match run_task_via(&task, seed.wrapping_add(r as u64 * 7919 + u64::from(task.id)), sensor, driver, fidelity, fleet.as_mut()) {
                Ok(done) => {
                    report.successes += 1;
                    report.placed += done.placed;
                    report.verified += done.verified;
                    wall += done.wall_s;
                    items += done.objects;
                    report.objects = done.objects;
                    report.max_position_error_m = report.max_position_error_m.max(done.max_error_m);
                    seconds += done.seconds_simulated;
                    report.retries += done.retries;
                    if let Some(why) = &done.perceived_off {
                        report.perceived_off_slot += 1;
                        eprintln!("task {} run {r}: placed, but perceived off: {why}", task.id);
                    }
                    for (action, n) in done.actions_used {
                        *report.actions_used.entry(action).or_insert(0) += n;
                    }
                }
                Err(failure) => {
                    if failure.kind == FailureKind::Collision {
                        report.collisions += 1;
                    }
                    report.retries += failure.retries;
                    *report.failures.entry(failure.kind).or_insert(0) += 1;
                    eprintln!("task {} run {r}: {failure}", task.id);
                    report.first_failure.get_or_insert(failure.to_string());
                }
            }
        }
        report.mean_seconds_simulated = if report.successes > 0 { seconds / report.successes as f64 } else { 0.0 };
        report.wall_s_per_item = if items > 0 { wall / items as f64 } else { 0.0 };
        tasks.push(report);
    }
    Ok(TasksBenchReport { path, sensor, driver: driver.clone(), fidelity, tasks })
}
