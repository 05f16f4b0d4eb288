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
}

fn main() -> std::process::ExitCode {
    robot_agent::process::main(run)
}

async fn run() -> anyhow::Result<()> {
    tracing_subscriber::fmt().with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,zenoh=warn".into())).init();
    match Cli::parse().command {
        Cmd::Run { robot, store, connect, sim, seconds_per_item, state_period_ms } => {
            anyhow::ensure!(sim, "only the simulated robot is available in this build: pass --sim");
            anyhow::ensure!(seconds_per_item.is_finite() && (0.0..=600.0).contains(&seconds_per_item), "--seconds-per-item must be between 0 and 600");
            anyhow::ensure!((10..=60_000).contains(&state_period_ms), "--state-period-ms must be between 10 and 60000");
            let mut config = AgentConfig::new(robot.parse().context("--robot")?, store.parse().context("--store")?, connect);
            config.state_period = Duration::from_millis(state_period_ms);
            let robot = SimulatedRobot::standalone(Duration::from_secs_f64(seconds_per_item));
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
    }
}
