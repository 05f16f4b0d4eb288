//! A simulated Fetch as a ROS node: any device set (the simulator's, in
//! `robot-agent fetch-sim`) served under the Fetch's own names, with the
//! same action semantics (status, result, cancel) and the state a Fetch
//! publishes: `/joint_states` (arm, torso, head, fingers), `/tf` (the
//! torso, the head camera, the boards of the store map), the head camera's
//! `PointCloud2`, and MoveIt's `/planning_scene_world`.
//!
//! One actor owns the devices: every goal, the arm's topic interface and
//! each camera frame go through it in turn, and the state that shows a
//! motion's effect is published, stamped, before the motion's result (the
//! driver waits for state no older than the result).

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use nalgebra::{Isometry3, Point3};
use protocol::{GripperState, ShelfGeometry, ShelfLocation, StoreId};
use roslibrust::codegen::integral_types::Time;
use roslibrust::ros1::{NodeHandle, Publisher};
use tokio::sync::{mpsc, oneshot};

use super::action::{serve as serve_action, status, Finished, FollowJointTrajectory, GripperCommand, MoveBase, PointHead};
use super::msgs::control_msgs::{FollowJointTrajectoryGoal, FollowJointTrajectoryResult, GripperCommandResult};
use super::msgs::geometry_msgs::TransformStamped;
use super::msgs::move_base_msgs::MoveBaseResult;
use super::msgs::moveit_msgs::PlanningSceneWorld;
use super::msgs::sensor_msgs::{JointState, PointCloud2};
use super::msgs::std_msgs::Header;
use super::msgs::tf2_msgs::TFMessage;
use super::msgs::trajectory_msgs::JointTrajectory as RosTrajectory;
use super::names;
use super::tf::{isometry_of_pose, transform_of};
use super::time::{duration_secs, now_stamp};
use super::RosError;
use robot_agent::devices::{DeviceError, FetchDevices, Site, Stance};
use robot_agent::fetch::HeadPose;
use robot_agent::motion::kinematics::ARM_DOF;
use robot_agent::motion::trajectory::{JointTrajectory, TrajectoryPoint};

/// Faults to inject, for the tests of what the agent does when the robot
/// misbehaves.
#[derive(Debug, Clone, Default)]
pub struct Faults {
    /// The arm controller aborts every trajectory after this many.
    pub arm_aborts_after: Option<usize>,
    /// The camera publishes this many frames, then stops.
    pub camera_stops_after: Option<usize>,
    /// The camera stops for good once this is set (a harness cuts it at
    /// the moment it chooses, e.g. mid-job).
    pub camera_cut: Arc<AtomicBool>,
    /// The camera stops once the gripper has released this many items (a
    /// point in a job fixed by the robot's own motions, not by a harness's
    /// timing).
    pub camera_stops_after_releases: Option<usize>,
}

/// How the node runs.
#[derive(Debug, Clone)]
pub struct FetchSimConfig {
    pub master_uri: String,
    pub node_name: String,
    /// Frames a second the head camera publishes.
    pub camera_hz: f64,
    /// The geometry of a board the store map does not list.
    pub default_geometry: ShelfGeometry,
    pub faults: Faults,
}

impl FetchSimConfig {
    pub fn new(master_uri: &str) -> Self {
        FetchSimConfig {
            master_uri: master_uri.into(),
            node_name: "fetch_sim".into(),
            camera_hz: 5.0,
            default_geometry: ShelfGeometry::default(),
            faults: Faults::default(),
        }
    }
}

/// The store map: the board frames the base can navigate to.
pub type SiteMap = Arc<Mutex<HashMap<String, Site>>>;

/// The site a board frame names: the map's entry, or one parsed from the
/// frame (`shelf_<store>_<aisle>_<bay>_<board>`) with the default geometry.
fn site_of_frame(frame: &str, sites: &SiteMap, geometry: ShelfGeometry) -> Option<Site> {
    if let Some(site) = sites.lock().unwrap_or_else(|p| p.into_inner()).get(frame) {
        return Some(site.clone());
    }
    let rest = frame.strip_prefix("shelf_")?;
    let mut parts = rest.rsplitn(4, '_');
    let board = parts.next()?.parse().ok()?;
    let bay = parts.next()?.parse().ok()?;
    let aisle = parts.next()?.parse().ok()?;
    let store = StoreId::new(parts.next()?.replace('_', "-")).ok()?;
    Some(Site { store, shelf: ShelfLocation { aisle, bay, board, geometry } })
}

