//! The `robot-agent` command: runs one robot's agent against a coordinator
//! on the robot's devices (the Fetch's ROS drivers with the `ros` feature,
//! or the simulator), checks a robot, and perceives depth files.
//!
//! This crate only composes: the pipeline is `robot-agent`, the devices are
//! `robot-ros` and `robot-sim`. The benchmarks are the `evaluation` crate's.
//! `src/main.rs` is one line; the test crates call [`main`] through it.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use robot_agent::perception::CloudFrame;
use robot_agent::shelf_inference::Stocking;
use robot_agent::AgentConfig;

#[cfg(feature = "ros")]
mod ros;

#[derive(Parser)]
#[command(version, about = "shelf-fleet robot agent")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Connect to the coordinator and take restocking jobs.
    Run {
        /// The robot's credential bundle (`coordinator robot enroll`): its
        /// id, store, the coordinator's endpoint and the link's TLS files.
        #[arg(long)]
        credentials: Option<std::path::PathBuf>,
        /// Robot id, unique in the fleet (from the credentials by default).
        #[arg(long)]
        robot: Option<String>,
        /// Store the robot works in (from the credentials by default).
        #[arg(long)]
        store: Option<String>,
        /// Coordinator endpoint(s) (from the credentials by default; a
        /// tcp/ endpoint without credentials is a link without security).
        #[arg(long)]
        connect: Vec<String>,
        /// Run the simulated robot (same as --driver sim).
        #[arg(long)]
        sim: bool,
        /// The robot's devices: `sim` (the simulator in this process) or
        /// `ros` (the Fetch's ROS drivers; feature `ros`).
        #[arg(long)]
        driver: Option<String>,
        /// With --driver ros: the robot's ROS master.
        #[arg(long)]
        ros_master: Option<String>,
        /// Simulated seconds per pick-and-place.
        #[arg(long, default_value_t = 0.2)]
        seconds_per_item: f64,
        /// The agent's settings file (JSON5; every key optional: see
        /// robot-agent/config/agent.json5 for the keys and defaults).
        #[arg(long)]
        config: Option<PathBuf>,
        /// State publication period in milliseconds (overrides the
        /// settings file; 500 by default).
        #[arg(long)]
        state_period_ms: Option<u64>,
        /// With --sim: the shortcut robot (no arm, no perception) on a
        /// world kept in this file, which several agent processes share
        /// (the chaos and fencing tests).
        #[arg(long)]
        shared_world: Option<PathBuf>,
        /// With --sim: release and push items in the rigid-body world
        /// (items can tip, slide and fall) rather than kinematically.
        #[arg(long, conflicts_with = "shared_world")]
        physics: bool,
    },
    /// Find the shelf surfaces and objects in a PCD file.
    Perceive {
        file: PathBuf,
        /// The product on the shelf (a Table II product name).
        #[arg(long)]
        product: Option<String>,
        /// The cloud is already in base_link (else: the camera frame, and the
        /// dominant support plane is found).
        #[arg(long)]
        base_frame: bool,
        /// The file's VIEWPOINT is the camera's pose in base_link (as
        /// `sim-scene` writes it): perceive in base_link.
        #[arg(long, conflicts_with = "base_frame")]
        viewpoint: bool,
        /// Perceive the frame this many times and report the median time.
        #[arg(long, default_value_t = 1)]
        repeats: usize,
        #[arg(long)]
        json: bool,
    },
    /// Teach from a stocked shelf (paper Sec. III-F): every product
    /// perceived on the board in a PCD file becomes a demonstration; prints
    /// τ_M and the four most likely arrangements.
    InferShelf {
        file: PathBuf,
        /// The product on the shelf (a Table II product name).
        #[arg(long)]
        product: String,
        /// The file's VIEWPOINT is the camera's pose in base_link.
        #[arg(long)]
        viewpoint: bool,
        /// Clear height above the board (m).
        #[arg(long, default_value_t = 0.35)]
        clearance: f64,
        /// The shelf is partly stocked: suggest how to complete it (by
        /// default it is full, and its counts are the arrangement's).
        #[arg(long)]
        partial: bool,
        #[arg(long)]
        json: bool,
    },
    /// Serve the simulated Fetch as a ROS node (feature `ros`).
    #[cfg(feature = "ros")]
    FetchSim(ros::FetchSimArgs),
    /// Dry run on the robot: move only the head and read one frame.
    Check {
        /// `ros`: the Fetch's ROS drivers.
        #[arg(long, default_value = "ros")]
        driver: String,
        #[arg(long)]
        ros_master: Option<String>,
    },
}

