//! The standard demonstrated actions (paper Sec. III-E): the poses a user
//! shows once, relative to their landmarks (the pick station, the goal
//! slot on the shelf, the left neighbour), with the gripper state at each.
//! The executor shifts them to every slot. Programs taught on the
//! dashboard and the benchmark tasks carry these.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use protocol::{Action, ActionStep, Arrangement, GripperState, Landmark, Primitive, Product};

use super::collision::{open_half_gap, top_grasp_offset, FINGERTIP_M, FINGER_HALF_THICKNESS_M};

/// The yaw of every board's shelf frame in `base_link` (x along the
/// board, to the robot's right): the station's frame has the robot's axes.
pub fn shelf_yaw() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2)
}

/// How the gripper holds the product: from the side (pointing into the
/// shelf, fingers across the board) for round products, from the top
/// (fingers across the narrower side of the footprint) for boxes and bags.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Grasp {
    Side,
    Top { fingers_along_depth: bool },
}

impl Grasp {
    pub fn of(p: &Product) -> Self {
        if p.shape.round() {
            Grasp::Side
        } else {
            Grasp::Top { fingers_along_depth: p.depth_m <= p.width_m }
        }
    }

    /// The gripper's orientation in the shelf's axes.
    pub fn rotation(self) -> UnitQuaternion<f64> {
        let (x, y) = match self {
            Grasp::Side => (Vector3::y(), -Vector3::x()),
            Grasp::Top { fingers_along_depth: true } => (-Vector3::z(), Vector3::y()),
            Grasp::Top { fingers_along_depth: false } => (-Vector3::z(), Vector3::x()),
        };
        let m = nalgebra::Matrix3::from_columns(&[x, y, x.cross(&y)]);
        UnitQuaternion::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m))
    }

    /// Height of the gripper above the item's centre.
    fn lift(self, p: &Product) -> f64 {
        match self {
            Grasp::Side => 0.0,
            Grasp::Top { .. } => top_grasp_offset(p),
        }
    }

    /// How far right of the item's right face the gripper's centre sits
    /// when its left side (closed fingers, or the palm if it reaches down
    /// beside the item) touches it.
    fn push_reach(self, p: &Product) -> f64 {
        let palm_beside = p.height_m > 0.105;
        match self {
            Grasp::Side => open_half_gap(p) + 2.0 * FINGER_HALF_THICKNESS_M,
            Grasp::Top { fingers_along_depth: true } => if palm_beside { 0.035 } else { 0.013 },
            Grasp::Top { fingers_along_depth: false } => if palm_beside { 0.065 } else { 2.0 * FINGER_HALF_THICKNESS_M },
        }
    }

    /// How far left of the item's centre its open fingers reach (along the
    /// board).
    fn open_reach(self, p: &Product) -> f64 {
        match self {
            Grasp::Side | Grasp::Top { fingers_along_depth: false } => open_half_gap(p) + 2.0 * FINGER_HALF_THICKNESS_M,
            Grasp::Top { fingers_along_depth: true } => 0.035,
        }
    }
}

/// A demonstrated offset kept to the micrometre, as a recorded
/// demonstration is: short decimals survive a JSON round trip (program
/// bundles) exactly.
pub fn to_micrometres(v: Vector3<f64>) -> Vector3<f64> {
    v.map(|c| (c * 1e6).round() / 1e6)
}

/// The standard actions for `product` toward `goal`, as a user
/// demonstrates them (`place_top`, `push_left`, `nest`: which of the
/// optional actions to show): the pick from the station,
/// then placing at the slot from the front (or from the top), and where
/// Table II pushes, placing short of the left neighbour and pushing the item
/// against it. Offsets are in the shelf's axes; the station's frame has the
/// robot's, so its poses are turned by the shelf's yaw.
/// The actions this robot performs a goal taught on the teach page with
/// (which teaches arrangements, not motions): pick from the station, place
/// from the front (from the top for soft packs), and where the goal has
/// columns, place short of the left neighbour and push against it; for
/// off-grid rows, push left and back into the hollow.
pub fn taught_goal_actions(product: &Product, goal: &Arrangement) -> Vec<Action> {
    standard_actions(product, goal, product.shape == protocol::Shape::SoftPack, goal.columns > 1, goal.layout == protocol::Layout::OffGrid)
}

