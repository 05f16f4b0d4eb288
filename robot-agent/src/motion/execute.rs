//! Executing a shelf program by demonstration (paper Sec. III-E/F), the
//! parts that need no robot: what perception saw in the board's frame,
//! where the robot stands for a slot, where each landmark is, the poses of
//! an action shifted to a slot, and running a plan through the arm and
//! gripper drivers. [`crate::fetch_executor::FetchExecutor`] puts them
//! together over the device traits.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use protocol::{Action, GripperState, Landmark, Product, Slot};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use super::collision::gripper_in_base;
use super::ik::{IkConfig, IkSolver};
use super::plan::Plan;
use super::trajectory::time_parameterize;
use crate::devices::{ArmDriver, DeviceError, GripperDriver, Stance, TorsoDriver};
use crate::perception::{normalise_angle, LabelEvidence, LabelReading, Perception};

/// Why an item could not be placed; names the slot.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlaceError {
    #[error("slot (row {}, column {}, stack {}): no demonstrated action is reachable there ({reasons})", slot.row, slot.column, slot.stack)]
    Unreachable { slot: Slot, reasons: String },
    #[error("slot (row {}, column {}, stack {}): {error}", slot.row, slot.column, slot.stack)]
    Driver { slot: Slot, error: DeviceError },
    #[error("perception failed: {0}")]
    Perception(String),
    #[error("{0}")]
    Device(DeviceError),
}

/// A perceived object in the board's shelf frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen {
    pub x: f64,
    pub y: f64,
    pub stack: u8,
    /// Which way its label faces, when perception could tell.
    pub label: Option<LabelReading>,
}

impl Seen {
    /// An object at a place, its label not read.
    pub fn at(x: f64, y: f64, stack: u8) -> Self {
        Seen { x, y, stack, label: None }
    }

    /// Whether its label is turned away from `slot`'s: by more than 45°,
    /// or seen side-on when the slot's label faces along the aisle's
    /// axis (which side it faces then does not matter: wrong either way).
    pub fn label_turned(&self, slot: &Slot) -> bool {
        let Some(label) = self.label else { return false };
        let off = normalise_angle(label.yaw - slot.theta);
        match label.evidence {
            LabelEvidence::Sideways => off.cos().abs() < std::f64::consts::FRAC_1_SQRT_2,
            LabelEvidence::Seen | LabelEvidence::OppositeSeen => off.abs() > std::f64::consts::FRAC_PI_4,
        }
    }
}

/// The torso lift that puts the shoulder 0.3 m above a board at
/// `board_top_m` (more for tall products and stacks, which are held
/// higher): the arm then reaches the front of the board with the gripper
/// level and the back of a 40 cm board with the arm outstretched.
pub fn torso_for_board(board_top_m: f64, product: &Product, stacks: u8) -> f64 {
    let tallest = product.height_m * f64::from(stacks.max(1));
    (board_top_m + 0.3 - 0.786 + (tallest - 0.15).max(0.0)).clamp(0.0, crate::fetch::TORSO_LIFT_RANGE.1)
}

/// The lateral stance that puts `slot` just right of the shoulder.
pub fn lateral_for_slot(width_m: f64, slot: &Slot) -> f64 {
    slot.x - width_m / 2.0 - 0.05
}

/// How far from the board's front edge the robot perceives from, and
/// stands for slots near the front.
pub const STANDOFF_M: f64 = 0.70;

/// Where the robot stands to work on `slot` of a board `width_m` wide:
/// beside it, and closer for slots deep in the shelf so they stay within
/// 0.95 m of the base (the arm's comfortable reach at board height).
pub fn stance_for_slot(width_m: f64, slot: &Slot) -> Stance {
    Stance { lateral_m: lateral_for_slot(width_m, slot), distance_m: (0.95 - slot.y).clamp(0.55, STANDOFF_M) }
}

/// Where the robot stands to perceive the goal's slots: in front of their
/// middle at the standoff distance.
pub fn stance_to_perceive(width_m: f64, slots: &[Slot]) -> Stance {
    let n = slots.len().max(1) as f64;
    let x = slots.iter().map(|s| s.x).sum::<f64>() / n;
    let lateral = lateral_for_slot(width_m, &Slot { row: 0, column: 0, stack: 0, x, y: 0.0, z: 0.0, theta: 0.0 });
    Stance { lateral_m: lateral, distance_m: STANDOFF_M }
}