/// The command line, parsed and run; the process's exit code.
pub fn main() -> std::process::ExitCode {
    fleet_link::process::main(run)
}

async fn run() -> anyhow::Result<()> {
    // Logs go to stderr: stdout carries the commands' JSON.
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,zenoh=warn,roslibrust=warn,roslibrust_ros1=warn".into()),
        )
        .init();
    match Cli::parse().command {
        Cmd::Run {
            credentials,
            robot,
            store,
            connect,
            sim,
            driver,
            ros_master,
            seconds_per_item,
            config: settings_file,
            state_period_ms,
            shared_world,
            physics,
        } => {
            let driver = match (sim, driver.as_deref()) {
                (true, None | Some("sim")) | (false, Some("sim")) => "sim",
                (false, Some("ros")) => "ros",
                (false, None) => anyhow::bail!("choose the robot's devices: --sim (or --driver sim), or --driver ros"),
                (_, Some(other)) => anyhow::bail!("--driver {other}: expected sim or ros (and not both --sim and --driver ros)"),
            };
            anyhow::ensure!(seconds_per_item.is_finite() && (0.0..=600.0).contains(&seconds_per_item), "--seconds-per-item must be between 0 and 600");
            let mut settings = match &settings_file {
                Some(path) => robot_agent::runtime::settings::AgentSettings::from_file(path)?,
                None => Default::default(),
            };
            if let Some(ms) = state_period_ms {
                settings.state_period_ms = ms;
                settings.check().context("--state-period-ms")?;
            }
            let mut config = agent_config(credentials, robot, store, connect)?;
            config.apply(&settings);
            if driver == "ros" {
                let master = ros_master.ok_or_else(|| anyhow::anyhow!("--driver ros needs --ros-master URI (or ROS_MASTER_URI)"))?;
                anyhow::ensure!(!physics, "--physics is the simulator's: give it to fetch-sim, which serves the simulated Fetch over ROS");
                return run_on_ros(config, &master).await;
            }
            run_simulated(config, Duration::from_secs_f64(seconds_per_item), shared_world, physics).await
        }
        #[cfg(feature = "ros")]
        Cmd::FetchSim(args) => ros::fetch_sim(args).await,
        Cmd::Check { driver, ros_master } => {
            anyhow::ensure!(driver == "ros", "--driver {driver}: the dry run checks a robot's ROS drivers (ros)");
            let master = ros_master.ok_or_else(|| anyhow::anyhow!("--driver ros needs --ros-master URI (or ROS_MASTER_URI)"))?;
            check_on_ros(&master).await
        }
        Cmd::Perceive { file, product, base_frame, viewpoint, repeats, json } => perceive_file(&file, product, base_frame, viewpoint, repeats, json),
        Cmd::InferShelf { file, product, viewpoint, clearance, partial, json } => {
            let stocking = if partial { Stocking::Partial } else { Stocking::Full };
            infer_shelf_file(&file, &product, viewpoint, clearance, stocking, json)
        }
    }
}

/// Runs the agent on the simulator's devices: it perceives its simulated
/// shelves and places with the arm.
async fn run_simulated(config: AgentConfig, per_item: Duration, shared_world: Option<PathBuf>, physics: bool) -> anyhow::Result<()> {
    let fidelity = robot_sim::Fidelity::physics_if(physics);
    let stop = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    let summary = match shared_world {
        Some(path) => robot_agent::run(config.clone(), robot_sim::SharedWorldRobot::new(path, config.robot.to_string(), per_item), stop).await?,
        None => robot_agent::run(config, robot_sim::SimulatedRobot::new(per_item, robot_sim::SimWorld::new(), 1).with_fidelity(fidelity), stop).await?,
    };
    println!("{}", summary_json(&summary));
    Ok(())
}

/// What a finished agent prints.
fn summary_json(summary: &robot_agent::AgentSummary) -> serde_json::Value {
    serde_json::json!({
        "jobs_completed": summary.jobs_completed,
        "jobs_failed": summary.jobs_failed,
        "jobs_cancelled": summary.jobs_cancelled,
        "items_placed": summary.items_placed,
        "rejected_commands": summary.rejected_commands,
    })
}