pub fn standard_actions(p: &Product, goal: &Arrangement, place_top: bool, push_left: bool, nest: bool) -> Vec<Action> {
    let shelf_yaw = &shelf_yaw();
    let grasp = Grasp::of(p);
    let lift = grasp.lift(p);
    let z = p.height_m / 2.0 + 0.004 + lift;
    let rot = grasp.rotation();
    let micro = to_micrometres;
    let at = |x: f64, y: f64, z: f64| Isometry3::from_parts(Translation3::from(micro(Vector3::new(x, y, z))), rot);
    let at_station = |x: f64, y: f64, z: f64| Isometry3::from_parts(Translation3::from(micro(shelf_yaw * Vector3::new(x, y, z))), shelf_yaw * rot);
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
        Grasp::Top { .. } => p.height_m / 2.0 - lift + 0.035,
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
    if place_top {
        let mut place_top = pick.clone();
        place_top.extend([
            step(Landmark::Shelf, at(0.0, front, z + 0.08), GripperState::Closed),
            step(Landmark::Shelf, at(0.0, 0.0, z + 0.08), GripperState::Closed),
            step(Landmark::Shelf, at(0.0, 0.0, z), GripperState::Open),
        ]);
        place_top.extend(leave(Landmark::Shelf, 0.0));
        actions = vec![Action { name: "pick, place from the top".into(), primitives: vec![Primitive::Pick, Primitive::PlaceTop], steps: place_top }];
    }
    if push_left {
        // Relative to the left neighbour: released short of its goal, far
        // enough for the opening fingers to clear the neighbour; then the
        // closed gripper comes down on the item's right and pushes it left
        // to its goal (touching: 4 mm past, into the stopped item, to be sure
        // of the contact).
        let pitch = p.width_m + f64::from(goal.column_gap.0.max(0.0));
        let short = pitch + (grasp.open_reach(p) - p.width_m / 2.0 + 0.02).max(0.03);
        let beside = p.width_m / 2.0 + grasp.push_reach(p);
        let press = if goal.column_gap.is_touching() { 0.004 } else { 0.0 };
        let left = Landmark::PlacedObject { row: 0, column: -1, stack: 0 };
        // The push runs at the item's middle (side grasp) or low beside it.
        let low = match grasp {
            Grasp::Side => z,
            Grasp::Top { .. } => 0.05,
        };
        let mut push = pick.clone();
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
    if nest && grasp == Grasp::Side {
        // Into a hollow between neighbours (off-grid rows nest in the row
        // behind): released in front and to the right of the slot, clear
        // of everything for the opening fingers; then the closed fingertips
        // push the item from its front right, left and back into the
        // hollow, where it slides along the cans it meets.
        let r = p.width_m / 2.0;
        let (dx, dy) = (-0.02, 0.03);
        let norm = f64::hypot(dx, dy);
        let (ux, uy) = (dx / norm, dy / norm);
        let (rx, ry) = (-dx, -dy);
        let tips = FINGERTIP_M;
        let contact = (rx - ux * r, ry - uy * r);
        // Just past the slot: further, an item sliding along a neighbour
        // overshoots the hollow.
        let press = 0.001;
        let mut steps = pick.clone();
        steps.extend([
            step(Landmark::Shelf, at(rx, front, z + 0.02), GripperState::Closed),
            step(Landmark::Shelf, at(rx, ry, z), GripperState::Open),
            step(Landmark::Shelf, at(rx, ry - 0.07, z), GripperState::Closed),
            step(Landmark::Shelf, at(contact.0, contact.1 - tips - 0.005, z), GripperState::Closed),
            step(Landmark::Shelf, at(contact.0 + dx + ux * press, contact.1 - tips + dy + uy * press, z), GripperState::Closed),
            step(Landmark::Shelf, at(contact.0 + dx, contact.1 - tips + dy - 0.12, z + 0.02), GripperState::Closed),
        ]);
        actions.push(Action { name: "pick, place from the front, push left and back".into(), primitives: vec![Primitive::Pick, Primitive::PlaceFront, Primitive::PushLeftFront], steps });
    }
    actions
}

