//! Planning one action: per demonstrated pose, a collision-free joint path
//! there (transits in joint space by way of a few IK solutions or the
//! tucked pose; straight moves in 2 cm steps), checked against the robot's
//! planning scene.

use nalgebra::{Isometry3, UnitQuaternion};
use protocol::{GripperState, Product};

use super::collision::{finger_half_gap, grasped_item_pose, gripper_in_base, ArmBody, CollisionWorld, Held, PATH_CHECK_STEP_RAD};
use super::ik::{check_reach, IkError, IkSolution, IkSolver};
use super::kinematics::{torso_in_base, ArmJoints, READY_JOINTS};
use crate::devices::Obstacles;
use crate::solids::{to_f32, Solid};

/// The joint plan of one action: per demonstrated pose, the joint
/// waypoints that lead there and the gripper state once there.
pub struct Plan {
    pub segments: Vec<(Vec<ArmJoints>, GripperState)>,
}

/// The arm as a plan starts from it: as the last action left it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmStart {
    pub joints: ArmJoints,
    pub torso_lift_m: f64,
    pub gripper: GripperState,
    pub holding: bool,
}

/// What a plan is checked against and where items come from.
pub struct PlanningWorld<'a> {
    pub obstacles: &'a Obstacles,
    /// The pick station (the robot's tote) in `base_link`: closing the
    /// gripper there takes an item.
    pub pick_station: Isometry3<f64>,
    /// The board frame's rotation in `base_link`: a grasped item is held
    /// upright and square to the shelf.
    pub shelf_rotation: UnitQuaternion<f64>,
}

/// Whether an item grasped with its centre at `item` is at the pick
/// station.
pub fn at_pick_station(pick_station: &Isometry3<f64>, item: &Isometry3<f64>) -> bool {
    (item.translation.vector - pick_station.translation.vector).norm() < 0.03
}

/// Moves shorter than this between demonstrated poses follow a straight
/// line in space (approaches, placements, pushes); longer ones are
/// transits in joint space.
const CARTESIAN_MOVE_M: f64 = 0.25;
/// Spacing of the poses along a straight move.
const CARTESIAN_STEP_M: f64 = 0.02;

/// Plans `poses` from `start`; Err(reason) when a pose has no IK solution
/// or a path collides. The landmarks in `poses` come from perception; the
/// occupancy the paths are checked against is the planning scene's.
pub fn plan(
    start: &ArmStart,
    world: &PlanningWorld<'_>,
    ik: &mut IkSolver,
    poses: &[(Isometry3<f64>, GripperState)],
    product: &Product,
) -> Result<Plan, String> {
    // A pose past the arm's reach fails every variant: say so before
    // planning the poses ahead of it.
    let inverse = torso_in_base(start.torso_lift_m).inverse();
    for (k, (pose, _)) in poses.iter().enumerate() {
        check_reach(&(inverse * pose)).map_err(|e| format!("pose {k}: {e}"))?;
    }
    first_variant(|variant| plan_variant(start, world, ik, poses, product, variant))
}

/// The first of a plan's variants that works. A straight move can fail
/// from one arm posture and work from another: the transits' other IK
/// solutions are tried before giving up. A pose the IK's whole search found
/// no solution for fails the others too. The error is the first variant's.
fn first_variant(mut attempt: impl FnMut(usize) -> Result<Plan, Failure>) -> Result<Plan, String> {
    let mut first_error = None;
    for variant in 0..4 {
        match attempt(variant) {
            Ok(plan) => return Ok(plan),
            Err(Failure::NoSolution(e)) => return Err(first_error.unwrap_or(e)),
            Err(Failure::Path(e)) => {
                first_error.get_or_insert(e);
            }
        }
    }
    Err(first_error.expect("tried at least once"))
}

/// Why one variant of a plan failed.
enum Failure {
    /// A pose has no joint solution: no other variant has one either.
    NoSolution(String),
    /// A path collides or leaves a straight line: another IK solution
    /// on the way may not.
    Path(String),
}

