//! `robot-agent bench-tasks`: the eight tasks of Table II, each taught in
//! code the way a user teaches through the teaching session (the first
//! items demonstrated by hand, the grid specified, confirm) and given the
//! demonstrated actions a user would show, then executed to completion by
//! the simulated Fetch through perception, inference, actions and motion.
//!
//! A run succeeds when the perceived final arrangement matches the goal:
//! every slot filled (centres within 1 cm, on the right stack level),
//! nothing else on the board, and no collision.

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use protocol::teach::{GapClass, Parameter, Placement, RowClass, Value};
use protocol::{Action, ActionStep, Arrangement, GripperState, Landmark, Primitive, Rows, ShelfGeometry, Slot};
use serde::Serialize;

use super::collision::{open_half_gap, top_grasp_offset, FINGER_HALF_THICKNESS_M};
use super::driver::ArmDriver;
use super::execute::{execution_ik, lateral_for_slot, next_empty, perceive_board, place_one, rng, seen_at, torso_for_board, PlaceContext, PlaceError, Seen};
use crate::inference::prior::{Prior, PriorParams};
use crate::inference::session::TeachingSession;
use crate::inference::space::HypothesisSpace;
use crate::sim::fetch::SimulatedFetch;
use crate::sim::scene::{Scene, ShelfUnit};
use crate::tasks::{table_ii, BenchmarkTask};

#[derive(Debug, Clone, Serialize)]
pub struct TaskReport {
    pub id: u8,
    pub runs: usize,
    pub successes: usize,
    pub objects: usize,
    pub max_position_error_m: f64,
    pub collisions: usize,
    pub mean_seconds_simulated: f64,
    /// The first failure's reason, if any run failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_failure: Option<String>,
}

#[derive(Debug, Clone, Serialize)]
pub struct TasksBenchReport {
    pub tasks: Vec<TaskReport>,
}

/// How the gripper holds the product: from the side (pointing into the
/// shelf, fingers across the board) for round products, from the top
/// (fingers across the narrower side of the footprint) for boxes and bags.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Grasp {
    Side,
    Top { fingers_along_depth: bool },
}

impl Grasp {
    fn of(p: &protocol::Product) -> Self {
        if p.shape.round() {
            Grasp::Side
        } else {
            Grasp::Top { fingers_along_depth: p.depth_m <= p.width_m }
        }
    }

    /// The gripper's orientation in the shelf's axes.
    fn rotation(self) -> UnitQuaternion<f64> {
        let (x, y) = match self {
            Grasp::Side => (Vector3::y(), -Vector3::x()),
            Grasp::Top { fingers_along_depth: true } => (-Vector3::z(), Vector3::y()),
            Grasp::Top { fingers_along_depth: false } => (-Vector3::z(), Vector3::x()),
        };
        let m = nalgebra::Matrix3::from_columns(&[x, y, x.cross(&y)]);
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m))
    }

    /// Height of the gripper above the item's centre.
    fn lift(self, p: &protocol::Product) -> f64 {
        match self {
            Grasp::Side => 0.0,
            Grasp::Top { .. } => top_grasp_offset(p),
        }
    }

    /// How far right of the item's right face the gripper's centre sits
    /// when its left side (closed fingers, or the palm if it reaches down
    /// beside the item) touches it.
    fn push_reach(self, p: &protocol::Product) -> f64 {
        let palm_beside = p.height_m > 0.105;
        match self {
            Grasp::Side => open_half_gap(p) + 2.0 * FINGER_HALF_THICKNESS_M,
            Grasp::Top { fingers_along_depth: true } => if palm_beside { 0.035 } else { 0.013 },
            Grasp::Top { fingers_along_depth: false } => if palm_beside { 0.065 } else { CLOSED_HALF_GAP_M + 2.0 * FINGER_HALF_THICKNESS_M },
        }
    }

    /// How far left of the item's centre its open fingers reach (along the
    /// board).
    fn open_reach(self, p: &protocol::Product) -> f64 {
        match self {
            Grasp::Side | Grasp::Top { fingers_along_depth: false } => open_half_gap(p) + 2.0 * FINGER_HALF_THICKNESS_M,
            Grasp::Top { fingers_along_depth: true } => 0.035,
        }
    }
}

