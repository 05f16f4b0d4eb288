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
            Grasp::Top { fingers_along_depth: true } => {
                if palm_beside {
                    0.035
                } else {
                    0.013
                }
            }
            Grasp::Top { fingers_along_depth: false } => {
                if palm_beside {
                    0.065
                } else {
                    2.0 * FINGER_HALF_THICKNESS_M
                }
            }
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

/// The actions this robot performs a goal taught on the teach page with
/// (which teaches arrangements, not motions): pick from the station, place
/// from the front (from the top for soft packs), and where the goal has
/// columns, place short of the left neighbour and push against it; for
/// off-grid rows, push left and back into the hollow.
pub fn taught_goal_actions(product: &Product, goal: &Arrangement) -> Vec<Action> {
    standard_actions(product, goal, product.shape == protocol::Shape::SoftPack, goal.columns > 1, goal.layout == protocol::Layout::OffGrid)
}

/// The standard actions for `product` toward `goal`, as a user
/// demonstrates them (`place_top`, `push_left`, `nest`: which of the
/// optional actions to show): the pick from the station,
/// then placing at the slot from the front (or from the top), and where
/// Table II pushes, placing short of the left neighbour and pushing the item
/// against it. Offsets are in the shelf's axes; the station's frame has the
/// robot's, so its poses are turned by the shelf's yaw.
pub fn standard_actions(p: &Product, goal: &Arrangement, place_top: bool, push_left: bool, nest: bool) -> Vec<Action> {
    let poses = Poses::of(p);
    let mut actions = vec![if place_top { poses.place_top() } else { poses.place_front() }];
    if push_left {
        actions.push(poses.push_left(goal));
    }
    if nest && poses.grasp == Grasp::Side {
        actions.push(poses.nest());
    }
    actions
}

/// One of the shape library's actions for `p` toward `goal`, as a teacher
/// adds it to a program; `None` where the product's grasp has no such
/// action (only side-grasped round products nest into a hollow).
pub fn library_action(p: &Product, goal: &Arrangement, which: protocol::LibraryAction) -> Option<Action> {
    let poses = Poses::of(p);
    match which {
        protocol::LibraryAction::PlaceFront => Some(poses.place_front()),
        protocol::LibraryAction::PlaceTop => Some(poses.place_top()),
        protocol::LibraryAction::PushLeft => Some(poses.push_left(goal)),
        protocol::LibraryAction::PushLeftBack => (poses.grasp == Grasp::Side).then(|| poses.nest()),
    }
}

fn step(landmark: Landmark, pose: Isometry3<f64>, gripper: GripperState) -> ActionStep {
    ActionStep { landmark, pose, gripper }
}

/// The gripper poses of one product's actions.
struct Poses<'a> {
    product: &'a Product,
    grasp: Grasp,
    rotation: UnitQuaternion<f64>,
    /// The grasp's height above the item's centre.
    lift: f64,
    /// The gripper's height above the slot when the item stands there.
    z: f64,
    /// Where the item waits in front of its slot: side grasps hold it
    /// further out, clear of the board's edge with the fingers around it.
    front: f64,
    /// How far the open gripper rises before backing out: side grasps slide
    /// out, top grasps rise until the fingertips clear the item's top.
    rise: f64,
}

impl<'a> Poses<'a> {
    fn of(product: &'a Product) -> Self {
        let grasp = Grasp::of(product);
        let lift = grasp.lift(product);
        let (front, rise) = match grasp {
            Grasp::Side => (-0.12, 0.0),
            Grasp::Top { .. } => (-0.07, product.height_m / 2.0 - lift + 0.035),
        };
        Poses { product, grasp, rotation: grasp.rotation(), lift, z: product.height_m / 2.0 + 0.004 + lift, front, rise }
    }

