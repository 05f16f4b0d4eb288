//! `robot-agent`: runs one robot's agent against a coordinator.

use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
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
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt().with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,zenoh=warn".into())).init();
    match Cli::parse().command {
        Cmd::Run { robot, store, connect, sim, seconds_per_item, state_period_ms } => {
            anyhow::ensure!(sim, "only the simulated robot is available in this build: pass --sim");
            anyhow::ensure!(seconds_per_item.is_finite() && (0.0..=600.0).contains(&seconds_per_item), "--seconds-per-item must be between 0 and 600");
            anyhow::ensure!((10..=60_000).contains(&state_period_ms), "--state-period-ms must be between 10 and 60000");
            let mut config = AgentConfig::new(robot.parse().context("--robot")?, store.parse().context("--store")?, connect);
            config.state_period = Duration::from_millis(state_period_ms);
            let robot = SimulatedRobot::new(Duration::from_secs_f64(seconds_per_item));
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
    }
}
