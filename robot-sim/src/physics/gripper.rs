//! The Fetch gripper in the physics world: the palm and the two fingers as
//! kinematic bodies (shaped as the planner shapes them, from
//! [`ArmBody::gripper_parts`]) that follow `gripper_link` and the finger
//! gap, and a grasp held by friction.
//!
//! The grasp is a joint from the palm to the item whose three linear axes
//! are springs limited to the pads' friction, `2 μ F` with the gripper's
//! 60 N force limit: an item whose weight and inertia need more slides
//! between the pads, and once it has slid [`SLIP_OUT_M`] it is out of the
//! grasp. (Rotation in the grasp is held rigidly: the pads' torque is not
//! modelled.) While held the item does not touch the fingers; released,
//! it does, so fingers still moving push it.

use nalgebra::{Isometry3, Translation3, Vector3};
use protocol::GripperState;
use rapier3d::prelude::*;

use super::world::{item_groups, to_f32, ItemId, PhysicsWorld, GRIPPER, ITEMS, SOFT, TIME_STEP_S};
use robot_agent::devices::DeviceError;
use robot_agent::motion::collision::{closed_half_gap, open_half_gap, ArmBody, ArmPart, FINGER_OPEN_HALF_M};
use robot_agent::motion::kinematics::FINGER_MAX_VELOCITY;

/// How far an item slides in the grasp before it is out of the fingers.
pub const SLIP_OUT_M: f64 = 0.03;

/// The grasp springs: stiff enough that a held item sags under a
/// millimetre, damped critically (acceleration-based, so any mass).
const GRASP_STIFFNESS: f32 = 4000.0;
const GRASP_DAMPING: f32 = 126.0;

struct Grasp {
    item: ItemId,
    joint: ImpulseJointHandle,
    /// The item's centre in `gripper_link` when grasped.
    in_gripper: Isometry3<f64>,
}

/// A straight motion of `gripper_link` under way.
struct Motion {
    from: Isometry3<f64>,
    to: Isometry3<f64>,
    start_s: f64,
    seconds: f64,
}

pub(super) struct Gripper {
    palm: RigidBodyHandle,
    /// Left (+y of `gripper_link`), right (-y).
    fingers: [RigidBodyHandle; 2],
    pose: Isometry3<f64>,
    half_gap: f64,
    target_half_gap: f64,
    motion: Option<Motion>,
    grasp: Option<Grasp>,
    /// Items that slid out of the grasp.
    slipped: Vec<ItemId>,
}

fn finger_pose(gripper: &Isometry3<f64>, side: f64, half_gap: f64) -> Isometry3<f64> {
    gripper * Translation3::new(0.0, side * half_gap, 0.0)
}

impl Gripper {
    /// Moves the kinematic bodies to where they are after this step.
    pub(super) fn before_step(&mut self, world: &mut PhysicsWorld) {
        let next_s = world.time_s + TIME_STEP_S;
        if let Some(m) = &self.motion {
            let t = ((next_s - m.start_s) / m.seconds).clamp(0.0, 1.0);
            self.pose = m.from.lerp_slerp(&m.to, t);
            if t >= 1.0 {
                self.motion = None;
            }
        }
        let travel = FINGER_MAX_VELOCITY * TIME_STEP_S;
        self.half_gap += (self.target_half_gap - self.half_gap).clamp(-travel, travel);
        world.bodies[self.palm].set_next_kinematic_position(to_f32(&self.pose));
        for (finger, side) in self.fingers.iter().zip([1.0, -1.0]) {
            world.bodies[*finger].set_next_kinematic_position(to_f32(&finger_pose(&self.pose, side, self.half_gap)));
        }
    }

    /// Ends a grasp whose item slid out of the fingers.
    pub(super) fn after_step(&mut self, world: &mut PhysicsWorld) {
        let Some(grasp) = &self.grasp else { return };
        let now = self.pose.inverse() * world.pose(grasp.item);
        let slid = (now.translation.vector - grasp.in_gripper.translation.vector).norm();
        if slid > SLIP_OUT_M {
            let item = grasp.item;
            self.let_go(world);
            self.slipped.push(item);
        }
    }

    fn let_go(&mut self, world: &mut PhysicsWorld) {
        if let Some(grasp) = self.grasp.take() {
            world.joints.remove(grasp.joint, true);
            let item = &world.items[grasp.item.0];
            let groups = item_groups(item.product.shape);
            world.colliders[item.collider].set_collision_groups(groups);
        }
    }
}

impl PhysicsWorld {
    /// Puts the gripper at `pose` (`gripper_link`), its fingers `half_gap`
    /// from the centre line.
    pub fn add_gripper(&mut self, pose: &Isometry3<f64>, half_gap: f64) {
        let shapes = ArmBody::fetch(0.0);
        let groups = InteractionGroups::new(GRIPPER, ITEMS | SOFT);
        let body_of =
            |world: &mut PhysicsWorld, at: Isometry3<f64>| world.bodies.insert(RigidBodyBuilder::kinematic_position_based().pose(to_f32(&at)).build());
        let palm = body_of(self, *pose);
        let fingers = [body_of(self, finger_pose(pose, 1.0, half_gap)), body_of(self, finger_pose(pose, -1.0, half_gap))];
        for (part, shape, local) in shapes.gripper_parts() {
            let body = match part {
                ArmPart::LeftFinger => fingers[0],
                ArmPart::RightFinger => fingers[1],
                _ => palm,
            };
            let collider = ColliderBuilder::new(shape.clone()).position(local).friction(0.5).collision_groups(groups).build();
            self.colliders.insert_with_parent(collider, body, &mut self.bodies);
        }
        self.gripper = Some(Gripper { palm, fingers, pose: *pose, half_gap, target_half_gap: half_gap, motion: None, grasp: None, slipped: Vec::new() });
    }