    /// A pose relative to a shelf landmark.
    fn at(&self, x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(to_micrometres(Vector3::new(x, y, z))), self.rotation)
    }

    /// A pose relative to the station, whose frame has the robot's axes.
    fn at_station(&self, x: f64, y: f64, z: f64) -> Isometry3<f64> {
        let yaw = shelf_yaw();
        Isometry3::from_parts(Translation3::from(to_micrometres(yaw * Vector3::new(x, y, z))), yaw * self.rotation)
    }

    /// Approach, close on the item and lift it, at the station: side grasps
    /// come in from the front, top grasps from above.
    fn pick(&self) -> Vec<ActionStep> {
        let approach = match self.grasp {
            Grasp::Side => (0.0, -0.12, 0.0),
            Grasp::Top { .. } => (0.0, 0.0, 0.10),
        };
        vec![
            step(Landmark::PickStation, self.at_station(approach.0, approach.1, self.lift + approach.2), GripperState::Open),
            step(Landmark::PickStation, self.at_station(0.0, 0.0, self.lift), GripperState::Closed),
            step(Landmark::PickStation, self.at_station(0.0, 0.0, self.lift + 0.08), GripperState::Closed),
        ]
    }

    /// Clear of the released item, then back out.
    fn leave(&self, landmark: Landmark, x: f64) -> Vec<ActionStep> {
        let mut steps = Vec::new();
        if self.rise > 0.0 {
            steps.push(step(landmark, self.at(x, 0.0, self.z + self.rise), GripperState::Open));
        }
        steps.push(step(landmark, self.at(x, -0.12, self.z + self.rise + 0.02), GripperState::Open));
        steps
    }

    fn place_front(&self) -> Action {
        let mut steps = self.pick();
        steps.extend([
            step(Landmark::Shelf, self.at(0.0, self.front, self.z + 0.02), GripperState::Closed),
            step(Landmark::Shelf, self.at(0.0, 0.0, self.z), GripperState::Open),
        ]);
        steps.extend(self.leave(Landmark::Shelf, 0.0));
        Action { name: "pick, place from the front".into(), primitives: vec![Primitive::Pick, Primitive::PlaceFront], steps }
    }

    fn place_top(&self) -> Action {
        let z = self.z;
        let mut steps = self.pick();
        steps.extend([
            step(Landmark::Shelf, self.at(0.0, self.front, z + 0.08), GripperState::Closed),
            step(Landmark::Shelf, self.at(0.0, 0.0, z + 0.08), GripperState::Closed),
            step(Landmark::Shelf, self.at(0.0, 0.0, z), GripperState::Open),
        ]);
        steps.extend(self.leave(Landmark::Shelf, 0.0));
        Action { name: "pick, place from the top".into(), primitives: vec![Primitive::Pick, Primitive::PlaceTop], steps }
    }

    /// Relative to the left neighbour: released short of its goal, far
    /// enough for the opening fingers to clear the neighbour; then the
    /// closed gripper comes down on the item's right and pushes it left to
    /// its goal (touching: 1 mm past, into the stopped item, to be sure of
    /// the contact).
    ///
    /// Taught again for physics: the push first ended 4 mm past. Against
    /// a touching neighbour that shoved the whole row 4 mm left with each
    /// item, and after three pushes the first can stood 10–11 mm off its
    /// slot (task 3). 1 mm past still closes the gap perception leaves.
    ///
    /// Taught again for stacks: let go 35 mm short (2 cm of room for the
    /// opening fingers), a can of an upper level stood with its centre on
    /// or past the rim of the one below (a soda can's top is 33 mm in
    /// radius) and fell to the board. With 1 cm of room, still several
    /// times perception's error, it is let go 25 mm short.
    fn push_left(&self, goal: &Arrangement) -> Action {
        let (p, z) = (self.product, self.z);
        let pitch = p.width_m + f64::from(goal.column_gap.0.max(0.0));
        let short = pitch + (self.grasp.open_reach(p) - p.width_m / 2.0 + 0.01).max(0.025);
        let beside = p.width_m / 2.0 + self.grasp.push_reach(p);
        let press = if goal.column_gap.is_touching() { 0.001 } else { 0.0 };
        let left = Landmark::PlacedObject { row: 0, column: -1, stack: 0 };
        // The push runs at the item's middle (side grasp) or low beside it.
        let (low, closed) = match self.grasp {
            Grasp::Side => (z, GripperState::Open),
            Grasp::Top { .. } => (0.05, GripperState::Closed),
        };
        let mut steps = self.pick();
        steps.extend([step(left, self.at(short, self.front, z + 0.02), GripperState::Closed), step(left, self.at(short, 0.0, z), GripperState::Open)]);
        steps.extend(self.leave(left, short));
        steps.extend([
            step(left, self.at(short + beside + 0.01, -0.12, low + 0.02), closed),
            step(left, self.at(short + beside + 0.01, 0.0, low), closed),
            step(left, self.at(pitch + beside - press, 0.0, low), closed),
            step(left, self.at(pitch + beside - press, -0.12, low + 0.02), closed),
        ]);
        Action { name: "pick, place from the front, push left".into(), primitives: vec![Primitive::Pick, Primitive::PlaceFront, Primitive::PushLeft], steps }
    }

    /// Into a hollow between neighbours (off-grid rows nest in the row
    /// behind): released in front and to the right of the slot, clear of
    /// everything for the opening fingers; then the closed fingertips push
    /// the item from its front right, left and back into the hollow, where
    /// it slides along the cans it meets.
    ///
    /// Taught again for physics, twice:
    /// - first shown 2 cm right and 3 cm in front, a front-row can (its
    ///   slot flush with the board's front edge) was let go with its centre
    ///   3 mm inside the edge, leaned over it and fell off when pushed.
    ///   Released 2.5 cm right and 2 cm in front, its centre is over the
    ///   board by 13 mm or more (soda can);
    /// - the fingertips' centre was first put at the point of the can's
    ///   side that faces the push. Their flat face is 2 cm wide, so its
    ///   left edge met the can first, further round, and sent it 5–10 mm
    ///   deeper than the slot (into the row behind, or past a back-row
    ///   slot). Now the face's left edge is put at that point: the can is
    ///   pushed along the push.
    fn nest(&self) -> Action {
        let z = self.z;
        let r = self.product.width_m / 2.0;
        let (dx, dy) = (-0.025, 0.02);
        let norm = f64::hypot(dx, dy);
        let (ux, uy) = (dx / norm, dy / norm);
        let (rx, ry) = (-dx, -dy);
        let tips = FINGERTIP_M;
        // The closed fingertips' face spans 2 finger thicknesses across.
        let edge = 2.0 * FINGER_HALF_THICKNESS_M;
        let contact = (rx - ux * r + edge, ry - uy * r);
        // Just past the slot: further, an item sliding along a neighbour
        // overshoots the hollow.
        let press = 0.001;
        let mut steps = self.pick();
        steps.extend([
            step(Landmark::Shelf, self.at(rx, self.front, z + 0.02), GripperState::Closed),
            step(Landmark::Shelf, self.at(rx, ry, z), GripperState::Open),
            step(Landmark::Shelf, self.at(rx, ry - 0.07, z), GripperState::Closed),
            step(Landmark::Shelf, self.at(contact.0, contact.1 - tips - 0.005, z), GripperState::Closed),
            step(Landmark::Shelf, self.at(contact.0 + dx + ux * press, contact.1 - tips + dy + uy * press, z), GripperState::Closed),
            step(Landmark::Shelf, self.at(contact.0 + dx, contact.1 - tips + dy - 0.12, z + 0.02), GripperState::Closed),
        ]);
        Action {
            name: "pick, place from the front, push left and back".into(),
            primitives: vec![Primitive::Pick, Primitive::PlaceFront, Primitive::PushLeftFront],
            steps,
        }
    }
}
