//! `coordinator`: serve the fleet, or run the demo fleet.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use coordinator::demo::{run_demo, DemoOptions};
use coordinator::CoordinatorConfig;

mod operator;

#[derive(Parser)]
#[command(version, about = "shelf-fleet coordinator")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the coordinator: Zenoh router, store, job dispatch.
    Serve {
        /// A JSON5 configuration file (see coordinator/config/coordinator.json5).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Data folder (overrides the file).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Zenoh listen endpoint(s) (override the file).
        #[arg(long)]
        listen: Vec<String>,
    },
    /// Run a demo fleet on localhost: coordinator, simulated robots, jobs.
    Demo {
        /// Number of simulated robots (spread over two stores).
        #[arg(long, default_value_t = 3)]
        robots: usize,
        /// Number of restocking jobs to submit.
        #[arg(long, default_value_t = 6)]
        jobs: usize,
        /// Stop when every job has ended and print a JSON summary last.
        #[arg(long)]
        exit_when_done: bool,
        /// Data folder (sled).
        #[arg(long, default_value = "./demo-data")]
        data: PathBuf,
        /// Zenoh listen endpoint; port 0 picks a free port.
        #[arg(long, default_value = "tcp/127.0.0.1:0")]
        listen: String,
        /// Simulated seconds per pick-and-place.
        #[arg(long, default_value_t = 0.05)]
        seconds_per_item: f64,
        /// With --exit-when-done: give up after this many seconds.
        #[arg(long, default_value_t = 600)]
        timeout_s: u64,
    },
    /// Restocking jobs on a running coordinator.
    Job {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(subcommand)]
        command: operator::JobCmd,
    },
    /// The fleet's robots on a running coordinator.
    Robots {
        #[command(flatten)]
        conn: operator::Connection,
    },
    /// Pause or resume one robot.
    Robot {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(subcommand)]
        command: operator::RobotCmd,
    },
    /// The program library: list, show, export, import.
    Program {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(subcommand)]
        command: operator::ProgramCmd,
    },
    /// The fleet's learned prior over arrangements.
    Priors {
        #[command(flatten)]
        conn: operator::Connection,
        /// How many of the most likely arrangements to show.
        #[arg(long, default_value_t = 10)]
        top: usize,
    },
}

/// Errors end the process with one clear line (and its causes), exit code 1.
fn main() -> std::process::ExitCode {
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return std::process::ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

async fn run() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn,zenoh=error".into()))
        .init();
    match Cli::parse().command {
        Cmd::Serve { config, data, listen } => {
            let mut cfg = match &config {
                Some(path) => CoordinatorConfig::from_file(path)?,
                None => CoordinatorConfig::default(),
            };
            if let Some(data) = data {
                cfg.data_dir = data;
            }
            if !listen.is_empty() {
                cfg.listen = listen;
            }
            let handle = coordinator::start(cfg).await.context("starting the coordinator")?;
            eprintln!("coordinator listening on {}", handle.endpoints.join(", "));
            let _ = tokio::signal::ctrl_c().await;
            handle.shutdown().await?;
            Ok(())
        }
        Cmd::Demo { robots, jobs, exit_when_done, data, listen, seconds_per_item, timeout_s } => {
            anyhow::ensure!((1..=1000).contains(&robots), "--robots must be between 1 and 1000");
            anyhow::ensure!(jobs <= 10_000, "--jobs must be at most 10000");
            anyhow::ensure!(seconds_per_item.is_finite() && (0.0..=60.0).contains(&seconds_per_item), "--seconds-per-item must be between 0 and 60");
            let options = DemoOptions { robots, jobs, exit_when_done, data_dir: data, listen, seconds_per_item, timeout: std::time::Duration::from_secs(timeout_s) };
            let report = run_demo(options, async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await?;
            println!("{}", serde_json::to_string(&report)?);
            Ok(())
        }
        Cmd::Job { conn, command } => operator::job(conn, command).await,
        Cmd::Robots { conn } => operator::robots(conn).await,
        Cmd::Robot { conn, command } => operator::robot(conn, command).await,
        Cmd::Program { conn, command } => operator::program(conn, command).await,
        Cmd::Priors { conn, top } => operator::priors(conn, top).await,
    }
}