#[cfg(feature = "ros")]
async fn run_on_ros(config: AgentConfig, master: &str) -> anyhow::Result<()> {
    ros::run_on_ros(config, master).await
}

#[cfg(not(feature = "ros"))]
async fn run_on_ros(_config: AgentConfig, _master: &str) -> anyhow::Result<()> {
    anyhow::bail!("this build has no ROS drivers: build with `--features ros`")
}

#[cfg(feature = "ros")]
async fn check_on_ros(master: &str) -> anyhow::Result<()> {
    ros::check(master).await
}

#[cfg(not(feature = "ros"))]
async fn check_on_ros(_master: &str) -> anyhow::Result<()> {
    anyhow::bail!("this build has no ROS drivers: build with `--features ros`")
}

/// The agent's identity and link: from a credential bundle (flags
/// override its id, store and endpoints), or from flags alone for a link
/// without security.
fn agent_config(credentials: Option<std::path::PathBuf>, robot: Option<String>, store: Option<String>, connect: Vec<String>) -> anyhow::Result<AgentConfig> {
    let mut config = match credentials {
        Some(dir) => AgentConfig::from_credentials(fleet_link::Credentials::load(&dir)?)?,
        None => {
            let (Some(robot), Some(store)) = (&robot, &store) else {
                anyhow::bail!(
                    "pass --credentials DIR (from `coordinator robot enroll`), or --robot, --store and --connect tcp/HOST:PORT for a link without security"
                )
            };
            let connect = if connect.is_empty() { vec!["tcp/127.0.0.1:7447".to_string()] } else { connect.clone() };
            AgentConfig::new(robot.parse().context("--robot")?, store.parse().context("--store")?, connect)
        }
    };
    if let Some(robot) = robot {
        config.robot = robot.parse().context("--robot")?;
    }
    if let Some(store) = store {
        config.store = store.parse().context("--store")?;
    }
    if !connect.is_empty() {
        config.connect = connect;
    }
    Ok(config)
}

/// `perceive`: one PCD file through the pipeline, `repeats` times for the
/// timing; the result as text or JSON.
fn perceive_file(file: &std::path::Path, product: Option<String>, base_frame: bool, viewpoint: bool, repeats: usize, json: bool) -> anyhow::Result<()> {
    anyhow::ensure!((1..=1000).contains(&repeats), "--repeats must be between 1 and 1000");
    let (cloud, pose) = robot_agent::perception::pcd::read_with_viewpoint(file)?;
    let pose = if viewpoint { Some(pose.with_context(|| format!("{}: --viewpoint, but the file's VIEWPOINT is the identity", file.display()))?) } else { None };
    let product = match product {
        Some(name) => Some(
            protocol::product::table_ii_products()
                .into_iter()
                .find(|p| p.name == name)
                .with_context(|| format!("--product {name:?}: one of tin can, soda can, cereal box, toothpaste, candy bag"))?,
        ),
        None => None,
    };
    let frame = match (&pose, base_frame) {
        (Some(pose), _) => CloudFrame::Camera(pose),
        (None, true) => CloudFrame::Base,
        (None, false) => CloudFrame::CameraUnposed,
    };
    let mut times = Vec::with_capacity(repeats);
    let mut result = None;
    for _ in 0..repeats {
        let started = std::time::Instant::now();
        result = Some(robot_agent::perception::perceive(&cloud, frame, product.as_ref(), &Default::default()).with_context(|| format!("{}", file.display()))?);
        times.push(started.elapsed().as_secs_f64() * 1000.0);
    }
    let result = result.expect("perceived at least once");
    times.sort_by(f64::total_cmp);
    let ms = times[times.len() / 2];
    let mut out = String::new();
    if json {
        let mut value = serde_json::to_value(&result)?;
        value["ms_median"] = serde_json::json!(ms);
        out = value.to_string();
    } else {
        use std::fmt::Write;
        let background = result.background;
        writeln!(out, "{} points, {} in the workspace, {:.1} ms", cloud.points.len(), result.points_in_workspace, ms)?;
        writeln!(
            out,
            "background: {} beyond {:.1} m, {} off the surfaces, {} flying pixels, {} noise",
            background.beyond_range,
            robot_agent::perception::PerceptionConfig::default().max_range_m,
            background.outside_surfaces,
            background.flying_pixels,
            background.noise
        )?;
        for (i, s) in result.surfaces.iter().enumerate() {
            writeln!(out, "surface {i}: height {:.3} m, {:.2} × {:.2} m in view, {} points", s.height_m, s.width_m, s.depth_m, s.points)?;
        }
        for o in &result.objects {
            let kind = match o.kind {
                robot_agent::perception::ObjectKind::Product => "product",
                robot_agent::perception::ObjectKind::Unknown => "unknown",
            };
            write!(
                out,
                "{kind} on surface {}: x {:.3} y {:.3} m, yaw {:.0}°, {:.3} × {:.3} × {:.3} m, stack {}, {} points",
                o.surface,
                o.x,
                o.y,
                o.theta.to_degrees(),
                o.footprint[0],
                o.footprint[1],
                o.height_m,
                o.stack,
                o.points
            )?;
            if let Some(c) = o.camera_xyz {
                write!(out, ", camera ({:.3}, {:.3}, {:.3})", c[0], c[1], c[2])?;
            }
            writeln!(out, "{}", if o.truncated { ", truncated" } else { "" })?;
        }
    }
    print_out(&out)
}