/// One request to the actor that owns the devices; each answer carries
/// the stamp of the state published after it.
enum Request {
    Follow(JointTrajectory, oneshot::Sender<(Result<f64, DeviceError>, Time)>),
    Torso(f64, oneshot::Sender<(Result<f64, DeviceError>, Time)>),
    /// The torso to a lift, then the arm along a trajectory (one goal of
    /// `arm_with_torso_controller` whose torso holds one lift).
    ArmWithTorso(f64, JointTrajectory, oneshot::Sender<(Result<f64, DeviceError>, Time)>),
    Gripper(GripperState, oneshot::Sender<(Result<bool, DeviceError>, Time)>),
    Head(Point3<f64>, oneshot::Sender<(Result<f64, DeviceError>, Time)>),
    Drive(Site, Stance, oneshot::Sender<(Result<f64, DeviceError>, Time)>),
}

struct Outputs {
    joints: Publisher<JointState>,
    tf: Publisher<TFMessage>,
    cloud: Publisher<PointCloud2>,
    world: Publisher<PlanningSceneWorld>,
}

/// The actor's state: the devices and what the Fetch publishes about them.
struct Robot<D> {
    devices: D,
    head: HeadPose,
    arm_goals: usize,
    /// Items the gripper let go of.
    releases: usize,
    frames: usize,
    faults: Faults,
}

fn header(stamp: &Time, frame: &str) -> Header {
    Header { seq: 0, stamp: stamp.clone(), frame_id: frame.into() }
}

fn edge(stamp: &Time, parent: &str, child: &str, pose: &Isometry3<f64>) -> TransformStamped {
    TransformStamped { header: header(stamp, parent), child_frame_id: child.into(), transform: transform_of(pose) }
}

impl<D: FetchDevices> Robot<D> {
    fn torso_in_base(&self) -> Isometry3<f64> {
        let o = robot_agent::fetch::TORSO_LIFT_ORIGIN;
        Isometry3::translation(o[0], o[1], o[2] + self.devices.torso_lift())
    }

    /// Joint states, the torso's and the board's TF, and the planning
    /// scene, all stamped `stamp`.
    async fn publish_state(&self, out: &Outputs, stamp: &Time) {
        let mut name: Vec<String> = names::ARM_JOINTS.iter().map(|s| (*s).to_owned()).collect();
        let mut position: Vec<f64> = self.devices.joints().to_vec();
        name.push(names::TORSO_JOINT.into());
        position.push(self.devices.torso_lift());
        name.extend(names::HEAD_JOINTS.iter().map(|s| (*s).to_owned()));
        position.extend([self.head.pan_rad, self.head.tilt_rad]);
        let finger = if self.devices.gripper_state() == GripperState::Open { 0.05 } else { 0.0 };
        name.extend(names::FINGER_JOINTS.iter().map(|s| (*s).to_owned()));
        position.extend([finger, finger]);
        let _ = out.joints.publish(&JointState { header: header(stamp, ""), name, position, velocity: vec![], effort: vec![] }).await;
        let mut transforms = vec![edge(stamp, names::BASE_FRAME, names::TORSO_FRAME, &self.torso_in_base())];
        if let Some(site) = self.devices.site() {
            transforms.push(edge(stamp, names::BASE_FRAME, &names::board_frame(site), &self.devices.board_frame()));
        }
        let _ = out.tf.publish(&TFMessage { transforms }).await;
        let _ = out.world.publish(&super::scene::world_of(&self.devices.obstacles(), header(stamp, names::BASE_FRAME))).await;
    }

    /// One camera frame, with the camera's TF at its stamp.
    async fn publish_frame(&mut self, out: &Outputs) {
        let cut = self.faults.camera_cut.load(Ordering::Relaxed) || self.faults.camera_stops_after_releases.is_some_and(|n| self.releases >= n);
        if self.faults.camera_stops_after.is_some_and(|n| self.frames >= n) || cut {
            return;
        }
        let frame = match self.devices.capture() {
            Ok(frame) => frame,
            Err(e) => return tracing::warn!(error = %e, "the simulated camera failed"),
        };
        self.frames += 1;
        let stamp = now_stamp();
        let torso = self.torso_in_base();
        let transforms = vec![
            edge(&stamp, names::BASE_FRAME, names::TORSO_FRAME, &torso),
            edge(&stamp, names::TORSO_FRAME, names::CAMERA_FRAME, &(torso.inverse() * frame.camera_in_base)),
        ];
        let _ = out.tf.publish(&TFMessage { transforms }).await;
        let _ = out.cloud.publish(&super::cloud::to_ros(&frame.cloud, header(&stamp, names::CAMERA_FRAME))).await;
    }

