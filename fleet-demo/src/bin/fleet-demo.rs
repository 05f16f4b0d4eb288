//! `fleet-demo`: a coordinator with simulated Fetch robots on localhost,
//! two sample programs and a batch of jobs, with the dashboard.

use std::path::PathBuf;

use clap::Parser;
use fleet_demo::{run_chain_demo, run_demo, ChainDemoOptions, DemoOptions};

#[derive(Parser)]
#[command(version, about = "shelf-fleet demo: a coordinator and simulated robots on localhost")]
struct Cli {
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
    /// Zenoh listen endpoint; port 0 picks a free port. tls/ secures the
    /// fleet link (robots enrolled with the demo's CA); tcp/ runs it plain.
    #[arg(long, default_value = "tls/127.0.0.1:0")]
    listen: String,
    /// Simulated seconds per pick-and-place (slow enough to watch on the
    /// dashboard; a real Fetch takes about 30).
    #[arg(long, default_value_t = 0.5)]
    seconds_per_item: f64,
    /// With --exit-when-done: give up after this many seconds.
    #[arg(long, default_value_t = 600)]
    timeout_s: u64,
    /// Dashboard and HTTP API address ("off" for none; port 0 picks one).
    #[arg(long, default_value = "127.0.0.1:8080")]
    http: String,
    /// Shoppers: items taken per minute in each store, from the front of
    /// the shelves; with it, the store manager scans every store's shelves
    /// each --audit-every-s and audits queue the restocking. Default: 4
    /// when the demo runs until Ctrl-C (the stores stay busy for a first
    /// visit), 0 with --exit-when-done or --exit-after-s.
    #[arg(long)]
    shoppers: Option<f64>,
    /// Seconds between audit rounds (with --shoppers).
    #[arg(long, default_value_t = 30)]
    audit_every_s: u64,
    /// Stop after this many seconds and print the JSON summary last.
    #[arg(long)]
    exit_after_s: Option<u64>,
    /// The robots release and push items in a rigid-body world, where
    /// items can tip, slide and fall (slower than the kinematic default).
    #[arg(long)]
    physics: bool,
    /// Run a chain: headquarters and this many stores, each store its own
    /// coordinator with --robots-per-site robots, linked to headquarters
    /// over a WAN link the demo controls (--jobs is then per store).
    #[arg(long)]
    sites: Option<usize>,
    /// Robots of each store (with --sites).
    #[arg(long, default_value_t = 2)]
    robots_per_site: usize,
    /// With --sites: cut the first store's WAN link for this many seconds
    /// (--cut-after-s after every store is up), then heal it.
    #[arg(long)]
    wan_cut_s: Option<u64>,
    #[arg(long, default_value_t = 20)]
    cut_after_s: u64,
}

/// Items a minute shoppers take in each store when the demo runs until
/// stopped: a first visitor finds robots at work, not an idle fleet.
const DEFAULT_SHOPPERS_PER_MIN: f64 = 4.0;

fn main() -> std::process::ExitCode {
    fleet_link::process::main(run)
}

async fn run() -> anyhow::Result<()> {
    coordinator::security::link_refusals::AccessControlDenials::install_with_log("warn,zenoh=error");
    let cli = Cli::parse();
    anyhow::ensure!((1..=1000).contains(&cli.robots), "--robots must be between 1 and 1000");
    anyhow::ensure!(cli.jobs <= 10_000, "--jobs must be at most 10000");
    anyhow::ensure!(cli.seconds_per_item.is_finite() && (0.0..=60.0).contains(&cli.seconds_per_item), "--seconds-per-item must be between 0 and 60");
    let until_stopped = !cli.exit_when_done && cli.exit_after_s.is_none();
    let shoppers = cli.shoppers.unwrap_or(if until_stopped { DEFAULT_SHOPPERS_PER_MIN } else { 0.0 });
    anyhow::ensure!(shoppers.is_finite() && (0.0..=600.0).contains(&shoppers), "--shoppers must be between 0 and 600 items a minute");
    anyhow::ensure!((1..=86_400).contains(&cli.audit_every_s), "--audit-every-s must be between 1 and 86400");
    anyhow::ensure!(cli.exit_after_s.is_none_or(|t| (1..=86_400).contains(&t)), "--exit-after-s must be between 1 and 86400");
    let http = (cli.http != "off").then_some(cli.http);
    if let Some(sites) = cli.sites {
        anyhow::ensure!((1..=50).contains(&sites), "--sites must be between 1 and 50");
        anyhow::ensure!((1..=100).contains(&cli.robots_per_site), "--robots-per-site must be between 1 and 100");
        anyhow::ensure!(cli.wan_cut_s.is_none_or(|s| (1..=3600).contains(&s)), "--wan-cut-s must be between 1 and 3600");
        let options = ChainDemoOptions {
            sites,
            robots_per_site: cli.robots_per_site,
            jobs_per_site: cli.jobs,
            data_dir: cli.data,
            listen: cli.listen,
            seconds_per_item: cli.seconds_per_item,
            http,
            wan_cut: cli.wan_cut_s.map(std::time::Duration::from_secs),
            cut_after: std::time::Duration::from_secs(cli.cut_after_s),
            exit_after: cli.exit_after_s.map(std::time::Duration::from_secs),
            announce_ms: 1_000,
        };
        let report = run_chain_demo(options, async {
            let _ = tokio::signal::ctrl_c().await;
        })
        .await?;
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    anyhow::ensure!(cli.wan_cut_s.is_none(), "--wan-cut-s needs --sites");
    let options = DemoOptions {
        robots: cli.robots,
        jobs: cli.jobs,
        exit_when_done: cli.exit_when_done,
        data_dir: cli.data,
        listen: cli.listen,
        seconds_per_item: cli.seconds_per_item,
        timeout: std::time::Duration::from_secs(cli.timeout_s),
        http,
        shoppers_per_min: shoppers,
        audit_every: std::time::Duration::from_secs(cli.audit_every_s),
        exit_after: cli.exit_after_s.map(std::time::Duration::from_secs),
        physics: cli.physics,
        ..DemoOptions::default()
    };
    let report = run_demo(options, async {
        let _ = tokio::signal::ctrl_c().await;
    })
    .await?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
