//! The robot's pipeline (perception, inference, landmark-shifted actions,
//! planning and execution) run on the simulator's devices: Table II tasks
//! end to end, demonstrations, grasps, releases and unreachable slots.

use evaluation::tasks::{table_ii, task_shelf, BenchmarkTask};
use evaluation::tasks_bench::{bench_executor, bench_site, run_task, shown_actions, TaskRun};
use nalgebra::{Isometry3, Translation3};
use protocol::GripperState;
use protocol::Slot;
use robot_agent::devices::{ArmDriver, BaseDriver, GripperDriver, Occupancy, TorsoDriver};
use robot_agent::fetch_executor::FetchConfig;
use robot_agent::motion::actions::{standard_actions, Grasp};
use robot_agent::motion::collision::{finger_half_gap, ArmBody, CollisionWorld, FINGER_OPEN_HALF_M};
use robot_agent::motion::demonstration::{assign, landmark_sites, record, Shown};
use robot_agent::motion::execute::{execution_ik, resolve, stance_for_slot, PlaceContext};
use robot_agent::motion::kinematics::{torso_in_base, READY_JOINTS};
use robot_agent::motion::trajectory::time_parameterize;
use robot_sim::scene::execution_scene;
use robot_sim::sensor::SensorModel;

fn task(id: u8) -> BenchmarkTask {
    table_ii().into_iter().find(|t| t.id == id).unwrap()
}

/// Perception, inference, landmark-shifted actions and motion, end to
/// end: four cans, 2 cm apart in depth.
#[test]
fn table_ii_task_1_runs_end_to_end() {
    let TaskRun { objects, max_error_m: error, seconds_simulated: seconds, .. } = run_task(&task(1), 3, SensorModel::Realistic).expect("task 1 succeeds");
    assert_eq!(objects, 4);
    assert!(error < 0.01 && seconds > 0.0, "{error} m, {seconds} s");
}

/// Touching cans: each is released short and pushed against its left
/// neighbour (found by perception), so pushes work in the simulator.
#[test]
fn touching_cans_are_pushed_into_place() {
    let TaskRun { objects, max_error_m: error, .. } = run_task(&task(3), 5, SensorModel::Realistic).expect("task 3 succeeds");
    assert_eq!(objects, 4);
    assert!(error < 0.01, "{error} m");
}

/// Interleaved bags touch row to row: the gripper pinches each by its
/// top seam, so the fingers fit between them.
#[test]
fn interleaved_bags_are_placed_by_their_seam() {
    let TaskRun { objects, max_error_m: error, .. } = run_task(&task(8), 2, SensorModel::Realistic).expect("task 8 succeeds");
    assert_eq!(objects, 6);
    assert!(error < 0.01, "{error} m");
}

/// Off-grid cans pushed into the hollows: after each push the fingers
/// stay closed, and the next transit is planned with them closed.
#[test]
fn off_grid_cans_are_pushed_into_the_hollows() {
    let TaskRun { objects, max_error_m: error, .. } = run_task(&task(6), 4, SensorModel::Realistic).expect("task 6 succeeds");
    assert_eq!(objects, 9);
    assert!(error < 0.01, "{error} m");
}

#[test]
fn the_fingers_close_to_touching_and_pinch_a_seam() {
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
    let inside = scene.unit.shelf_frame(0) * Isometry3::from_parts(Translation3::new(0.5, 0.1, -0.01), Grasp::Side.rotation());
    let q = execution_ik(1).solve(&(torso_in_base(0.3).inverse() * inside), &READY_JOINTS).expect("reachable").joints;
    let contact = world.contact(&body, None, 0.3, &q).expect("inside the board");
    assert_eq!(contact.object, None, "{contact}");
}

