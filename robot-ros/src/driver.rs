//! The Fetch's device traits over ROS 1: the robot's own controllers and
//! sensors, as its launch files start them (names in [`super::names`]).
//!
//! - arm: `FollowJointTrajectory` on the arm controller; torso: on the
//!   torso controller; gripper: `GripperCommand` ("stalled" means it
//!   holds something); head: `PointHead`; base: `MoveBase` to the stance
//!   in the board's frame of the store map.
//! - state: `/joint_states`; camera: the head camera's `PointCloud2`, its
//!   pose from TF at the cloud's stamp; planning scene: MoveIt's
//!   `/planning_scene_world`.
//!
//! Every call is bounded: an action that does not finish, a camera that
//! stops publishing, state that never catches up with a motion, and a
//! master that stops answering each become a [`DeviceError`], never a
//! hang. The ROS node runs on a runtime of its own; the device calls,
//! which are synchronous, hand it their work and wait.
//!
//! "Catching up": a motion's effect shows in the state published after
//! its result (the controllers stamp both); the driver waits for state
//! (frames, TF, the planning scene) stamped no earlier than the last
//! motion's result.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use protocol::GripperState;
use roslibrust::ros1::NodeHandle;

use super::action::{status, ActionClient, FollowJointTrajectory, GripperCommand, MoveBase, Outcome, PointHead};
use super::heard::{listen, lock, watch_master, Heard, Shared};
use super::msgs::control_msgs::GripperCommand as GripperCommandMsg;
use super::msgs::control_msgs::{FollowJointTrajectoryGoal, FollowJointTrajectoryResult, GripperCommandGoal};
use super::msgs::geometry_msgs::{Point, PointStamped, PoseStamped, Vector3 as RosVector3};
use super::msgs::move_base_msgs::MoveBaseGoal;
use super::msgs::std_msgs::Header;
use super::msgs::trajectory_msgs::{JointTrajectory as RosTrajectory, JointTrajectoryPoint};
use super::names;
use super::tf::pose_of;
use super::time::{duration, now_stamp, ros_time_to_secs};
use super::RosError;
use robot_agent::devices::{
    ArmDriver, BaseDriver, DepthCamera, DeviceError, Frame, GripperDriver, HeadDriver, Obstacles, Occupancy, Site, Stance, TorsoDriver,
};
use robot_agent::motion::kinematics::{ArmJoints, READY_JOINTS, TORSO_MAX_VELOCITY};
use robot_agent::motion::trajectory::JointTrajectory;

/// How long each kind of call may take before it fails.
#[derive(Debug, Clone)]
pub struct Timeouts {
    /// Beyond a trajectory's own duration.
    pub trajectory_margin: Duration,
    pub gripper: Duration,
    pub head: Duration,
    pub base: Duration,
    /// For a frame (or state) newer than the last motion.
    pub sensing: Duration,
    /// For the master to answer a liveness check.
    pub master: Duration,
}

impl Default for Timeouts {
    fn default() -> Self {
        Timeouts {
            trajectory_margin: Duration::from_secs(5),
            gripper: Duration::from_secs(5),
            head: Duration::from_secs(5),
            base: Duration::from_secs(60),
            sensing: Duration::from_secs(3),
            master: Duration::from_secs(2),
        }
    }
}

/// Where the driver finds the robot.
#[derive(Debug, Clone)]
pub struct RosConfig {
    /// The ROS master, e.g. `http://127.0.0.1:11311`.
    pub master_uri: String,
    /// This node's name.
    pub node_name: String,
    pub timeouts: Timeouts,
    /// The gripper's force limit (N): the Fetch gripper's 60 N.
    pub gripper_effort_n: f64,
}

impl RosConfig {
    pub fn new(master_uri: &str, node_name: &str) -> Self {
        RosConfig { master_uri: master_uri.to_owned(), node_name: node_name.to_owned(), timeouts: Timeouts::default(), gripper_effort_n: 60.0 }
    }
}

/// Which FollowJointTrajectory controller a goal goes to.
#[derive(Debug, Clone, Copy)]
enum Controller {
    Arm,
    Torso,
    ArmWithTorso,
}

struct Clients {
    arm: ActionClient<FollowJointTrajectory>,
    torso: ActionClient<FollowJointTrajectory>,
    arm_with_torso: ActionClient<FollowJointTrajectory>,
    gripper: ActionClient<GripperCommand>,
    head: ActionClient<PointHead>,
    base: ActionClient<MoveBase>,
}