    fn gripper_mut(&mut self) -> &mut Gripper {
        self.gripper.as_mut().expect("the world has a gripper (add_gripper)")
    }

    /// Where `gripper_link` is.
    pub fn gripper_pose(&self) -> Isometry3<f64> {
        self.gripper.as_ref().map_or_else(Isometry3::identity, |g| g.pose)
    }

    /// Moves the gripper in a straight line (and a slerp of its rotation)
    /// to `to` over `seconds`, stepping the world meanwhile.
    pub fn move_gripper(&mut self, to: &Isometry3<f64>, seconds: f64) {
        self.start_gripper_motion(to, seconds);
        self.run_for(seconds);
    }

    /// Starts a straight motion of the gripper without stepping: it goes on
    /// through whatever steps come next (a release on the way).
    pub fn start_gripper_motion(&mut self, to: &Isometry3<f64>, seconds: f64) {
        let start_s = self.time_s;
        let gripper = self.gripper_mut();
        gripper.motion = Some(Motion { from: gripper.pose, to: *to, start_s, seconds: seconds.max(TIME_STEP_S) });
    }

    /// Closes the fingers on `item`, which must lie between them: it is
    /// then held by the pads' friction.
    pub fn grasp(&mut self, item: ItemId) -> Result<(), DeviceError> {
        let gripper_pose = self.gripper_pose();
        let in_gripper = gripper_pose.inverse() * self.pose(item);
        let product = self.items[item.0].product.clone();
        // The item's half extent along each of the gripper's axes (a top
        // grasp holds it along x, a side grasp along z).
        let half = Vector3::new(product.width_m, product.depth_m, product.height_m) / 2.0;
        let r = in_gripper.rotation.to_rotation_matrix();
        let extent = |i: usize| (0..3).map(|j| (r[(i, j)] * half[j]).abs()).sum::<f64>();
        let off = in_gripper.translation.vector;
        // Centred between the fingers, and overlapping the pads (6.5 cm
        // behind the grasp centre to 2.5 cm past it, 1.3 cm either side).
        let between = off.y.abs() <= 0.01 && off.z.abs() <= extent(2) + 0.013 && off.x - extent(0) <= 0.025 && off.x + extent(0) >= -0.065;
        if !between {
            return Err(DeviceError::NothingToGrasp);
        }
        let limit = self.items[item.0].material.grasp_limit_n() as f32;
        let mut joint = GenericJointBuilder::new(JointAxesMask::ANG_AXES).local_frame1(to_f32(&in_gripper)).local_frame2(Isometry::identity());
        for axis in [JointAxis::LinX, JointAxis::LinY, JointAxis::LinZ] {
            joint = joint.motor_position(axis, 0.0, GRASP_STIFFNESS, GRASP_DAMPING).motor_max_force(axis, limit);
        }
        let (palm, body, collider) = (self.gripper_mut().palm, self.items[item.0].body, self.items[item.0].collider);
        let handle = self.joints.insert(palm, body, joint.build(), true);
        let groups = item_groups(product.shape);
        self.colliders[collider].set_collision_groups(InteractionGroups::new(groups.memberships, groups.filter.difference(GRIPPER)));
        let gripper = self.gripper_mut();
        gripper.grasp = Some(Grasp { item, joint: handle, in_gripper });
        gripper.half_gap = closed_half_gap(&product);
        gripper.target_half_gap = gripper.half_gap;
        Ok(())
    }

    /// Opens the fingers to `half_gap`: the item is let go and falls as
    /// it will.
    pub fn release_to(&mut self, half_gap: f64) {
        let Some(mut gripper) = self.gripper.take() else { return };
        gripper.let_go(self);
        gripper.target_half_gap = half_gap;
        self.gripper = Some(gripper);
    }

    /// Opens the fingers wide, as the drivers command the Fetch gripper
    /// (position 0.1 m).
    pub fn release(&mut self) {
        self.release_to(FINGER_OPEN_HALF_M);
    }

    /// Opens the fingers just clear of what they hold (5 mm each side, as
    /// the planner shapes an open gripper).
    pub fn release_around(&mut self) {
        let product = self.held().map(|i| self.items[i.0].product.clone());
        self.release_to(product.map_or(FINGER_OPEN_HALF_M, |p| open_half_gap(&p)));
    }

    /// The item the gripper holds.
    pub fn held(&self) -> Option<ItemId> {
        self.gripper.as_ref()?.grasp.as_ref().map(|g| g.item)
    }

    /// Items that slid out of the grasp, oldest first.
    pub fn slipped(&self) -> &[ItemId] {
        self.gripper.as_ref().map_or(&[], |g| &g.slipped)
    }

    /// The gripper's state as the device reports it.
    pub fn gripper_state(&self) -> GripperState {
        match &self.gripper {
            Some(g) if g.grasp.is_some() || g.target_half_gap <= 0.0 => GripperState::Closed,
            _ => GripperState::Open,
        }
    }

    /// The gripper's linear velocity now (m/s).
    pub fn gripper_velocity(&self) -> Vector3<f64> {
        let Some(g) = &self.gripper else { return Vector3::zeros() };
        self.bodies[g.palm].linvel().cast::<f64>()
    }
}