fn no_solution(k: usize, e: IkError) -> Failure {
    Failure::NoSolution(format!("pose {k}: {e}"))
}

impl From<String> for Failure {
    fn from(reason: String) -> Self {
        Failure::Path(reason)
    }
}

/// The state a plan tracks from pose to pose.
struct Planning {
    solids: Vec<Solid>,
    yielding: Vec<usize>,
    /// The index the released item takes among the objects.
    released_index: usize,
    released: bool,
    q: ArmJoints,
    gripper: GripperState,
    held: Option<Held>,
    previous: Option<Isometry3<f64>>,
}

fn plan_variant(
    start: &ArmStart,
    world: &PlanningWorld<'_>,
    ik: &mut IkSolver,
    poses: &[(Isometry3<f64>, GripperState)],
    product: &Product,
    variant: usize,
) -> Result<Plan, Failure> {
    if start.holding {
        return Err(Failure::NoSolution("the gripper already holds an item".into()));
    }
    let torso = start.torso_lift_m;
    let inverse = torso_in_base(torso).inverse();
    // The item this action releases joins the world where it is let go;
    // the fingers may then touch it (to push it), as the simulator allows.
    let yielding = if product.shape == protocol::Shape::SoftPack { world.obstacles.soft.clone() } else { Vec::new() };
    let mut state = Planning {
        solids: world.obstacles.solids.clone(),
        yielding,
        released_index: world.obstacles.objects,
        released: false,
        q: start.joints,
        // The fingers start as the last action left them.
        gripper: start.gripper,
        held: None,
        previous: None,
    };
    state.follow(world, ik, &inverse, torso, poses, product, variant)
}

impl Planning {
    /// Plans `poses` one after the other from this state: the waypoints
    /// to each, then its gripper command.
    #[allow(clippy::too_many_arguments)]
    fn follow(
        &mut self,
        world: &PlanningWorld<'_>,
        ik: &mut IkSolver,
        inverse: &Isometry3<f64>,
        torso: f64,
        poses: &[(Isometry3<f64>, GripperState)],
        product: &Product,
        variant: usize,
    ) -> Result<Plan, Failure> {
        let mut segments = Vec::with_capacity(poses.len());
        for (k, (pose, gripper_then)) in poses.iter().enumerate() {
            let waypoints = self.waypoints_to(k, pose, ik, inverse, torso, product, variant)?;
            self.update_gripper(world, pose, *gripper_then, product);
            self.previous = Some(*pose);
            segments.push((waypoints, *gripper_then));
        }
        Ok(Plan { segments })
    }