/// The Fetch over ROS: every device trait.
pub struct RosFetch {
    runtime: NodeRuntime,
    /// The node and its action clients: taken on drop, so the node
    /// unregisters from the master before its runtime stops.
    node: Option<NodeHandle>,
    clients: Option<Arc<Clients>>,
    heard: Shared,
    config: RosConfig,
    gripper: GripperState,
    holding: bool,
    site: Option<Site>,
    stance: Stance,
    board_in_base: Isometry3<f64>,
    /// The last motion's result stamp (s): state older than it is stale.
    settled_s: f64,
}

impl RosFetch {
    /// Starts the node on `config.master_uri` and connects to the robot's
    /// controllers and sensors; fails when the master does not answer.
    pub fn connect(config: RosConfig) -> Result<Self, RosError> {
        let runtime = NodeRuntime::start()?;
        let heard: Shared = Arc::default();
        let (cfg, h) = (config.clone(), Arc::clone(&heard));
        let (node, clients) = runtime.run(async move {
            let (config, heard) = (cfg, h);
            let nh = tokio::time::timeout(config.timeouts.master * 3, NodeHandle::new(&config.master_uri, &config.node_name))
                .await
                .map_err(|_| RosError::Timeout { what: format!("the ROS master at {}", config.master_uri), after: config.timeouts.master * 3 })?
                .map_err(|e| RosError::Node(format!("the ROS master at {}: {e}", config.master_uri)))?;
            listen(&nh, &heard).await?;
            let node = &config.node_name;
            let wait = config.timeouts.sensing;
            let clients = Clients {
                arm: connect_client(&nh, node, names::ARM_ACTION, wait).await?,
                torso: connect_client(&nh, node, names::TORSO_ACTION, wait).await?,
                arm_with_torso: connect_client(&nh, node, names::ARM_WITH_TORSO_ACTION, wait).await?,
                gripper: connect_client(&nh, node, names::GRIPPER_ACTION, wait).await?,
                head: connect_client(&nh, node, names::HEAD_ACTION, wait).await?,
                base: connect_client(&nh, node, names::MOVE_BASE_ACTION, wait).await?,
            };
            Ok::<_, RosError>((nh, clients))
        })?;
        runtime.handle.spawn(watch_master(config.master_uri.clone(), config.node_name.clone(), config.timeouts.master, Arc::clone(&heard)));
        Ok(RosFetch {
            runtime,
            node: Some(node),
            clients: Some(Arc::new(clients)),
            heard,
            config,
            gripper: GripperState::Open,
            holding: false,
            site: None,
            stance: Stance { lateral_m: 0.0, distance_m: 0.7 },
            board_in_base: Isometry3::identity(),
            settled_s: 0.0,
        })
    }

