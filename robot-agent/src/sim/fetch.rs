//! The simulated Fetch: an [`ArmDriver`] over the simulated scene, with
//! physics enough to matter for the actions. A grasped object follows the
//! gripper; a released one settles onto the board or the object below it;
//! an object the gripper moves into slides along with it until it touches
//! a neighbour. Any other contact of the arm (or of the object it holds)
//! with the shelf or the objects is a collision: it is counted and stops
//! the motion, as a real arm's safety controller would.
//!
//! The pick station is the robot's tote: closing the gripper at it hands
//! the gripper a new item of the stocked product, upright and square to the
//! shelf (the station itself is not a solid).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use protocol::{GripperState, Product, Shape};

use super::scene::Scene;
use crate::motion::collision::{finger_half_gap, gripper_in_base, ArmBody, CollisionWorld, Held, PATH_CHECK_STEP_RAD};
use crate::motion::driver::{ArmDriver, DriverError};
use crate::motion::kinematics::{ArmJoints, FINGER_MAX_VELOCITY, FINGER_RANGE_M, TORSO_MAX_VELOCITY};
use crate::motion::trajectory::JointTrajectory;
use crate::fetch::TORSO_LIFT_RANGE;

/// An item in the gripper.
#[derive(Debug, Clone)]
struct HeldItem {
    product: Product,
    /// Its centre's pose in `gripper_link`.
    in_gripper: Isometry3<f64>,
}

/// Where the arm rests between actions: tucked beside the torso's front.
pub const READY_JOINTS: ArmJoints = [1.32, 1.40, -0.2, 1.72, 0.0, 1.66, 0.0];

pub struct SimulatedFetch {
    pub scene: Scene,
    /// What the pick station hands out.
    pub stock: Product,
    torso: f64,
    q: ArmJoints,
    gripper: GripperState,
    held: Option<HeldItem>,
    /// The object released last: the gripper may touch and push it.
    last_released: Option<usize>,
    /// Collisions seen (each stopped a motion).
    pub collisions: Vec<String>,
    /// Seconds of simulated motion.
    pub simulated_s: f64,
}

impl SimulatedFetch {
    pub fn new(scene: Scene, stock: Product) -> Self {
        SimulatedFetch { scene, stock, torso: 0.3, q: READY_JOINTS, gripper: GripperState::Open, held: None, last_released: None, collisions: Vec::new(), simulated_s: 0.0 }
    }


    /// Ends an action: the item it released is no longer the gripper's to
    /// push, so touching it from now on is a collision.
    pub fn end_action(&mut self) {
        self.last_released = None;
    }

    /// Whether an item grasped with its centre at `item` is the station's:
    /// closing there hands the gripper a new one.
    pub fn at_pick_station(&self, item: &Isometry3<f64>) -> bool {
        (item.translation.vector - self.scene.pick_station.translation.vector).norm() < 0.03
    }

    fn body(&self) -> ArmBody {
        let product = self.held.as_ref().map_or(&self.stock, |h| &h.product);
        ArmBody::fetch(finger_half_gap(self.gripper, product, self.held.is_some()))
    }

    fn held_shape(&self) -> Option<Held> {
        self.held.as_ref().map(|h| Held::of(&h.product, &h.in_gripper))
    }