    /// One arm goal, as the controller runs it (or aborts it, when a
    /// fault says so).
    fn follow(&mut self, mut trajectory: JointTrajectory) -> Result<f64, DeviceError> {
        self.arm_goals += 1;
        // A trajectory whose first point lies ahead starts from where the
        // arm is, as the controller interpolates.
        if trajectory.points.first().is_some_and(|p| p.time_from_start_s > 0.0) {
            trajectory.points.insert(0, TrajectoryPoint { time_from_start_s: 0.0, positions: self.devices.joints(), velocities: [0.0; ARM_DOF] });
        }
        if self.faults.arm_aborts_after.is_some_and(|n| self.arm_goals > n) {
            return Err(DeviceError::Rejected("fault injected: the arm controller aborts".into()));
        }
        self.devices.follow(&trajectory)
    }

    fn handle(&mut self, request: &mut Option<Request>) -> Option<Box<dyn FnOnce(Time) + Send>> {
        Some(match request.take()? {
            Request::Follow(trajectory, reply) => {
                let result = self.follow(trajectory);
                Box::new(move |t| drop(reply.send((result, t))))
            }
            Request::ArmWithTorso(lift, trajectory, reply) => {
                let result = self.devices.set_torso(lift).and_then(|lifted| Ok(lifted + self.follow(trajectory)?));
                Box::new(move |t| drop(reply.send((result, t))))
            }
            Request::Torso(lift, reply) => {
                let result = self.devices.set_torso(lift);
                Box::new(move |t| drop(reply.send((result, t))))
            }
            Request::Gripper(state, reply) => {
                let held = self.devices.holding();
                let result = self.devices.gripper(state).map(|_| self.devices.holding());
                if held && state == GripperState::Open && result.is_ok() {
                    self.releases += 1;
                }
                Box::new(move |t| drop(reply.send((result, t))))
            }
            Request::Head(target, reply) => {
                let result = self.devices.look_at(target);
                if result.is_ok() {
                    self.head = HeadPose::looking_at(target.coords, self.devices.torso_lift());
                }
                Box::new(move |t| drop(reply.send((result, t))))
            }
            Request::Drive(site, stance, reply) => {
                let result = self.devices.drive_to(&site, stance);
                Box::new(move |t| drop(reply.send((result, t))))
            }
        })
    }
}

