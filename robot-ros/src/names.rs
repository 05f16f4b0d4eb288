//! The Fetch's ROS names: the controllers' action namespaces, topics,
//! frames and joints, as the robot's own launch files name them. Defined
//! once here; the driver and the simulated Fetch both use them.

use robot_agent::devices::Site;

/// The arm and torso together (the Fetch's `arm_with_torso_controller`).
pub const ARM_WITH_TORSO_ACTION: &str = "/arm_with_torso_controller/follow_joint_trajectory";
pub const ARM_ACTION: &str = "/arm_controller/follow_joint_trajectory";
/// The arm controller's topic interface (a `trajectory_msgs/JointTrajectory`
/// to follow, no result): what `rostopic pub` and scripts use.
pub const ARM_COMMAND_TOPIC: &str = "/arm_controller/command";
pub const TORSO_ACTION: &str = "/torso_controller/follow_joint_trajectory";
pub const GRIPPER_ACTION: &str = "/gripper_controller/gripper_action";
pub const HEAD_ACTION: &str = "/head_controller/point_head";
pub const MOVE_BASE_ACTION: &str = "/move_base";
pub const CLOUD_TOPIC: &str = "/head_camera/depth_registered/points";
pub const JOINT_STATES_TOPIC: &str = "/joint_states";
pub const TF_TOPIC: &str = "/tf";
pub const TF_STATIC_TOPIC: &str = "/tf_static";
/// The planning scene's world (collision objects), as MoveIt's
/// `move_group` reads it.
pub const PLANNING_SCENE_WORLD_TOPIC: &str = "/planning_scene_world";

pub const BASE_FRAME: &str = "base_link";
pub const TORSO_FRAME: &str = "torso_lift_link";
pub const CAMERA_FRAME: &str = "head_camera_rgb_optical_frame";
pub const MAP_FRAME: &str = "map";

/// The Fetch arm's joints, shoulder to wrist.
pub const ARM_JOINTS: [&str; 7] =
    ["shoulder_pan_joint", "shoulder_lift_joint", "upperarm_roll_joint", "elbow_flex_joint", "forearm_roll_joint", "wrist_flex_joint", "wrist_roll_joint"];
pub const TORSO_JOINT: &str = "torso_lift_joint";
pub const HEAD_JOINTS: [&str; 2] = ["head_pan_joint", "head_tilt_joint"];
pub const FINGER_JOINTS: [&str; 2] = ["l_gripper_finger_joint", "r_gripper_finger_joint"];

/// The TF frame of a site's board, as the store's map names it:
/// `shelf_<store>_<aisle>_<bay>_<board>` (ids keep to TF's characters).
pub fn board_frame(site: &Site) -> String {
    let store: String = site.store.as_str().chars().map(|c| if c.is_ascii_alphanumeric() { c } else { '_' }).collect();
    format!("shelf_{store}_{}_{}_{}", site.shelf.aisle, site.shelf.bay, site.shelf.board)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arm_joints_are_the_kinematic_models() {
        let model: Vec<&str> = robot_agent::motion::kinematics::FETCH_ARM.iter().map(|j| j.name).collect();
        assert_eq!(model, ARM_JOINTS);
    }
}
