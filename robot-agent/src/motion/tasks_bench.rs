//! `robot-agent bench-tasks`: the eight tasks of Table II, each taught in
//! code the way a user teaches through the teaching session (the first
//! items demonstrated by hand, the grid specified, confirm) and given the
//! demonstrated actions a user would show, then executed to completion by
//! the simulated Fetch through perception, inference, actions and motion.
//!
//! A run succeeds when the perceived final arrangement matches the goal:
//! every slot filled (centres within 1 cm, on the right stack level),
//! nothing else on the board, and no collision.

use std::collections::BTreeMap;
use std::sync::Arc;

use protocol::teach::{GapClass, Parameter, Placement, RowClass, Value};
use protocol::{Action, Arrangement, Landmark, Primitive, Rows, ShelfGeometry, Slot};
use serde::Serialize;

use super::actions::standard_actions;
use super::driver::ArmDriver;
use super::demonstration::{assign, landmark_sites, record, DemonstrationError};
use super::execute::{execution_scene, execution_ik, next_empty, perceive_board, place_one, resolve, rng, seen_at, slot_at, slots_centre, stand_for_slot, stand_to_perceive, torso_for_board, PlaceContext, PlaceError, Seen};
use crate::inference::prior::{Prior, PriorParams};
use crate::inference::session::TeachingSession;
use crate::inference::space::HypothesisSpace;
use crate::sim::fetch::SimulatedFetch;
use crate::tasks::{table_ii, task_shelf, BenchmarkTask};

#[derive(Debug, Clone, Serialize)]
pub struct TaskReport {
    pub id: u8,
    pub runs: usize,
    pub successes: usize,
    pub objects: usize,
    pub max_position_error_m: f64,
    pub collisions: usize,
    pub mean_seconds_simulated: f64,
    /// How often each demonstrated action was chosen, over the successful
    /// runs (an action the arm could not be guided through is absent).
    pub actions_used: BTreeMap<String, usize>,
    /// The first failure's reason, if any run failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_failure: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TasksBenchReport {
    pub tasks: Vec<TaskReport>,
}

/// What the user's hand does for `task`'s actions (see
/// [`standard_actions`]): the poses relative to the landmarks the user has
/// in mind.
pub fn shown_actions(task: &BenchmarkTask, goal: &Arrangement) -> Vec<Action> {
    let nest = task.primitives.contains(&Primitive::PushLeftFront);
    standard_actions(&task.product, goal, task.primitives.contains(&Primitive::PlaceTop), nest || task.primitives.contains(&Primitive::PushLeft), nest)
}

