use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::*;
use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};
use robot_agent::ros::fetch_sim::{FetchSimConfig, SiteMap};
use robot_agent::ros::{RosConfig, RosFetch};
use robot_agent::sim::{SimWorld, SimulatedFetch};
use robot_agent::AgentConfig;

use super::skip;
use crate::support::*;

/// `roscore` on a free port, in a ROS home of its own; killed on drop.
struct Master {
    child: Child,
    uri: String,
    _home: tempfile::TempDir,
}

impl Drop for Master {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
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
    while robot_agent::ros::master::get_pid(&master.uri, "fleet_tests").await.is_err() {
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
fn start_fetch_sim(master: &Master, world: &SimWorld) -> (tokio::runtime::Runtime, tokio::sync::oneshot::Sender<()>) {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    let mut body = SimulatedFetch::new(world.clone(), cans_program().product);
    body.next_frame_seed = 7;
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let mut config = FetchSimConfig::new(&master.uri);
    config.camera_hz = 10.0;
    runtime.spawn(async move {
        let sites: SiteMap = Default::default();
        if let Err(e) = robot_agent::ros::fetch_sim::serve(config, body, sites, async move {
            let _ = stopped.await;
        })
        .await
        {
            panic!("fetch-sim: {e}");
        }
    });
    (runtime, stop)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robot_through_ros() {
    // Every node of this process (the simulated Fetch and the driver) on
    // loopback: roslibrust reads ROS_IP. This is the binary's only ROS test.
    std::env::set_var("ROS_IP", "127.0.0.1");
    let Some(master) = start_master().await else { return };
    let world = SimWorld::new();
    let (sim_runtime, stop_sim) = start_fetch_sim(&master, &world);

    // The standard tools see a Fetch.
    let joints = tokio::task::spawn_blocking({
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
    let (text, hz, followed) = within(120, "the ROS tools", joints).await.unwrap();
    let followed: serde_json::Value = serde_json::from_str(followed.trim()).expect("the rospy script prints JSON");
    assert_eq!((followed["width"].as_u64(), followed["height"].as_u64()), (Some(640), Some(480)), "{followed}");
    assert_eq!(followed["frame"], "head_camera_rgb_optical_frame");
    assert!((followed["reached_pan"].as_f64().unwrap() - followed["start_pan"].as_f64().unwrap() - 0.1).abs() < 1e-3, "the arm did not follow: {followed}");
    for joint in [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "upperarm_roll_joint",
        "elbow_flex_joint",
        "forearm_roll_joint",
        "wrist_flex_joint",
        "wrist_roll_joint",
        "torso_lift_joint",
    ] {
        assert!(text.contains(joint), "rostopic echo /joint_states lacks {joint}: {text}");
    }
    assert!(hz.contains("average rate"), "rostopic hz saw no camera frames: {hz}");

    // An agent on the ROS drivers completes a coordinator's job.
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let op = operator(&coordinator.endpoints).await;
    assert!(matches!(call(&op, Request::UploadProgram(cans_program())).await.unwrap(), Reply::ProgramStored(_)));
    let uri = master.uri.clone();
    let devices = within(60, "the ROS drivers connect", tokio::task::spawn_blocking(move || RosFetch::connect(RosConfig::new(&uri, "fleet_test_agent"))))
        .await
        .unwrap()
        .expect("the drivers connect");
    let mut config = AgentConfig::new(RobotId::new("fetch-1").unwrap(), StoreId::new("store-a").unwrap(), coordinator.endpoints.clone());
    config.state_period = Duration::from_millis(200);
    let executor = FetchExecutor::new(devices, FetchConfig::default());
    let (stop_agent, mut agent_stopped) = tokio::sync::watch::channel(false);
    let agent = tokio::spawn(robot_agent::run(config, executor, async move {
        let _ = agent_stopped.wait_for(|s| *s).await;
    }));
    let id = submit(&op, spec("store-a", &cans_program(), Quantity::Items(2), 1)).await;
    let records = wait_all_ended(&op, &[id], 300).await;
    let record = &records[0];
    assert!(matches!(record.state, JobState::Completed { .. }), "the job over ROS ended {:?}", record.state);
    assert_eq!(record.progress.placed, 2);
    // The items are in the simulated Fetch's world, placed through ROS.
    assert_eq!(world.placed(&record.job), 2);
    let _ = stop_agent.send(true);
    let summary = within(30, "agent stop", agent).await.unwrap().unwrap();
    assert_eq!(summary.items_placed, 2);
    let _ = stop_sim.send(());
    sim_runtime.shutdown_background();
}
