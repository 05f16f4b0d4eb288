//! `robot-agent`: runs one robot's agent against a coordinator.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use robot_agent::inference::prior::PriorParams;
use robot_agent::inference::strategies::{evaluate_strategies, EvalConfig};
use robot_agent::inference::plot;
use robot_agent::sim::SimulatedRobot;
use robot_agent::AgentConfig;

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
        /// Robot id, unique in the fleet.
        #[arg(long)]
        robot: String,
        /// Store the robot works in.
        #[arg(long)]
        store: String,
        /// Coordinator endpoint(s).
        #[arg(long, default_value = "tcp/127.0.0.1:7447")]
        connect: Vec<String>,
        /// Run the simulated robot (the only driver in this build).
        #[arg(long)]
        sim: bool,
        /// Simulated seconds per pick-and-place.
        #[arg(long, default_value_t = 0.2)]
        seconds_per_item: f64,
        /// State publication period in milliseconds.
        #[arg(long, default_value_t = 500)]
        state_period_ms: u64,
    },
    /// Evaluate the ten teaching strategies (paper Sec. IV-A/B, Fig. 5 and 6).
    Strategies {
        /// Arrangements drawn from the Table I prior.
        #[arg(long, default_value_t = 3949)]
        samples: usize,
        /// Seed of the data set.
        #[arg(long, default_value_t = 2019)]
        seed: u64,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Write fig6-steps.svg and fig5-learning-curves.svg into this folder.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// P(rows fill the depth) of the prior (the paper gives no split).
        #[arg(long, default_value_t = 0.9)]
        fill_rows: f64,
    },
    /// Write the simulated head-camera cloud of a Table II task as PCD.
    SimScene {
        /// Table II task, 1 to 8.
        #[arg(long)]
        task: u8,
        /// Only the first K items of the arrangement (default: all).
        #[arg(long)]
        partial: Option<usize>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// ascii, binary or binary_compressed.
        #[arg(long, default_value = "binary_compressed")]
        encoding: robot_agent::perception::pcd::Encoding,
        /// Write the cloud in base_link instead of the camera frame.
        #[arg(long)]
        base_frame: bool,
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
        #[arg(long)]
        json: bool,
    },
    /// The perception pipeline over simulated frames of all Table II tasks.
    BenchPerception {
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Timed runs per frame.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        #[arg(long)]
        json: bool,
    },
    /// Table II end to end in simulation: teach each task, execute it with
    /// perception, inference, actions and motion, check the result.
    BenchTasks {
        #[arg(long, default_value_t = 20)]
        runs: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Only this task (1–8).
        #[arg(long)]
        task: Option<u8>,
        #[arg(long)]
        json: bool,
    },
    /// Inverse kinematics of the Fetch arm on the TRAC-IK protocol: random
    /// reachable poses, nominal seed, 1e-5 tolerance, 5 ms timeout.
    BenchIk {
        #[arg(long, default_value_t = 10_000)]
        samples: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        json: bool,
    },
}

fn main() -> std::process::ExitCode {
    robot_agent::process::main(run)
}

