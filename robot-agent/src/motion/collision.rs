//! Collision checks of the Fetch arm against the planning scene with
//! parry3d. The arm is a few convex shapes in its link frames (upper arm,
//! forearm and wrist as capsules, the gripper palm and fingers as boxes),
//! tested against the shelf boards and the objects of the scene. A held
//! object moves with the gripper and is checked too.
//!
//! The shapes are padded approximations of the Fetch links (their meshes
//! in the URDF are for display): a few millimetres of margin make a pose
//! that passes here safe on the real arm. Self-collision of the arm with
//! the torso and base is not modelled; the shelf is in front of the robot
//! and the actions keep the arm there.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::bounding_volume::BoundingVolume;
use parry3d::query::intersection_test;
use parry3d::shape::SharedShape;

use super::kinematics::{frames, torso_in_base, ArmJoints, FETCH_ARM};
use crate::solids::{to_f32, Solid};

/// Which part of the arm a shape belongs to (reported on contact).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmPart {
    UpperArm,
    Forearm,
    Wrist,
    Palm,
    LeftFinger,
    RightFinger,
    HeldObject,
}

impl std::fmt::Display for ArmPart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let name = match self {
            ArmPart::UpperArm => "upper arm",
            ArmPart::Forearm => "forearm",
            ArmPart::Wrist => "wrist",
            ArmPart::Palm => "gripper palm",
            ArmPart::LeftFinger => "left finger",
            ArmPart::RightFinger => "right finger",
            ArmPart::HeldObject => "held object",
        };
        f.write_str(name)
    }
}

/// What a shape is attached to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Attach {
    /// The frame after arm joint `i` (0 = shoulder pan).
    Link(usize),
    Gripper,
}

struct PartShape {
    part: ArmPart,
    attach: Attach,
    shape: SharedShape,
    local: Isometry3<f32>,
}

/// How far each finger travels from the centre line: the Fetch gripper
/// closes to touching pads and opens to 10 cm. (The URDF's 1.5 cm finger
/// joint offset places the link frames; the pads' meshes sit inward of
/// them.)
pub const FINGER_TRAVEL_M: f64 = 0.05;
/// Half the finger opening when fully open.
pub const FINGER_OPEN_HALF_M: f64 = FINGER_TRAVEL_M;
/// How far the fingertips reach past the grasp centre (along the
/// gripper's pointing axis).
pub const FINGERTIP_M: f64 = 0.025;
/// Finger thickness (each finger's box is twice this half).
pub const FINGER_HALF_THICKNESS_M: f64 = 0.005;
/// A soft pack's crimped top seam, which the gripper pinches: the top of
/// the bag (its outline in the scene) is film flattened to this height and
/// half thickness. Holding the seam keeps the fingers within the bag's own
/// outline, so they fit between interleaved bags that touch.
pub const SEAM_HEIGHT_M: f64 = 0.015;
pub const SEAM_HALF_THICKNESS_M: f64 = 0.002;

/// Half the thickness the fingers close on: the narrower side of the
/// footprint, or a soft pack's seam.
fn held_half_width(product: &protocol::Product) -> f64 {
    if product.shape == protocol::Shape::SoftPack {
        SEAM_HALF_THICKNESS_M
    } else {
        product.width_m.min(product.depth_m) / 2.0
    }
}

/// Half the finger gap the gripper opens to around `product`: 5 mm of
/// clearance each side, so releasing an item does not knock its touching
/// neighbours.
pub fn open_half_gap(product: &protocol::Product) -> f64 {
    // A pinched seam needs only 2 mm to come free, and the bags around it
    // are close.
    let clearance = if product.shape == protocol::Shape::SoftPack { 0.002 } else { 0.005 };
    (held_half_width(product) + clearance).min(FINGER_OPEN_HALF_M)
}

/// Half the finger gap when closed on `product`.
pub fn closed_half_gap(product: &protocol::Product) -> f64 {
    held_half_width(product)
}

/// Half the finger gap of a gripper working with `product` in `state`:
/// open around it, closed on it when `holding`, else closed on nothing.
/// The planner and the simulated arm shape the fingers alike with this.
pub fn finger_half_gap(state: protocol::GripperState, product: &protocol::Product, holding: bool) -> f64 {
    match state {
        protocol::GripperState::Open => open_half_gap(product),
        protocol::GripperState::Closed if holding => closed_half_gap(product),
        protocol::GripperState::Closed => 0.0,
    }
}

/// The largest joint step between the configurations a path check tests:
/// about 1 cm of gripper motion at full reach, so a contact cannot slip
/// between two checks. The planner and the simulated arm use the same.
pub const PATH_CHECK_STEP_RAD: f64 = 0.01;

/// The arm as convex shapes, with the fingers at `finger_half_gap_m` from
/// the centre line.
pub struct ArmBody {
    parts: Vec<PartShape>,
}