/// Half the finger gap with the fingers closed on nothing.
const CLOSED_HALF_GAP_M: f64 = 0.015425;

/// The actions a user demonstrates for `task`: the pick from the station,
/// then placing at the slot from the front (or from the top), and where
/// Table II pushes, placing short of the left neighbour and pushing the item
/// against it. Offsets are in the shelf's axes; the station's frame has the
/// robot's, so its poses are turned by the shelf's yaw.
pub fn demonstrated_actions(task: &BenchmarkTask, goal: &Arrangement, shelf_yaw: &UnitQuaternion<f64>) -> Vec<Action> {
    let p = &task.product;
    let grasp = Grasp::of(p);
    let lift = grasp.lift(p);
    let z = p.height_m / 2.0 + 0.004 + lift;
    let rot = grasp.rotation();
    let at = |x: f64, y: f64, z: f64| Isometry3::from_parts(Translation3::new(x, y, z), rot);
    let at_station = |x: f64, y: f64, z: f64| Isometry3::from_parts(Translation3::from(shelf_yaw * Vector3::new(x, y, z)), shelf_yaw * rot);
    let step = |landmark, pose, gripper| ActionStep { landmark, pose, gripper };
    // Side grasps come in from the front, top grasps from above.
    let approach = match grasp {
        Grasp::Side => (0.0, -0.12, 0.0),
        Grasp::Top { .. } => (0.0, 0.0, 0.10),
    };
    // Where the item waits in front of its slot: side grasps hold it
    // further out, clear of the board's edge with the fingers around it.
    let front = match grasp {
        Grasp::Side => -0.12,
        Grasp::Top { .. } => -0.07,
    };
    let pick = vec![
        step(Landmark::PickStation, at_station(approach.0, approach.1, lift + approach.2), GripperState::Open),
        step(Landmark::PickStation, at_station(0.0, 0.0, lift), GripperState::Closed),
        step(Landmark::PickStation, at_station(0.0, 0.0, lift + 0.08), GripperState::Closed),
    ];
    // Clear of the item before backing out: side grasps slide out, top
    // grasps rise until the fingertips clear its top.
    let rise = match grasp {
        Grasp::Side => 0.0,
        Grasp::Top { .. } => p.height_m / 2.0 - lift + 0.055,
    };
    let leave = |landmark: Landmark, x: f64| {
        let mut steps = Vec::new();
        if rise > 0.0 {
            steps.push(step(landmark, at(x, 0.0, z + rise), GripperState::Open));
        }
        steps.push(step(landmark, at(x, -0.12, z + rise + 0.02), GripperState::Open));
        steps
    };
    let mut place_front = pick.clone();
    place_front.extend([step(Landmark::Shelf, at(0.0, front, z + 0.02), GripperState::Closed), step(Landmark::Shelf, at(0.0, 0.0, z), GripperState::Open)]);
    place_front.extend(leave(Landmark::Shelf, 0.0));
    let mut actions = vec![Action { name: "pick, place from the front".into(), primitives: vec![Primitive::Pick, Primitive::PlaceFront], steps: place_front }];
    if task.primitives.contains(&Primitive::PlaceTop) {
        let mut place_top = pick.clone();
        place_top.extend([
            step(Landmark::Shelf, at(0.0, front, z + 0.08), GripperState::Closed),
            step(Landmark::Shelf, at(0.0, 0.0, z + 0.08), GripperState::Closed),
            step(Landmark::Shelf, at(0.0, 0.0, z), GripperState::Open),
        ]);
        place_top.extend(leave(Landmark::Shelf, 0.0));
        actions = vec![Action { name: "pick, place from the top".into(), primitives: vec![Primitive::Pick, Primitive::PlaceTop], steps: place_top }];
    }
    if task.primitives.contains(&Primitive::PushLeft) {
        // Relative to the left neighbour: released short of its goal, far
        // enough for the opening fingers to clear the neighbour; then the
        // closed gripper comes down on the item's right and pushes it left
        // to its goal (touching: 4 mm past, into the stopped item, to be sure
        // of the contact).
        let pitch = p.width_m + f64::from(goal.column_gap.0.max(0.0));
        let short = pitch + (grasp.open_reach(p) - p.width_m / 2.0 + 0.01).max(0.02);
        let beside = p.width_m / 2.0 + grasp.push_reach(p);
        let press = if goal.column_gap.is_touching() { 0.004 } else { 0.0 };
        let left = Landmark::PlacedObject { row: 0, column: -1, stack: 0 };
        // The push runs at the item's middle (side grasp) or low beside it.
        let low = match grasp {
            Grasp::Side => z,
            Grasp::Top { .. } => 0.05,
        };
        let mut push = pick;
        push.extend([step(left, at(short, front, z + 0.02), GripperState::Closed), step(left, at(short, 0.0, z), GripperState::Open)]);
        push.extend(leave(left, short));
        let closed = match grasp {
            Grasp::Side => GripperState::Open,
            Grasp::Top { .. } => GripperState::Closed,
        };
        push.extend([
            step(left, at(short + beside + 0.01, -0.12, low + 0.02), closed),
            step(left, at(short + beside + 0.01, 0.0, low), closed),
            step(left, at(pitch + beside - press, 0.0, low), closed),
            step(left, at(pitch + beside - press, -0.12, low + 0.02), closed),
        ]);
        actions.push(Action { name: "pick, place from the front, push left".into(), primitives: vec![Primitive::Pick, Primitive::PlaceFront, Primitive::PushLeft], steps: push });
    }
    actions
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

/// The execution scene: a gondola with boards at 0.80 m and 1.55 m, 0.70 m
/// in front of the robot, and the pick station (the robot's tote, on a
/// stand) just in front of it on the left.
pub fn execution_scene() -> Scene {
    let mut unit = ShelfUnit::gondola(&crate::tasks::task_shelf(), 2, 0.80, 0.70);
    unit.board_tops_m[1] = 1.55;
    let mut scene = Scene::new(unit);
    scene.pick_station = Isometry3::translation(0.60, 0.20, 0.88);
    scene
}

/// One run: teach, execute to completion, check.
pub fn run_task(task: &BenchmarkTask, seed: u64) -> Result<(usize, f64, f64), String> {
    let (goal, shelf) = teach(task)?;
    let slots = goal.slots(&task.product, &shelf).map_err(|e| e.to_string())?;
    let truth = task.goal.slots(&task.product, &shelf).map_err(|e| e.to_string())?;
    if slots.len() != truth.len() || slots.iter().zip(&truth).any(|(a, b)| (a.x - b.x).hypot(a.y - b.y) > 0.005 || a.stack != b.stack) {
        return Err(format!("taught {goal}, not the task's goal {}", task.goal));
    }
    let mut fetch = SimulatedFetch::new(execution_scene(), task.product.clone());
    let actions = demonstrated_actions(task, &goal, &fetch.scene.unit.shelf_frame(0).rotation);
    let mut ik = execution_ik(seed);
    let mut choose = rng(seed ^ 0xac7);
    let centre = {
        let n = slots.len() as f64;
        slots.iter().fold((0.0, 0.0), |(a, b), s| (a + s.x / n, b + s.y / n))
    };
    fetch.set_torso(torso_for_board(fetch.scene.unit.board_tops_m[0], &task.product)).map_err(|e| e.to_string())?;
    let look = |fetch: &SimulatedFetch, k: u64| -> Result<Vec<Seen>, String> { perceive_board(fetch, &task.product, centre, seed.wrapping_mul(31).wrapping_add(k)).map_err(|e| e.to_string()) };
    for k in 0..(slots.len() as u64 + 3) {
        // Perceive from in front of the arrangement, then work from in
        // front of the slot.
        fetch.scene.unit.lateral_m = lateral_for_slot(fetch.scene.unit.width_m, &Slot { x: centre.0, ..slots[0] });
        let seen = look(&fetch, k)?;
        let Some(slot) = next_empty(&slots, &seen, &task.product).copied() else { break };
        tracing::debug!(task = task.id, item = k, row = slot.row, column = slot.column, stack = slot.stack, seen = ?seen, "next slot");
        let lateral = lateral_for_slot(fetch.scene.unit.width_m, &slot);
        fetch.simulated_s += (fetch.scene.unit.lateral_m - lateral).abs() / 0.5;
        fetch.scene.unit.lateral_m = lateral;
        let context = PlaceContext { actions: &actions, product: &task.product, slots: &slots, seen: &seen };
        let (action, _) = place_one(&mut fetch, &mut ik, &mut choose, &context, &slot).map_err(|e: PlaceError| e.to_string())?;
        let truth: Vec<(f64, f64, u8)> = fetch.scene.objects.iter().map(|o| (o.x, o.y, o.stack)).collect();
        tracing::debug!(task = task.id, item = k, action, objects = ?truth, "placed");
    }
    fetch.scene.unit.lateral_m = lateral_for_slot(fetch.scene.unit.width_m, &Slot { x: centre.0, ..slots[0] });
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
        return Err(format!("an item {:.1} mm off its slot", worst * 1000.0));
    }
    Ok((slots.len(), worst, fetch.simulated_s))
}