/// Serves `devices` as the Fetch on `config.master_uri` until `shutdown`;
/// returns them (a harness reads what happened to them).
pub async fn serve<D: FetchDevices>(
    config: FetchSimConfig,
    devices: D,
    sites: SiteMap,
    shutdown: impl std::future::Future<Output = ()>,
) -> Result<D, RosError> {
    let nh =
        NodeHandle::new(&config.master_uri, &config.node_name).await.map_err(|e| RosError::Node(format!("the ROS master at {}: {e}", config.master_uri)))?;
    let advertise_err = |topic: &str, e: String| RosError::Node(format!("{topic}: {e}"));
    let out = Outputs {
        joints: nh.advertise(names::JOINT_STATES_TOPIC, 50, false).await.map_err(|e| advertise_err(names::JOINT_STATES_TOPIC, e.to_string()))?,
        tf: nh.advertise(names::TF_TOPIC, 100, false).await.map_err(|e| advertise_err(names::TF_TOPIC, e.to_string()))?,
        cloud: nh.advertise(names::CLOUD_TOPIC, 2, false).await.map_err(|e| advertise_err(names::CLOUD_TOPIC, e.to_string()))?,
        world: nh.advertise(names::PLANNING_SCENE_WORLD_TOPIC, 10, true).await.map_err(|e| advertise_err(names::PLANNING_SCENE_WORLD_TOPIC, e.to_string()))?,
    };
    // The TF tree has no static part here; the topic exists for tools.
    let _tf_static: Publisher<TFMessage> =
        nh.advertise(names::TF_STATIC_TOPIC, 10, true).await.map_err(|e| advertise_err(names::TF_STATIC_TOPIC, e.to_string()))?;
    let (requests, mut inbox) = mpsc::channel::<Request>(16);
    let mut tasks = vec![
        tokio::spawn(serve_action::<FollowJointTrajectory, _, _>(nh.clone(), names::ARM_ACTION.into(), trajectory_handler(requests.clone(), arm_request))),
        tokio::spawn(serve_action::<FollowJointTrajectory, _, _>(nh.clone(), names::TORSO_ACTION.into(), trajectory_handler(requests.clone(), torso_request))),
        tokio::spawn(serve_action::<FollowJointTrajectory, _, _>(
            nh.clone(),
            names::ARM_WITH_TORSO_ACTION.into(),
            trajectory_handler(requests.clone(), arm_with_torso_request),
        )),
        tokio::spawn(serve_action::<GripperCommand, _, _>(nh.clone(), names::GRIPPER_ACTION.into(), {
            let requests = requests.clone();
            move |goal: super::msgs::control_msgs::GripperCommandGoal, _| {
                let requests = requests.clone();
                async move {
                    let state = if goal.command.position >= 0.05 { GripperState::Open } else { GripperState::Closed };
                    let (tx, rx) = oneshot::channel();
                    let _ = requests.send(Request::Gripper(state, tx)).await;
                    match rx.await {
                        Ok((Ok(holding), t)) => Finished {
                            state: if holding { status::ABORTED } else { status::SUCCEEDED },
                            text: if holding { "stalled on an object".into() } else { String::new() },
                            result: GripperCommandResult {
                                position: if state == GripperState::Open { 0.1 } else { 0.0 },
                                effort: if holding { goal.command.max_effort } else { 0.0 },
                                stalled: holding,
                                reached_goal: !holding,
                            },
                            stamp: Some(t),
                        },
                        Ok((Err(e), t)) => Finished { state: status::ABORTED, text: e.to_string(), result: GripperCommandResult::default(), stamp: Some(t) },
                        Err(_) => {
                            Finished { state: status::ABORTED, text: "the robot is shutting down".into(), result: GripperCommandResult::default(), stamp: None }
                        }
                    }
                }
            }
        })),
        tokio::spawn(serve_action::<PointHead, _, _>(nh.clone(), names::HEAD_ACTION.into(), {
            let requests = requests.clone();
            move |goal: super::msgs::control_msgs::PointHeadGoal, _| {
                let requests = requests.clone();
                async move {
                    let frame = goal.target.header.frame_id.trim_start_matches('/');
                    if frame != names::BASE_FRAME && !frame.is_empty() {
                        return Finished {
                            state: status::REJECTED,
                            text: format!("targets in {frame} are not served; use base_link"),
                            result: Default::default(),
                            stamp: None,
                        };
                    }
                    let p = &goal.target.point;
                    let (tx, rx) = oneshot::channel();
                    let _ = requests.send(Request::Head(Point3::new(p.x, p.y, p.z), tx)).await;
                    finish(rx.await, Default::default())
                }
            }
        })),
        tokio::spawn(serve_action::<MoveBase, _, _>(nh.clone(), names::MOVE_BASE_ACTION.into(), {
            let requests = requests.clone();
            let geometry = config.default_geometry;
            move |goal: super::msgs::move_base_msgs::MoveBaseGoal, _| {
                let (requests, sites) = (requests.clone(), Arc::clone(&sites));
                async move {
                    let frame = goal.target_pose.header.frame_id.trim_start_matches('/').to_owned();
                    let Some(site) = site_of_frame(&frame, &sites, geometry) else {
                        return Finished {
                            state: status::REJECTED,
                            text: format!("{frame} is not a board of the store map"),
                            result: MoveBaseResult::default(),
                            stamp: None,
                        };
                    };
                    let stance = super::driver::stance_of(&isometry_of_pose(&goal.target_pose.pose), site.shelf.geometry.width_m);
                    let (tx, rx) = oneshot::channel();
                    let _ = requests.send(Request::Drive(site, stance, tx)).await;
                    finish(rx.await, MoveBaseResult::default())
                }
            }
        })),
    ];
    // The arm controller's topic interface: a trajectory to follow from
    // where the arm is (no result; a refusal is logged).
    let mut commands = nh.subscribe::<RosTrajectory>(names::ARM_COMMAND_TOPIC, 10).await.map_err(|e| advertise_err(names::ARM_COMMAND_TOPIC, e.to_string()))?;
    let command_requests = requests.clone();
    tasks.push(tokio::spawn(async move {
        while let Some(message) = commands.next().await {
            let Ok(message) = message else { continue };
            let (tx, rx) = oneshot::channel();
            let Some(trajectory) = from_topic_trajectory(&message) else {
                tracing::warn!("a trajectory on {} that names other joints", names::ARM_COMMAND_TOPIC);
                continue;
            };
            let _ = command_requests.send(Request::Follow(trajectory, tx)).await;
            if let Ok((Err(e), _)) = rx.await {
                tracing::warn!(error = %e, "a trajectory from {} not followed", names::ARM_COMMAND_TOPIC);
            }
        }
        Ok(())
    }));
    drop(requests);
    let mut robot = Robot {
        devices,
        head: HeadPose { torso_lift_m: 0.0, pan_rad: 0.0, tilt_rad: 0.0 },
        arm_goals: 0,
        releases: 0,
        frames: 0,
        faults: config.faults.clone(),
    };
    let mut camera = tokio::time::interval(Duration::from_secs_f64(1.0 / config.camera_hz.clamp(0.1, 30.0)));
    camera.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut state = tokio::time::interval(Duration::from_millis(100));
    tokio::pin!(shutdown);
    robot.publish_state(&out, &now_stamp()).await;
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            request = inbox.recv() => {
                let mut request = request;
                let Some(reply) = robot.handle(&mut request) else { break };
                let stamp = now_stamp();
                robot.publish_state(&out, &stamp).await;
                reply(stamp);
            }
            _ = camera.tick() => robot.publish_frame(&out).await,
            _ = state.tick() => robot.publish_state(&out, &now_stamp()).await,
        }
    }
    for task in tasks {
        task.abort();
        let _ = task.await;
    }
    // The node unregisters its topics from the master once every handle
    // is gone; give it the moment it needs.
    drop((out, _tf_static));
    tokio::time::sleep(Duration::from_millis(200)).await;
    drop(nh);
    tokio::time::sleep(Duration::from_millis(300)).await;
    Ok(robot.devices)
}