impl ArmBody {
    pub fn fetch(finger_half_gap_m: f64) -> Self {
        let capsule = |length: f64, radius: f64| SharedShape::capsule(Point3::new(0.0, 0.0, 0.0), Point3::new(length as f32, 0.0, 0.0), radius as f32);
        let upper = FETCH_ARM[2].origin[0] + FETCH_ARM[3].origin[0];
        let fore = FETCH_ARM[4].origin[0] + FETCH_ARM[5].origin[0];
        let wrist = FETCH_ARM[6].origin[0];
        let g = finger_half_gap_m as f32;
        let t = FINGER_HALF_THICKNESS_M as f32;
        // Finger pads from the palm (6.5 cm behind the grasp centre) to 2.5 cm past it.
        let finger = |side: f32| Isometry3::from_parts(Translation3::new(-0.02, side * (g + t), 0.0), UnitQuaternion::identity());
        ArmBody {
            parts: vec![
                // The upper arm spans shoulder lift to elbow; the roll joint turns it about its own axis.
                PartShape { part: ArmPart::UpperArm, attach: Attach::Link(1), shape: capsule(upper, 0.06), local: Isometry3::identity() },
                PartShape { part: ArmPart::Forearm, attach: Attach::Link(3), shape: capsule(fore, 0.055), local: Isometry3::identity() },
                // Stops short of the palm box, which covers the rest.
                PartShape { part: ArmPart::Wrist, attach: Attach::Link(5), shape: capsule(wrist * 0.6, 0.05), local: Isometry3::identity() },
                PartShape {
                    part: ArmPart::Palm,
                    attach: Attach::Gripper,
                    shape: SharedShape::cuboid(0.045, 0.065, 0.035),
                    local: Isometry3::translation(-0.1, 0.0, 0.0),
                },
                PartShape { part: ArmPart::LeftFinger, attach: Attach::Gripper, shape: SharedShape::cuboid(0.045, t, 0.013), local: finger(1.0) },
                PartShape { part: ArmPart::RightFinger, attach: Attach::Gripper, shape: SharedShape::cuboid(0.045, t, 0.013), local: finger(-1.0) },
            ],
        }
    }
}

impl ArmBody {
    /// The palm and fingers, each with its pose in `gripper_link` (what a
    /// physics world moves as the gripper's kinematic bodies).
    pub fn gripper_parts(&self) -> impl Iterator<Item = (ArmPart, &SharedShape, Isometry3<f32>)> {
        self.parts.iter().filter(|p| matches!(p.attach, Attach::Gripper)).map(|p| (p.part, &p.shape, p.local))
    }
}

/// How far above a top-grasped item's centre the gripper holds it: the
/// palm clear of its top, the fingertips clear of the board; a soft pack
/// by its seam, the fingertips 2 mm above the seam's foot.
pub fn top_grasp_offset(product: &protocol::Product) -> f64 {
    if product.shape == protocol::Shape::SoftPack {
        return product.height_m / 2.0 - SEAM_HEIGHT_M + 0.002 + FINGERTIP_M;
    }
    (product.height_m / 2.0 - 0.06).max(0.05 - product.height_m / 2.0)
}

/// The pose (centre, square to the shelf) of an item the gripper at
/// `gripper` closes on: at the grasp point for a side grasp, below it by
/// [`top_grasp_offset`] when the gripper points down.
pub fn grasped_item_pose(gripper: &Isometry3<f64>, product: &protocol::Product, square: &UnitQuaternion<f64>) -> Isometry3<f64> {
    let down = (gripper.rotation * Vector3::x()).z < -0.7;
    let offset = if down { top_grasp_offset(product) } else { 0.0 };
    Isometry3::from_parts(Translation3::from(gripper.translation.vector - Vector3::z() * offset), *square)
}

/// A part of the arm, its pose in `base_link` and its shape.
pub type PosedPart = (ArmPart, Isometry3<f32>, SharedShape);

impl ArmBody {
    /// The gripper's pose and every part's shape and pose in `base_link` at
    /// `q` (torso at `torso_lift_m`).
    pub fn posed(&self, torso_lift_m: f64, q: &ArmJoints) -> (Isometry3<f32>, Vec<PosedPart>) {
        let torso = torso_in_base(torso_lift_m);
        let f = frames(q);
        let pose_of = |attach: Attach| -> Isometry3<f32> {
            let link = match attach {
                Attach::Link(i) => f.links[i],
                Attach::Gripper => f.gripper,
            };
            to_f32(&(torso * link))
        };
        let parts = self.parts.iter().map(|p| (p.part, pose_of(p.attach) * p.local, p.shape.clone())).collect();
        (pose_of(Attach::Gripper), parts)
    }

    /// The contact normals (horizontal, from the gripper towards the solid)
    /// where the palm or a finger touches `solid` at `q`: the directions in
    /// which the gripper can push it.
    pub fn push_normals(&self, torso_lift_m: f64, q: &ArmJoints, solid: &Solid) -> Vec<Vector3<f64>> {
        let (_, parts) = self.posed(torso_lift_m, q);
        parts
            .iter()
            .filter(|(part, _, _)| matches!(part, ArmPart::Palm | ArmPart::LeftFinger | ArmPart::RightFinger))
            .filter_map(|(_, pose, shape)| parry3d::query::contact(pose, shape.as_ref(), &solid.pose, solid.shape.as_ref(), 0.0).ok().flatten())
            .map(|c| horizontal(c.normal1.into_inner().cast::<f64>()))
            .filter(|n| n.norm() > 0.5)
            .collect()
    }
}

