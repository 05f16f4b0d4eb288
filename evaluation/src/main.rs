//! `evaluation`: the teaching strategies, simulated scenes and the
//! benchmarks, each a subcommand; JSON on stdout, logs on stderr.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use evaluation::strategies::{evaluate_strategies, EvalConfig};
use evaluation::{ik_bench, perception_bench, plot, tasks, tasks_bench};
use goal_inference::prior::PriorParams;

#[derive(Parser)]
#[command(version, about = "shelf-fleet evaluations: the paper's Table II, perception, IK and the teaching strategies")]
struct Cli {
    #[command(subcommand)]
    command: EvalCmd,
}

fn main() -> std::process::ExitCode {
    fleet_link::process::main_sync(|| {
        tracing_subscriber::fmt()
            .with_writer(std::io::stderr)
            .with_env_filter(
                tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,zenoh=warn,roslibrust=warn,roslibrust_ros1=warn".into()),
            )
            .init();
        run(Cli::parse().command)
    })
}

#[derive(Subcommand)]
enum EvalCmd {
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
        /// The simulated sensor: clean, or realistic (structured light, in
        /// a cluttered store).
        #[arg(long, default_value = "realistic")]
        sensor: robot_sim::sensor::SensorModel,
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
        /// The simulated head camera: realistic (structured light, in a
        /// cluttered store) or clean.
        #[arg(long, default_value = "realistic")]
        sensor: robot_sim::sensor::SensorModel,
        /// `sim`: the simulator's devices in this process; `ros`: each
        /// run's simulated Fetch served as a ROS node on --ros-master and
        /// driven through the ROS drivers (feature `ros`).
        #[arg(long, default_value = "sim")]
        driver: String,
        #[arg(long)]
        ros_master: Option<String>,
        /// `fleet` (default): every run a job through a coordinator and a
        /// robot agent over loopback Zenoh, the path a store's robot
        /// takes; `direct`: the executor's fill loop called directly (the
        /// earlier measurement; `--driver ros` runs here).
        #[arg(long, default_value = "fleet")]
        path: String,
        /// Releases and pushes in the rigid-body world (rapier3d): items
        /// fall, settle, tip and slide, and each placement is judged by
        /// where it came to rest.
        #[arg(long)]
        physics: bool,
        /// One JSON report on stdout instead of the table.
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
    /// Teach to run: arrangements of every Table II product taught through
    /// the HTTP teach API as the page sends them, then scheduled and run
    /// as fills by a simulated Fetch with an arm.
    BenchJourneys {
        /// Only the few cases the test command runs.
        #[arg(long)]
        small: bool,
        /// Only the cases whose name contains this (e.g. "soda can: fill depth").
        #[arg(long)]
        case: Option<String>,
        /// One JSON report on stdout instead of a table.
        #[arg(long)]
        json: bool,
    },
}

