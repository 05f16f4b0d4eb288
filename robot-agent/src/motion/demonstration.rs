//! Kinesthetic demonstrations (paper Sec. III-E, recorded the way Rapid
//! PbD records them): the user guides the arm through a few gripper poses,
//! opening and closing the gripper, and each saved pose is assigned by
//! heuristic to the nearest landmark within 0.4 m (the pick station, the
//! shelf at the goal slot, an item already placed). The user can reassign
//! any step to another landmark. The result is an [`Action`] whose poses are
//! relative to their landmarks, which the executor shifts to every slot.

use nalgebra::Isometry3;
use protocol::{Action, GripperState, Landmark, Primitive, Product, Slot};
use thiserror::Error;

use super::execute::{follow_plan, landmark_pose, seen_at, LandmarkFrames, PlaceContext};
use super::ik::IkSolver;
use super::plan::{plan, ArmStart, PlanningWorld};
use crate::devices::FetchDevices;

/// How near a landmark a saved pose must be to be assigned to it.
pub const LANDMARK_REACH_M: f64 = 0.4;

/// A recorded demonstration: the gripper poses the user saved (in
/// `base_link`) and the gripper state commanded at each.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    pub name: String,
    pub primitives: Vec<Primitive>,
    pub steps: Vec<(Isometry3<f64>, GripperState)>,
}

/// A landmark where it was during the demonstration (`base_link`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandmarkSite {
    pub landmark: Landmark,
    pub pose: Isometry3<f64>,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum DemonstrationError {
    #[error("the demonstration saved no pose")]
    Empty,
    #[error("step {step}: no landmark within {reach_m} m (the nearest is {nearest_m:.2} m away); reassign it", reach_m = LANDMARK_REACH_M)]
    NoLandmark { step: usize, nearest_m: f64 },
    #[error("step {step}: reassigned to {landmark:?}, which is not in the scene")]
    UnknownLandmark { step: usize, landmark: Landmark },
    #[error("step {step} does not exist (the demonstration has {steps})")]
    NoSuchStep { step: usize, steps: usize },
    #[error("the arm cannot be guided there: {0}")]
    Unreachable(String),
    #[error("recording failed: {0}")]
    Recording(String),
}

/// The landmarks around `slot` as perception sees them: the pick station,
/// the shelf at the slot, and every perceived item filling a goal slot (by
/// its grid offset from `slot`).
pub fn landmark_sites(slot: &Slot, context: &PlaceContext<'_>, frames: &LandmarkFrames) -> Vec<LandmarkSite> {
    let offset = |a: u8, b: u8| i8::try_from(i16::from(a) - i16::from(b)).ok();
    let placed = context.slots.iter().filter(|s| seen_at(context.seen, s, context.product).is_some()).filter_map(|s| {
        Some(Landmark::PlacedObject { row: offset(s.row, slot.row)?, column: offset(s.column, slot.column)?, stack: offset(s.stack, slot.stack)? })
    });
    [Landmark::PickStation, Landmark::Shelf]
        .into_iter()
        .chain(placed)
        .filter_map(|landmark| landmark_pose(landmark, slot, context, frames).map(|pose| LandmarkSite { landmark, pose }))
        .collect()
}

/// The demonstrated action: each step relative to the nearest landmark
/// within [`LANDMARK_REACH_M`] (the first listed on a tie), or to the one
/// `reassigned` gives for it.
pub fn assign(demo: &Demonstration, sites: &[LandmarkSite], reassigned: &[(usize, Landmark)]) -> Result<Action, DemonstrationError> {
    if demo.steps.is_empty() {
        return Err(DemonstrationError::Empty);
    }
    if let Some(&(step, _)) = reassigned.iter().find(|(step, _)| *step >= demo.steps.len()) {
        return Err(DemonstrationError::NoSuchStep { step, steps: demo.steps.len() });
    }
    let steps = demo
        .steps
        .iter()
        .enumerate()
        .map(|(k, (pose, gripper))| {
            let site = match reassigned.iter().find(|(step, _)| *step == k) {
                Some(&(_, landmark)) => sites.iter().find(|s| s.landmark == landmark).ok_or(DemonstrationError::UnknownLandmark { step: k, landmark })?,
                None => {
                    let distance = |s: &LandmarkSite| (s.pose.translation.vector - pose.translation.vector).norm();
                    let nearest = sites
                        .iter()
                        .min_by(|a, b| distance(a).total_cmp(&distance(b)))
                        .ok_or(DemonstrationError::NoLandmark { step: k, nearest_m: f64::INFINITY })?;
                    if distance(nearest) > LANDMARK_REACH_M {
                        return Err(DemonstrationError::NoLandmark { step: k, nearest_m: distance(nearest) });
                    }
                    nearest
                }
            };
            let mut relative = site.pose.inverse() * pose;
            relative.translation.vector = super::actions::to_micrometres(relative.translation.vector);
            Ok(protocol::ActionStep { landmark: site.landmark, pose: relative, gripper: *gripper })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Action { name: demo.name.clone(), primitives: demo.primitives.clone(), steps })
}

/// What a demonstration is shown as: its name, primitives and the poses
/// the user guides the arm through (`base_link`) with the gripper state at
/// each.
pub struct Shown<'a> {
    pub name: &'a str,
    pub primitives: &'a [Primitive],
    pub poses: &'a [(Isometry3<f64>, GripperState)],
}