async fn run() -> anyhow::Result<()> {
    // Logs go to stderr: stdout carries the commands' JSON.
    tracing_subscriber::fmt().with_writer(std::io::stderr).with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,zenoh=warn".into())).init();
    match Cli::parse().command {
        Cmd::Run { robot, store, connect, sim, seconds_per_item, state_period_ms } => {
            anyhow::ensure!(sim, "only the simulated robot is available in this build: pass --sim");
            anyhow::ensure!(seconds_per_item.is_finite() && (0.0..=600.0).contains(&seconds_per_item), "--seconds-per-item must be between 0 and 600");
            anyhow::ensure!((10..=60_000).contains(&state_period_ms), "--state-period-ms must be between 10 and 60000");
            let mut config = AgentConfig::new(robot.parse().context("--robot")?, store.parse().context("--store")?, connect);
            config.state_period = Duration::from_millis(state_period_ms);
            // Perceives its simulated shelves and places with the arm.
            let robot = SimulatedRobot::with_motion(Duration::from_secs_f64(seconds_per_item), robot_agent::sim::SimWorld::new(), 1);
            let summary = robot_agent::run(config, robot, async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await?;
            println!("{}", serde_json::json!({
                "jobs_completed": summary.jobs_completed,
                "jobs_failed": summary.jobs_failed,
                "jobs_cancelled": summary.jobs_cancelled,
                "items_placed": summary.items_placed,
                "rejected_commands": summary.rejected_commands,
            }));
            Ok(())
        }
        Cmd::Strategies { samples, seed, json, plot: plot_dir, fill_rows } => {
            anyhow::ensure!((1..=1_000_000).contains(&samples), "--samples must be between 1 and 1000000");
            anyhow::ensure!(fill_rows.is_finite() && (0.0..=1.0).contains(&fill_rows), "--fill-rows must be a probability");
            let started = std::time::Instant::now();
            let config = EvalConfig { samples, seed, ..EvalConfig::default() };
            let report = evaluate_strategies(&config, PriorParams { fill_rows, ..PriorParams::default() });
            if let Some(dir) = plot_dir {
                std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
                plot::steps_bar_chart(&dir.join("fig6-steps.svg"), report.samples, &report.stats).map_err(anyhow::Error::msg)?;
                plot::learning_curves(&dir.join("fig5-learning-curves.svg"), &report.curves).map_err(anyhow::Error::msg)?;
                eprintln!("wrote {}/fig6-steps.svg and fig5-learning-curves.svg", dir.display());
            }
            if json {
                println!("{}", report.to_json());
            } else {
                println!("{} arrangements drawn from Table I (seed {seed}), {:.2} s", report.samples, started.elapsed().as_secs_f64());
                println!("{:<12} {:>6} {:>6}", "strategy", "mean", "sd");
                for (name, s) in &report.stats {
                    let paper = if name == "PaS+select" { "   (paper: 1.85)" } else { "" };
                    println!("{name:<12} {:>6.2} {:>6.2}{paper}", s.mean, s.sd);
                }
            }
            Ok(())
        }
        Cmd::SimScene { task, partial, seed, out, encoding, base_frame } => {
            let tasks = robot_agent::tasks::table_ii();
            let task = tasks.iter().find(|t| t.id == task).with_context(|| format!("--task {task}: Table II has tasks 1 to {}", tasks.len()))?;
            let total = task.items(&robot_agent::tasks::task_shelf());
            let count = partial.unwrap_or(total);
            anyhow::ensure!(count <= total, "--partial {count}: task {} has {total} items", task.id);
            let (_, frame) = robot_agent::perception::bench::task_frame(task, count, seed);
            let cloud = if base_frame { frame.cloud.transformed(&frame.camera_in_base) } else { frame.cloud };
            robot_agent::perception::pcd::write(&out, &cloud, encoding)?;
            eprintln!("task {} ({} of {total} items of {}): {} points, {} valid, written to {}", task.id, count, task.product.name, cloud.points.len(), cloud.valid_count(), out.display());
            Ok(())
        }
        Cmd::Perceive { file, product, base_frame, json } => {
            let cloud = robot_agent::perception::pcd::read(&file)?;
            let product = match product {
                Some(name) => Some(
                    protocol::product::table_ii_products()
                        .into_iter()
                        .find(|p| p.name == name)
                        .with_context(|| format!("--product {name:?}: one of tin can, soda can, cereal box, toothpaste, candy bag"))?,
                ),
                None => None,
            };
            let identity = nalgebra::Isometry3::identity();
            let started = std::time::Instant::now();
            let result = robot_agent::perception::perceive(&cloud, base_frame.then_some(&identity), product.as_ref(), &Default::default())?;
            let ms = started.elapsed().as_secs_f64() * 1000.0;
            if json {
                println!("{}", serde_json::to_string(&result)?);
            } else {
                println!("{} points, {} in the workspace, {:.1} ms", cloud.points.len(), result.points_in_workspace, ms);
                for (i, s) in result.surfaces.iter().enumerate() {
                    println!("surface {i}: height {:.3} m, {:.2} × {:.2} m in view, {} points", s.height_m, s.width_m, s.depth_m, s.points);
                }
                for o in &result.objects {
                    println!("object on surface {}: x {:.3} y {:.3} m, stack {}", o.surface, o.x, o.y, o.stack);
                }
            }
            Ok(())
        }
        Cmd::BenchPerception { seed, repeats, json } => {
            anyhow::ensure!((1..=1000).contains(&repeats), "--repeats must be between 1 and 1000");
            let report = robot_agent::perception::bench::run(seed, repeats);
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
            Ok(())
        }
        Cmd::BenchTasks { runs, seed, task, json } => {
            anyhow::ensure!((1..=10_000).contains(&runs), "--runs must be between 1 and 10,000");
            anyhow::ensure!(task.is_none_or(|t| (1..=8).contains(&t)), "--task must be between 1 and 8");
            let report = robot_agent::motion::tasks_bench::run(runs, seed, task);
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
            Ok(())
        }
        Cmd::BenchIk { samples, seed, json } => {
            anyhow::ensure!((1..=10_000_000).contains(&samples), "--samples must be between 1 and 10,000,000");
            let report = robot_agent::motion::bench::run(samples, seed);
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
            Ok(())
        }
    }
}