/// What a held object looks like from the gripper.
#[derive(Clone)]
pub struct Held {
    pub shape: SharedShape,
    /// Its pose in `gripper_link`.
    pub in_gripper: Isometry3<f32>,
    /// Its index in the scene (skipped among the world's solids).
    pub object: Option<usize>,
}

impl Held {
    /// `product` held with its centre at `centre_in_gripper`, a millimetre
    /// shy of its true size each side: a held item placed against its
    /// neighbour touches it without that counting as a hit.
    pub fn of(product: &protocol::Product, centre_in_gripper: &Isometry3<f64>) -> Self {
        let shrunk =
            protocol::Product { width_m: product.width_m - 0.003, depth_m: product.depth_m - 0.003, height_m: product.height_m - 0.003, ..product.clone() };
        let (shape, local) = crate::solids::product_shape(&shrunk);
        Held { shape, in_gripper: to_f32(centre_in_gripper) * local, object: None }
    }
}

/// A contact found by a check.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    pub part: ArmPart,
    /// The scene object hit, `None` for the shelf unit.
    pub object: Option<usize>,
}

impl std::fmt::Display for Contact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.object {
            Some(i) => write!(f, "{} against object {i}", self.part),
            None => write!(f, "{} against the shelf", self.part),
        }
    }
}

/// The world as the checks see it.
pub struct CollisionWorld<'a> {
    pub solids: &'a [Solid],
    /// Scene objects the gripper may touch without it counting (the item
    /// it just released and pushes).
    pub allowed: Vec<usize>,
    /// Scene objects the held item may press into: soft packs give way to
    /// a soft pack placed overlapping them (interleaving).
    pub yielding: Vec<usize>,
}

impl CollisionWorld<'_> {
    /// The first contact of the arm at `q` (torso at `torso_lift_m`),
    /// or `None` when it is free.
    pub fn contact(&self, body: &ArmBody, held: Option<&Held>, torso_lift_m: f64, q: &ArmJoints) -> Option<Contact> {
        let (gripper, posed) = body.posed(torso_lift_m, q);
        let shapes = posed.iter().map(|(part, pose, shape)| (*part, *pose, shape));
        let held_shape = held.map(|h| (ArmPart::HeldObject, gripper * h.in_gripper, &h.shape));
        for (part, pose, shape) in shapes.chain(held_shape) {
            let aabb = shape.compute_aabb(&pose);
            for solid in self.solids {
                if let Some(i) = solid.object {
                    if held.and_then(|h| h.object) == Some(i) {
                        continue;
                    }
                    let finger = matches!(part, ArmPart::LeftFinger | ArmPart::RightFinger | ArmPart::Palm);
                    if (finger && self.allowed.contains(&i)) || (part == ArmPart::HeldObject && self.yielding.contains(&i)) {
                        continue;
                    }
                }
                if !aabb.intersects(&solid.shape.compute_aabb(&solid.pose)) {
                    continue;
                }
                if intersection_test(&pose, shape.as_ref(), &solid.pose, solid.shape.as_ref()).unwrap_or(true) {
                    return Some(Contact { part, object: solid.object });
                }
            }
        }
        None
    }

    /// Checks the straight joint-space motion from `from` to `to` at steps
    /// of at most `step_rad` on any joint; returns the fraction reached and
    /// the contact at the first colliding configuration.
    pub fn path_contact(
        &self,
        body: &ArmBody,
        held: Option<&Held>,
        torso_lift_m: f64,
        from: &ArmJoints,
        to: &ArmJoints,
        step_rad: f64,
    ) -> Option<(f64, Contact)> {
        let largest = from.iter().zip(to).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max);
        let steps = ((largest / step_rad).ceil() as usize).max(1);
        for k in 0..=steps {
            let t = k as f64 / steps as f64;
            let q: ArmJoints = std::array::from_fn(|i| from[i] + (to[i] - from[i]) * t);
            if let Some(c) = self.contact(body, held, torso_lift_m, &q) {
                return Some((t, c));
            }
        }
        None
    }
}

/// The gripper (`gripper_link`) pose in `base_link`.
pub fn gripper_in_base(torso_lift_m: f64, q: &ArmJoints) -> Isometry3<f64> {
    torso_in_base(torso_lift_m) * super::kinematics::forward(q)
}

/// Horizontal unit vector of a direction (for pushes).
pub fn horizontal(v: Vector3<f64>) -> Vector3<f64> {
    let h = Vector3::new(v.x, v.y, 0.0);
    if h.norm() > 1e-9 {
        h.normalize()
    } else {
        Vector3::zeros()
    }
}