/// Records a demonstration: the arm is moved through the shown poses as
/// the user guides it (planned and followed, so it really goes there and
/// really grasps and releases), and each pose it reached is saved (forward
/// kinematics of its joints, not the target). The pick station is at
/// `pick_station` (`base_link`).
pub fn record<D: FetchDevices>(
    devices: &mut D,
    ik: &mut IkSolver,
    pick_station: Isometry3<f64>,
    shown: &Shown<'_>,
    product: &Product,
) -> Result<Demonstration, DemonstrationError> {
    let Shown { name, primitives, poses } = *shown;
    let start = ArmStart { joints: devices.joints(), torso_lift_m: devices.torso_lift(), gripper: devices.gripper_state(), holding: devices.holding() };
    let obstacles = devices.obstacles();
    let world = PlanningWorld { obstacles: &obstacles, pick_station, shelf_rotation: devices.board_frame().rotation };
    let plan = plan(&start, &world, ik, poses, product).map_err(DemonstrationError::Unreachable)?;
    let (_, reached) = follow_plan(devices, &plan).map_err(|e| DemonstrationError::Recording(e.to_string()))?;
    let steps = reached.into_iter().zip(poses).map(|(pose, (_, gripper))| (pose, *gripper)).collect();
    Ok(Demonstration { name: name.to_string(), primitives: primitives.to_vec(), steps })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
    }

    fn sites() -> Vec<LandmarkSite> {
        vec![
            LandmarkSite { landmark: Landmark::PickStation, pose: at(0.6, 0.2, 0.9) },
            LandmarkSite { landmark: Landmark::Shelf, pose: at(0.8, -0.3, 0.8) },
            LandmarkSite { landmark: Landmark::PlacedObject { row: 0, column: -1, stack: 0 }, pose: at(0.8, -0.2, 0.8) },
        ]
    }

    fn demo(poses: &[Isometry3<f64>]) -> Demonstration {
        Demonstration { name: "shown".into(), primitives: vec![Primitive::Pick], steps: poses.iter().map(|p| (*p, GripperState::Closed)).collect() }
    }

    #[test]
    fn each_pose_goes_to_its_nearest_landmark_and_is_kept_relative_to_it() {
        let action = assign(&demo(&[at(0.6, 0.2, 1.0), at(0.8, -0.31, 0.85), at(0.8, -0.19, 0.85)]), &sites(), &[]).unwrap();
        let landmarks: Vec<Landmark> = action.steps.iter().map(|s| s.landmark).collect();
        assert_eq!(landmarks, [Landmark::PickStation, Landmark::Shelf, Landmark::PlacedObject { row: 0, column: -1, stack: 0 }]);
        assert!((action.steps[0].pose.translation.vector - nalgebra::Vector3::new(0.0, 0.0, 0.1)).norm() < 1e-9);
        assert!((action.steps[1].pose.translation.vector - nalgebra::Vector3::new(0.0, -0.01, 0.05)).norm() < 1e-9);
    }

    #[test]
    fn a_pose_far_from_every_landmark_must_be_reassigned() {
        let far = demo(&[at(0.0, 1.0, 0.3)]);
        assert!(matches!(assign(&far, &sites(), &[]), Err(DemonstrationError::NoLandmark { step: 0, nearest_m }) if nearest_m > LANDMARK_REACH_M));
        let action = assign(&far, &sites(), &[(0, Landmark::PickStation)]).unwrap();
        assert_eq!(action.steps[0].landmark, Landmark::PickStation);
        assert!(
            (sites()[0].pose * action.steps[0].pose).translation.vector.metric_distance(&at(0.0, 1.0, 0.3).translation.vector) < 1e-9,
            "reassigning keeps the saved pose"
        );
    }

    #[test]
    fn bad_reassignments_and_empty_demonstrations_are_errors() {
        let one = demo(&[at(0.8, -0.3, 0.85)]);
        assert_eq!(assign(&one, &sites(), &[(3, Landmark::Shelf)]), Err(DemonstrationError::NoSuchStep { step: 3, steps: 1 }));
        let missing = Landmark::PlacedObject { row: 1, column: 0, stack: 0 };
        assert_eq!(assign(&one, &sites(), &[(0, missing)]), Err(DemonstrationError::UnknownLandmark { step: 0, landmark: missing }));
        assert_eq!(assign(&demo(&[]), &sites(), &[]), Err(DemonstrationError::Empty));
    }
}
