//! `bench-chain`: a store chain on one machine, measured (see
//! `fleet_demo::chain_bench`); prints one JSON line.

use std::time::Duration;

use clap::Parser;
use fleet_demo::chain_bench::{bench_chain, ChainBenchOptions};
use fleet_demo::ChainDemoOptions;

#[derive(Parser)]
#[command(version, about = "shelf-fleet: a store chain on one machine, measured (program spread, WAN bytes, convergence after a cut, memory)")]
struct Cli {
    /// Stores (besides headquarters).
    #[arg(long, default_value_t = 3)]
    sites: usize,
    #[arg(long, default_value_t = 2)]
    robots_per_site: usize,
    /// Programs taught (at the stores in turn) and timed to every other site.
    #[arg(long, default_value_t = 100)]
    samples: usize,
    /// Seconds between those teachings (the busy window).
    #[arg(long, default_value_t = 0.5)]
    teach_every_s: f64,
    /// Seconds of the idle window.
    #[arg(long, default_value_t = 20.0)]
    idle_s: f64,
    /// Seconds the first store's WAN link is cut.
    #[arg(long, default_value_t = 30.0)]
    cut_s: f64,
    /// Print the report as JSON (the only output form; kept for the
    /// command the issue names).
    #[arg(long)]
    json: bool,
}

fn main() -> std::process::ExitCode {
    fleet_link::process::main(run)
}

async fn run() -> anyhow::Result<()> {
    coordinator::security::link_refusals::AccessControlDenials::install_with_log("warn,zenoh=error");
    let cli = Cli::parse();
    anyhow::ensure!((1..=50).contains(&cli.sites), "--sites must be between 1 and 50");
    anyhow::ensure!((0..=20).contains(&cli.robots_per_site), "--robots-per-site must be between 0 and 20");
    anyhow::ensure!((1..=10_000).contains(&cli.samples), "--samples must be between 1 and 10000");
    for (name, v) in [("--teach-every-s", cli.teach_every_s), ("--idle-s", cli.idle_s), ("--cut-s", cli.cut_s)] {
        anyhow::ensure!(v.is_finite() && (0.0..=3600.0).contains(&v), "{name} must be between 0 and 3600");
    }
    let data = tempfile::tempdir()?;
    let options = ChainBenchOptions {
        chain: ChainDemoOptions {
            sites: cli.sites,
            robots_per_site: cli.robots_per_site,
            jobs_per_site: 0,
            data_dir: data.path().to_path_buf(),
            listen: "tcp/127.0.0.1:0".into(),
            seconds_per_item: 0.5,
            http: None,
            wan_cut: None,
            cut_after: Duration::ZERO,
            exit_after: None,
            announce_ms: 1_000,
        },
        samples: cli.samples,
        teach_every: Duration::from_secs_f64(cli.teach_every_s),
        idle: Duration::from_secs_f64(cli.idle_s),
        cut: Duration::from_secs_f64(cli.cut_s),
    };
    let report = bench_chain(options).await?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