/// The middle of the goal's slots (shelf frame): where the head looks.
pub fn slots_centre(slots: &[Slot]) -> (f64, f64) {
    let n = slots.len().max(1) as f64;
    slots.iter().fold((0.0, 0.0), |(a, b), s| (a + s.x / n, b + s.y / n))
}

/// The slot at a placed object's grid offset from `slot`, among `slots`.
pub fn slot_at<'a>(slots: &'a [Slot], slot: &Slot, (row, column, stack): (i8, i8, i8)) -> Option<&'a Slot> {
    let at = |a: u8, d: i8| i16::from(a) + i16::from(d);
    slots
        .iter()
        .find(|n| i16::from(n.row) == at(slot.row, row) && i16::from(n.column) == at(slot.column, column) && i16::from(n.stack) == at(slot.stack, stack))
}

/// The perceived objects standing on the board (directly or stacked), in
/// its shelf frame.
pub fn seen_on_board(perception: &Perception, board: &Isometry3<f64>, product: &Product) -> Vec<Seen> {
    let inverse = board.inverse();
    perception
        .products()
        .filter(|o| (o.position[2] - board.translation.z).abs() < 0.05 + f64::from(o.stack) * product.height_m)
        .map(|o| {
            let local = inverse * Point3::new(o.position[0], o.position[1], o.position[2]);
            Seen { x: local.x, y: local.y, stack: o.stack, label: o.label }
        })
        .collect()
}

/// What one look at the board showed: the products on it, and where the
/// camera saw a surface (1 cm cells of the board frame, by height), so
/// that a slot hidden behind taller items is not taken for an empty one.
#[derive(Debug, Clone, Default)]
pub struct BoardView {
    pub seen: Vec<Seen>,
    /// Objects that are not the product, in the board's shelf frame (those
    /// standing at the board's height, wherever along it).
    pub unknown: Vec<Point3<f64>>,
    surfaces: std::collections::HashSet<(i32, i32, i32)>,
}

/// Cells of a [`BoardView`]'s surface grid.
const VIEW_CELL_M: f64 = 0.01;
/// Surface cells a slot's footprint must show to count as seen.
const MIN_VISIBLE_CELLS: usize = 3;

fn cell(v: f64) -> i32 {
    (v / VIEW_CELL_M).floor() as i32
}

impl BoardView {
    /// The view of `points` (in `base_link`) over the board with `board`'s
    /// shelf frame: returns from the board's top up to `height_m` above it.
    pub fn new(seen: Vec<Seen>, points: impl Iterator<Item = Point3<f64>>, board: &Isometry3<f64>, height_m: f64) -> Self {
        let inverse = board.inverse();
        let surfaces = points.map(|p| inverse * p).filter(|p| (-0.01..=height_m).contains(&p.z)).map(|p| (cell(p.x), cell(p.y), cell(p.z))).collect();
        BoardView { seen, unknown: Vec::new(), surfaces }
    }

    /// Whether the camera saw what `slot`'s item would stand on (the board,
    /// or the top of the item below) within a third of the product's
    /// smaller side around the slot's centre. An item standing there hides
    /// it, as do taller items in front.
    pub fn sees(&self, slot: &Slot, product: &Product) -> bool {
        let reach = product.width_m.min(product.depth_m) / 3.0;
        let cells = (reach / VIEW_CELL_M).ceil() as i32;
        let (cx, cy) = (cell(slot.x), cell(slot.y));
        let (low, high) = (cell(slot.z - 0.01), cell(slot.z + 0.015));
        let mut visible = 0;
        for dx in -cells..=cells {
            for dy in -cells..=cells {
                let centre = ((f64::from(cx + dx) + 0.5) * VIEW_CELL_M, (f64::from(cy + dy) + 0.5) * VIEW_CELL_M);
                let inside = (centre.0 - slot.x).hypot(centre.1 - slot.y) <= reach;
                if inside && (low..=high).any(|z| self.surfaces.contains(&(cx + dx, cy + dy, z))) {
                    visible += 1;
                }
            }
        }
        visible >= MIN_VISIBLE_CELLS
    }