/// A topic trajectory as the simulator's: the Fetch arm's joints (in any
/// order), from the arm's current joints, as the controller interpolates.
fn from_topic_trajectory(message: &RosTrajectory) -> Option<JointTrajectory> {
    let order: Vec<usize> = names::ARM_JOINTS.iter().map(|j| message.joint_names.iter().position(|n| n == j)).collect::<Option<_>>()?;
    let points = message
        .points
        .iter()
        .map(|p| {
            let pick = |values: &[f64], i: usize| values.get(order[i]).copied().unwrap_or(0.0);
            (p.positions.len() == order.len().max(message.joint_names.len())).then(|| TrajectoryPoint {
                time_from_start_s: duration_secs(&p.time_from_start),
                positions: std::array::from_fn(|i| pick(&p.positions, i)),
                velocities: std::array::from_fn(|i| pick(&p.velocities, i)),
            })
        })
        .collect::<Option<Vec<_>>>()?;
    Some(JointTrajectory { joint_names: std::array::from_fn(|i| names::ARM_JOINTS[i]), points })
}

fn finish<R: Default>(answer: Result<(Result<f64, DeviceError>, Time), oneshot::error::RecvError>, result: R) -> Finished<R> {
    match answer {
        Ok((Ok(_), t)) => Finished { state: status::SUCCEEDED, text: String::new(), result, stamp: Some(t) },
        Ok((Err(e), t)) => Finished { state: status::ABORTED, text: e.to_string(), result: R::default(), stamp: Some(t) },
        Err(_) => Finished { state: status::ABORTED, text: "the robot is shutting down".into(), result: R::default(), stamp: None },
    }
}

