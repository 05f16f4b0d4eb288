//! `coordinator`: serve the fleet, administer it, and benchmark it. The
//! demo fleet (a coordinator with simulated robots) is the `fleet-demo`
//! crate's binary.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use coordinator::CoordinatorConfig;

mod access;
mod bench;
mod layout;
mod operator;
mod shelves;
mod store;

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
        /// Serve this one store, as the store's own coordinator in a chain:
        /// jobs, layouts, audits, robots and enrolments of other stores are
        /// refused (overrides the file's `site`).
        #[arg(long)]
        site: Option<String>,
        /// Zenoh listen endpoint(s) (override the file).
        #[arg(long)]
        listen: Vec<String>,
        /// The chain router listens here (headquarters; the file's
        /// `chain.listen`).
        #[arg(long, value_name = "ENDPOINT")]
        chain_listen: Vec<String>,
        /// Link this site's chain router to these (a store: headquarters'
        /// chain router; the file's `chain.connect`).
        #[arg(long, value_name = "ENDPOINT")]
        chain_connect: Vec<String>,
        /// The store's site credential for tls/ chain endpoints (the
        /// folder `coordinator site enroll` wrote at headquarters).
        #[arg(long, value_name = "DIR")]
        chain_credentials: Option<PathBuf>,
        /// Serve the HTTP API and dashboard on this address (e.g. 8080 or
        /// 127.0.0.1:8080; a bare port binds 127.0.0.1), or `off`.
        #[arg(long)]
        http: Option<String>,
        /// HTTPS for the API: a PEM certificate chain and its private key.
        #[arg(long, num_args = 2, value_names = ["CERT", "KEY"])]
        http_tls: Option<Vec<PathBuf>>,
        /// The fleet link's security: mtls (default) or none (plain TCP,
        /// for a coordinator no one else can reach).
        #[arg(long)]
        link_security: Option<String>,
        /// Start even when the store is damaged or older than what was
        /// acknowledged (damaged records are skipped; jobs acknowledged
        /// since may be lost or run again).
        #[arg(long)]
        accept_rollback: bool,
        /// A folder outside the data folder (another disk) for a second
        /// witness of the store's generation: an older copy of the whole
        /// data folder put back is refused at start.
        #[arg(long)]
        witness: Option<PathBuf>,
    },
    /// The data folder's store: verify, backup, restore.
    Store {
        #[command(subcommand)]
        command: store::StoreCmd,
    },
    /// Restocking jobs on a running coordinator.
    Job {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(subcommand)]
        command: operator::JobCmd,
    },
    /// The stores' layouts (aisles, bays, boards): import, show, list.
    Layout {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(subcommand)]
        command: layout::LayoutCmd,
    },
    /// The fleet's robots on a running coordinator.
    Robots {
        #[command(flatten)]
        conn: operator::Connection,
    },
    /// Each store a running coordinator serves, at a glance: robots, open
    /// jobs, low shelves, last contact.
    Sites {
        #[command(flatten)]
        conn: operator::Connection,
    },
    /// Site credentials for the chain's stores (at headquarters).
    Site {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(subcommand)]
        command: access::SiteCmd,
    },
    /// What this coordinator's site knows of its chain: the library, the
    /// conflicts to settle, the other sites and the stores they serve.
    Chain {
        #[command(flatten)]
        conn: operator::Connection,
    },
    /// Shelf locations and what is known to stand on them.
    Shelves {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(flatten)]
        filter: shelves::ShelfFilter,
    },
    /// One shelf location: what stands on it and its fill over time.
    Shelf {
        #[command(flatten)]
        conn: operator::Connection,
        /// The shelf as STORE/AISLE/BAY/BOARD, e.g. store-a/2/1/3.
        location: String,
    },
    /// Audit known shelves: a robot perceives each (no arm motion); shelves
    /// below the store's restock_below get a fill job.
    Scan {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(flatten)]
        target: shelves::ScanTarget,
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
    /// Benchmark: N lightweight robots publishing state and taking jobs over
    /// loopback Zenoh; prints one JSON object.
    BenchFleet {
        #[arg(long, default_value_t = 1000)]
        robots: usize,
        /// State messages per robot per second.
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Jobs submitted per second.
        #[arg(long, default_value_t = 50.0)]
        jobs_per_s: f64,
        /// Zenoh sessions the robots share.
        #[arg(long, default_value_t = 4)]
        sessions: usize,
        /// Stores the robots and jobs are spread over, as in a chain.
        #[arg(long, default_value_t = 1)]
        stores: usize,
        /// No HTTP server and no dashboard following the event stream.
        #[arg(long)]
        no_dashboard: bool,
        /// The secured link: mutual TLS and access control, every robot
        /// enrolled with a certificate and a session of its own.
        #[arg(long)]
        secure: bool,
        /// Print JSON only (it is always the last line).
        #[arg(long)]
        json: bool,
    },
    /// Benchmark: GET /api/jobs at a fixed rate (open loop, from a second
    /// process) against a coordinator holding many jobs; prints one JSON
    /// object with the served latency, the shed requests and the RSS.
    BenchHttp {
        #[arg(long, default_value_t = 100_000)]
        jobs: usize,
        /// Shelf locations the jobs are spread over.
        #[arg(long, default_value_t = 10_000)]
        shelves: usize,
        #[arg(long, default_value_t = 2000.0)]
        rate: f64,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[arg(long, default_value_t = 128)]
        connections: usize,
        #[arg(long, default_value = "/api/jobs?limit=100")]
        path: String,
        /// Keep the seeded store here for the next run.
        #[arg(long)]
        data: Option<PathBuf>,
        /// Robots reporting state meanwhile (from a third process, as
        /// bench-fleet's robots; 0 for none).
        #[arg(long, default_value_t = 1000)]
        robots: usize,
        /// Their state rate, Hz.
        #[arg(long, default_value_t = 10.0)]
        robot_rate: f64,
    },
    /// The load process of bench-http (started by it).
    #[command(hide = true)]
    BenchHttpLoad {
        #[arg(long)]
        addr: String,
        #[arg(long)]
        token: String,
        #[arg(long)]
        path: String,
        #[arg(long)]
        rate: f64,
        #[arg(long)]
        seconds: f64,
        #[arg(long)]
        connections: usize,
    },
    /// The robot process of bench-fleet (started by it).
    #[command(hide = true)]
    BenchAgents {
        #[arg(long)]
        connect: Vec<String>,
        #[arg(long)]
        robots: usize,
        #[arg(long)]
        rate: f64,
        #[arg(long)]
        seconds: f64,
        #[arg(long)]
        sessions: usize,
        #[arg(long, default_value_t = 1)]
        stores: usize,
        /// The enrolled bundles (secured link): one session per robot.
        #[arg(long)]
        credentials: Option<std::path::PathBuf>,
    },
    /// API tokens for the dashboard and HTTP API (admins).
    Token {
        #[command(flatten)]
        conn: operator::Connection,
        #[command(subcommand)]
        command: access::TokenCmd,
    },
    /// Every change operators made, newest first (admins).
    Audit {
        #[command(flatten)]
        conn: operator::Connection,
        /// The newest this many entries.
        #[arg(long, default_value_t = 50)]
        limit: u32,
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

fn main() -> std::process::ExitCode {
    fleet_link::process::main(run)
}

async fn run() -> anyhow::Result<()> {
    coordinator::security::link_refusals::AccessControlDenials::install_with_log("warn,zenoh=error");
    match Cli::parse().command {
        Cmd::Serve { config, data, site, listen, chain_listen, chain_connect, chain_credentials, http, http_tls, link_security, accept_rollback, witness } => {
            let mut cfg = match &config {
                Some(path) => CoordinatorConfig::from_file(path)?,
                None => CoordinatorConfig::default(),
            };
            if let Some(data) = data {
                cfg.data_dir = data;
            }
            if site.is_some() {
                cfg.site = site;
            }
            if !listen.is_empty() {
                cfg.listen = listen;
            }
            if !chain_listen.is_empty() || !chain_connect.is_empty() || chain_credentials.is_some() {
                let chain = cfg.chain.get_or_insert_with(Default::default);
                if chain_credentials.is_some() {
                    chain.credentials = chain_credentials;
                }
                if !chain_listen.is_empty() {
                    chain.listen = chain_listen;
                }
                if !chain_connect.is_empty() {
                    chain.connect = chain_connect;
                }
            }
            match http.as_deref() {
                None => {}
                Some("off") => cfg.http = None,
                // A bare port binds loopback only: exposing the API is a choice.
                Some(http) => cfg.http = Some(if http.contains(':') { http.to_string() } else { format!("127.0.0.1:{http}") }),
            }
            if let Some(paths) = http_tls {
                let [certificate, private_key] = <[PathBuf; 2]>::try_from(paths).map_err(|_| anyhow::anyhow!("--http-tls takes CERT KEY"))?;
                cfg.http_tls = Some(coordinator::config::HttpTls { certificate, private_key });
            }
            cfg.accept_rollback = accept_rollback;
            if witness.is_some() {
                cfg.witness_dir = witness;
            }
            if let Some(mode) = link_security {
                cfg.link_security = match mode.as_str() {
                    "mtls" => coordinator::config::LinkSecurity::Mtls,
                    "none" => coordinator::config::LinkSecurity::None,
                    other => anyhow::bail!("--link-security {other:?}: mtls or none"),
                };
            }
            let handle = coordinator::start(cfg).await.context("starting the coordinator")?;
            eprintln!("coordinator listening on {}", handle.endpoints.join(", "));
            if !handle.chain_endpoints.is_empty() {
                eprintln!("chain router listening on {}", handle.chain_endpoints.join(", "));
            }
            if let Some(admin) = &handle.admin_credentials {
                eprintln!("operator credentials for this host's tools in {}", admin.dir.display());
            }
            if let Some(addr) = handle.http_addr {
                eprintln!("dashboard and API on {}://{addr}/", if handle.https { "https" } else { "http" });
            }
            let _ = tokio::signal::ctrl_c().await;
            handle.shutdown().await?;
            Ok(())
        }
        Cmd::Store { command } => store::store(command).await,
        Cmd::Job { conn, command } => operator::job(conn, command).await,
        Cmd::Layout { conn, command } => layout::layout(conn, command).await,
        Cmd::Robots { conn } => operator::robots(conn).await,
        Cmd::Sites { conn } => operator::sites(conn).await,
        Cmd::Chain { conn } => operator::chain(conn).await,
        Cmd::Site { conn, command } => access::site(conn, command).await,
        Cmd::Shelves { conn, filter } => shelves::shelves(conn, filter).await,
        Cmd::Scan { conn, target } => shelves::scan(conn, target).await,
        Cmd::Shelf { conn, location } => shelves::shelf(conn, &location).await,
        Cmd::Robot { conn, command } => operator::robot(conn, command).await,
        Cmd::Program { conn, command } => operator::program(conn, command).await,
        Cmd::Priors { conn, top } => operator::priors(conn, top).await,
        Cmd::Token { conn, command } => access::token(conn, command).await,
        Cmd::Audit { conn, limit } => access::audit(conn, limit).await,
        Cmd::BenchFleet { robots, rate, seconds, jobs_per_s, sessions, stores, no_dashboard, secure, json } => {
            let options = bench::FleetBenchOptions { robots, rate_hz: rate, seconds, jobs_per_s, sessions, stores, dashboard: !no_dashboard, secure };
            bench_fleet(options, json).await
        }
        Cmd::BenchHttp { jobs, shelves, rate, seconds, connections, path, data, robots, robot_rate } => {
            let options = bench::http_load::HttpBenchOptions { jobs, shelves, rate, seconds, connections, path, data, robots, robot_rate };
            bench_http(options).await
        }
        Cmd::BenchHttpLoad { addr, token, path, rate, seconds, connections } => {
            let report = bench::http_load::run_load(addr, token, path, rate, seconds, connections).await?;
            println!("{}", serde_json::to_string(&report)?);
            Ok(())
        }
        Cmd::BenchAgents { connect, robots, rate, seconds, sessions, stores, credentials } => {
            let report = bench::run_agents(connect, robots, rate, seconds, sessions, stores, credentials).await?;
            println!("{}", serde_json::to_string(&report)?);
            Ok(())
        }
    }
}

/// `bench-http`: checks the options, runs the benchmark, prints its JSON.
async fn bench_http(options: bench::http_load::HttpBenchOptions) -> anyhow::Result<()> {
    let bench::http_load::HttpBenchOptions { jobs, shelves, rate, seconds, connections, ref path, robots, robot_rate, .. } = options;
    anyhow::ensure!(robots <= 10_000, "--robots must be at most 10000");
    anyhow::ensure!(robot_rate.is_finite() && (0.1..=100.0).contains(&robot_rate), "--robot-rate must be between 0.1 and 100 Hz");
    anyhow::ensure!((1..=2_000_000).contains(&jobs), "--jobs must be between 1 and 2000000");
    anyhow::ensure!((1..=2_000_000).contains(&shelves), "--shelves must be between 1 and 2000000");
    anyhow::ensure!(rate.is_finite() && (1.0..=100_000.0).contains(&rate), "--rate must be between 1 and 100000");
    anyhow::ensure!(seconds.is_finite() && (1.0..=600.0).contains(&seconds), "--seconds must be between 1 and 600");
    anyhow::ensure!((1..=4096).contains(&connections), "--connections must be between 1 and 4096");
    anyhow::ensure!(path.starts_with('/'), "--path must start with /");
    let exe = std::env::current_exe().context("locating this binary")?;
    let report = bench::http_load::run_http_bench(options, exe).await?;
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}

/// `bench-fleet`: checks the options, runs the benchmark, prints its JSON
/// (and a summary line unless `json`).
async fn bench_fleet(options: bench::FleetBenchOptions, json: bool) -> anyhow::Result<()> {
    let bench::FleetBenchOptions { robots, rate_hz: rate, seconds, jobs_per_s, sessions, stores, .. } = options.clone();
    anyhow::ensure!((1..=robots).contains(&stores), "--stores must be between 1 and --robots");
    anyhow::ensure!((1..=20_000).contains(&robots), "--robots must be between 1 and 20000");
    anyhow::ensure!(rate.is_finite() && (0.1..=1000.0).contains(&rate), "--rate must be between 0.1 and 1000 Hz");
    anyhow::ensure!(seconds.is_finite() && (1.0..=3600.0).contains(&seconds), "--seconds must be between 1 and 3600");
    anyhow::ensure!(jobs_per_s.is_finite() && (0.0..=10_000.0).contains(&jobs_per_s), "--jobs-per-s must be between 0 and 10000");
    anyhow::ensure!((1..=robots).contains(&sessions), "--sessions must be between 1 and --robots");
    let exe = std::env::current_exe().context("locating this binary")?;
    let report = bench::run_bench(options, exe).await?;
    if !json {
        eprintln!(
            "{robots} robots ({} link, {} sessions) at {rate} Hz for {seconds} s: {:.0} state msgs/s, {} dropped, dispatch p50 {:.3} ms p99 {:.3} ms, raw Zenoh RTT under load p99 {:.3} ms, RSS {:.1} MiB",
            report.link,
            report.sessions,
            report.state_msgs_per_s,
            report.dropped,
            report.dispatch_ms_p50,
            report.dispatch_ms_p99,
            report.raw_zenoh_loaded_rtt_ms_p99,
            report.coordinator_rss_mib
        );
    }
    println!("{}", serde_json::to_string(&report)?);
    Ok(())
}