    /// Runs `work` on the node's runtime and waits for it. The device
    /// calls come from the agent's own runtime, whose threads must not
    /// enter another one: the work is handed over, not blocked on.
    fn run<T: Send + 'static>(&self, work: impl Future<Output = T> + Send + 'static) -> T {
        self.runtime.run(work)
    }

    /// Fails when the master is gone: the robot's nodes may still talk,
    /// but nothing new can connect and the robot is not as configured.
    fn master_alive(&self) -> Result<(), DeviceError> {
        match &lock(&self.heard).master_down {
            Some(why) => Err(DeviceError::Unavailable { device: "ROS master", why: why.clone() }),
            None => Ok(()),
        }
    }

    /// Waits until `ready` holds on what was heard, up to the sensing
    /// timeout.
    fn wait_for<T>(&self, device: &'static str, mut ready: impl FnMut(&Heard) -> Option<T>) -> Result<T, DeviceError> {
        let deadline = Instant::now() + self.config.timeouts.sensing;
        loop {
            self.master_alive()?;
            if let Some(value) = ready(&lock(&self.heard)) {
                return Ok(value);
            }
            if Instant::now() > deadline {
                return Err(DeviceError::Timeout { device, after: self.config.timeouts.sensing });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn clients(&self) -> Arc<Clients> {
        Arc::clone(self.clients.as_ref().expect("the clients live until the driver drops"))
    }

    /// Messages heard that did not decode.
    pub fn malformed(&self) -> u64 {
        lock(&self.heard).malformed
    }

    fn joint(&self, name: &str) -> Option<f64> {
        lock(&self.heard).joints.get(name).copied()
    }

    /// Follows a trajectory on one controller; the outcome's stamp is
    /// recorded as the state to wait for.
    fn follow_on(&mut self, controller: Controller, goal: FollowJointTrajectoryGoal, seconds: f64) -> Result<f64, DeviceError> {
        self.master_alive()?;
        let clients = self.clients();
        let timeout = Duration::from_secs_f64(seconds) + self.config.timeouts.trajectory_margin;
        let device = match controller {
            Controller::Arm => "arm controller",
            Controller::Torso => "torso controller",
            Controller::ArmWithTorso => "arm-with-torso controller",
        };
        let outcome = self.run(async move {
            let client = match controller {
                Controller::Arm => &clients.arm,
                Controller::Torso => &clients.torso,
                Controller::ArmWithTorso => &clients.arm_with_torso,
            };
            client.call(goal, timeout).await
        });
        let outcome = outcome.map_err(|e| to_device_error(device, e))?;
        self.settled_s = self.settled_s.max(outcome.stamp_s);
        trajectory_outcome(device, &outcome)?;
        // The joints as published after the motion.
        let settled = self.settled_s;
        self.wait_for("joint states", |h| (h.joints_stamp_s >= settled).then_some(()))?;
        Ok(seconds)
    }
}

impl Drop for RosFetch {
    /// Drops the node on its runtime and lets it unregister its topics (a
    /// master that keeps a dead node's topics sends every later subscriber
    /// to it).
    fn drop(&mut self) {
        let (node, clients) = (self.node.take(), self.clients.take());
        self.runtime.run(async move {
            // Publishers first: each unregisters through the node, which
            // must still be there.
            drop(clients);
            tokio::time::sleep(Duration::from_millis(200)).await;
            drop(node);
            tokio::time::sleep(Duration::from_millis(300)).await;
        });
    }
}

/// The node's runtime, on a thread of its own: it is started, used and
/// dropped from any context (the agent's async tasks included, where a
/// runtime may be neither blocked on nor dropped).
struct NodeRuntime {
    handle: tokio::runtime::Handle,
    _stop: tokio::sync::oneshot::Sender<()>,
}

impl NodeRuntime {
    fn start() -> Result<Self, RosError> {
        let (handle_tx, handle_rx) = std::sync::mpsc::channel();
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        std::thread::Builder::new()
            .name("ros-driver".into())
            .spawn(move || {
                let runtime = match tokio::runtime::Builder::new_multi_thread().worker_threads(2).thread_name("ros-driver").enable_all().build() {
                    Ok(runtime) => runtime,
                    Err(e) => return drop(handle_tx.send(Err(e.to_string()))),
                };
                let _ = handle_tx.send(Ok(runtime.handle().clone()));
                runtime.block_on(async {
                    let _ = stopped.await;
                });
            })
            .map_err(|e| RosError::Node(e.to_string()))?;
        let handle = handle_rx.recv().map_err(|e| RosError::Node(e.to_string()))?.map_err(RosError::Node)?;
        Ok(NodeRuntime { handle, _stop: stop })
    }

    /// Runs `work` on the node's runtime and waits for it.
    fn run<T: Send + 'static>(&self, work: impl Future<Output = T> + Send + 'static) -> T {
        let (tx, rx) = std::sync::mpsc::channel();
        self.handle.spawn(async move {
            let _ = tx.send(work.await);
        });
        rx.recv().expect("the driver's runtime runs until the driver drops")
    }
}

fn to_device_error(device: &'static str, error: RosError) -> DeviceError {
    tracing::warn!(device, %error, "a ROS call failed");
    match error {
        RosError::Timeout { after, .. } => DeviceError::Timeout { device, after },
        other => DeviceError::Unavailable { device, why: other.to_string() },
    }
}

/// A trajectory's result as the executor knows failures: a path that
/// stopped on contact is a collision; any other refusal is a rejection.
fn trajectory_outcome(device: &'static str, outcome: &Outcome<FollowJointTrajectoryResult>) -> Result<(), DeviceError> {
    let code = outcome.result.error_code;
    if outcome.state == status::SUCCEEDED && code == FollowJointTrajectoryResult::SUCCESSFUL {
        return Ok(());
    }
    let why = if outcome.result.error_string.is_empty() { outcome.text.clone() } else { outcome.result.error_string.clone() };
    if code == FollowJointTrajectoryResult::PATH_TOLERANCE_VIOLATED {
        // "... at t = 1.23 s ..." when the controller says when.
        let time_s = why.split("t = ").nth(1).and_then(|s| s.split(' ').next()).and_then(|s| s.parse().ok()).unwrap_or(0.0);
        return Err(DeviceError::Collision { time_s, what: why });
    }
    Err(DeviceError::Rejected(format!("the {device} {} the trajectory (error code {code}): {why}", status::name(outcome.state))))
}

/// The pipeline's trajectory as a controller's goal.
pub fn trajectory_goal(joint_names: &[&str], points: impl Iterator<Item = (f64, Vec<f64>, Vec<f64>)>) -> FollowJointTrajectoryGoal {
    FollowJointTrajectoryGoal {
        trajectory: RosTrajectory {
            header: Header { seq: 0, stamp: now_stamp(), frame_id: String::new() },
            joint_names: joint_names.iter().map(|n| (*n).to_owned()).collect(),
            points: points
                .map(|(t, positions, velocities)| JointTrajectoryPoint { positions, velocities, time_from_start: duration(t), ..Default::default() })
                .collect(),
        },
        ..Default::default()
    }
}

/// A client of the action server at `ns`, once its status is heard
/// (within three sensing timeouts: a controller still starting gets that
/// long). The client is not made anew on failure: roslibrust cannot
/// advertise a topic again while its earlier publication shuts down.
async fn connect_client<A: super::action::Action>(nh: &NodeHandle, node: &str, ns: &str, wait: Duration) -> Result<ActionClient<A>, RosError> {
    let client = ActionClient::<A>::new(nh, node, ns).await?;
    if client.wait_for_server(wait * 3).await {
        return Ok(client);
    }
    Err(RosError::Timeout { what: format!("the action server {ns} (is its controller running?)"), after: wait * 3 })
}

impl ArmDriver for RosFetch {
    fn joints(&self) -> ArmJoints {
        let heard = lock(&self.heard);
        std::array::from_fn(|i| heard.joints.get(names::ARM_JOINTS[i]).copied().unwrap_or(READY_JOINTS[i]))
    }

    fn follow(&mut self, trajectory: &JointTrajectory) -> Result<f64, DeviceError> {
        let goal = trajectory_goal(&names::ARM_JOINTS, trajectory.points.iter().map(|p| (p.time_from_start_s, p.positions.to_vec(), p.velocities.to_vec())));
        self.follow_on(Controller::Arm, goal, trajectory.duration_s())
    }
}

impl RosFetch {
    /// Follows `trajectory` with the torso held at `lift_m`, as one goal of
    /// the Fetch's `arm_with_torso_controller` (the controller MoveIt's
    /// arm-with-torso group drives).
    pub fn follow_with_torso(&mut self, lift_m: f64, trajectory: &JointTrajectory) -> Result<f64, DeviceError> {
        let joints: Vec<&str> = std::iter::once(names::TORSO_JOINT).chain(names::ARM_JOINTS).collect();
        let with_lift = |values: &[f64]| std::iter::once(lift_m).chain(values.iter().copied()).collect::<Vec<_>>();
        let goal = trajectory_goal(
            &joints,
            trajectory.points.iter().map(|p| (p.time_from_start_s, with_lift(&p.positions), std::iter::once(0.0).chain(p.velocities).collect())),
        );
        let moved = (lift_m - self.torso_lift()).abs() / TORSO_MAX_VELOCITY;
        self.follow_on(Controller::ArmWithTorso, goal, trajectory.duration_s() + moved)
    }
}

impl GripperDriver for RosFetch {
    fn gripper_state(&self) -> GripperState {
        self.gripper
    }

    fn holding(&self) -> bool {
        self.holding
    }

    fn gripper(&mut self, state: GripperState) -> Result<f64, DeviceError> {
        self.master_alive()?;
        let started = Instant::now();
        // The Fetch gripper's gap: 0 (closed) to 0.1 m.
        let position = if state == GripperState::Open { 0.1 } else { 0.0 };
        let goal = GripperCommandGoal { command: GripperCommandMsg { position, max_effort: self.config.gripper_effort_n } };
        let (clients, timeout) = (self.clients(), self.config.timeouts.gripper);
        let outcome = self.run(async move { clients.gripper.call(goal, timeout).await }).map_err(|e| to_device_error("gripper", e))?;
        self.settled_s = self.settled_s.max(outcome.stamp_s);
        // Closing on an item stalls the fingers: success for a grasp.
        let done = outcome.state == status::SUCCEEDED || (state == GripperState::Closed && outcome.result.stalled);
        if !done {
            return Err(DeviceError::Rejected(format!("the gripper {} the command: {}", status::name(outcome.state), outcome.text)));
        }
        self.gripper = state;
        self.holding = state == GripperState::Closed && outcome.result.stalled;
        Ok(started.elapsed().as_secs_f64())
    }
}

impl TorsoDriver for RosFetch {
    fn torso_lift(&self) -> f64 {
        self.joint(names::TORSO_JOINT).unwrap_or(0.0)
    }

    fn set_torso(&mut self, lift_m: f64) -> Result<f64, DeviceError> {
        let from = self.torso_lift();
        let seconds = ((lift_m - from).abs() / TORSO_MAX_VELOCITY).max(0.05);
        let goal = trajectory_goal(&[names::TORSO_JOINT], [(0.0, vec![from], vec![0.0]), (seconds, vec![lift_m], vec![0.0])].into_iter());
        self.follow_on(Controller::Torso, goal, seconds)
    }
}

impl HeadDriver for RosFetch {
    fn look_at(&mut self, target: Point3<f64>) -> Result<f64, DeviceError> {
        self.master_alive()?;
        let started = Instant::now();
        let goal = super::msgs::control_msgs::PointHeadGoal {
            target: PointStamped {
                header: Header { seq: 0, stamp: now_stamp(), frame_id: names::BASE_FRAME.into() },
                point: Point { x: target.x, y: target.y, z: target.z },
            },
            pointing_axis: RosVector3 { x: 0.0, y: 0.0, z: 1.0 },
            pointing_frame: names::CAMERA_FRAME.into(),
            min_duration: duration(0.0),
            max_velocity: robot_agent::fetch::HEAD_JOINT_VELOCITY,
        };
        let (clients, timeout) = (self.clients(), self.config.timeouts.head);
        let outcome = self.run(async move { clients.head.call(goal, timeout).await }).map_err(|e| to_device_error("head", e))?;
        self.settled_s = self.settled_s.max(outcome.stamp_s);
        if outcome.state != status::SUCCEEDED {
            return Err(DeviceError::Rejected(format!("the head {} the target: {}", status::name(outcome.state), outcome.text)));
        }
        Ok(started.elapsed().as_secs_f64())
    }
}

impl DepthCamera for RosFetch {
    /// The first cloud stamped after the last motion, with the camera's
    /// pose from TF at its stamp.
    fn capture(&mut self) -> Result<Frame, DeviceError> {
        let settled = self.settled_s;
        let message = self.wait_for("head camera", |h| h.cloud.as_ref().filter(|c| ros_time_to_secs(&c.header.stamp) >= settled).cloned())?;
        let stamp = ros_time_to_secs(&message.header.stamp);
        let frame_id = message.header.frame_id.trim_start_matches('/').to_owned();
        let camera_in_base = self
            .wait_for("TF of the head camera", |h| {
                h.tf.lookup(names::BASE_FRAME, &frame_id, Some(stamp)).filter(|(_, known)| *known >= stamp - 1e-6).map(|(pose, _)| pose)
            })
            .map_err(|_| DeviceError::Unavailable { device: "head camera", why: format!("no transform from {frame_id} to base_link at the cloud's stamp") })?;
        let cloud = super::cloud::from_ros(&message).map_err(|e| DeviceError::Unavailable { device: "head camera", why: e.to_string() })?;
        Ok(Frame { cloud, camera_in_base })
    }
}

/// The base's pose in the board's frame for `stance`: the inverse of the
/// board frame in `base_link` (board top at the base's height: the
/// navigation goal is planar).
pub fn base_in_board(stance: Stance, width_m: f64) -> Isometry3<f64> {
    let board_in_base = Isometry3::from_parts(
        Translation3::new(stance.distance_m, stance.lateral_m + width_m / 2.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2),
    );
    board_in_base.inverse()
}

/// The stance a planar base pose in the board's frame stands at.
pub fn stance_of(base_in_board: &Isometry3<f64>, width_m: f64) -> Stance {
    let board_in_base = base_in_board.inverse();
    Stance { distance_m: board_in_base.translation.x, lateral_m: board_in_base.translation.y - width_m / 2.0 }
}

impl BaseDriver for RosFetch {
    fn drive_to(&mut self, site: &Site, stance: Stance) -> Result<f64, DeviceError> {
        self.master_alive()?;
        let started = Instant::now();
        let frame = names::board_frame(site);
        let goal = MoveBaseGoal {
            target_pose: PoseStamped {
                header: Header { seq: 0, stamp: now_stamp(), frame_id: frame.clone() },
                pose: pose_of(&base_in_board(stance, site.shelf.geometry.width_m)),
            },
        };
        let (clients, timeout) = (self.clients(), self.config.timeouts.base);
        let outcome = self.run(async move { clients.base.call(goal, timeout).await }).map_err(|e| to_device_error("base", e))?;
        self.settled_s = self.settled_s.max(outcome.stamp_s);
        if outcome.state != status::SUCCEEDED {
            return Err(DeviceError::Rejected(format!("move_base {} the goal: {}", status::name(outcome.state), outcome.text)));
        }
        // Where the board is now, from localization's TF.
        let settled = self.settled_s;
        self.board_in_base =
            self.wait_for("TF of the shelf", |h| h.tf.lookup(names::BASE_FRAME, &frame, None).filter(|(_, stamp)| *stamp >= settled).map(|(pose, _)| pose))?;
        self.site = Some(site.clone());
        self.stance = stance;
        Ok(started.elapsed().as_secs_f64())
    }

    fn site(&self) -> Option<&Site> {
        self.site.as_ref()
    }

    fn stance(&self) -> Stance {
        self.stance
    }

    fn board_frame(&self) -> Isometry3<f64> {
        self.board_in_base
    }
}

impl Occupancy for RosFetch {
    /// The planning scene's world as published after the last motion (the
    /// latest one, with a warning, when none newer arrives in time).
    fn obstacles(&self) -> Obstacles {
        let settled = self.settled_s;
        let world = self.wait_for("planning scene", |h| h.world.as_ref().filter(|(stamp, _)| *stamp >= settled).map(|(_, w)| Arc::clone(w)));
        let world = match world {
            Ok(world) => world,
            Err(e) => {
                tracing::warn!(error = %e, "planning with an older planning scene");
                match lock(&self.heard).world.as_ref() {
                    Some((_, w)) => Arc::clone(w),
                    None => return Obstacles { solids: Vec::new(), objects: 0, soft: Vec::new() },
                }
            }
        };
        super::scene::obstacles_of(&world)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stance_survives_the_navigation_goal() {
        let stance = Stance { lateral_m: -0.23, distance_m: 0.61 };
        let back = stance_of(&base_in_board(stance, 1.2), 1.2);
        assert!((back.lateral_m - stance.lateral_m).abs() < 1e-12 && (back.distance_m - stance.distance_m).abs() < 1e-12);
    }

    #[test]
    fn a_collision_keeps_its_time_and_a_refusal_its_reason() {
        let outcome = |state, error_code, text: &str| Outcome {
            state,
            text: String::new(),
            result: FollowJointTrajectoryResult { error_code, error_string: text.into() },
            stamp_s: 0.0,
        };
        let hit = trajectory_outcome(
            "arm controller",
            &outcome(status::ABORTED, FollowJointTrajectoryResult::PATH_TOLERANCE_VIOLATED, "the arm hit something at t = 1.25 s: board"),
        );
        assert!(matches!(hit, Err(DeviceError::Collision { time_s, .. }) if time_s == 1.25));
        let refused = trajectory_outcome("arm controller", &outcome(status::REJECTED, FollowJointTrajectoryResult::INVALID_JOINTS, "joint names differ"));
        assert!(matches!(refused, Err(DeviceError::Rejected(why)) if why.contains("rejected") && why.contains("joint names differ")));
        assert!(trajectory_outcome("arm controller", &outcome(status::SUCCEEDED, 0, "")).is_ok());
    }
}
