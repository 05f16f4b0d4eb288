//! Which of a goal's slots a program's actions reach, known when the goal
//! is taught rather than when a job fails at the back row.
//!
//! The check plans every action at every slot exactly as the executor
//! does at run time ([`crate::fetch_executor::FetchExecutor::place_one`]):
//! the same stance beside the slot (and the same 8 cm side steps), the
//! same torso height, the same landmarks and the same planner and IK,
//! against a planning scene of the taught shelf: the board at a standard
//! gondola height, the board above it at the shelf's clearance, and the
//! items of the slots filled before (in the goal's filling order), where
//! the goal puts them. A slot no action reaches is named with the
//! planner's reasons; the slots after it are planned without its item, as
//! a job that skipped it would find the shelf.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;
use protocol::arrangement::LayoutError;
use protocol::{Action, Arrangement, GripperState, Product, ShelfGeometry, Slot};

use crate::devices::{Obstacles, Stance};
use crate::fetch_executor::{FetchConfig, SIDE_STEP_M};
use crate::motion::execute::{execution_ik, resolve, stance_for_slot, torso_for_board, unsupported_release, LandmarkFrames, PlaceContext, Seen};
use crate::motion::kinematics::READY_JOINTS;
use crate::motion::plan::{plan, ArmStart, PlanningWorld};
use crate::solids::{product_shape, to_f32, Solid};

/// The top of the board a taught shelf is checked on: a gondola's
/// working board, as the robot's shelves are built (the torso follows the
/// board's height, so the arm's reach in the board's frame changes little
/// with it).
pub const CHECKED_BOARD_TOP_M: f64 = 0.80;
const BOARD_THICKNESS_M: f64 = 0.02;
/// The least room above a working board the robot's stores give the arm
/// (the next board of a gondola): a top grasp and the forearm above it
/// need about that. A shelf's `clearance_m` is the products' height limit.
pub const MIN_OVERHEAD_M: f64 = 0.75;

/// How far above the working board's top the next board's top is, on a
/// shelf of `shelf`'s clearance: the simulated stores build it so, and
/// the check plans against it.
pub fn overhead_m(shelf: &ShelfGeometry) -> f64 {
    (shelf.clearance_m + BOARD_THICKNESS_M).max(MIN_OVERHEAD_M)
}

/// A goal slot no action of the program reaches, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Unreached {
    pub slot: Slot,
    /// The planner's reason per action, from the planned stance.
    pub reason: String,
}

/// The robot's kinematic model for the check: where its tote is and how
/// its IK is seeded (the executor's own configuration).
#[derive(Debug, Clone)]
pub struct ReachModel {
    pick_station: Isometry3<f64>,
    ik_seed: u64,
}

impl ReachModel {
    /// The model of the robot an executor with `config` drives.
    pub fn of(config: &FetchConfig) -> Self {
        ReachModel { pick_station: config.pick_station, ik_seed: config.ik_seed }
    }

    /// The slots of `goal` on `shelf` that none of `actions` reaches, in
    /// filling order; empty when every slot is reached.
    pub fn unreached(&self, product: &Product, goal: &Arrangement, actions: &[Action], shelf: &ShelfGeometry) -> Result<Vec<Unreached>, LayoutError> {
        let slots = goal.slots(product, shelf)?;
        let mut ik = execution_ik(self.ik_seed);
        let mut placed: Vec<Slot> = Vec::with_capacity(slots.len());
        let mut unreached = Vec::new();
        for slot in &slots {
            let seen: Vec<Seen> = placed.iter().map(|s| Seen::at(s.x, s.y, s.stack)).collect();
            let context = PlaceContext { actions, product, slots: &slots, seen: &seen };
            let planned = stance_for_slot(shelf.width_m, slot);
            let mut reasons = Vec::new();
            let reached = [0.0, SIDE_STEP_M, -SIDE_STEP_M].into_iter().any(|offset| {
                let stance = Stance { lateral_m: planned.lateral_m + offset, ..planned };
                let why = self.reasons_at(&mut ik, stance, shelf, goal, &context, &placed, slot);
                let reached = why.is_none();
                if reasons.is_empty() {
                    reasons = why.unwrap_or_default();
                }
                reached
            });
            if reached {
                placed.push(*slot);
            } else {
                unreached.push(Unreached { slot: *slot, reason: reasons.join("; ") });
            }
        }
        Ok(unreached)
    }