    /// The collision-checked joint waypoints from the current joints to
    /// pose `k`.
    #[allow(clippy::too_many_arguments)]
    fn waypoints_to(
        &mut self,
        k: usize,
        pose: &Isometry3<f64>,
        ik: &mut IkSolver,
        inverse: &Isometry3<f64>,
        torso: f64,
        product: &Product,
        variant: usize,
    ) -> Result<Vec<ArmJoints>, Failure> {
        let targets: Vec<Isometry3<f64>> = match self.previous {
            Some(from) if (pose.translation.vector - from.translation.vector).norm() < CARTESIAN_MOVE_M => {
                let n = ((pose.translation.vector - from.translation.vector).norm() / CARTESIAN_STEP_M).ceil().max(1.0) as usize;
                (1..=n).map(|i| from.lerp_slerp(pose, i as f64 / n as f64)).collect()
            }
            _ => vec![*pose],
        };
        let body = ArmBody::fetch(finger_half_gap(self.gripper, product, self.held.is_some()));
        let allowed = if self.released && self.held.is_none() { vec![self.released_index] } else { Vec::new() };
        let world = CollisionWorld { solids: &self.solids, allowed, yielding: self.yielding.clone() };
        let chain = if targets.len() > 1 { straight_chain(ik, inverse, &targets, &self.q) } else { None };
        let solutions: Vec<ArmJoints> = match chain {
            Some(chain) => chain,
            None if targets.len() > 1 => {
                let end = ik.solve(&(inverse * pose), &self.q).map_err(|e| no_solution(k, e))?;
                if !follows_line(&self.q, &end.joints, self.previous.as_ref().expect("a straight move has a start"), pose, torso) {
                    return Err(format!("pose {k}: no joint path follows the straight move").into());
                }
                vec![end.joints]
            }
            None => transit(ik, &world, &body, self.held.as_ref(), torso, &self.q, &(inverse * pose), variant).map_err(|e| match e {
                Failure::NoSolution(e) => Failure::NoSolution(format!("pose {k}: {e}")),
                Failure::Path(e) => Failure::Path(format!("pose {k}: {e}")),
            })?,
        };
        let mut waypoints = Vec::with_capacity(solutions.len());
        for joints in solutions {
            let solution = IkSolution { joints, attempts: 1, steps: 0 };
            if let Some((t, contact)) = world.path_contact(&body, self.held.as_ref(), torso, &self.q, &solution.joints, PATH_CHECK_STEP_RAD) {
                return Err(format!("path to pose {k} collides at {:.0} %: {contact}", t * 100.0).into());
            }
            self.q = solution.joints;
            waypoints.push(self.q);
        }
        Ok(waypoints)
    }

    /// The gripper's command at `pose`: closing at the station takes an
    /// item (elsewhere, as for a push with closed fingers, it closes on
    /// nothing); opening releases the held item into the world.
    fn update_gripper(&mut self, world: &PlanningWorld<'_>, pose: &Isometry3<f64>, then: GripperState, product: &Product) {
        if self.gripper == GripperState::Open && then == GripperState::Closed {
            let square = grasped_item_pose(pose, product, &world.shelf_rotation);
            if at_pick_station(&world.pick_station, &square) {
                self.held = Some(Held::of(product, &(pose.inverse() * square)));
            }
        } else if then == GripperState::Open {
            if let Some(h) = self.held.take() {
                self.solids.push(Solid { shape: h.shape, pose: to_f32(pose) * h.in_gripper, object: Some(self.released_index) });
                self.released = true;
            }
        }
        self.gripper = then;
    }
}

/// Plans putting the item the gripper holds back in the tote, when a
/// collision stopped its placement: from where the arm is (tucked), by
/// `poses` (a pick's station poses backwards, the gripper opening at the
/// grasp pose), with the held item checked along the way.
pub fn put_back(
    start: &ArmStart,
    world: &PlanningWorld<'_>,
    ik: &mut IkSolver,
    poses: &[(Isometry3<f64>, GripperState)],
    product: &Product,
) -> Result<Plan, String> {
    let torso = start.torso_lift_m;
    let inverse = torso_in_base(torso).inverse();
    let gripper = gripper_in_base(torso, &start.joints);
    let square = grasped_item_pose(&gripper, product, &world.shelf_rotation);
    first_variant(|variant| {
        let mut state = Planning {
            solids: world.obstacles.solids.clone(),
            yielding: Vec::new(),
            released_index: world.obstacles.objects,
            released: false,
            q: start.joints,
            gripper: GripperState::Closed,
            held: Some(Held::of(product, &(gripper.inverse() * square))),
            previous: None,
        };
        state.follow(world, ik, &inverse, torso, poses, product, variant)
    })
}

