//! The simulated Fetch: every device trait over the simulated scene of the
//! shelf location the robot stands at, with physics enough to matter for
//! the actions. A grasped object follows the gripper; a released one
//! settles onto the board or the object below it; an object the gripper
//! moves into slides along with it until it touches a neighbour. Any other
//! contact of the arm (or of the object it holds) with the shelf or the
//! objects is a collision: it is counted and stops the motion, as a real
//! arm's safety controller would.
//!
//! The pick station is the robot's tote: closing the gripper at it hands
//! the gripper a new item of the stocked product, upright and square to the
//! shelf (the tote itself is not a solid).
//!
//! The scenes belong to the [`SimWorld`], shared by the robots of a store:
//! the robot locks its site's scene for each operation and places the
//! shelf unit in `base_link` by its own stance.

use std::sync::{Arc, Mutex, MutexGuard};

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use protocol::{GripperState, Product, Shape};

use super::camera::{DepthNoise, RayCastCamera};
use super::physics::scene_world::{restack, world_of, write_back, Landed};
use super::physics::{ItemId, PhysicsWorld};
use super::push::{push_released, separate};
use super::scene::Scene;
use super::world::SimWorld;
use robot_agent::devices::{
    ArmDriver, BaseDriver, DepthCamera, DeviceError, Frame, GripperDriver, HeadDriver, Obstacles, Occupancy, Site, Stance, TorsoDriver,
};
use robot_agent::fetch::{HeadPose, HEAD_JOINT_VELOCITY, TORSO_LIFT_RANGE};
use robot_agent::motion::collision::{
    closed_half_gap, finger_half_gap, grasped_item_pose, gripper_in_base, ArmBody, CollisionWorld, Held, PATH_CHECK_STEP_RAD,
};
use robot_agent::motion::kinematics::{ArmJoints, FINGER_MAX_VELOCITY, FINGER_RANGE_M, READY_JOINTS, TORSO_MAX_VELOCITY};
use robot_agent::motion::plan::at_pick_station;
use robot_agent::motion::trajectory::JointTrajectory;

/// The base's driving speed between stances (m/s).
pub const BASE_SPEED: f64 = 0.5;

/// An item in the gripper.
#[derive(Debug, Clone)]
struct HeldItem {
    product: Product,
    /// Its centre's pose in `gripper_link`.
    in_gripper: Isometry3<f64>,
}

pub struct SimulatedFetch {
    world: SimWorld,
    site: Option<Site>,
    /// The scene at `site` (an empty one before the robot first drives).
    scene: Arc<Mutex<Scene>>,
    stance: Stance,
    /// What the tote holds: the pick station hands out one of these.
    pub stock: Product,
    torso: f64,
    q: ArmJoints,
    gripper: GripperState,
    held: Option<HeldItem>,
    /// The id of the object released last: the fingers may touch and push
    /// it until the robot drives on.
    last_released: Option<u64>,
    head: HeadPose,
    /// The depth camera's noise model.
    pub noise: DepthNoise,
    /// The seed of the next frame's noise; each capture takes the next.
    pub next_frame_seed: u64,
    /// Collisions seen (each stopped a motion).
    pub collisions: Vec<String>,
    /// Seconds of simulated motion (arm, gripper, torso, head, base).
    pub simulated_s: f64,
    /// Releases and pushes in the rigid-body world ([`super::physics`])
    /// rather than kinematically.
    pub physics: bool,
    /// Items that fell off the board (physics only).
    pub dropped: usize,
    /// Items let go at the pick station: back in the tote.
    pub returned_to_tote: usize,
    /// Items a release or a push moved by more than [`DISTURBED_M`] other
    /// than the one released or pushed (physics only): how many, and the
    /// first (a count and one line, so a long run's memory stays bounded).
    pub disturbed: usize,
    pub first_disturbed: Option<String>,
}

/// How far a neighbour may be moved by an operation on another item
/// before the shelf counts as disturbed.
pub const DISTURBED_M: f64 = 0.01;

/// Where each object of `scene` stands now, by id.
fn positions(scene: &Scene) -> Vec<(u64, f64, f64)> {
    scene.objects.iter().map(|o| (o.id, o.x, o.y)).collect()
}

