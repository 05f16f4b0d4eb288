//! The rigid-body world: fixed boards, products as dynamic bodies and the
//! gripper as kinematic ones, stepped at a fixed time step on `rapier3d`.
//! Poses come and go in `f64` (the rest of the robot's types); rapier
//! works in `f32`.
//!
//! The world holds no randomness: the same calls give the same motion, so
//! a seeded scenario replays exactly.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use protocol::{Product, Shape};
use rapier3d::prelude::*;

use super::gripper::Gripper;
use super::materials::{Material, BOARD_FRICTION};

/// The fixed time step (s): 240 Hz keeps a 4 cm toothpaste box's contacts
/// stable at the gripper's speeds.
pub const TIME_STEP_S: f64 = 1.0 / 240.0;

/// Speeds under which an item counts as at rest.
const REST_LINEAR_M_S: f64 = 0.002;
const REST_ANGULAR_RAD_S: f64 = 0.02;

/// Collision groups: the gripper does not touch the item it holds (the
/// grasp joint carries it), and soft packs do not touch one another (see
/// [`super::materials`]); everything else touches everything.
pub(super) const ITEMS: Group = Group::GROUP_1;
pub(super) const GRIPPER: Group = Group::GROUP_2;
pub(super) const SOFT: Group = Group::GROUP_3;

/// The groups of an item of `shape` when nothing holds it.
pub(super) fn item_groups(shape: Shape) -> InteractionGroups {
    match shape {
        Shape::SoftPack => InteractionGroups::new(SOFT, Group::ALL.difference(SOFT)),
        _ => InteractionGroups::new(ITEMS, Group::ALL),
    }
}

/// An item of the world, by the order it was added.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ItemId(pub usize);

pub(super) struct Item {
    pub product: Product,
    pub material: Material,
    pub body: RigidBodyHandle,
    pub collider: ColliderHandle,
}

/// The rapier sets and the world's items.
pub struct PhysicsWorld {
    pub(super) bodies: RigidBodySet,
    pub(super) colliders: ColliderSet,
    pub(super) joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    ccd: CCDSolver,
    parameters: IntegrationParameters,
    pub(super) items: Vec<Item>,
    pub(super) gripper: Option<Gripper>,
    /// Simulated time (s).
    pub time_s: f64,
    /// Time asked of [`PhysicsWorld::run_for`] but shorter than a step,
    /// carried to the next call: a path cut into pieces shorter than a
    /// step still moves the gripper in step with the arm.
    owed_s: f64,
}

impl Default for PhysicsWorld {
    fn default() -> Self {
        Self::new()
    }
}

pub(super) fn to_f32(pose: &Isometry3<f64>) -> Isometry<f32> {
    pose.cast::<f32>()
}

pub(super) fn to_f64(pose: &Isometry<f32>) -> Isometry3<f64> {
    pose.cast::<f64>()
}

impl PhysicsWorld {
    pub fn new() -> Self {
        let parameters = IntegrationParameters { dt: TIME_STEP_S as f32, num_solver_iterations: 8, ..IntegrationParameters::default() };
        PhysicsWorld {
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            ccd: CCDSolver::new(),
            parameters,
            items: Vec::new(),
            gripper: None,
            time_s: 0.0,
            owed_s: 0.0,
        }
    }

    /// A board whose top face spans `x ∈ [0, width]`, `y ∈ [0, depth]` at
    /// `z = 0` of `shelf_frame` (the scene's shelf frame), `thickness` thick.
    pub fn add_board(&mut self, shelf_frame: &Isometry3<f64>, width_m: f64, depth_m: f64, thickness_m: f64) {
        let centre = shelf_frame * Isometry3::translation(width_m / 2.0, depth_m / 2.0, -thickness_m / 2.0);
        let board = ColliderBuilder::cuboid((width_m / 2.0) as f32, (depth_m / 2.0) as f32, (thickness_m / 2.0) as f32)
            .position(to_f32(&centre))
            .friction(BOARD_FRICTION as f32)
            .collision_groups(InteractionGroups::new(ITEMS, Group::ALL))
            .build();
        self.colliders.insert(board);
    }

    /// A box-shaped fixed obstacle (an upright, a lip, the floor) centred
    /// at `centre`.
    pub fn add_fixed_box(&mut self, centre: &Isometry3<f64>, half_extents: [f64; 3]) {
        let [x, y, z] = half_extents.map(|h| h as f32);
        let fixed = ColliderBuilder::cuboid(x, y, z)
            .position(to_f32(centre))
            .friction(BOARD_FRICTION as f32)
            .collision_groups(InteractionGroups::new(ITEMS, Group::ALL))
            .build();
        self.colliders.insert(fixed);
    }

    /// A product at rest with its centre at `centre`, of its own material.
    pub fn add_item(&mut self, product: &Product, centre: &Isometry3<f64>) -> ItemId {
        self.add_item_of(product, Material::of(product), centre)
    }