    /// `None` when some action reaches `slot` from `stance`; otherwise
    /// each action's reason.
    #[allow(clippy::too_many_arguments)]
    fn reasons_at(
        &self,
        ik: &mut crate::motion::ik::IkSolver,
        stance: Stance,
        shelf: &ShelfGeometry,
        goal: &Arrangement,
        context: &PlaceContext<'_>,
        placed: &[Slot],
        slot: &Slot,
    ) -> Option<Vec<String>> {
        let board = board_frame(stance, shelf);
        let obstacles = scene(&board, shelf, context.product, placed);
        let start = ArmStart {
            joints: READY_JOINTS,
            torso_lift_m: torso_for_board(CHECKED_BOARD_TOP_M, context.product, goal.stacks),
            gripper: GripperState::Open,
            holding: false,
        };
        let world = PlanningWorld { obstacles: &obstacles, pick_station: self.pick_station, shelf_rotation: board.rotation };
        let frames = LandmarkFrames { board, pick_station: self.pick_station };
        let mut reasons = Vec::new();
        for action in context.actions {
            let Some(poses) = resolve(action, slot, context, &frames) else {
                reasons.push(format!("{}: a landmark is missing", action.name));
                continue;
            };
            if let Some(why) = unsupported_release(&poses, slot, context, &frames.board) {
                reasons.push(format!("{}: {why}", action.name));
                continue;
            }
            match plan(&start, &world, ik, &poses, context.product) {
                Ok(_) => return None,
                Err(reason) => reasons.push(format!("{}: {reason}", action.name)),
            }
        }
        Some(reasons)
    }
}

/// The checked board's shelf frame in `base_link` with the robot at
/// `stance`: the front edge ahead, x along the board to the robot's right.
fn board_frame(stance: Stance, shelf: &ShelfGeometry) -> Isometry3<f64> {
    let origin = Vector3::new(stance.distance_m, stance.lateral_m + shelf.width_m / 2.0, CHECKED_BOARD_TOP_M);
    Isometry3::from_parts(Translation3::from(origin), crate::motion::actions::shelf_yaw())
}

