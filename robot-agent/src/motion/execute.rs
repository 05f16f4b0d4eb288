//! Executing a shelf program by demonstration (paper Sec. III-E/F): for
//! each item, perceive the shelf (the perception pipeline on the head
//! camera, not the simulator's truth), find the next empty slot of the goal
//! arrangement, shift each demonstrated action to that slot's landmarks,
//! keep the ones that are reachable (IK within limits, and a collision-free
//! joint path through every pose), pick one at random (seeded), and run it
//! through the driver as time-parameterized trajectories.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use protocol::{Action, GripperState, Landmark, Product, Slot};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use super::collision::{finger_half_gap, ArmBody, CollisionWorld, Held, PATH_CHECK_STEP_RAD};
use super::driver::{ArmDriver, DriverError};
use super::ik::{IkConfig, IkSolver};
use super::kinematics::{torso_in_base, ArmJoints};
use super::trajectory::time_parameterize;
use crate::fetch::HeadPose;
use crate::perception::{perceive, PerceptionConfig};
use crate::sim::camera::DepthCamera;
use crate::sim::fetch::SimulatedFetch;
use crate::sim::scene::{to_f32, Solid};

/// Why an item could not be placed; names the slot.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlaceError {
    #[error("slot (row {}, column {}, stack {}): no demonstrated action is reachable there ({reasons})", slot.row, slot.column, slot.stack)]
    Unreachable { slot: Slot, reasons: String },
    #[error("slot (row {}, column {}, stack {}): {error}", slot.row, slot.column, slot.stack)]
    Driver { slot: Slot, error: DriverError },
    #[error("perception failed: {0}")]
    Perception(String),
}

/// A perceived object in board 0's shelf frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    pub x: f64,
    pub y: f64,
    pub stack: u8,
}

/// The torso lift that puts the shoulder 0.3 m above a board at
/// `board_top_m` (more for tall products and stacks, which are held
/// higher): the arm
/// then reaches the front of the board with the gripper level and the back
/// of a 40 cm board with the arm outstretched.
pub fn torso_for_board(board_top_m: f64, product: &Product, stacks: u8) -> f64 {
    let tallest = product.height_m * f64::from(stacks.max(1));
    (board_top_m + 0.3 - 0.786 + (tallest - 0.15).max(0.0)).clamp(0.0, crate::fetch::TORSO_LIFT_RANGE.1)
}

/// Where the robot stands to work on `slot`: the unit's lateral offset
/// that puts the slot just right of the shoulder.
pub fn lateral_for_slot(width_m: f64, slot: &Slot) -> f64 {
    slot.x - width_m / 2.0 - 0.05
}

/// How far from the board's front edge the robot perceives from, and
/// stands for slots near the front.
pub const STANDOFF_M: f64 = 0.70;

/// Moves the robot (the unit, in `base_link`) to work on `slot`: beside
/// it, and closer for slots deep in the shelf so they stay within 0.95 m of
/// the base (the arm's comfortable reach at board height); returns the
/// distance driven.
pub fn stand_for_slot(unit: &mut crate::sim::scene::ShelfUnit, slot: &Slot) -> f64 {
    let (lateral, distance) = (lateral_for_slot(unit.width_m, slot), (0.95 - slot.y).clamp(0.55, STANDOFF_M));
    let driven = (unit.lateral_m - lateral).hypot(unit.distance_m - distance);
    unit.lateral_m = lateral;
    unit.distance_m = distance;
    driven
}

/// Moves the robot to perceive the goal's slots: in front of their middle
/// at the standoff distance; returns the distance driven.
pub fn stand_to_perceive(unit: &mut crate::sim::scene::ShelfUnit, slots: &[Slot]) -> f64 {
    let n = slots.len().max(1) as f64;
    let x = slots.iter().map(|s| s.x).sum::<f64>() / n;
    let lateral = lateral_for_slot(unit.width_m, &Slot { row: 0, column: 0, stack: 0, x, y: 0.0, z: 0.0, theta: 0.0 });
    let driven = (unit.lateral_m - lateral).hypot(unit.distance_m - STANDOFF_M);
    unit.lateral_m = lateral;
    unit.distance_m = STANDOFF_M;
    driven
}

