//! The ROS subcommands (feature `ros`): the simulated Fetch as a ROS node,
//! the agent on the robot's ROS drivers, and the operator's dry run.

use clap::Args;
use robot_agent::devices::{DepthCamera, HeadDriver};
use robot_agent::fetch_executor::{FetchConfig, FetchExecutor};
use robot_agent::AgentConfig;
use robot_ros::fetch_sim::{Faults, FetchSimConfig};
use robot_ros::{RosConfig, RosFetch};

/// `robot-agent fetch-sim`: the simulator's Fetch, served over ROS.
#[derive(Args)]
pub struct FetchSimArgs {
    /// The ROS master (e.g. http://127.0.0.1:11311).
    #[arg(long)]
    pub ros_master: String,
    /// The node's name.
    #[arg(long, default_value = "fetch_sim")]
    pub node: String,
    /// Frames a second the head camera publishes.
    #[arg(long, default_value_t = 5.0)]
    pub camera_hz: f64,
    /// The product the simulated clerk loads the tote with (a Table II
    /// product name).
    #[arg(long, default_value = "tin can")]
    pub stock: String,
    /// Seed of the camera's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Fault: the arm controller aborts every trajectory after this many.
    #[arg(long)]
    pub arm_aborts_after: Option<usize>,
    /// Fault: the camera stops publishing after this many frames.
    #[arg(long)]
    pub camera_stops_after: Option<usize>,
    /// Release and push items in the rigid-body world (items can tip,
    /// slide and fall) rather than kinematically.
    #[arg(long)]
    pub physics: bool,
}

pub async fn fetch_sim(args: FetchSimArgs) -> anyhow::Result<()> {
    let stock = super::product_named(&args.stock)?;
    let mut body = robot_sim::SimulatedFetch::new(robot_sim::SimWorld::new(), stock);
    body.next_frame_seed = args.seed;
    body.physics = args.physics;
    let mut config = FetchSimConfig::new(&args.ros_master);
    config.node_name = args.node;
    config.camera_hz = args.camera_hz;
    config.faults = Faults { arm_aborts_after: args.arm_aborts_after, camera_stops_after: args.camera_stops_after, ..Faults::default() };
    anyhow::ensure!(config.camera_hz.is_finite() && config.camera_hz > 0.0, "--camera-hz must be positive");
    let stop = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    tracing::info!(master = %config.master_uri, "serving the simulated Fetch over ROS");
    robot_ros::fetch_sim::serve(config, body, Default::default(), stop).await?;
    tracing::info!("the simulated Fetch stopped");
    Ok(())
}

/// Connects the robot's ROS drivers (off the async threads).
async fn connect(master: &str, node: &str) -> anyhow::Result<RosFetch> {
    let config = RosConfig::new(master, node);
    Ok(tokio::task::spawn_blocking(move || RosFetch::connect(config)).await??)
}

/// `robot-agent run --driver ros`: the agent over the robot's drivers.
pub async fn run_on_ros(config: AgentConfig, master: &str) -> anyhow::Result<()> {
    let node = format!("shelf_fleet_agent_{}", config.robot.as_str().replace('-', "_"));
    let devices = connect(master, &node).await?;
    let executor = FetchExecutor::new(devices, FetchConfig::default());
    let stop = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    let summary = robot_agent::run(config, executor, stop).await?;
    println!("{}", serde_json::to_string(&super::summary_json(&summary))?);
    Ok(())
}

/// `robot-agent check --driver ros`: the operator's first dry run: only
/// the head moves (to look ahead and down), then one frame is read.
pub async fn check(master: &str) -> anyhow::Result<()> {
    let mut devices = connect(master, "shelf_fleet_check").await?;
    let report = tokio::task::spawn_blocking(move || -> anyhow::Result<serde_json::Value> {
        let looked = devices.look_at(nalgebra::Point3::new(1.0, 0.0, 0.6))?;
        let frame = devices.capture()?;
        let t = frame.camera_in_base.translation.vector;
        Ok(serde_json::json!({
            "head_s": looked,
            "frame": { "width": frame.cloud.width, "height": frame.cloud.height, "valid_points": frame.cloud.valid_count() },
            "camera_in_base_m": [t.x, t.y, t.z],
            "malformed_messages": devices.malformed(),
        }))
    })
    .await??;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