fn run(command: EvalCmd) -> anyhow::Result<()> {
    match command {
        EvalCmd::Strategies { samples, seed, json, plot: plot_dir, fill_rows } => {
            anyhow::ensure!((1..=1_000_000).contains(&samples), "--samples must be between 1 and 1000000");
            anyhow::ensure!(fill_rows.is_finite() && (0.0..=1.0).contains(&fill_rows), "--fill-rows must be a probability");
            let started = std::time::Instant::now();
            let config = EvalConfig { samples, seed, ..EvalConfig::default() };
            let report = evaluate_strategies(&config, PriorParams { fill_rows, ..PriorParams::default() });
            if let Some(dir) = plot_dir {
                std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
                // Counted as the paper counts (from the first action), beside its 1.85.
                plot::steps_bar_chart(&dir.join("fig6-steps.svg"), report.samples, &report.stats_from_first_action).map_err(anyhow::Error::msg)?;
                plot::learning_curves(&dir.join("fig5-learning-curves.svg"), &report.curves).map_err(anyhow::Error::msg)?;
                eprintln!("wrote {}/fig6-steps.svg and fig5-learning-curves.svg", dir.display());
            }
            if json {
                println!("{}", report.to_json());
            } else {
                println!(
                    "{} arrangements drawn from Table I (seed {seed}, P(fill the depth) = {fill_rows}), {:.2} s",
                    report.samples,
                    started.elapsed().as_secs_f64()
                );
                println!("{:<12} {:>19} {:>25}", "", "from the prior", "from the first action");
                println!("{:<12} {:>9} {:>9} {:>12} {:>12}", "strategy", "mean", "sd", "mean", "sd");
                for ((name, s), (_, f)) in report.stats.iter().zip(&report.stats_from_first_action) {
                    let paper = if name == "PaS+select" { "   (paper: 1.85)" } else { "" };
                    println!("{name:<12} {:>9.2} {:>9.2} {:>12.2} {:>12.2}{paper}", s.mean, s.sd, f.mean, f.sd);
                }
                for title in &report.impossible_examples {
                    println!("Fig. 5 example {title}: probability 0 under this prior, no curve");
                }
            }
            Ok(())
        }
        EvalCmd::SimScene { task, partial, seed, out, encoding, base_frame, sensor } => {
            let tasks = tasks::table_ii();
            let task = tasks.iter().find(|t| t.id == task).with_context(|| format!("--task {task}: Table II has tasks 1 to {}", tasks.len()))?;
            let total = task.items(&tasks::task_shelf());
            let count = partial.unwrap_or(total);
            anyhow::ensure!(count <= total, "--partial {count}: task {} has {total} items", task.id);
            let (_, frame) = perception_bench::task_frame_with(task, count, seed, sensor);
            // In the camera frame, the header's VIEWPOINT carries the pose.
            let (cloud, viewpoint) =
                if base_frame { (frame.cloud.transformed(&frame.camera_in_base), None) } else { (frame.cloud, Some(frame.camera_in_base)) };
            robot_agent::perception::pcd::write_with_viewpoint(&out, &cloud, encoding, viewpoint.as_ref())?;
            eprintln!(
                "task {} ({} of {total} items of {}): {} points, {} valid, written to {}",
                task.id,
                count,
                task.product.name,
                cloud.points.len(),
                cloud.valid_count(),
                out.display()
            );
            Ok(())
        }
        EvalCmd::BenchPerception { seed, repeats, json } => {
            anyhow::ensure!((1..=1000).contains(&repeats), "--repeats must be between 1 and 1000");
            let report = perception_bench::run(seed, repeats);
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
            Ok(())
        }
        EvalCmd::BenchTasks { runs, seed, task, sensor, driver, ros_master, path, physics, json } => {
            let path = match path.as_str() {
                "fleet" => tasks_bench::BenchPath::Fleet,
                "direct" => tasks_bench::BenchPath::Direct,
                other => anyhow::bail!("--path {other}: expected fleet or direct"),
            };
            anyhow::ensure!((1..=10_000).contains(&runs), "--runs must be between 1 and 10,000");
            anyhow::ensure!(task.is_none_or(|t| (1..=8).contains(&t)), "--task must be between 1 and 8");
            let driver = match driver.as_str() {
                "sim" => tasks_bench::BenchDriver::InProcess,
                "ros" => {
                    let master = ros_master.ok_or_else(|| anyhow::anyhow!("--driver ros needs --ros-master URI"))?;
                    anyhow::ensure!(cfg!(feature = "ros"), "this build has no ROS drivers: build with `--features ros`");
                    tasks_bench::BenchDriver::Ros(master)
                }
                other => anyhow::bail!("--driver {other}: expected sim or ros"),
            };
            let fidelity = robot_sim::Fidelity::physics_if(physics);
            let report = tasks_bench::run(runs, seed, task, sensor, &driver, fidelity, path).map_err(anyhow::Error::msg)?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
            Ok(())
        }
        EvalCmd::BenchJourneys { small, case, json } => {
            let mut cases = evaluation::journeys::matrix(small);
            if let Some(wanted) = &case {
                cases.retain(|c| c.name().contains(wanted.as_str()));
                anyhow::ensure!(!cases.is_empty(), "no case of the matrix is named like {wanted:?}");
            }
            let report = evaluation::journeys::run(&cases).map_err(anyhow::Error::msg)?;
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                for case in &report.cases {
                    println!("{:<60} {}", case.case, serde_json::to_string(&case.outcome)?);
                }
                println!(
                    "{} completed with every slot placed, {} refused at confirm ({} of them then ran as partial programs skipping exactly the named slots), {} failed ({} with nothing placed)",
                    report.completed, report.refused, report.partial_runs_consistent, report.failed, report.failed_with_nothing_placed
                );
            }
            Ok(())
        }
        EvalCmd::BenchIk { samples, seed, json } => {
            anyhow::ensure!((1..=10_000_000).contains(&samples), "--samples must be between 1 and 10,000,000");
            let report = ik_bench::run(samples, seed);
            if json {
                println!("{}", serde_json::to_string(&report)?);
            } else {
                println!("{}", serde_json::to_string_pretty(&report)?);
            }
            Ok(())
        }
    }
}