/// The middle of the goal's slots (shelf frame): where the head looks.
pub fn slots_centre(slots: &[Slot]) -> (f64, f64) {
    let n = slots.len().max(1) as f64;
    slots.iter().fold((0.0, 0.0), |(a, b), s| (a + s.x / n, b + s.y / n))
}

/// The slot at a placed object's grid offset from `slot`, among `slots`.
pub fn slot_at<'a>(slots: &'a [Slot], slot: &Slot, (row, column, stack): (i8, i8, i8)) -> Option<&'a Slot> {
    let at = |a: u8, d: i8| i16::from(a) + i16::from(d);
    slots.iter().find(|n| i16::from(n.row) == at(slot.row, row) && i16::from(n.column) == at(slot.column, column) && i16::from(n.stack) == at(slot.stack, stack))
}

/// Perceives board 0 of the fetch's scene with the head camera aimed at
/// `look_at` (shelf frame).
pub fn perceive_board(fetch: &SimulatedFetch, product: &Product, look_at: (f64, f64), seed: u64) -> Result<Vec<Seen>, PlaceError> {
    let frame0 = fetch.scene.unit.shelf_frame(0);
    let target = frame0 * Point3::new(look_at.0, look_at.1, 0.0);
    let head = HeadPose::looking_at(target.coords, crate::perception::bench::PERCEIVE_TORSO_M);
    let frame = DepthCamera::head_camera(head).capture(&fetch.scene, seed);
    let p = perceive(&frame.cloud, Some(&frame.camera_in_base), Some(product), &PerceptionConfig::default()).map_err(|e| PlaceError::Perception(e.to_string()))?;
    let inverse = frame0.inverse();
    Ok(p
        .objects
        .iter()
        .filter(|o| (o.position[2] - frame0.translation.z).abs() < 0.05 + f64::from(o.stack) * product.height_m)
        .map(|o| {
            let local = inverse * Point3::new(o.position[0], o.position[1], o.position[2]);
            Seen { x: local.x, y: local.y, stack: o.stack }
        })
        .collect())
}

/// The perceived object filling `slot`, if any: the same stack level and
/// within a third of the footprint.
pub fn seen_at<'a>(seen: &'a [Seen], slot: &Slot, product: &Product) -> Option<&'a Seen> {
    let reach = product.width_m.min(product.depth_m) / 3.0;
    seen.iter().filter(|s| s.stack == slot.stack && (s.x - slot.x).hypot(s.y - slot.y) < reach).min_by(|a, b| (a.x - slot.x).hypot(a.y - slot.y).total_cmp(&(b.x - slot.x).hypot(b.y - slot.y)))
}

/// The first slot (in filling order) not yet filled whose support is there.
pub fn next_empty<'a>(slots: &'a [Slot], seen: &[Seen], product: &Product) -> Option<&'a Slot> {
    slots.iter().find(|s| seen_at(seen, s, product).is_none())
}

/// Where `landmark` is (in `base_link`) for work on `slot`: the pick
/// station, the shelf at the slot, or the perceived item at the slot's grid
/// offset; `None` when that item is not on the shelf.
pub fn landmark_pose(landmark: Landmark, slot: &Slot, slots: &[Slot], seen: &[Seen], product: &Product, fetch: &SimulatedFetch) -> Option<Isometry3<f64>> {
    let shelf = fetch.scene.unit.shelf_frame(0);
    let at = |x: f64, y: f64, z: f64, theta: f64| shelf * Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta));
    match landmark {
        Landmark::PickStation => Some(fetch.scene.pick_station),
        Landmark::Shelf => Some(at(slot.x, slot.y, slot.z, slot.theta)),
        Landmark::PlacedObject { row, column, stack } => {
            let neighbour = slot_at(slots, slot, (row, column, stack))?;
            let o = seen_at(seen, neighbour, product)?;
            Some(at(o.x, o.y, f64::from(o.stack) * product.height_m, neighbour.theta))
        }
    }
}

/// An action's poses in `base_link` for `slot`, or `None` when a landmark it
/// needs (a neighbour) is not on the shelf.
pub fn resolve(action: &Action, slot: &Slot, slots: &[Slot], seen: &[Seen], product: &Product, fetch: &SimulatedFetch) -> Option<Vec<(Isometry3<f64>, GripperState)>> {
    action.steps.iter().map(|step| Some((landmark_pose(step.landmark, slot, slots, seen, product, fetch)? * step.pose, step.gripper))).collect()
}