fn trajectory_finish(answer: Result<(Result<f64, DeviceError>, Time), oneshot::error::RecvError>) -> Finished<FollowJointTrajectoryResult> {
    let (code, text, stamp) = match answer {
        Ok((Ok(_), t)) => (FollowJointTrajectoryResult::SUCCESSFUL, String::new(), Some(t)),
        Ok((Err(e @ DeviceError::Collision { .. }), t)) => (FollowJointTrajectoryResult::PATH_TOLERANCE_VIOLATED, e.to_string(), Some(t)),
        Ok((Err(e), t)) => (FollowJointTrajectoryResult::INVALID_GOAL, e.to_string(), Some(t)),
        Err(_) => (FollowJointTrajectoryResult::INVALID_GOAL, "the robot is shutting down".into(), None),
    };
    let state = if code == FollowJointTrajectoryResult::SUCCESSFUL { status::SUCCEEDED } else { status::ABORTED };
    Finished { state, text: text.clone(), result: FollowJointTrajectoryResult { error_code: code, error_string: text }, stamp }
}

fn refuse(text: String) -> Finished<FollowJointTrajectoryResult> {
    Finished {
        state: status::REJECTED,
        text: text.clone(),
        result: FollowJointTrajectoryResult { error_code: FollowJointTrajectoryResult::INVALID_JOINTS, error_string: text },
        stamp: None,
    }
}

/// The answer channel of a motion request.
type MotionReply = oneshot::Sender<(Result<f64, DeviceError>, Time)>;

/// A controller's goal as the request it makes of the devices, or why
/// the controller refuses it.
type ToRequest = fn(&RosTrajectory, MotionReply) -> Result<Request, String>;

fn arm_request(t: &RosTrajectory, reply: MotionReply) -> Result<Request, String> {
    match from_topic_trajectory(t) {
        Some(trajectory) if t.joint_names.len() == ARM_DOF => Ok(Request::Follow(trajectory, reply)),
        _ => Err(format!("the arm controller drives {:?}, not {:?}", names::ARM_JOINTS, t.joint_names)),
    }
}

fn torso_request(t: &RosTrajectory, reply: MotionReply) -> Result<Request, String> {
    if t.joint_names != [names::TORSO_JOINT] {
        return Err(format!("the torso controller drives [{}], not {:?}", names::TORSO_JOINT, t.joint_names));
    }
    let lift = t.points.last().and_then(|p| p.positions.first().copied()).ok_or("an empty torso trajectory")?;
    Ok(Request::Torso(lift, reply))
}

/// The arm and the torso in one goal. The simulator's devices move the
/// torso only between arm motions, so the torso must hold one lift over
/// the goal (what the agent's plans do); it is reached first.
fn arm_with_torso_request(t: &RosTrajectory, reply: MotionReply) -> Result<Request, String> {
    let torso = t.joint_names.iter().position(|n| n == names::TORSO_JOINT);
    let (Some(torso), Some(trajectory)) = (torso, from_topic_trajectory(t)) else {
        return Err(format!("the arm-with-torso controller drives {:?} and {}, not {:?}", names::ARM_JOINTS, names::TORSO_JOINT, t.joint_names));
    };
    if t.joint_names.len() != ARM_DOF + 1 {
        return Err(format!("the arm-with-torso controller drives 8 joints, not {:?}", t.joint_names));
    }
    let lifts: Vec<f64> = t.points.iter().filter_map(|p| p.positions.get(torso).copied()).collect();
    let lift = *lifts.first().ok_or("an empty trajectory")?;
    if lifts.iter().any(|l| (l - lift).abs() > 1e-3) {
        return Err("this simulated Fetch moves the torso only between arm motions: hold torso_lift_joint at one lift over the goal".into());
    }
    Ok(Request::ArmWithTorso(lift, trajectory, reply))
}

/// A FollowJointTrajectory server's handler: each goal becomes the
/// request `to_request` makes of it.
fn trajectory_handler(
    requests: mpsc::Sender<Request>,
    to_request: ToRequest,
) -> impl FnMut(
    FollowJointTrajectoryGoal,
    super::action::GoalHandle,
) -> std::pin::Pin<Box<dyn std::future::Future<Output = Finished<FollowJointTrajectoryResult>> + Send>>
       + Send
       + 'static {
    move |goal, _| {
        let requests = requests.clone();
        Box::pin(async move {
            let (tx, rx) = oneshot::channel();
            match to_request(&goal.trajectory, tx) {
                Ok(request) => {
                    let _ = requests.send(request).await;
                    trajectory_finish(rx.await)
                }
                Err(why) => refuse(why),
            }
        })
    }
}