/// The actions a user demonstrates for `task` toward `goal` (its `slots`):
/// each shown once with the simulated arm, kinesthetically, at the first
/// slot where its landmarks are on the shelf (the slots before it filled).
/// The saved poses are assigned to their nearest landmarks by the
/// heuristic, and the steps the user meant for another landmark (the
/// pushes, relative to the left neighbour) are reassigned, as on the
/// teaching page.
pub fn demonstrated_actions(task: &BenchmarkTask, goal: &Arrangement, slots: &[Slot], seed: u64) -> Result<Vec<Action>, String> {
    let product = &task.product;
    let mut ik = execution_ik(seed ^ 0xde30);
    let centre = slots_centre(slots);
    shown_actions(task, goal)
        .iter()
        .map(|shown| {
            let has_landmarks = |k: usize| {
                shown.steps.iter().all(|step| match step.landmark {
                    Landmark::PlacedObject { row, column, stack } => slot_at(&slots[..k], &slots[k], (row, column, stack)).is_some(),
                    _ => true,
                })
            };
            // The user shows it where the arm reaches: the first slot with
            // its landmarks on the shelf, or the next such one; stepping
            // aside, like the executor, when the arm cannot reach from
            // where the robot stands.
            let mut demo = Err(DemonstrationError::Unreachable(format!("no slot has the landmarks of {}", shown.name)));
            let mut at = None;
            for k in (0..slots.len()).filter(|&k| has_landmarks(k)) {
                let mut scene = execution_scene(&task_shelf());
                for s in &slots[..k] {
                    scene.place(product, 0, s.x, s.y, s.theta);
                }
                let mut fetch = SimulatedFetch::new(scene, product.clone());
                fetch.set_torso(torso_for_board(fetch.scene.unit.board_tops_m[0], product, goal.stacks)).map_err(|e| e.to_string())?;
                stand_to_perceive(&mut fetch.scene.unit, slots);
                let seen = perceive_board(&fetch, product, centre, seed.wrapping_add(k as u64)).map_err(|e| e.to_string())?;
                stand_for_slot(&mut fetch.scene.unit, &slots[k]);
                let stance = fetch.scene.unit.lateral_m;
                for offset in [0.0, 0.08, -0.08] {
                    fetch.scene.unit.lateral_m = stance + offset;
                    let Some(poses) = resolve(shown, &slots[k], slots, &seen, product, &fetch) else { break };
                    demo = record(&mut fetch, &mut ik, &shown.name, &shown.primitives, &poses, product);
                    if !matches!(demo, Err(DemonstrationError::Unreachable(_))) {
                        break;
                    }
                }
                if !matches!(demo, Err(DemonstrationError::Unreachable(_))) {
                    at = Some((k, fetch, seen));
                    break;
                }
            }
            // An action the arm cannot be guided through anywhere is not
            // part of the program (the user could not show it).
            if let Err(DemonstrationError::Unreachable(reason)) = &demo {
                tracing::warn!(task = task.id, action = shown.name, reason, "the action cannot be demonstrated; left out");
                return Ok(None);
            }
            let demo = demo.map_err(|e| format!("{}: {e}", shown.name))?;
            let (k, fetch, seen) = at.expect("a recorded demonstration has its slot");
            let sites = landmark_sites(&fetch, &slots[k], slots, &seen, product);
            let by_heuristic = assign(&demo, &sites, &[]).map_err(|e| format!("{}: {e}", shown.name))?;
            let reassigned: Vec<(usize, Landmark)> =
                by_heuristic.steps.iter().zip(&shown.steps).enumerate().filter(|(_, (got, meant))| got.landmark != meant.landmark).map(|(i, (_, meant))| (i, meant.landmark)).collect();
            tracing::debug!(task = task.id, action = shown.name, slot = k, reassigned = reassigned.len(), "demonstrated");
            assign(&demo, &sites, &reassigned).map(Some).map_err(|e| format!("{}: {e}", shown.name))
        })
        .collect::<Result<Vec<Option<Action>>, String>>()
        .and_then(|shown| {
            let actions: Vec<Action> = shown.into_iter().flatten().collect();
            if actions.is_empty() {
                Err(format!("task {}: no action could be demonstrated", task.id))
            } else {
                Ok(actions)
            }
        })
}