/// A collision-free joint path from `q` to some solution for `target`:
/// straight to one of a few IK solutions (roomiest first, or the
/// `variant`-th), or by way of the tucked ready pose.
#[allow(clippy::too_many_arguments)]
fn transit(
    ik: &mut IkSolver,
    world: &CollisionWorld<'_>,
    body: &ArmBody,
    held: Option<&Held>,
    torso: f64,
    q: &ArmJoints,
    target: &Isometry3<f64>,
    variant: usize,
) -> Result<Vec<ArmJoints>, Failure> {
    let mut candidates = ik.solutions(target, q, 6).map_err(|e| Failure::NoSolution(e.to_string()))?;
    // Variant k tries the k-th roomiest solution first.
    let k = variant % candidates.len();
    candidates.rotate_left(k);
    let ready = READY_JOINTS;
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
    Err(Failure::Path(format!("every joint path of {} solutions collides ({last})", candidates.len())))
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
        let p = gripper_in_base(torso, &q).translation.vector;
        let along = if line.norm() > 1e-9 { ((p - p0).dot(&line) / line.norm_squared()).clamp(0.0, 1.0) } else { 0.0 };
        (p - (p0 + line * along)).norm() <= 0.015
    })
}

/// A collision-free joint path from `start` to the tucked pose, or why
/// there is none: the arm is tucked before the base drives. Straight in
/// joint space when that is free; otherwise the gripper first backs
/// straight out of the shelf (toward the robot, rising a little), since
/// from deep in a stocked shelf the straight joint path can sweep the
/// forearm through the items.
/// Failing that, by way of one of `via` (gripper poses in `base_link`
/// that the arm reaches from the tucked pose, such as the pick station's
/// approach). It touches nothing, not even the item just released.
pub fn tuck(start: &ArmStart, obstacles: &Obstacles, product: &Product, ik: &mut IkSolver, via: &[Isometry3<f64>]) -> Result<Vec<ArmJoints>, String> {
    if start.joints == READY_JOINTS {
        return Ok(Vec::new());
    }
    let body = ArmBody::fetch(finger_half_gap(start.gripper, product, false));
    let world = CollisionWorld { solids: &obstacles.solids, allowed: Vec::new(), yielding: Vec::new() };
    let torso = start.torso_lift_m;
    let free = |a: &ArmJoints, b: &ArmJoints| world.path_contact(&body, None, torso, a, b, PATH_CHECK_STEP_RAD);
    let Some((t, contact)) = free(&start.joints, &READY_JOINTS) else { return Ok(vec![READY_JOINTS]) };
    let inverse = torso_in_base(torso).inverse();
    let from = gripper_in_base(torso, &start.joints);
    let retreats = [0.1, 0.2, 0.3].into_iter().flat_map(|back| [0.05, 0.15, 0.25].map(|rise| (back, rise)));
    for (back_m, rise_m) in retreats {
        let steps = (f64::hypot(back_m, rise_m) / 0.02).round() as usize;
        let targets: Vec<Isometry3<f64>> = (1..=steps)
            .map(|i| {
                let f = i as f64 / steps as f64;
                let shift = nalgebra::Vector3::new(-back_m * f, 0.0, rise_m * f);
                Isometry3::from_parts(nalgebra::Translation3::from(from.translation.vector + shift), from.rotation)
            })
            .collect();
        let Some(chain) = straight_chain(ik, &inverse, &targets, &start.joints) else { continue };
        let mut path = Vec::with_capacity(chain.len() + 1);
        let mut q = start.joints;
        for next in chain.into_iter().chain([READY_JOINTS]) {
            if free(&q, &next).is_some() {
                break;
            }
            path.push(next);
            q = next;
        }
        if q == READY_JOINTS {
            return Ok(path);
        }
    }
    for pose in via {
        for variant in 0..4 {
            let Ok(mut path) = transit(ik, &world, &body, None, torso, &start.joints, &(inverse * pose), variant) else { continue };
            let last = *path.last().expect("a transit has an end");
            if free(&last, &READY_JOINTS).is_none() {
                path.push(READY_JOINTS);
                return Ok(path);
            }
        }
    }
    Err(format!("the arm cannot be tucked: the path collides at {:.0} %: {contact}", t * 100.0))
}