fn lock(scene: &Mutex<Scene>) -> MutexGuard<'_, Scene> {
    scene.lock().unwrap_or_else(|p| p.into_inner())
}

impl SimulatedFetch {
    /// A robot in `world`, at no site yet, arm tucked, stocked with `stock`.
    pub fn new(world: SimWorld, stock: Product) -> Self {
        let scene = Arc::new(Mutex::new(Scene::new(super::scene::ShelfUnit::gondola(&protocol::ShelfGeometry::default(), 1, 0.8, 0.7))));
        SimulatedFetch {
            world,
            site: None,
            scene,
            stance: Stance { lateral_m: 0.0, distance_m: 0.7 },
            stock,
            torso: 0.3,
            q: READY_JOINTS,
            gripper: GripperState::Open,
            held: None,
            last_released: None,
            head: HeadPose { torso_lift_m: 0.3, pan_rad: 0.0, tilt_rad: 0.0 },
            noise: DepthNoise::default(),
            next_frame_seed: 0,
            collisions: Vec::new(),
            simulated_s: 0.0,
            physics: false,
            dropped: 0,
            returned_to_tote: 0,
            disturbed: 0,
            first_disturbed: None,
        }
    }

    /// A robot standing at `site` in front of `scene` (its unit's
    /// placement is the stance), in a world of its own.
    pub fn at(scene: Scene, site: Site, stock: Product) -> Self {
        let world = SimWorld::new();
        let stance = Stance { lateral_m: scene.unit.lateral_m, distance_m: scene.unit.distance_m };
        let shared = world.insert_scene(&site, scene);
        SimulatedFetch { site: Some(site), scene: shared, stance, ..Self::new(world, stock) }
    }

    pub fn world(&self) -> &SimWorld {
        &self.world
    }

    /// The scene at the robot's site as the robot sees it (the unit placed
    /// by its stance), locked.
    pub fn scene(&self) -> MutexGuard<'_, Scene> {
        let mut scene = lock(&self.scene);
        scene.unit.lateral_m = self.stance.lateral_m;
        scene.unit.distance_m = self.stance.distance_m;
        scene
    }

    fn body(&self) -> ArmBody {
        let product = self.held.as_ref().map_or(&self.stock, |h| &h.product);
        ArmBody::fetch(finger_half_gap(self.gripper, product, self.held.is_some()))
    }

    fn held_shape(&self) -> Option<Held> {
        self.held.as_ref().map(|h| Held::of(&h.product, &h.in_gripper))
    }

    /// Releases the held item where it is: onto the board below it, or
    /// the object under it.
    fn release(&mut self, scene: &mut Scene, item: HeldItem, gripper: &Isometry3<f64>) -> Result<(), DeviceError> {
        if self.physics {
            return self.release_in_physics(scene, item, gripper);
        }
        let centre = gripper * item.in_gripper;
        let bottom = centre.translation.vector - Vector3::new(0.0, 0.0, item.product.height_m / 2.0);
        let unit = &scene.unit;
        let board = (0..unit.board_tops_m.len())
            .filter(|&b| unit.board_tops_m[b] <= bottom.z + 0.01)
            .max_by(|a, b| unit.board_tops_m[*a].total_cmp(&unit.board_tops_m[*b]));
        let Some(board) = board else { return Err(DeviceError::Rejected("released below every board".into())) };
        let local = unit.shelf_frame(board).inverse() * centre;
        let (x, y) = (local.translation.x, local.translation.y);
        if x < 0.0 || x > unit.width_m || y < 0.0 || y > unit.depth_m {
            return Err(DeviceError::Rejected(format!("released off the board at ({x:.3}, {y:.3}) m")));
        }
        let (_, _, yaw) = local.rotation.euler_angles();
        scene.place(&item.product, board, x, y, yaw);
        let i = scene.objects.len() - 1;
        separate(scene, i);
        self.last_released = Some(scene.objects[i].id);
        Ok(())
    }

    /// Releases the held item in the rigid-body world: the fingers open
    /// just clear of it and it falls and settles as it will, with what it
    /// lands on or knocks. One that falls off the board is gone (counted).
    fn release_in_physics(&mut self, scene: &mut Scene, item: HeldItem, gripper: &Isometry3<f64>) -> Result<(), DeviceError> {
        let centre = gripper * item.in_gripper;
        let before = positions(scene);
        let (mut world, mut items) = world_of(scene);
        let held = world.add_item(&item.product, &centre);
        world.add_gripper(gripper, closed_half_gap(&item.product));
        world.grasp(held)?;
        world.release_around();
        world.run_for(0.2);
        world.settle(2.0);
        // A placeholder for the released item, posed from the world below.
        scene.place(&item.product, 0, 0.0, 0.0, 0.0);
        items.push(held);
        tracing::trace!(tilt = world.tilt_rad(held).to_degrees(), from = ?centre.translation.vector, to = ?world.pose(held).translation.vector, "released");
        let landed = write_back(&world, &items, scene, true);
        self.note_disturbed(scene, &before, None, "a release");
        self.simulated_s += world.time_s;
        match landed.last() {
            Some(Landed::OnBoard { index, .. }) => {
                restack(scene, *index);
                self.last_released = Some(scene.objects[*index].id);
            }
            _ => {
                self.dropped += 1;
                self.last_released = None;
            }
        }
        Ok(())
    }

    /// Closing the gripper: at the tote it takes a new item; on an object
    /// between the fingers it takes that one.
    fn grasp(&mut self, scene: &mut Scene, gripper: &Isometry3<f64>) {
        // Upright and square to board 0's shelf frame.
        let square = scene.unit.shelf_frame(0).rotation;
        let item = grasped_item_pose(gripper, &self.stock, &square);
        if at_pick_station(&scene.pick_station, &item) {
            self.held = Some(HeldItem { product: self.stock.clone(), in_gripper: gripper.inverse() * item });
        } else if let Some(i) = between_fingers(scene, gripper) {
            let o = scene.objects.remove(i);
            self.last_released = None;
            let centre = scene.unit.shelf_frame(o.board) * o.centre_in_shelf();
            self.held = Some(HeldItem { product: o.product, in_gripper: gripper.inverse() * centre });
        }
    }
}