/// A shelf as deep as `goal`'s rows need, so "rows to depth" (the
/// paper's n = 2) holds exactly the Table II row count.
pub fn teaching_shelf(task: &BenchmarkTask) -> ShelfGeometry {
    let base = crate::tasks::task_shelf();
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

/// The base's driving speed between stances (m/s).
const BASE_SPEED: f64 = 0.5;

/// A successful run.
#[derive(Debug, Clone)]
pub struct TaskRun {
    pub objects: usize,
    /// The largest distance of a perceived item from its slot.
    pub max_error_m: f64,
    pub seconds_simulated: f64,
    /// How often each demonstrated action was chosen.
    pub actions_used: BTreeMap<String, usize>,
}

/// One run: teach, demonstrate the actions, execute to completion, check.
pub fn run_task(task: &BenchmarkTask, seed: u64) -> Result<TaskRun, String> {
    let (goal, shelf) = teach(task)?;
    let slots = goal.slots(&task.product, &shelf).map_err(|e| e.to_string())?;
    let truth = task.goal.slots(&task.product, &shelf).map_err(|e| e.to_string())?;
    if slots.len() != truth.len() || slots.iter().zip(&truth).any(|(a, b)| (a.x - b.x).hypot(a.y - b.y) > 0.005 || a.stack != b.stack) {
        return Err(format!("taught {goal}, not the task's goal {}", task.goal));
    }
    let actions = demonstrated_actions(task, &goal, &slots, seed)?;
    let mut fetch = SimulatedFetch::new(execution_scene(&task_shelf()), task.product.clone());
    let mut ik = execution_ik(seed);
    let mut choose = rng(seed ^ 0xac7);
    let mut actions_used = BTreeMap::new();
    let centre = slots_centre(&slots);
    fetch.set_torso(torso_for_board(fetch.scene.unit.board_tops_m[0], &task.product, goal.stacks)).map_err(|e| e.to_string())?;
    let look = |fetch: &SimulatedFetch, k: u64| -> Result<Vec<Seen>, String> { perceive_board(fetch, &task.product, centre, seed.wrapping_mul(31).wrapping_add(k)).map_err(|e| e.to_string()) };
    for k in 0..(slots.len() as u64 + 3) {
        // Perceive from in front of the arrangement, then work from in
        // front of the slot.
        fetch.simulated_s += stand_to_perceive(&mut fetch.scene.unit, &slots) / BASE_SPEED;
        let seen = look(&fetch, k)?;
        let Some(slot) = next_empty(&slots, &seen, &task.product).copied() else { break };
        tracing::debug!(task = task.id, item = k, row = slot.row, column = slot.column, stack = slot.stack, seen = ?seen, "next slot");
        fetch.simulated_s += stand_for_slot(&mut fetch.scene.unit, &slot) / BASE_SPEED;
        let context = PlaceContext { actions: &actions, product: &task.product, slots: &slots, seen: &seen };
        let (action, _) = place_one(&mut fetch, &mut ik, &mut choose, &context, &slot).map_err(|e: PlaceError| e.to_string())?;
        *actions_used.entry(action.clone()).or_insert(0) += 1;
        let truth: Vec<(f64, f64, u8)> = fetch.scene.objects.iter().map(|o| (o.x, o.y, o.stack)).collect();
        tracing::debug!(task = task.id, item = k, action, objects = ?truth, "placed");
    }
    stand_to_perceive(&mut fetch.scene.unit, &slots);
    let seen = look(&fetch, 999)?;
    if !fetch.collisions.is_empty() {
        return Err(format!("collisions: {}", fetch.collisions.join("; ")));
    }
    let mut worst: f64 = 0.0;
    for s in &slots {
        let Some(o) = seen_at(&seen, s, &task.product) else { return Err(format!("slot (row {}, column {}, stack {}) empty at the end", s.row, s.column, s.stack)) };
        worst = worst.max((o.x - s.x).hypot(o.y - s.y));
    }
    if seen.len() != slots.len() {
        return Err(format!("{} objects on the board for {} slots", seen.len(), slots.len()));
    }
    if worst > 0.01 {
        // What the simulator knows, for the report: is it the item or the
        // perception of it that is off?
        let truth = slots.iter().map(|s| fetch.scene.objects.iter().filter(|o| o.stack == s.stack).map(|o| (o.x - s.x).hypot(o.y - s.y)).fold(f64::INFINITY, f64::min)).fold(0.0, f64::max);
        return Err(format!("an item {:.1} mm off its slot as perceived ({:.1} mm in the simulator)", worst * 1000.0, truth * 1000.0));
    }
    Ok(TaskRun { objects: slots.len(), max_error_m: worst, seconds_simulated: fetch.simulated_s, actions_used })
}

pub fn run(runs: usize, seed: u64, only: Option<u8>) -> TasksBenchReport {
    let mut tasks = Vec::new();
    for task in table_ii().into_iter().filter(|t| only.is_none_or(|id| id == t.id)) {
        let mut report = TaskReport { id: task.id, runs, successes: 0, objects: 0, max_position_error_m: 0.0, collisions: 0, mean_seconds_simulated: 0.0, actions_used: BTreeMap::new(), first_failure: None };
        let mut seconds = 0.0;
        for r in 0..runs {
            match run_task(&task, seed.wrapping_add(r as u64 * 7919 + u64::from(task.id))) {
                Ok(done) => {
                    report.successes += 1;
                    report.objects = done.objects;
                    report.max_position_error_m = report.max_position_error_m.max(done.max_error_m);
                    seconds += done.seconds_simulated;
                    for (action, n) in done.actions_used {
                        *report.actions_used.entry(action).or_insert(0) += n;
                    }
                }
                Err(reason) => {
                    if reason.starts_with("collisions") || reason.contains("the arm hit something") {
                        report.collisions += 1;
                    }
                    report.first_failure.get_or_insert(reason);
                }
            }
        }
        report.mean_seconds_simulated = if report.successes > 0 { seconds / report.successes as f64 } else { 0.0 };
        tasks.push(report);
    }
    TasksBenchReport { tasks }
}
#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3};
    use protocol::GripperState;
    use crate::motion::collision::{ArmBody, CollisionWorld, FINGER_OPEN_HALF_M};
    use crate::motion::execute::execution_ik;
    use crate::motion::kinematics::torso_in_base;
    use crate::sim::fetch::READY_JOINTS;

    fn task(id: u8) -> BenchmarkTask {
        table_ii().into_iter().find(|t| t.id == id).unwrap()
    }

    /// Perception, inference, landmark-shifted actions and motion, end to
    /// end: four cans, 2 cm apart in depth.
    #[test]
    fn table_ii_task_1_runs_end_to_end() {
        let TaskRun { objects, max_error_m: error, seconds_simulated: seconds, .. } = run_task(&task(1), 3).expect("task 1 succeeds");
        assert_eq!(objects, 4);
        assert!(error < 0.01 && seconds > 0.0, "{error} m, {seconds} s");
    }

    /// Touching cans: each is released short and pushed against its left
    /// neighbour (found by perception), so pushes work in the simulator.
    #[test]
    fn touching_cans_are_pushed_into_place() {
        let TaskRun { objects, max_error_m: error, .. } = run_task(&task(3), 5).expect("task 3 succeeds");
        assert_eq!(objects, 4);
        assert!(error < 0.01, "{error} m");
    }

    /// Interleaved bags touch row to row: the gripper pinches each by its
    /// top seam, so the fingers fit between them.
    #[test]
    fn interleaved_bags_are_placed_by_their_seam() {
        let TaskRun { objects, max_error_m: error, .. } = run_task(&task(8), 2).expect("task 8 succeeds");
        assert_eq!(objects, 6);
        assert!(error < 0.01, "{error} m");
    }

    /// Off-grid cans pushed into the hollows: after each push the fingers
    /// stay closed, and the next transit is planned with them closed.
    #[test]
    fn off_grid_cans_are_pushed_into_the_hollows() {
        let TaskRun { objects, max_error_m: error, .. } = run_task(&task(6), 4).expect("task 6 succeeds");
        assert_eq!(objects, 9);
        assert!(error < 0.01, "{error} m");
    }

    #[test]
    fn the_fingers_close_to_touching_and_pinch_a_seam() {
        use crate::motion::collision::{finger_half_gap, FINGER_OPEN_HALF_M};
        let can = task(1).product;
        let bag = task(8).product;
        assert_eq!(finger_half_gap(GripperState::Closed, &can, false), 0.0, "closed on nothing");
        assert!((finger_half_gap(GripperState::Closed, &can, true) - can.width_m / 2.0).abs() < 1e-9);
        assert!(finger_half_gap(GripperState::Closed, &bag, true) < 0.005, "a bag is held by its thin seam");
        assert!(finger_half_gap(GripperState::Open, &bag, false) < bag.depth_m / 2.0, "open around the seam, within the bag's outline");
        let wide = protocol::Product { width_m: 0.3, depth_m: 0.3, ..can };
        assert_eq!(finger_half_gap(GripperState::Open, &wide, false), FINGER_OPEN_HALF_M, "the Fetch opens to 10 cm");
    }

    #[test]
    fn the_ready_pose_is_clear_and_a_gripper_in_the_board_is_not() {
        let scene = execution_scene(&task_shelf());
        let solids = scene.solids();
        let world = CollisionWorld { solids: &solids, allowed: Vec::new(), yielding: Vec::new() };
        let body = ArmBody::fetch(FINGER_OPEN_HALF_M);
        assert_eq!(world.contact(&body, None, 0.3, &READY_JOINTS), None);
        // The gripper 1 cm down into the board, pointing in.
        let inside = scene.unit.shelf_frame(0) * Isometry3::from_parts(Translation3::new(0.5, 0.1, -0.01), crate::motion::actions::Grasp::Side.rotation());
        let q = execution_ik(1).solve(&(torso_in_base(0.3).inverse() * inside), &READY_JOINTS).expect("reachable").joints;
        let contact = world.contact(&body, None, 0.3, &q).expect("inside the board");
        assert_eq!(contact.object, None, "{contact}");
    }

    /// An item handed over at the station goes where the gripper takes it
    /// and, released, settles on the board.
    #[test]
    fn a_grasped_item_follows_the_gripper_and_settles_on_release() {
        use crate::motion::driver::ArmDriver;
        use crate::motion::trajectory::time_parameterize;
        let can = task(1).product;
        let mut fetch = SimulatedFetch::new(execution_scene(&task_shelf()), can.clone());
        fetch.set_torso(0.3).unwrap();
        let mut ik = execution_ik(2);
        let torso = torso_in_base(0.3).inverse();
        let station = Isometry3::from_parts(fetch.scene.pick_station.translation, fetch.scene.unit.shelf_frame(0).rotation * crate::motion::actions::Grasp::Side.rotation());
        let mut go = |fetch: &mut SimulatedFetch, target: &Isometry3<f64>| {
            let q = ik.solve(&(torso * target), &fetch.joints()).unwrap().joints;
            // Teleport-free: a real trajectory, but through free space here.
            let t = time_parameterize(&[fetch.joints(), q], 1.0, 5);
            fetch.scene.objects.is_empty().then_some(()).unwrap();
            let _ = fetch.follow(&t);
        };
        go(&mut fetch, &station);
        fetch.gripper(GripperState::Closed).unwrap();
        assert!(fetch.holding());
        let lateral = fetch.scene.unit.lateral_m;
        let above = fetch.scene.unit.shelf_frame(0) * Isometry3::from_parts(Translation3::new(0.5 - lateral, 0.1, can.height_m / 2.0 + 0.01), crate::motion::actions::Grasp::Side.rotation());
        go(&mut fetch, &above);
        fetch.gripper(GripperState::Open).unwrap();
        assert!(!fetch.holding());
        let placed = &fetch.scene.objects[0];
        assert_eq!((placed.board, placed.stack, placed.z), (0, 0, 0.0));
        assert!((placed.x - (0.5 - lateral)).abs() < 1e-6 && (placed.y - 0.1).abs() < 1e-6, "({}, {})", placed.x, placed.y);
    }

    /// A slot out of the arm's reach is an error naming the slot and why,
    /// not a loop or a panic.
    #[test]
    fn an_unreachable_slot_names_the_slot_and_the_reason() {
        let t = task(1);
        let mut fetch = SimulatedFetch::new(execution_scene(&task_shelf()), t.product.clone());
        fetch.set_torso(0.3).unwrap();
        let actions = shown_actions(&t, &t.goal);
        // The robot stands at the board's middle; the slot is at its far
        // right corner, at the back: beyond the arm's reach.
        let slot = Slot { row: 0, column: 9, stack: 0, x: 0.99, y: 0.39, z: 0.0, theta: 0.0 };
        let context = PlaceContext { actions: &actions, product: &t.product, slots: &[slot], seen: &[] };
        let error = crate::motion::execute::place_one(&mut fetch, &mut execution_ik(1), &mut crate::motion::execute::rng(1), &context, &slot).unwrap_err();
        let text = error.to_string();
        assert!(text.contains("row 0, column 9, stack 0") && text.contains("no demonstrated action is reachable"), "{text}");
        assert!(fetch.scene.objects.is_empty());
    }
}