/// An item handed over at the station goes where the gripper takes it
/// and, released, settles on the board.
#[test]
fn a_grasped_item_follows_the_gripper_and_settles_on_release() {
    let can = task(1).product;
    let mut robot = bench_executor(execution_scene(&task_shelf()), &can, 1, FetchConfig::default());
    let fetch = robot.devices_mut();
    fetch.set_torso(0.3).unwrap();
    let mut ik = execution_ik(2);
    let torso = torso_in_base(0.3).inverse();
    let board = fetch.board_frame();
    let station = Isometry3::from_parts(fetch.scene().pick_station.translation, board.rotation * Grasp::Side.rotation());
    let mut go = |fetch: &mut robot_sim::SimulatedFetch, target: &Isometry3<f64>| {
        let q = ik.solve(&(torso * target), &fetch.joints()).unwrap().joints;
        // Teleport-free: a real trajectory, but through free space here.
        let t = time_parameterize(&[fetch.joints(), q], 1.0, 5);
        assert!(fetch.scene().objects.is_empty());
        let _ = fetch.follow(&t);
    };
    go(fetch, &station);
    fetch.gripper(GripperState::Closed).unwrap();
    assert!(fetch.holding());
    let lateral = fetch.stance().lateral_m;
    let above = board * Isometry3::from_parts(Translation3::new(0.5 - lateral, 0.1, can.height_m / 2.0 + 0.01), Grasp::Side.rotation());
    go(fetch, &above);
    fetch.gripper(GripperState::Open).unwrap();
    assert!(!fetch.holding());
    let scene = fetch.scene();
    let placed = &scene.objects[0];
    assert_eq!((placed.board, placed.stack, placed.z), (0, 0, 0.0));
    assert!((placed.x - (0.5 - lateral)).abs() < 1e-6 && (placed.y - 0.1).abs() < 1e-6, "({}, {})", placed.x, placed.y);
}

/// A slot out of the arm's reach is an error naming the slot and why,
/// not a loop or a panic.
#[test]
fn an_unreachable_slot_names_the_slot_and_the_reason() {
    let t = task(1);
    let mut robot = bench_executor(execution_scene(&task_shelf()), &t.product, 1, FetchConfig::default());
    robot.devices_mut().set_torso(0.3).unwrap();
    let actions = shown_actions(&t, &t.goal);
    // The robot stands at the board's middle; the slot is at its far
    // right corner, at the back: beyond the arm's reach.
    let slot = Slot { row: 0, column: 9, stack: 0, x: 0.99, y: 0.39, z: 0.0, theta: 0.0 };
    let context = PlaceContext { actions: &actions, product: &t.product, slots: &[slot], seen: &[] };
    let error = robot.place_one(&bench_site(), &context, &slot).unwrap_err();
    let text = error.to_string();
    assert!(text.contains("row 0, column 9, stack 0") && text.contains("no demonstrated action is reachable"), "{text}");
    assert!(robot.devices().scene().objects.is_empty());
    assert!(robot.devices().obstacles().objects == 0);
}

/// Recorded with the simulated arm at the first slot of Table II's task 1
/// and assigned by the heuristic, a pick and place from the front comes out
/// as the user meant it: the pick at the station, the placement at the
/// shelf, the same offsets to a tenth of a millimetre.
#[test]
fn a_recorded_demonstration_gives_back_the_action_shown() {
    let task = task(1);
    let shelf = task_shelf();
    let slots = task.goal.slots(&task.product, &shelf).unwrap();
    let shown = standard_actions(&task.product, &task.goal, false, false, false).remove(0);
    let site = bench_site();
    let mut robot = bench_executor(execution_scene(&shelf), &task.product, 1, FetchConfig::default());
    robot.torso_to_work(&task.product, 1).unwrap();
    robot.go_to(&site, stance_for_slot(shelf.width_m, &slots[0]), &task.product).unwrap();
    let seen = robot.perceive(&task.product, (slots[0].x, slots[0].y)).unwrap();
    robot.torso_to_work(&task.product, 1).unwrap();
    let context = PlaceContext { actions: std::slice::from_ref(&shown), product: &task.product, slots: &slots, seen: &seen };
    let poses = resolve(&shown, &slots[0], &context, &robot.landmark_frames()).unwrap();
    let pick = robot.config().pick_station;
    let demo =
        record(robot.devices_mut(), &mut execution_ik(1), pick, &Shown { name: &shown.name, primitives: &shown.primitives, poses: &poses }, &task.product)
            .unwrap();
    assert_eq!(robot.devices().scene().objects.len(), 1, "the demonstration placed the item");
    let action = assign(&demo, &landmark_sites(&slots[0], &context, &robot.landmark_frames()), &[]).unwrap();
    assert_eq!(action.steps.len(), shown.steps.len());
    for (got, meant) in action.steps.iter().zip(&shown.steps) {
        assert_eq!((got.landmark, got.gripper), (meant.landmark, meant.gripper));
        assert!(got.pose.translation.vector.metric_distance(&meant.pose.translation.vector) < 1e-4, "{got:?} for {meant:?}");
    }
}