    /// The object between the fingers: the one whose centre is nearest
    /// where a grasp here holds an item of its kind.
    fn between_fingers(&self, gripper: &Isometry3<f64>) -> Option<usize> {
        let solids = self.scene.solids();
        solids
            .iter()
            .filter_map(|s| s.object.map(|i| (i, s.pose.translation.vector.cast::<f64>())))
            .filter_map(|(i, c)| {
                let o = &self.scene.objects[i];
                let held_at = crate::motion::collision::grasped_item_pose(gripper, &o.product, &UnitQuaternion::identity()).translation.vector;
                let off = c - held_at;
                (off.xy().norm() < 0.025 && off.z.abs() < o.product.height_m / 2.0).then_some((i, off.norm()))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }

    /// Releases the held item where it is: onto the board below it, or
    /// the object under it.
    fn release(&mut self, item: HeldItem, gripper: &Isometry3<f64>) -> Result<(), DriverError> {
        let centre = gripper * item.in_gripper;
        let bottom = centre.translation.vector - Vector3::new(0.0, 0.0, item.product.height_m / 2.0);
        let unit = &self.scene.unit;
        let board = (0..unit.board_tops_m.len()).filter(|&b| unit.board_tops_m[b] <= bottom.z + 0.01).max_by(|a, b| unit.board_tops_m[*a].total_cmp(&unit.board_tops_m[*b]));
        let Some(board) = board else { return Err(DriverError::Rejected("released below every board".into())) };
        let local = unit.shelf_frame(board).inverse() * centre;
        let (x, y) = (local.translation.x, local.translation.y);
        if x < 0.0 || x > unit.width_m || y < 0.0 || y > unit.depth_m {
            return Err(DriverError::Rejected(format!("released off the board at ({x:.3}, {y:.3}) m")));
        }
        let (_, _, yaw) = local.rotation.euler_angles();
        self.scene.place(&item.product, board, x, y, yaw);
        let i = self.scene.objects.len() - 1;
        self.separate(i);
        self.last_released = Some(i);
        Ok(())
    }

    /// A released item that would overlap a neighbour on its level is
    /// pushed off it (solids do not interpenetrate; a soft pack gives way
    /// instead, which interleaving relies on).
    fn separate(&mut self, i: usize) {
        if self.scene.objects[i].product.shape == Shape::SoftPack {
            return;
        }
        for _ in 0..4 {
            let me = self.scene.objects[i].clone();
            let Some(other) = self.scene.objects.iter().enumerate().find(|(j, o)| *j != i && o.board == me.board && o.stack == me.stack && footprints_overlap(&me, o)).map(|(_, o)| o.clone()) else { return };
            let (dx, dy) = (me.x - other.x, me.y - other.y);
            let d = dx.hypot(dy).max(1e-9);
            let round = matches!(me.product.shape, Shape::Cylinder | Shape::Cone) && matches!(other.product.shape, Shape::Cylinder | Shape::Cone);
            let o = &mut self.scene.objects[i];
            if round {
                let overlap = (me.product.width_m + other.product.width_m) / 2.0 - d + 0.0005;
                o.x += dx / d * overlap;
                o.y += dy / d * overlap;
            } else {
                // Boxes: out along the axis of least overlap.
                let ox = (me.product.width_m + other.product.width_m) / 2.0 - dx.abs() + 0.0005;
                let oy = (me.product.depth_m + other.product.depth_m) / 2.0 - dy.abs() + 0.0005;
                if ox < oy {
                    o.x += ox * dx.signum();
                } else {
                    o.y += oy * dy.signum();
                }
            }
        }
    }

    /// Slides objects the gripper moved into by the gripper's horizontal
    /// step, each until it touches another object.
    fn push(&mut self, body: &ArmBody, from: &Isometry3<f64>, to: &Isometry3<f64>) {
        let step = to.translation.vector - from.translation.vector;
        let step = Vector3::new(step.x, step.y, 0.0);
        if step.norm() < 1e-9 {
            return;
        }
        let Some(i) = self.last_released else { return };
        let solids = self.scene.solids();
        let Some(item) = solids.iter().find(|s| s.object == Some(i)) else { return };
        // Only a gripper moving into the item pushes it: along a contact
        // normal within 60° of the step. Sliding past it or backing off
        // leaves it where it is.
        let normals = body.push_normals(self.torso, &self.q, item);
        if !normals.iter().any(|n| n.dot(&step) >= 0.5 * step.norm()) {
            return;
        }
        let o = &self.scene.objects[i];
        let frame = self.scene.unit.shelf_frame(o.board);
        // Slide along the step; on meeting another item, keep sliding
        // along it (the step less its part into the blocker), as a pushed
        // can rolls off its neighbour.
        let mut remaining = frame.inverse_transform_vector(&step);
        for _ in 0..3 {
            if remaining.xy().norm() < 1e-5 {
                break;
            }
            let (x0, y0) = (self.scene.objects[i].x, self.scene.objects[i].y);
            let blocker = |scene: &Scene, t: f64| {
                let mut moved = scene.objects[i].clone();
                moved.x = x0 + remaining.x * t;
                moved.y = y0 + remaining.y * t;
                scene.objects.iter().enumerate().find(|(j, other)| *j != i && other.board == moved.board && other.stack == moved.stack && footprints_overlap(&moved, other)).map(|(_, o)| (o.x, o.y))
            };
            let Some(_) = blocker(&self.scene, 1.0) else {
                let o = &mut self.scene.objects[i];
                o.x = x0 + remaining.x;
                o.y = y0 + remaining.y;
                break;
            };
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..16 {
                let mid = (lo + hi) / 2.0;
                if blocker(&self.scene, mid).is_some() {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            let (bx, by) = blocker(&self.scene, hi).expect("blocked at the contact");
            let o = &mut self.scene.objects[i];
            o.x = x0 + remaining.x * lo;
            o.y = y0 + remaining.y * lo;
            let left = remaining * (1.0 - lo);
            let normal = Vector3::new(o.x - bx, o.y - by, 0.0);
            let normal = if normal.norm() > 1e-9 { normal.normalize() } else { break };
            let into = left.dot(&normal);
            remaining = if into < 0.0 { left - normal * into } else { left };
        }
    }
}

/// Footprints (discs for round products, boxes square to the shelf
/// otherwise) overlapping by more than half a millimetre.
pub fn footprints_overlap(a: &super::scene::SceneObject, b: &super::scene::SceneObject) -> bool {
    let round = |o: &super::scene::SceneObject| matches!(o.product.shape, Shape::Cylinder | Shape::Cone);
    let slack = 0.0005;
    if round(a) && round(b) {
        return (a.x - b.x).hypot(a.y - b.y) < (a.product.width_m + b.product.width_m) / 2.0 - slack;
    }
    (a.x - b.x).abs() < (a.product.width_m + b.product.width_m) / 2.0 - slack && (a.y - b.y).abs() < (a.product.depth_m + b.product.depth_m) / 2.0 - slack
}

impl ArmDriver for SimulatedFetch {
    fn joints(&self) -> ArmJoints {
        self.q
    }

    fn torso_lift(&self) -> f64 {
        self.torso
    }

    fn set_torso(&mut self, lift_m: f64) -> Result<f64, DriverError> {
        if !(TORSO_LIFT_RANGE.0..=TORSO_LIFT_RANGE.1).contains(&lift_m) {
            return Err(DriverError::Rejected(format!("torso lift {lift_m:.3} m outside {TORSO_LIFT_RANGE:?}")));
        }
        let seconds = (lift_m - self.torso).abs() / TORSO_MAX_VELOCITY;
        self.torso = lift_m;
        self.simulated_s += seconds;
        Ok(seconds)
    }

    fn follow(&mut self, trajectory: &JointTrajectory) -> Result<f64, DriverError> {
        let Some(first) = trajectory.points.first() else { return Ok(0.0) };
        if first.positions.iter().zip(&self.q).any(|(a, b)| (a - b).abs() > 1e-3) {
            return Err(DriverError::Rejected("the trajectory does not start at the current joints".into()));
        }
        let body = self.body();
        let held = self.held_shape();
        let mut last = gripper_in_base(self.torso, &self.q);
        for point in &trajectory.points[1..] {
            // Between the trajectory's points the arm moves on a straight
            // joint line: step along it as finely as the planner checks.
            let from = self.q;
            let largest = from.iter().zip(&point.positions).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max);
            let steps = ((largest / PATH_CHECK_STEP_RAD).ceil() as usize).max(1);
            for k in 1..=steps {
                let t = k as f64 / steps as f64;
                self.q = std::array::from_fn(|i| from[i] + (point.positions[i] - from[i]) * t);
                let now = gripper_in_base(self.torso, &self.q);
                if self.held.is_none() {
                    self.push(&body, &last, &now);
                }
                last = now;
                let solids = self.scene.solids();
                let allowed = if self.held.is_none() { self.last_released.into_iter().collect() } else { Vec::new() };
                let yielding = self.held.as_ref().map_or_else(Vec::new, |h| self.scene.yielding_to(&h.product));
                let world = CollisionWorld { solids: &solids, allowed, yielding };
                if let Some(contact) = world.contact(&body, held.as_ref(), self.torso, &self.q) {
                    let g = now.translation.vector;
                    let what = format!("{contact}, gripper at ({:.3}, {:.3}, {:.3}) in base_link", g.x, g.y, g.z);
                    tracing::debug!(collision = %what, from = ?from, to = ?point.positions, "the simulated arm hit something");
                    self.collisions.push(what.clone());
                    self.simulated_s += point.time_from_start_s;
                    return Err(DriverError::Collision { time_s: point.time_from_start_s, what });
                }
            }
        }
        let seconds = trajectory.duration_s();
        self.simulated_s += seconds;
        Ok(seconds)
    }

    fn holding(&self) -> bool {
        self.held.is_some()
    }

    fn gripper_state(&self) -> GripperState {
        self.gripper
    }

    fn gripper(&mut self, state: GripperState) -> Result<f64, DriverError> {
        let seconds = (FINGER_RANGE_M.1 - FINGER_RANGE_M.0) / FINGER_MAX_VELOCITY;
        let gripper = gripper_in_base(self.torso, &self.q);
        match (self.gripper, state) {
            (GripperState::Open, GripperState::Closed) => {
                // Upright and square to board 0's shelf frame.
                let square = self.scene.unit.shelf_frame(0).rotation;
                let item = crate::motion::collision::grasped_item_pose(&gripper, &self.stock, &square);
                if self.at_pick_station(&item) {
                    self.held = Some(HeldItem { product: self.stock.clone(), in_gripper: gripper.inverse() * item });
                } else if let Some(i) = self.between_fingers(&gripper) {
                    let o = self.scene.objects.remove(i);
                    self.last_released = None;
                    let frame = self.scene.unit.shelf_frame(o.board);
                    let centre = frame * Isometry3::from_parts(Translation3::new(o.x, o.y, o.z + o.product.height_m / 2.0), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), o.theta));
                    self.held = Some(HeldItem { product: o.product, in_gripper: gripper.inverse() * centre });
                }
            }
            (GripperState::Closed, GripperState::Open) => {
                if let Some(item) = self.held.take() {
                    self.release(item, &gripper)?;
                }
            }
            _ => {}
        }
        self.gripper = state;
        self.simulated_s += seconds;
        Ok(seconds)
    }
}