    /// Whether an item stands near `slot` but off it: at its stack level,
    /// beyond a third of the footprint from its centre (where it would fill
    /// it) and within three quarters of it.
    pub fn off_slot(&self, slot: &Slot, product: &Product) -> bool {
        let side = product.width_m.min(product.depth_m);
        seen_at(&self.seen, slot, product).is_none() && self.seen.iter().any(|s| s.stack == slot.stack && (s.x - slot.x).hypot(s.y - slot.y) < 0.75 * side)
    }

    /// Whether `slot` (one of `slots`) is seen empty: nothing perceived
    /// there or beside it, and what its item would stand on in view, or
    /// the slot below seen empty (nothing stands on air).
    pub fn seen_empty(&self, slot: &Slot, product: &Product, slots: &[Slot]) -> bool {
        if seen_at(&self.seen, slot, product).is_some() || self.off_slot(slot, product) {
            return false;
        }
        if self.sees(slot, product) {
            return true;
        }
        let below = slots.iter().find(|s| s.row == slot.row && s.column == slot.column && s.stack + 1 == slot.stack);
        below.is_some_and(|b| self.seen_empty(b, product, slots))
    }
}

/// The perceived object filling `slot`, if any: the same stack level and
/// within a third of the footprint.
pub fn seen_at<'a>(seen: &'a [Seen], slot: &Slot, product: &Product) -> Option<&'a Seen> {
    let reach = product.width_m.min(product.depth_m) / 3.0;
    seen.iter()
        .filter(|s| s.stack == slot.stack && (s.x - slot.x).hypot(s.y - slot.y) < reach)
        .min_by(|a, b| (a.x - slot.x).hypot(a.y - slot.y).total_cmp(&(b.x - slot.x).hypot(b.y - slot.y)))
}

/// The perceived object standing for `slot`'s item as a landmark: the
/// nearest at its stack level within half the footprint. Looser than
/// [`seen_at`] (which decides whether the slot is filled): a neighbour a
/// little off its slot, or a stack seen by a top a little off, is still
/// the object to work against, and no other object stands that close.
pub fn seen_as_landmark<'a>(seen: &'a [Seen], slot: &Slot, product: &Product) -> Option<&'a Seen> {
    let reach = product.width_m.min(product.depth_m) / 2.0;
    seen.iter()
        .filter(|s| s.stack == slot.stack && (s.x - slot.x).hypot(s.y - slot.y) < reach)
        .min_by(|a, b| (a.x - slot.x).hypot(a.y - slot.y).total_cmp(&(b.x - slot.x).hypot(b.y - slot.y)))
}

/// Where the landmarks are, in `base_link`, for work at one slot.
#[derive(Debug, Clone, Copy)]
pub struct LandmarkFrames {
    /// The board's shelf frame.
    pub board: Isometry3<f64>,
    /// The pick station (the robot's tote).
    pub pick_station: Isometry3<f64>,
}

/// What one placement works from: the program's actions and product, the
/// goal's slots and what perception saw.
pub struct PlaceContext<'a> {
    pub actions: &'a [Action],
    pub product: &'a Product,
    pub slots: &'a [Slot],
    pub seen: &'a [Seen],
}

/// Where `landmark` is (in `base_link`) for work on `slot`: the pick
/// station, the shelf at the slot, or the perceived item at the slot's grid
/// offset; `None` when that item is not on the shelf.
pub fn landmark_pose(landmark: Landmark, slot: &Slot, context: &PlaceContext<'_>, frames: &LandmarkFrames) -> Option<Isometry3<f64>> {
    let at = |x: f64, y: f64, z: f64, theta: f64| {
        frames.board * Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta))
    };
    match landmark {
        Landmark::PickStation => Some(frames.pick_station),
        Landmark::Shelf => Some(at(slot.x, slot.y, slot.z, slot.theta)),
        Landmark::PlacedObject { row, column, stack } => {
            let neighbour = slot_at(context.slots, slot, (row, column, stack))?;
            let o = seen_as_landmark(context.seen, neighbour, context.product)?;
            Some(at(o.x, o.y, f64::from(o.stack) * context.product.height_m, neighbour.theta))
        }
    }
}