/// A Table II product by name.
fn product_named(name: &str) -> anyhow::Result<protocol::Product> {
    protocol::product::table_ii_products()
        .into_iter()
        .find(|p| p.name == name)
        .with_context(|| format!("--product {name:?}: one of tin can, soda can, cereal box, toothpaste, candy bag"))
}

/// `infer-shelf`: perceive the file with the product known, and teach from
/// what stands on the board.
fn infer_shelf_file(file: &std::path::Path, product: &str, viewpoint: bool, clearance: f64, stocking: Stocking, json: bool) -> anyhow::Result<()> {
    use std::fmt::Write;
    anyhow::ensure!(clearance.is_finite() && (0.05..=3.0).contains(&clearance), "--clearance must be between 0.05 and 3 m");
    let product = product_named(product)?;
    let (cloud, pose) = robot_agent::perception::pcd::read_with_viewpoint(file)?;
    let pose = if viewpoint { Some(pose.with_context(|| format!("{}: --viewpoint, but the file's VIEWPOINT is the identity", file.display()))?) } else { None };
    let frame = pose.as_ref().map_or(CloudFrame::CameraUnposed, CloudFrame::Camera);
    let seen = robot_agent::perception::perceive(&cloud, frame, Some(&product), &Default::default()).with_context(|| format!("{}", file.display()))?;
    let space = std::sync::Arc::new(goal_inference::HypothesisSpace::new(true));
    let prior = std::sync::Arc::new(goal_inference::Prior::table_i(&space, Default::default()));
    let (_, inference) =
        robot_agent::shelf_inference::infer_shelf(&seen, &product, space, prior, clearance, stocking).with_context(|| format!("{}", file.display()))?;
    if json {
        return print_out(&serde_json::to_string(&inference)?);
    }
    let mut out = String::new();
    let o = &inference.view.observation;
    writeln!(
        out,
        "{} {} on surface {} ({} shelf; {} skipped, {} unknown objects)",
        inference.demonstrations.len(),
        product.name,
        inference.surface,
        match stocking {
            robot_agent::shelf_inference::Stocking::Full => "full",
            robot_agent::shelf_inference::Stocking::Partial => "partly stocked",
        },
        inference.skipped.len(),
        inference.unknown_objects
    )?;
    writeln!(
        out,
        "τ_M: {} rows, {} columns, {} stacks, row gap {}, column gap {}, layout {}",
        o.rows,
        o.columns,
        o.stacks,
        protocol::teach::or_none(o.row_gap),
        protocol::teach::or_none(o.column_gap),
        protocol::teach::or_none(o.layout)
    )?;
    for (i, s) in inference.view.suggestions.iter().enumerate() {
        writeln!(out, "{}. {} (p = {:.3})", i + 1, s.arrangement, s.probability)?;
    }
    for reason in &inference.skipped {
        writeln!(out, "skipped {reason}")?;
    }
    print_out(&out)
}

/// Prints `text` (and a newline when it has none); a closed pipe (`| head`)
/// ends the output quietly instead of a panic.
fn print_out(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    let result = stdout.write_all(text.as_bytes()).and_then(|()| if text.ends_with('\n') { Ok(()) } else { stdout.write_all(b"\n") });
    match result.and_then(|()| stdout.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}