/// The planning scene: the board, the board above, and
/// an item on each of `placed`.
fn scene(board: &Isometry3<f64>, shelf: &ShelfGeometry, product: &Product, placed: &[Slot]) -> Obstacles {
    let slab = |z_centre: f64| {
        let centre = board * Point3::new(shelf.width_m / 2.0, shelf.depth_m / 2.0, z_centre);
        let half = [shelf.width_m / 2.0, shelf.depth_m / 2.0, BOARD_THICKNESS_M / 2.0].map(|v| v as f32);
        Solid {
            shape: SharedShape::cuboid(half[0], half[1], half[2]),
            pose: to_f32(&Isometry3::from_parts(Translation3::from(centre.coords), board.rotation)),
            object: None,
        }
    };
    let mut solids = vec![slab(-BOARD_THICKNESS_M / 2.0), slab(overhead_m(shelf) - BOARD_THICKNESS_M / 2.0)];
    let (shape, local) = product_shape(product);
    for (i, s) in placed.iter().enumerate() {
        let centre =
            Isometry3::from_parts(Translation3::new(s.x, s.y, s.z + product.height_m / 2.0), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), s.theta));
        solids.push(Solid { shape: shape.clone(), pose: to_f32(&(board * centre)) * local, object: Some(i) });
    }
    let soft = if product.shape == protocol::Shape::SoftPack { (0..placed.len()).collect() } else { Vec::new() };
    Obstacles { solids, objects: placed.len(), soft }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::actions::taught_goal_actions;
    use protocol::{Gap, Rows};

    fn product(name: &str) -> Product {
        protocol::product::table_ii_products().into_iter().find(|p| p.name == name).expect("a Table II product")
    }

    #[test]
    fn a_row_along_the_front_is_reached_everywhere() {
        let p = product("toothpaste");
        let goal = Arrangement { rows: Rows::Count(1), columns: 3, column_gap: Gap(0.03), ..Arrangement::default() };
        let actions = taught_goal_actions(&p, &goal);
        let unreached = ReachModel::of(&FetchConfig::default()).unreached(&p, &goal, &actions, &ShelfGeometry::default()).unwrap();
        assert!(unreached.is_empty(), "{unreached:?}");
    }

    #[test]
    fn a_board_too_deep_for_the_arm_names_its_back_rows() {
        let p = product("toothpaste");
        let deep = ShelfGeometry { width_m: 0.4, depth_m: 1.2, clearance_m: 0.35 };
        let goal = Arrangement { rows: Rows::FillDepth, columns: 1, ..Arrangement::default() };
        let actions = taught_goal_actions(&p, &goal);
        let unreached = ReachModel::of(&FetchConfig::default()).unreached(&p, &goal, &actions, &deep).unwrap();
        assert!(!unreached.is_empty(), "a 1.2 m deep board is beyond the arm");
        let slots = goal.slots(&p, &deep).unwrap();
        assert!(unreached.iter().all(|u| u.slot.y > 0.2), "the front row is reached: {unreached:?}");
        let deep_slots = slots.iter().filter(|s| s.y > 0.5).count();
        assert_eq!(unreached.iter().filter(|u| u.slot.y > 0.5).count(), deep_slots, "every slot half a metre in is out of reach");
        assert!(unreached[0].reason.contains("beyond the arm's"), "the planner's reason: {}", unreached[0].reason);
    }

    /// A push short of the neighbour lets a narrow box go beside the one
    /// below: on the upper level, where the place from the front meets the
    /// neighbour, the slot is named with that reason; a can, wide enough,
    /// is pushed on its stack.
    #[test]
    fn an_upper_item_let_go_beyond_the_one_below_is_named() {
        let goal = Arrangement { rows: Rows::Count(1), columns: 2, stacks: 2, ..Arrangement::default() };
        let model = ReachModel::of(&FetchConfig::default());
        let shelf = ShelfGeometry::default();
        let toothpaste = product("toothpaste");
        let unreached = model.unreached(&toothpaste, &goal, &taught_goal_actions(&toothpaste, &goal), &shelf).unwrap();
        let named: Vec<(u8, u8)> = unreached.iter().map(|u| (u.slot.column, u.slot.stack)).collect();
        assert_eq!(named, [(1, 1)], "{unreached:?}");
        assert!(unreached[0].reason.contains("beyond its top"), "{}", unreached[0].reason);
        let can = product("soda can");
        let unreached = model.unreached(&can, &goal, &taught_goal_actions(&can, &goal), &shelf).unwrap();
        assert!(unreached.is_empty(), "{unreached:?}");
    }

    #[test]
    fn a_place_from_the_top_reaches_no_fewer_slots() {
        let p = product("soda can");
        let deep = ShelfGeometry { width_m: 0.4, depth_m: 1.2, clearance_m: 0.35 };
        let goal = Arrangement { rows: Rows::FillDepth, columns: 1, ..Arrangement::default() };
        let mut actions = taught_goal_actions(&p, &goal);
        let model = ReachModel::of(&FetchConfig::default());
        let front = model.unreached(&p, &goal, &actions, &deep).unwrap();
        actions.push(crate::motion::actions::library_action(&p, &goal, protocol::LibraryAction::PlaceTop).unwrap());
        let both = model.unreached(&p, &goal, &actions, &deep).unwrap();
        assert!(!both.is_empty() && both.len() <= front.len(), "{} then {}", front.len(), both.len());
    }
}