pub fn run(runs: usize, seed: u64, only: Option<u8>) -> TasksBenchReport {
    let mut tasks = Vec::new();
    for task in table_ii().into_iter().filter(|t| only.is_none_or(|id| id == t.id)) {
        let mut report = TaskReport { id: task.id, runs, successes: 0, objects: 0, max_position_error_m: 0.0, collisions: 0, mean_seconds_simulated: 0.0, first_failure: None };
        let mut seconds = 0.0;
        for r in 0..runs {
            match run_task(&task, seed.wrapping_add(r as u64 * 7919 + u64::from(task.id))) {
                Ok((objects, error, s)) => {
                    report.successes += 1;
                    report.objects = objects;
                    report.max_position_error_m = report.max_position_error_m.max(error);
                    seconds += s;
                }
                Err(reason) => {
                    if reason.starts_with("collisions") {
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
        let (objects, error, seconds) = run_task(&task(1), 3).expect("task 1 succeeds");
        assert_eq!(objects, 4);
        assert!(error < 0.01 && seconds > 0.0, "{error} m, {seconds} s");
    }

    /// Touching cans: each is released short and pushed against its left
    /// neighbour (found by perception), so pushes work in the simulator.
    #[test]
    fn touching_cans_are_pushed_into_place() {
        let (objects, error, _) = run_task(&task(3), 5).expect("task 3 succeeds");
        assert_eq!(objects, 4);
        assert!(error < 0.01, "{error} m");
    }

    #[test]
    fn the_ready_pose_is_clear_and_a_gripper_in_the_board_is_not() {
        let scene = execution_scene();
        let solids = scene.solids();
        let world = CollisionWorld { solids: &solids, allowed: Vec::new(), yielding: Vec::new() };
        let body = ArmBody::fetch(FINGER_OPEN_HALF_M);
        assert_eq!(world.contact(&body, None, 0.3, &READY_JOINTS), None);
        // The gripper 1 cm down into the board, pointing in.
        let inside = scene.unit.shelf_frame(0) * Isometry3::from_parts(Translation3::new(0.5, 0.1, -0.01), Grasp::Side.rotation());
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
        let mut fetch = SimulatedFetch::new(execution_scene(), can.clone());
        fetch.set_torso(0.3).unwrap();
        let mut ik = execution_ik(2);
        let torso = torso_in_base(0.3).inverse();
        let station = Isometry3::from_parts(fetch.scene.pick_station.translation, fetch.scene.unit.shelf_frame(0).rotation * Grasp::Side.rotation());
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
        let above = fetch.scene.unit.shelf_frame(0) * Isometry3::from_parts(Translation3::new(0.5 - lateral, 0.1, can.height_m / 2.0 + 0.01), Grasp::Side.rotation());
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
        let mut fetch = SimulatedFetch::new(execution_scene(), t.product.clone());
        fetch.set_torso(0.3).unwrap();
        let actions = demonstrated_actions(&t, &t.goal, &fetch.scene.unit.shelf_frame(0).rotation);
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