/// An action's poses in `base_link` for `slot`, or `None` when a landmark it
/// needs (a neighbour) is not on the shelf.
pub fn resolve(action: &Action, slot: &Slot, context: &PlaceContext<'_>, frames: &LandmarkFrames) -> Option<Vec<(Isometry3<f64>, GripperState)>> {
    action.steps.iter().map(|step| Some((landmark_pose(step.landmark, slot, context, frames)? * step.pose, step.gripper))).collect()
}

/// Why the action resolved at `slot` as `poses` cannot place there before
/// any planning: on an upper level it lets the item go with its centre
/// beyond the top of the one it would stand on (the one `seen` there, or
/// the slot's), where it topples. A release short of the neighbour, to
/// push the item there after, suits the board; on a stack only where the
/// item below is wide enough. `None` when the release is over its support.
pub fn unsupported_release(poses: &[(Isometry3<f64>, GripperState)], slot: &Slot, context: &PlaceContext<'_>, board: &Isometry3<f64>) -> Option<String> {
    if slot.stack == 0 {
        return None;
    }
    let product = context.product;
    let release = poses.windows(2).find(|w| w[0].1 == GripperState::Closed && w[1].1 == GripperState::Open)?;
    // The actions hold the item's centre under the gripper's tool point.
    let at = board.inverse() * Point3::from(release[1].0.translation.vector);
    let below = slot_at(context.slots, slot, (0, 0, -1)).and_then(|b| seen_as_landmark(context.seen, b, product)).map_or((slot.x, slot.y), |s| (s.x, s.y));
    let (dx, dy) = (at.x - below.0, at.y - below.1);
    let over = match product.shape {
        protocol::Shape::Cylinder | protocol::Shape::Cone => dx.hypot(dy) < product.width_m.min(product.depth_m) / 2.0,
        _ => dx.abs() < product.width_m / 2.0 && dy.abs() < product.depth_m / 2.0,
    };
    (!over).then(|| format!("it lets the item go {:.0} mm off the centre of the one below, beyond its top", dx.hypot(dy) * 1000.0))
}

/// Runs `plan` through the drivers: each segment as a time-parameterized
/// trajectory, then its gripper command. Returns the seconds it took and
/// the gripper pose reached at the end of each segment.
pub fn follow_plan<D: ArmDriver + GripperDriver + TorsoDriver + ?Sized>(devices: &mut D, plan: &Plan) -> Result<(f64, Vec<Isometry3<f64>>), FollowError> {
    let mut released = false;
    follow_segments(devices, plan, &mut released).map_err(|error| FollowError { error, after_release: released })
}

/// A plan that stopped part way: the device's error, and whether the
/// gripper had already let go of the item it carried (the item is then
/// on the shelf, whatever failed after).
#[derive(Debug, Clone, PartialEq)]
pub struct FollowError {
    pub error: DeviceError,
    pub after_release: bool,
}

impl std::fmt::Display for FollowError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        self.error.fmt(f)
    }
}

fn follow_segments<D: ArmDriver + GripperDriver + TorsoDriver + ?Sized>(
    devices: &mut D,
    plan: &Plan,
    released: &mut bool,
) -> Result<(f64, Vec<Isometry3<f64>>), DeviceError> {
    let mut seconds = 0.0;
    let mut reached = Vec::with_capacity(plan.segments.len());
    let mut grasped = false;
    for (index, (waypoints, state)) in plan.segments.iter().enumerate() {
        tracing::trace!(segment = index, from = ?devices.joints(), to = ?waypoints.last(), waypoints = waypoints.len(), "segment");
        let mut path = vec![devices.joints()];
        path.extend(waypoints.iter().copied());
        let trajectory = time_parameterize(&path, 0.6, 10);
        seconds += devices.follow(&trajectory)?;
        reached.push(gripper_in_base(devices.torso_lift(), &devices.joints()));
        let closing = devices.gripper_state() == GripperState::Open && *state == GripperState::Closed;
        let opening = grasped && devices.gripper_state() == GripperState::Closed && *state == GripperState::Open;
        seconds += devices.gripper(*state)?;
        if opening {
            *released = true;
        }
        if closing && !grasped {
            // The action's grasp (at the station) came up empty: stop
            // rather than place nothing.
            if !devices.holding() {
                return Err(DeviceError::NothingToGrasp);
            }
            grasped = true;
        }
    }
    Ok((seconds, reached))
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
