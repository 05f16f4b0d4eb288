"""A rospy client of the simulated Fetch: reads one head-camera cloud,
then sends the arm a trajectory on the arm controller's command topic
(shoulder pan +0.1 rad and back) and waits until /joint_states shows the
arm got there. Prints one JSON line."""
import json
import sys

import rospy
from sensor_msgs.msg import JointState, PointCloud2
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

ARM = ["shoulder_pan_joint", "shoulder_lift_joint", "upperarm_roll_joint", "elbow_flex_joint",
       "forearm_roll_joint", "wrist_flex_joint", "wrist_roll_joint"]

rospy.init_node("follow_script", anonymous=True)
cloud = rospy.wait_for_message("/head_camera/depth_registered/points", PointCloud2, timeout=20)
fields = [f.name for f in cloud.fields]
state = rospy.wait_for_message("/joint_states", JointState, timeout=10)
start = [state.position[state.name.index(j)] for j in ARM]
publisher = rospy.Publisher("/arm_controller/command", JointTrajectory, queue_size=1)

def pan(target, deadline):
    """Sends the pan to `target` until the arm reports it."""
    goal = list(start)
    goal[0] = target
    while rospy.Time.now().to_sec() < deadline:
        trajectory = JointTrajectory(joint_names=ARM, points=[
            JointTrajectoryPoint(positions=goal, velocities=[0.0] * 7, time_from_start=rospy.Duration(0.5))])
        publisher.publish(trajectory)
        state = rospy.wait_for_message("/joint_states", JointState, timeout=5)
        now = state.position[state.name.index("shoulder_pan_joint")]
        if abs(now - target) < 1e-3:
            return now
        rospy.sleep(0.3)
    return None

deadline = rospy.Time.now().to_sec() + 20
reached = pan(start[0] + 0.1, deadline)
back = pan(start[0], deadline)
print(json.dumps({"width": cloud.width, "height": cloud.height, "fields": fields,
                  "frame": cloud.header.frame_id, "start_pan": start[0], "reached_pan": reached, "back_pan": back}))
sys.exit(0 if reached is not None and back is not None else 1)
