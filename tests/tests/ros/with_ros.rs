use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::*;
use robot_agent::devices::{ArmDriver, TorsoDriver};
use robot_agent::fetch_executor::{site_of, FetchConfig, FetchExecutor};
use robot_agent::motion::trajectory::{JointTrajectory, TrajectoryPoint};
use robot_agent::{AgentConfig, AgentSummary};
use robot_ros::driver::Timeouts;
use robot_ros::fetch_sim::{Faults, FetchSimConfig, SiteMap};
use robot_ros::{names, RosConfig, RosError, RosFetch};
use robot_sim::{SimWorld, SimulatedFetch};

use super::skip;
use crate::support::*;

/// `roscore` on a free port, in a ROS home of its own; killed on drop.
struct Master {
    child: Child,
    uri: String,
    _home: tempfile::TempDir,
}

impl Master {
    /// The master dies (its nodes keep their peer-to-peer connections):
    /// `roscore` and the `rosmaster` and `rosout` it started. Those run in
    /// sessions of their own (killing `roscore` leaves them running); each
    /// names this master's ROS home in its log path.
    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let home = self._home.path().to_string_lossy().into_owned();
        let _ = Command::new("pkill").args(["-KILL", "-f", &format!("__log:={home}/")]).status();
    }
}

impl Drop for Master {
    fn drop(&mut self) {
        self.kill();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The ROS environment of every node here: loopback only.
fn ros_env(command: &mut Command, uri: &str, home: &std::path::Path) {
    command.env("ROS_IP", "127.0.0.1").env("ROS_MASTER_URI", uri).env("ROS_HOME", home).env_remove("ROS_HOSTNAME");
}

async fn start_master() -> Option<Master> {
    if Command::new("roscore").arg("--help").stdout(Stdio::null()).stderr(Stdio::null()).status().is_err() {
        skip("`roscore` is not on PATH (Debian: apt install ros-core python3-rospy python3-rostopic)");
        return None;
    }
    let home = tempfile::tempdir().unwrap();
    let port = free_port();
    let uri = format!("http://127.0.0.1:{port}");
    let mut command = Command::new("roscore");
    command.args(["-p", &port.to_string()]).stdout(Stdio::null()).stderr(Stdio::null());
    ros_env(&mut command, &uri, home.path());
    let child = command.spawn().expect("roscore starts");
    let master = Master { child, uri, _home: home };
    let started = Instant::now();
    while robot_ros::master::get_pid(&master.uri, "fleet_tests").await.is_err() {
        assert!(started.elapsed() < Duration::from_secs(30), "roscore did not answer on {}", master.uri);
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    Some(master)
}

/// A ROS command-line tool against `master`, bounded in time.
fn ros_tool(uri: &str, home: &std::path::Path, program: &str, args: &[&str], secs: u64) -> String {
    let mut command = Command::new("timeout");
    command.arg(secs.to_string()).arg(program).args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    ros_env(&mut command, uri, home);
    let output = command.output().unwrap_or_else(|e| panic!("{program}: {e}"));
    let text = String::from_utf8_lossy(&output.stdout).into_owned();
    assert!(output.status.success(), "{program} {args:?} failed: {text}\n{}", String::from_utf8_lossy(&output.stderr));
    text
}

/// What `rostopic hz` prints about `topic` in `secs` seconds.
fn hz_of(uri: &str, home: &std::path::Path, topic: &str, secs: u64) -> String {
    let mut command = Command::new("timeout");
    command.args(["-s", "INT", &secs.to_string(), "rostopic", "hz", "-w", "3", topic]).stdout(Stdio::piped()).stderr(Stdio::piped());
    ros_env(&mut command, uri, home);
    let output = command.output().expect("rostopic hz runs");
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// The simulated Fetch as a ROS node, on a runtime of its own (the other
/// side of the ROS link: nothing of it is reachable from the agent).
struct FetchSim {
    runtime: tokio::runtime::Runtime,
    stop: tokio::sync::oneshot::Sender<()>,
    served: tokio::task::JoinHandle<Result<SimulatedFetch, RosError>>,
}

impl FetchSim {
    fn start(master: &Master, world: &SimWorld, node: &str, faults: Faults) -> FetchSim {
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
        let mut body = SimulatedFetch::new(world.clone(), cans_program().product);
        body.next_frame_seed = 7;
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let mut config = FetchSimConfig::new(&master.uri);
        config.node_name = node.into();
        config.camera_hz = 10.0;
        config.faults = faults;
        let sites: SiteMap = Default::default();
        let served = runtime.spawn(robot_ros::fetch_sim::serve(config, body, sites, async move {
            let _ = stopped.await;
        }));
        FetchSim { runtime, stop, served }
    }

    /// Stops the node and waits until it has unregistered (the next
    /// simulated Fetch publishes the same topics).
    async fn stop(self) {
        let _ = self.stop.send(());
        within(30, "fetch-sim stops", self.served).await.unwrap().expect("fetch-sim served");
        self.runtime.shutdown_background();
    }
}

/// The ROS drivers, connected from a blocking thread (they block).
async fn connect_drivers(master: &Master, node: &str) -> RosFetch {
    let mut config = RosConfig::new(&master.uri, node);
    // A loaded CI machine (two cores, the build beside it) can take longer
    // than the real robot's 3 s for a state or frame newer than a motion:
    // the test's bounds, not the robot's.
    config.timeouts = Timeouts { sensing: Duration::from_secs(10), head: Duration::from_secs(10), gripper: Duration::from_secs(10), ..Timeouts::default() };
    within(60, "the ROS drivers connect", tokio::task::spawn_blocking(move || RosFetch::connect(config))).await.unwrap().expect("the drivers connect")
}

/// An agent whose executor holds only the ROS drivers: it cannot reach
/// the simulator but through ROS.
struct RosAgent {
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<Result<AgentSummary, robot_agent::AgentError>>,
}

impl RosAgent {
    fn spawn(devices: RosFetch, robot: &str, store: &str, endpoints: &[String]) -> RosAgent {
        let mut config = AgentConfig::new(RobotId::new(robot).unwrap(), StoreId::new(store).unwrap(), endpoints.to_vec());
        config.state_period = Duration::from_millis(200);
        let executor = FetchExecutor::new(devices, FetchConfig::default());
        let (stop, mut stopped) = tokio::sync::watch::channel(false);
        let task = tokio::spawn(robot_agent::run(config, executor, async move {
            let _ = stopped.wait_for(|s| *s).await;
        }));
        RosAgent { stop, task }
    }

    async fn stop(self) -> AgentSummary {
        let _ = self.stop.send(true);
        within(30, "agent stop", self.task).await.unwrap().unwrap()
    }
}

/// The items on the job's board, each on a slot of its own and as many
/// as the job reports placed: nothing placed twice.
fn assert_placed_once(world: &SimWorld, record: &JobRecord) {
    let scene = world.scene_at(&site_of(&record.job));
    let scene = scene.lock().unwrap();
    let items: Vec<_> = scene.objects.iter().filter(|o| o.board == 0).collect();
    assert_eq!(items.len(), usize::from(record.progress.placed), "items on the board against the job's count: {:?}", record.state);
    let product = cans_program().product;
    for (i, a) in items.iter().enumerate() {
        for b in &items[i + 1..] {
            let apart = (a.x - b.x).hypot(a.y - b.y);
            assert!(a.stack != b.stack || apart > product.width_m * 0.5, "two items on one slot ({:.3} m apart): {a:?} {b:?}", apart);
        }
    }
}

/// A small arm motion from `start`, its pan joint turned by `pan`.
fn pan_motion(start: [f64; 7], pan: f64) -> JointTrajectory {
    let mut end = start;
    end[0] += pan;
    let point = |t: f64, positions| TrajectoryPoint { time_from_start_s: t, positions, velocities: [0.0; 7] };
    JointTrajectory { joint_names: names::ARM_JOINTS, points: vec![point(0.0, start), point(0.5, end)] }
}

/// The ROS tools see a Fetch: joint states, camera frames, and an arm
/// that follows a rospy script's trajectory.
async fn the_tools_see_a_fetch(master: &Master) {
    let tools = tokio::task::spawn_blocking({
        let (uri, home) = (master.uri.clone(), master._home.path().to_owned());
        move || {
            let text = ros_tool(&uri, &home, "rostopic", &["echo", "-n", "1", "/joint_states"], 30);
            // `rostopic hz` runs until stopped: `timeout` ends it (status 124).
            let hz = hz_of(&uri, &home, "/head_camera/depth_registered/points", 10);
            let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/ros/follow_script.py");
            let followed = ros_tool(&uri, &home, "/usr/bin/python3", &[script], 60);
            (text, hz, followed)
        }
    });
    let (text, hz, followed) = within(120, "the ROS tools", tools).await.unwrap();
    let followed: serde_json::Value = serde_json::from_str(followed.trim()).expect("the rospy script prints JSON");
    assert_eq!((followed["width"].as_u64(), followed["height"].as_u64()), (Some(640), Some(480)), "{followed}");
    assert_eq!(followed["frame"], "head_camera_rgb_optical_frame");
    assert!((followed["reached_pan"].as_f64().unwrap() - followed["start_pan"].as_f64().unwrap() - 0.1).abs() < 1e-3, "the arm did not follow: {followed}");
    for joint in names::ARM_JOINTS.iter().chain([&names::TORSO_JOINT]) {
        assert!(text.contains(joint), "rostopic echo /joint_states lacks {joint}: {text}");
    }
    assert!(hz.contains("average rate"), "rostopic hz saw no camera frames: {hz}");
}

/// How a scenario's robot misbehaves.
#[derive(Clone, Copy)]
enum Trouble {
    /// The arm controller aborts every goal after this many.
    ArmAbortsAfter(usize),
    /// The head camera stops once the gripper has released the first item.
    CameraStops,
    /// The master dies once the job has placed an item.
    MasterDies,
}

/// A 2-item job for `robot` in `store` on a fresh simulated Fetch that
/// misbehaves as told; returns the job as it ended and the world it
/// worked in.
async fn job_with_trouble(master: &mut Master, op: &zenoh::Session, endpoints: &[String], robot: &str, store: &str, trouble: Trouble) -> (JobRecord, SimWorld) {
    let world = SimWorld::new();
    let faults = Faults {
        arm_aborts_after: if let Trouble::ArmAbortsAfter(n) = trouble { Some(n) } else { None },
        // Fixed by the robot's own motions: polling the job for its first
        // item let a fast planner place the second before the cut.
        camera_stops_after_releases: matches!(trouble, Trouble::CameraStops).then_some(1),
        ..Faults::default()
    };
    let sim = FetchSim::start(master, &world, &format!("fetch_sim_{robot}").replace('-', "_"), faults);
    let devices = connect_drivers(master, &format!("agent_{robot}").replace('-', "_")).await;
    let agent = RosAgent::spawn(devices, robot, store, endpoints);
    // The master's loss is noticed within about two seconds (two missed
    // polls): a longer job, so it is noticed before the job ends.
    let items = if matches!(trouble, Trouble::MasterDies) { MASTER_JOB_ITEMS } else { 2 };
    let id = submit(op, spec(store, &cans_program(), Quantity::Items(items), 1)).await;
    if matches!(trouble, Trouble::MasterDies) {
        let started = Instant::now();
        while job(op, &id).await.progress.placed == 0 {
            assert!(started.elapsed() < Duration::from_secs(120), "no item placed before the trouble was to start");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        master.kill();
    }
    let record = wait_all_ended(op, &[id], 300).await.remove(0);
    agent.stop().await;
    sim.stop().await;
    (record, world)
}

fn failed_because(record: &JobRecord, cause: &str) {
    match &record.state {
        JobState::Failed { reason, .. } => assert!(reason.contains(cause), "the job failed, but not for {cause:?}: {reason}"),
        other => panic!("the job was to fail ({cause}); it ended {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robot_through_ros() {
    // Every node of this process (the simulated Fetch and the driver) on
    // loopback: roslibrust reads ROS_IP. This is the binary's only ROS test:
    // its scenarios run one after another on one master, each simulated
    // Fetch stopped before the next publishes the same topics.
    std::env::set_var("ROS_IP", "127.0.0.1");
    let Some(mut master) = start_master().await else { return };
    let started = Instant::now();
    let world = SimWorld::new();
    let sim = FetchSim::start(&master, &world, "fetch_sim", Faults::default());
    the_tools_see_a_fetch(&master).await;

    // The arm and torso in one goal, on arm_with_torso_controller, and back.
    let mut devices = connect_drivers(&master, "fleet_test_agent").await;
    let devices = within(
        60,
        "arm with torso",
        tokio::task::spawn_blocking(move || {
            let (lift, start) = (devices.torso_lift(), devices.joints());
            devices.follow_with_torso(lift + 0.05, &pan_motion(start, 0.05)).expect("arm_with_torso_controller follows");
            assert!(
                (devices.torso_lift() - lift - 0.05).abs() < 1e-3 && (devices.joints()[0] - start[0] - 0.05).abs() < 1e-3,
                "the arm and torso did not follow"
            );
            devices.follow_with_torso(lift, &pan_motion(devices.joints(), -0.05)).expect("and back");
            devices
        }),
    )
    .await
    .unwrap();

    // An agent on the ROS drivers completes a coordinator's job.
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let op = operator(&coordinator.endpoints).await;
    assert!(matches!(call(&op, Request::UploadProgram(cans_program())).await.unwrap(), Reply::ProgramStored(_)));
    let agent = RosAgent::spawn(devices, "fetch-1", "store-a", &coordinator.endpoints);
    let id = submit(&op, spec("store-a", &cans_program(), Quantity::Items(2), 1)).await;
    let record = wait_all_ended(&op, &[id], 300).await.remove(0);
    assert!(matches!(record.state, JobState::Completed { .. }), "the job over ROS ended {:?}", record.state);
    assert_eq!(record.progress.placed, 2);
    // The items are in the simulated Fetch's world, placed through ROS.
    assert_placed_once(&world, &record);
    assert_eq!(agent.stop().await.items_placed, 2);
    sim.stop().await;
    eprintln!("the tools, arm_with_torso and a job over ROS: {:.1} s", started.elapsed().as_secs_f64());

    // A controller that aborts, a camera that stops, a master that dies:
    // each ends its job with a clear reason, nothing placed twice.
    let endpoints = coordinator.endpoints.clone();
    let troubles = [
        ("fetch-2", "store-b", Trouble::ArmAbortsAfter(ARM_GOALS_BEFORE_ABORT), "arm controller"),
        ("fetch-3", "store-c", Trouble::CameraStops, "head camera did not answer"),
        ("fetch-4", "store-d", Trouble::MasterDies, "ROS master"),
    ];
    for (robot, store, trouble, cause) in troubles {
        let started = Instant::now();
        let (record, world) = job_with_trouble(&mut master, &op, &endpoints, robot, store, trouble).await;
        eprintln!("{robot}: {:?} after {:.1} s, {} placed", record.state, started.elapsed().as_secs_f64(), record.progress.placed);
        failed_because(&record, cause);
        if matches!(trouble, Trouble::MasterDies) {
            assert!((1..MASTER_JOB_ITEMS).contains(&record.progress.placed), "{robot}: the master died after the first item, before the last");
        } else {
            assert_eq!(record.progress.placed, 1, "{robot}: the trouble came after the first item");
        }
        assert_placed_once(&world, &record);
    }
}

/// Items of the job whose master dies after its first.
const MASTER_JOB_ITEMS: u16 = 8;

/// Arm goals the faulty controller runs before it aborts every later
/// one: those of the first item, not the second's.
const ARM_GOALS_BEFORE_ABORT: usize = 8;