    /// A product of a given material.
    pub fn add_item_of(&mut self, product: &Product, material: Material, centre: &Isometry3<f64>) -> ItemId {
        let body = RigidBodyBuilder::dynamic()
            .pose(to_f32(centre))
            .linear_damping(material.damping as f32)
            .angular_damping(material.damping as f32)
            .ccd_enabled(true)
            .build();
        let body = self.bodies.insert(body);
        let collider = item_collider(product, &material);
        let collider = self.colliders.insert_with_parent(collider, body, &mut self.bodies);
        self.items.push(Item { product: product.clone(), material, body, collider });
        ItemId(self.items.len() - 1)
    }

    /// The items, in the order they were added.
    pub fn item_ids(&self) -> impl Iterator<Item = ItemId> {
        (0..self.items.len()).map(ItemId)
    }

    /// The centre pose of `item`.
    pub fn pose(&self, item: ItemId) -> Isometry3<f64> {
        to_f64(self.bodies[self.items[item.0].body].position())
    }

    /// How far `item` leans from upright (rad): the angle between its own
    /// up axis and the world's.
    pub fn tilt_rad(&self, item: ItemId) -> f64 {
        let up = self.pose(item).rotation * Vector3::z();
        up.z.clamp(-1.0, 1.0).acos()
    }

    /// Sets `item` moving (m/s), as if carried until now.
    pub fn set_velocity(&mut self, item: ItemId, velocity: Vector3<f64>) {
        self.bodies[self.items[item.0].body].set_linvel(velocity.cast::<f32>(), true);
    }

    pub fn velocity(&self, item: ItemId) -> Vector3<f64> {
        self.bodies[self.items[item.0].body].linvel().cast::<f64>()
    }

    /// Whether every item is at rest (or asleep).
    pub fn at_rest(&self) -> bool {
        self.items.iter().all(|i| {
            let body = &self.bodies[i.body];
            body.is_sleeping() || (body.linvel().norm() < REST_LINEAR_M_S as f32 && body.angvel().norm() < REST_ANGULAR_RAD_S as f32)
        })
    }

    /// One time step: the gripper's kinematic bodies move to their next
    /// poses first, and a grasp that slipped out of the fingers ends.
    pub fn step(&mut self) {
        if let Some(mut gripper) = self.gripper.take() {
            gripper.before_step(self);
            self.gripper = Some(gripper);
        }
        self.pipeline.step(
            &vector![0.0, 0.0, -9.81],
            &self.parameters,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.joints,
            &mut self.multibody_joints,
            &mut self.ccd,
            &(),
            &(),
        );
        self.time_s += TIME_STEP_S;
        if let Some(mut gripper) = self.gripper.take() {
            gripper.after_step(self);
            self.gripper = Some(gripper);
        }
    }

    /// Steps for `seconds` of simulated time.
    pub fn run_for(&mut self, seconds: f64) {
        self.owed_s += seconds.max(0.0);
        // The small tolerance keeps a whole number of steps whole.
        let steps = (self.owed_s / TIME_STEP_S + 1e-6).floor();
        self.owed_s = (self.owed_s - steps * TIME_STEP_S).max(0.0);
        for _ in 0..steps as usize {
            self.step();
        }
    }

    /// Steps until every item has been at rest for a tenth of a second, or
    /// `max_s` has passed; returns whether the world settled.
    pub fn settle(&mut self, max_s: f64) -> bool {
        let (mut rest_steps, needed) = (0, (0.1 / TIME_STEP_S) as usize);
        let steps = (max_s / TIME_STEP_S).round() as usize;
        for _ in 0..steps {
            self.step();
            rest_steps = if self.at_rest() { rest_steps + 1 } else { 0 };
            if rest_steps >= needed {
                return true;
            }
        }
        false
    }
}

/// A product's collider in its body's frame (centre, z up): a box, a
/// cylinder (parry's axis is y: turned onto z), or a soft pack's rounded
/// box. Pyramids and cones are their bounding box and cylinder.
fn item_collider(product: &Product, material: &Material) -> Collider {
    let (w, d, h) = ((product.width_m / 2.0) as f32, (product.depth_m / 2.0) as f32, (product.height_m / 2.0) as f32);
    let builder = match product.shape {
        Shape::Cylinder | Shape::Cone => ColliderBuilder::cylinder(h, w)
            .position(Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::FRAC_PI_2))),
        Shape::SoftPack => {
            let r = (material.rounding_m as f32).min(w.min(d).min(h) * 0.9);
            ColliderBuilder::round_cuboid(w - r, d - r, h - r, r)
        }
        Shape::Box | Shape::SquarePyramid => ColliderBuilder::cuboid(w, d, h),
    };
    builder
        .mass(material.mass_kg as f32)
        .friction(material.friction as f32)
        .restitution(material.restitution as f32)
        .collision_groups(item_groups(product.shape))
        .build()
}