/// The joint plan of one action: per demonstrated pose, the joint
/// waypoints that lead there and the gripper state once there.
pub struct Plan {
    pub segments: Vec<(Vec<ArmJoints>, GripperState)>,
}

/// Moves shorter than this between demonstrated poses follow a straight
/// line in space (approaches, placements, pushes); longer ones are
/// transits in joint space.
const CARTESIAN_MOVE_M: f64 = 0.25;
/// Spacing of the poses along a straight move.
const CARTESIAN_STEP_M: f64 = 0.02;

/// Plans `poses` from the fetch's current state; Err(reason) when a pose
/// has no IK solution or a path collides. The landmarks in `poses` come
/// from perception; the occupancy the paths are checked against is the
/// fetch's scene, as a real robot's depth map would give it.
pub fn plan(fetch: &SimulatedFetch, ik: &mut IkSolver, poses: &[(Isometry3<f64>, GripperState)], product: &Product) -> Result<Plan, String> {
    // A straight move can fail from one arm posture and work from another:
    // try the transits' other IK solutions before giving up.
    let mut first_error = None;
    for variant in 0..4 {
        match plan_variant(fetch, ik, poses, product, variant) {
            Ok(plan) => return Ok(plan),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    Err(first_error.expect("tried at least once"))
}

fn plan_variant(fetch: &SimulatedFetch, ik: &mut IkSolver, poses: &[(Isometry3<f64>, GripperState)], product: &Product, variant: usize) -> Result<Plan, String> {
    let scene = &fetch.scene;
    let torso = torso_in_base(fetch.torso_lift());
    let inverse = torso.inverse();
    if fetch.holding() {
        return Err("the gripper already holds an item".into());
    }
    let mut solids = scene.solids();
    let yielding = scene.yielding_to(product);
    // The item this action releases joins the world where it is let go;
    // the fingers may then touch it (to push it), as the simulator allows.
    let released_index = scene.objects.len();
    let mut released = false;
    // The fingers start as the last action left them.
    let mut q = fetch.joints();
    let mut gripper = fetch.gripper_state();
    let mut held: Option<Held> = None;
    let mut previous: Option<Isometry3<f64>> = None;
    let mut segments = Vec::new();
    for (k, (pose, state)) in poses.iter().enumerate() {
        let targets: Vec<Isometry3<f64>> = match previous {
            Some(from) if (pose.translation.vector - from.translation.vector).norm() < CARTESIAN_MOVE_M => {
                let n = ((pose.translation.vector - from.translation.vector).norm() / CARTESIAN_STEP_M).ceil().max(1.0) as usize;
                (1..=n).map(|i| from.lerp_slerp(pose, i as f64 / n as f64)).collect()
            }
            _ => vec![*pose],
        };
        let body = ArmBody::fetch(finger_half_gap(gripper, product, held.is_some()));
        let allowed = if released && held.is_none() { vec![released_index] } else { Vec::new() };
        let world = CollisionWorld { solids: &solids, allowed, yielding: yielding.clone() };
        let chain = if targets.len() > 1 { straight_chain(ik, &inverse, &targets, &q) } else { None };
        let solutions: Vec<ArmJoints> = match chain {
            Some(chain) => chain,
            None if targets.len() > 1 => {
                let end = ik.solve(&(inverse * pose), &q).map_err(|e| format!("pose {k}: {e}"))?;
                if !follows_line(&q, &end.joints, previous.as_ref().expect("a straight move has a start"), pose, fetch.torso_lift()) {
                    return Err(format!("pose {k}: no joint path follows the straight move"));
                }
                vec![end.joints]
            }
            None => transit(ik, &world, &body, held.as_ref(), fetch.torso_lift(), &q, &(inverse * pose), variant).map_err(|e| format!("pose {k}: {e}"))?,
        };
        let mut waypoints = Vec::with_capacity(solutions.len());
        for joints in solutions {
            let solution = super::ik::IkSolution { joints, attempts: 1, steps: 0 };
            if let Some((t, contact)) = world.path_contact(&body, held.as_ref(), fetch.torso_lift(), &q, &solution.joints, PATH_CHECK_STEP_RAD) {
                return Err(format!("path to pose {k} collides at {:.0} %: {contact}", t * 100.0));
            }
            q = solution.joints;
            waypoints.push(q);
        }
        if gripper == GripperState::Open && *state == GripperState::Closed {
            // Closing at the station takes an item; elsewhere (a push with
            // closed fingers) it closes on nothing.
            let square = super::collision::grasped_item_pose(pose, product, &fetch.scene.unit.shelf_frame(0).rotation);
            if fetch.at_pick_station(&square) {
                held = Some(Held::of(product, &(pose.inverse() * square)));
            }
        } else if *state == GripperState::Open {
            if let Some(h) = held.take() {
                solids.push(Solid { shape: h.shape, pose: to_f32(pose) * h.in_gripper, object: Some(released_index) });
                released = true;
            }
        }
        gripper = *state;
        previous = Some(*pose);
        segments.push((waypoints, *state));
    }
    Ok(Plan { segments })
}

/// A collision-free joint path from `q` to some solution for `target`:
/// straight to one of a few IK solutions (roomiest first, or the
/// `variant`-th), or by way of the tucked ready pose.
#[allow(clippy::too_many_arguments)]
fn transit(ik: &mut IkSolver, world: &CollisionWorld<'_>, body: &ArmBody, held: Option<&Held>, torso: f64, q: &ArmJoints, target: &Isometry3<f64>, variant: usize) -> Result<Vec<ArmJoints>, String> {
    let mut candidates = ik.solutions(target, q, 6).map_err(|e| e.to_string())?;
    // Variant k tries the k-th roomiest solution first.
    let k = variant % candidates.len();
    candidates.rotate_left(k);
    let ready = crate::sim::fetch::READY_JOINTS;
    let mut last = String::new();
    for c in &candidates {
        match world.path_contact(body, held, torso, q, c, PATH_CHECK_STEP_RAD) {
            None => return Ok(vec![*c]),
            Some((_, contact)) => last = contact.to_string(),
        }
    }
    if world.path_contact(body, held, torso, q, &ready, PATH_CHECK_STEP_RAD).is_none() {
        for c in &candidates {
            match world.path_contact(body, held, torso, &ready, c, PATH_CHECK_STEP_RAD) {
                None => return Ok(vec![ready, *c]),
                Some((_, contact)) => last = contact.to_string(),
            }
        }
    }
    Err(format!("every joint path of {} solutions collides ({last})", candidates.len()))
}

/// Joints for each pose of a straight move, each a short descent from the
/// one before; `None` when a step would leave the branch.
fn straight_chain(ik: &mut IkSolver, inverse: &Isometry3<f64>, targets: &[Isometry3<f64>], start: &ArmJoints) -> Option<Vec<ArmJoints>> {
    let mut q = *start;
    let mut out = Vec::with_capacity(targets.len());
    for target in targets {
        let s = ik.solve_near(&(inverse * target), &q).ok()?;
        if s.joints.iter().zip(&q).any(|(a, b)| (a - b).abs() > 0.5) {
            return None;
        }
        q = s.joints;
        out.push(q);
    }
    Some(out)
}

/// Whether the straight joint path from `a` to `b` keeps the gripper
/// within 1.5 cm of the straight line between the poses `from` and `to`.
fn follows_line(a: &ArmJoints, b: &ArmJoints, from: &Isometry3<f64>, to: &Isometry3<f64>, torso: f64) -> bool {
    let (p0, p1) = (from.translation.vector, to.translation.vector);
    let line = p1 - p0;
    (0..=10).all(|i| {
        let t = f64::from(i) / 10.0;
        let q: ArmJoints = std::array::from_fn(|j| a[j] + (b[j] - a[j]) * t);
        let p = super::collision::gripper_in_base(torso, &q).translation.vector;
        let along = if line.norm() > 1e-9 { ((p - p0).dot(&line) / line.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
        (p - (p0 + line * along)).norm() <= 0.015
    })
}

/// What one placement works from: the program's actions and product, the
/// goal's slots and what perception saw.
pub struct PlaceContext<'a> {
    pub actions: &'a [Action],
    pub product: &'a Product,
    pub slots: &'a [Slot],
    pub seen: &'a [Seen],
}

/// Fills `slot`: plans every action at it, picks a reachable one at
/// random and executes it. Returns the chosen action's name and the
/// seconds it took.
pub fn place_one(fetch: &mut SimulatedFetch, ik: &mut IkSolver, rng: &mut ChaCha8Rng, context: &PlaceContext<'_>, slot: &Slot) -> Result<(String, f64), PlaceError> {
    let PlaceContext { actions, product, slots, seen } = *context;
    let mut reachable = Vec::new();
    let mut reasons = Vec::new();
    // Where it stands matters near the arm's limits: when nothing is
    // reachable from the planned stance, the robot steps 8 cm either way.
    let stance = fetch.scene.unit.lateral_m;
    let mut stepped = 0.0;
    for offset in [0.0, 0.08, -0.08] {
        fetch.scene.unit.lateral_m = stance + offset;
        stepped = offset;
        for action in actions {
            let Some(poses) = resolve(action, slot, slots, seen, product, fetch) else {
                reasons.push(format!("{}: a landmark is missing", action.name));
                continue;
            };
            match plan(fetch, ik, &poses, product) {
                Ok(p) => reachable.push((action.name.clone(), p)),
                Err(reason) => reasons.push(format!("{}: {reason}", action.name)),
            }
        }
        if !reachable.is_empty() {
            break;
        }
    }
    if reachable.is_empty() {
        fetch.scene.unit.lateral_m = stance;
        // The reasons from the planned stance say most.
        reasons.truncate(actions.len());
        return Err(PlaceError::Unreachable { slot: *slot, reasons: reasons.join("; ") });
    }
    let (name, plan) = reachable.swap_remove(rng.random_range(0..reachable.len()));
    let (seconds, _) = follow_plan(fetch, &plan).map_err(|error| PlaceError::Driver { slot: *slot, error })?;
    // The arm stays where the action left it: the next action's transit
    // starts there and is planned against the shelf as it is then.
    fetch.end_action();
    Ok((name, seconds + stepped.abs() / 0.5))
}

/// Runs `plan` through the driver: each segment as a time-parameterized
/// trajectory, then its gripper command. Returns the seconds it took and
/// the gripper pose reached at the end of each segment.
pub fn follow_plan(fetch: &mut SimulatedFetch, plan: &Plan) -> Result<(f64, Vec<Isometry3<f64>>), DriverError> {
    let mut seconds = 0.0;
    let mut reached = Vec::with_capacity(plan.segments.len());
    let mut grasped = false;
    for (index, (waypoints, state)) in plan.segments.iter().enumerate() {
        tracing::trace!(segment = index, from = ?fetch.joints(), to = ?waypoints.last(), waypoints = waypoints.len(), "segment");
        let mut path = vec![fetch.joints()];
        path.extend(waypoints.iter().copied());
        let trajectory = time_parameterize(&path, 0.6, 10);
        seconds += fetch.follow(&trajectory)?;
        reached.push(super::collision::gripper_in_base(fetch.torso_lift(), &fetch.joints()));
        let closing = fetch.gripper_state() == GripperState::Open && *state == GripperState::Closed;
        seconds += fetch.gripper(*state)?;
        if closing && !grasped {
            // The action's grasp (at the station) came up empty: stop
            // rather than place nothing.
            if !fetch.holding() {
                return Err(DriverError::NothingToGrasp);
            }
            grasped = true;
        }
    }
    Ok((seconds, reached))
}

/// The scene a robot works in at a shelf location of `shelf`'s size: a
/// gondola with the board at 0.80 m and the next one at least 0.75 m above
/// (room for top grasps), 0.70 m in front of the robot, and the pick
/// station (the robot's tote, on a stand) just in front of it on the left.
pub fn execution_scene(shelf: &protocol::ShelfGeometry) -> crate::sim::scene::Scene {
    let mut unit = crate::sim::scene::ShelfUnit::gondola(shelf, 2, 0.80, 0.70);
    unit.board_tops_m[1] = 0.80 + (shelf.clearance_m + 0.02).max(0.75);
    let mut scene = crate::sim::scene::Scene::new(unit);
    scene.pick_station = Isometry3::translation(0.60, 0.20, 0.88);
    scene
}

/// The solver used for execution: the benchmark's tolerance with a budget
/// of attempts, not time (1,000 restarts find a reachable pose; the time
/// limit only guards against a stall), so plans are the same in any build.
pub fn execution_ik(seed: u64) -> IkSolver {
    IkSolver::new(IkConfig { timeout: std::time::Duration::from_secs(2), max_attempts: Some(1000), ..IkConfig::default() }, seed)
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