/// The object between the fingers: the one whose centre is nearest where
/// a grasp here holds an item of its kind.
fn between_fingers(scene: &Scene, gripper: &Isometry3<f64>) -> Option<usize> {
    let solids = scene.solids();
    solids
        .iter()
        .filter_map(|s| s.object.map(|i| (i, s.pose.translation.vector.cast::<f64>())))
        .filter_map(|(i, c)| {
            let o = &scene.objects[i];
            let held_at = grasped_item_pose(gripper, &o.product, &UnitQuaternion::identity()).translation.vector;
            let off = c - held_at;
            (off.xy().norm() < 0.025 && off.z.abs() < o.product.height_m / 2.0).then_some((i, off.norm()))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

impl ArmDriver for SimulatedFetch {
    fn joints(&self) -> ArmJoints {
        self.q
    }

    fn follow(&mut self, trajectory: &JointTrajectory) -> Result<f64, DeviceError> {
        let Some(first) = trajectory.points.first() else { return Ok(0.0) };
        if first.positions.iter().zip(&self.q).any(|(a, b)| (a - b).abs() > 1e-3) {
            return Err(DeviceError::Rejected("trajectory rejected: the trajectory does not start at the current joints".into()));
        }
        let body = self.body();
        let held = self.held_shape();
        let shared = Arc::clone(&self.scene);
        let mut scene = lock(&shared);
        scene.unit.lateral_m = self.stance.lateral_m;
        scene.unit.distance_m = self.stance.distance_m;
        // A shopper may have taken it (or another item) since the release.
        let released = self.last_released.and_then(|id| scene.index_of(id));
        let mut last = gripper_in_base(self.torso, &self.q);
        // Under physics the fingers push the released item (and it what it
        // touches) through contacts, stepped along the motion.
        let mut physics = (self.physics && self.held.is_none() && released.is_some()).then(|| {
            let (mut world, items) = world_of(&scene);
            world.add_gripper(&last, finger_half_gap(self.gripper, &self.stock, false));
            (world, items, positions(&scene))
        });
        let mut previous_s = first.time_from_start_s;
        for point in &trajectory.points[1..] {
            let step_s = (point.time_from_start_s - previous_s).max(0.0);
            previous_s = point.time_from_start_s;
            // Between the trajectory's points the arm moves on a straight
            // joint line: step along it as finely as the planner checks.
            let from = self.q;
            let largest = from.iter().zip(&point.positions).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max);
            let steps = ((largest / PATH_CHECK_STEP_RAD).ceil() as usize).max(1);
            for k in 1..=steps {
                let t = k as f64 / steps as f64;
                self.q = std::array::from_fn(|i| from[i] + (point.positions[i] - from[i]) * t);
                let now = gripper_in_base(self.torso, &self.q);
                if let Some((world, items, _)) = physics.as_mut() {
                    let dt = step_s / steps as f64;
                    world.start_gripper_motion(&now, dt);
                    world.run_for(dt);
                    write_back(world, items, &mut scene, false);
                } else if self.held.is_none() {
                    if let Some(i) = released {
                        push_released(&mut scene, i, &body, self.torso, &self.q, &last, &now);
                    }
                }
                last = now;
                let solids = scene.solids();
                let allowed = if self.held.is_none() { released.into_iter().collect() } else { Vec::new() };
                let yielding = self.held.as_ref().map_or_else(Vec::new, |h| scene.yielding_to(&h.product));
                let world = CollisionWorld { solids: &solids, allowed, yielding };
                if let Some(contact) = world.contact(&body, held.as_ref(), self.torso, &self.q) {
                    let g = now.translation.vector;
                    let what = format!("{contact}, gripper at ({:.3}, {:.3}, {:.3}) in base_link", g.x, g.y, g.z);
                    tracing::debug!(collision = %what, from = ?from, to = ?point.positions, "the simulated arm hit something");
                    self.collisions.push(what.clone());
                    self.simulated_s += point.time_from_start_s;
                    if let Some((world, items, before)) = physics.take() {
                        self.settle_pushed(world, &items, &mut scene, &before);
                    }
                    return Err(DeviceError::Collision { time_s: point.time_from_start_s, what });
                }
            }
        }
        if let Some((world, items, before)) = physics {
            self.settle_pushed(world, &items, &mut scene, &before);
        }
        let seconds = trajectory.duration_s();
        self.simulated_s += seconds;
        Ok(seconds)
    }
}

impl SimulatedFetch {
    /// After a motion under physics: what the fingers pushed comes to rest
    /// (whatever fell off the board is gone, counted), and a neighbour it
    /// moved from where it stood `before` is noted.
    fn settle_pushed(&mut self, mut world: PhysicsWorld, items: &[ItemId], scene: &mut Scene, before: &[(u64, f64, f64)]) {
        world.settle(1.0);
        for (i, item) in items.iter().enumerate() {
            let before = scene.objects[i].clone();
            let after = world.pose(*item).translation.vector;
            tracing::trace!(object = before.id, tilt = world.tilt_rad(*item).to_degrees(), x = after.x, y = after.y, z = after.z, "after a push");
        }
        let fell = write_back(&world, items, scene, true).iter().filter(|l| **l == Landed::Fell).count();
        self.dropped += fell;
        self.note_disturbed(scene, before, self.last_released, "a push");
    }

    /// Notes every object other than `moved_on_purpose` (the released one
    /// is new, so not in `before`) that `operation` moved by more than
    /// [`DISTURBED_M`] from where it stood `before`.
    fn note_disturbed(&mut self, scene: &Scene, before: &[(u64, f64, f64)], moved_on_purpose: Option<u64>, operation: &str) {
        for o in &scene.objects {
            let Some(&(_, x, y)) = before.iter().find(|(id, _, _)| *id == o.id) else { continue };
            let moved = (o.x - x).hypot(o.y - y);
            if Some(o.id) != moved_on_purpose && moved > DISTURBED_M {
                tracing::debug!(object = o.id, moved_mm = moved * 1000.0, operation, "a neighbour was moved");
                self.disturbed += 1;
                self.first_disturbed.get_or_insert_with(|| format!("{operation} moved object {} by {:.1} mm", o.id, moved * 1000.0));
            }
        }
    }
}

impl GripperDriver for SimulatedFetch {
    fn holding(&self) -> bool {
        self.held.is_some()
    }

    fn gripper_state(&self) -> GripperState {
        self.gripper
    }

    fn gripper(&mut self, state: GripperState) -> Result<f64, DeviceError> {
        let seconds = (FINGER_RANGE_M.1 - FINGER_RANGE_M.0) / FINGER_MAX_VELOCITY;
        let gripper = gripper_in_base(self.torso, &self.q);
        let shared = Arc::clone(&self.scene);
        let mut scene = lock(&shared);
        scene.unit.lateral_m = self.stance.lateral_m;
        scene.unit.distance_m = self.stance.distance_m;
        match (self.gripper, state) {
            (GripperState::Open, GripperState::Closed) => self.grasp(&mut scene, &gripper),
            (GripperState::Closed, GripperState::Open) => {
                if let Some(item) = self.held.take() {
                    if at_pick_station(&scene.pick_station, &(gripper * item.in_gripper)) {
                        // Let go at the station: back in the tote.
                        self.returned_to_tote += 1;
                    } else {
                        self.release(&mut scene, item, &gripper)?;
                    }
                }
            }
            _ => {}
        }
        self.gripper = state;
        self.simulated_s += seconds;
        Ok(seconds)
    }
}

impl TorsoDriver for SimulatedFetch {
    fn torso_lift(&self) -> f64 {
        self.torso
    }

    fn set_torso(&mut self, lift_m: f64) -> Result<f64, DeviceError> {
        if !(TORSO_LIFT_RANGE.0..=TORSO_LIFT_RANGE.1).contains(&lift_m) {
            return Err(DeviceError::Rejected(format!("torso lift {lift_m:.3} m outside {TORSO_LIFT_RANGE:?}")));
        }
        let seconds = (lift_m - self.torso).abs() / TORSO_MAX_VELOCITY;
        self.torso = lift_m;
        self.simulated_s += seconds;
        Ok(seconds)
    }
}

impl HeadDriver for SimulatedFetch {
    fn look_at(&mut self, target: Point3<f64>) -> Result<f64, DeviceError> {
        let to = HeadPose::looking_at(target.coords, self.torso);
        let seconds = (to.pan_rad - self.head.pan_rad).abs().max((to.tilt_rad - self.head.tilt_rad).abs()) / HEAD_JOINT_VELOCITY;
        self.head = to;
        self.simulated_s += seconds;
        Ok(seconds)
    }
}

impl DepthCamera for SimulatedFetch {
    /// Renders the scene from the head as it points now, with the torso
    /// where it is.
    fn capture(&mut self) -> Result<Frame, DeviceError> {
        let head = HeadPose { torso_lift_m: self.torso, ..self.head };
        let camera = RayCastCamera { noise: self.noise, ..RayCastCamera::head_camera(head) };
        let seed = self.next_frame_seed;
        self.next_frame_seed = seed.wrapping_add(1);
        Ok(camera.capture(&self.scene(), seed))
    }
}

impl BaseDriver for SimulatedFetch {
    /// Moves to `stance` at `site`, taking that site's scene from the world
    /// (an empty gondola the first time). Travel between sites is not
    /// timed; the stance change is, at [`BASE_SPEED`].
    fn drive_to(&mut self, site: &Site, stance: Stance) -> Result<f64, DeviceError> {
        if self.site.as_ref().is_none_or(|at| !at.same_board(site)) {
            self.scene = self.world.scene_at(site);
            self.site = Some(site.clone());
        }
        let driven = (self.stance.lateral_m - stance.lateral_m).hypot(self.stance.distance_m - stance.distance_m);
        self.stance = stance;
        // The item just released is left behind: touching it from now on
        // is a collision, not a push.
        self.last_released = None;
        let seconds = driven / BASE_SPEED;
        self.simulated_s += seconds;
        Ok(seconds)
    }

    fn site(&self) -> Option<&Site> {
        self.site.as_ref()
    }

    fn stance(&self) -> Stance {
        self.stance
    }

    fn board_frame(&self) -> Isometry3<f64> {
        self.scene().unit.shelf_frame(0)
    }
}

impl Occupancy for SimulatedFetch {
    /// The scene's own solids: the simulator stands in for the occupancy a
    /// real robot builds from its depth camera.
    fn obstacles(&self) -> Obstacles {
        let scene = self.scene();
        let soft = scene.objects.iter().enumerate().filter(|(_, o)| o.product.shape == Shape::SoftPack).map(|(i, _)| i).collect();
        Obstacles { solids: scene.solids(), objects: scene.objects.len(), soft }
    }
}
