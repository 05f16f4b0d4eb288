//! `coordinator bench-fleet`: many lightweight simulated robots against one
//! coordinator over loopback Zenoh.
//!
//! The coordinator runs in this process; the robots run in a child process
//! (`coordinator bench-agents`, spread over a few Zenoh client sessions).
//! Each robot declares its liveliness token, publishes its state at the
//! given rate and takes jobs: on an assignment it records the latency from
//! the coordinator's decision (`assigned_at_us`, same clock) to its arrival,
//! then reports `Started` and `Completed` as acknowledged queries. The
//! benchmark also measures the raw Zenoh put → subscriber → put round trip
//! between the two processes, so every run shows our overhead as a ratio.
//!
//! With `--secure` the link is the production one: mutual TLS with the
//! fleet's CA and Zenoh access control, every robot enrolled and speaking
//! on its own session with its own certificate.

mod enrol;
pub mod http_load;
mod load;
mod measure;

use std::time::Duration;

use protocol::messages::client_to_coordinator::Request;
use protocol::*;
use serde::{Deserialize, Serialize};

pub use load::run_agents;

use coordinator::config::CoordinatorConfig;
use coordinator::error::CoordinatorError;
use coordinator::fleet::Metrics;

pub(crate) const PING: &str = "shelf/bench/ping";
pub(crate) const PONG: &str = "shelf/bench/pong";
pub(crate) const STOP: &str = "shelf/bench/stop";
pub(crate) const BENCH_STORE: &str = "bench-store";

/// Bays per aisle of each store when there are `stores`: the whole bench
/// store's shelves shared out (at least 5 bays), so the layouts the
/// coordinator keeps stay the same size whatever the spread.
pub(crate) fn bench_bays(stores: usize) -> u16 {
    (usize::from(BENCH_BAYS) / stores.max(1)).max(5) as u16
}

/// The store of robot `i` (and of job `i`) when the benchmark spreads the
/// fleet over `stores` stores, as a chain does; one store keeps the name
/// [`BENCH_STORE`].
pub(crate) fn bench_store(i: usize, stores: usize) -> protocol::StoreId {
    let name = if stores <= 1 { BENCH_STORE.to_string() } else { format!("{BENCH_STORE}-{}", i % stores) };
    protocol::StoreId::new(name).expect("valid id")
}
/// The bench store: 40 aisles of this many bays of one standard board.
pub(crate) const BENCH_BAYS: u16 = 200;

#[derive(Debug, Clone)]
pub struct FleetBenchOptions {
    pub robots: usize,
    pub rate_hz: f64,
    pub seconds: f64,
    /// Jobs submitted per second during the run.
    pub jobs_per_s: f64,
    /// Zenoh sessions the robots share in the child process.
    pub sessions: usize,
    /// Stores the robots and jobs are spread over (robot and job `i` in
    /// store `i % stores`).
    pub stores: usize,
    /// Serve HTTP and follow the event stream as one dashboard would.
    pub dashboard: bool,
    /// The secured link: mutual TLS and access control, every robot
    /// enrolled and on a session of its own (`sessions` is then ignored).
    pub secure: bool,
}

/// The benchmark's result line.
#[derive(Debug, Clone, Serialize)]
pub struct FleetBenchReport {
    /// `mtls+acl` or `plain`.
    pub link: &'static str,
    pub robots: usize,
    /// Zenoh sessions the robots used.
    pub sessions: usize,
    /// From starting the robot process to every robot online, seconds
    /// (TLS handshakes included when secured).
    pub connect_s: f64,
    pub rate_hz: f64,
    pub seconds: f64,
    pub state_msgs_per_s: f64,
    pub state_sent: u64,
    pub state_received: u64,
    pub dropped: u64,
    pub dispatch_ms_p50: f64,
    pub dispatch_ms_p99: f64,
    pub dispatches: usize,
    pub jobs_submitted: usize,
    /// Distinct jobs the robots finished.
    pub jobs_completed: usize,
    /// Jobs worked, counting a job assigned again after a requeue each
    /// time; beside it the coordinator's own counts.
    pub job_runs: u64,
    pub jobs_assigned: u64,
    pub jobs_requeued: u64,
    pub coordinator_rss_mib: f64,
    pub raw_zenoh_rtt_ms_p50: f64,
    /// The raw round trip during the measured window, beside dispatch.
    pub raw_zenoh_loaded_rtt_ms_p50: f64,
    pub raw_zenoh_loaded_rtt_ms_p99: f64,
    pub raw_zenoh_one_way_ms_p50: f64,
    /// dispatch p50 over the raw one-way time.
    pub dispatch_overhead_ratio: f64,
    /// The dashboard's event stream during the window: `fleet` events and
    /// bytes per second one browser receives.
    pub sse_events_per_s: f64,
    pub sse_kib_per_s: f64,
    /// `GET /api/robots` (every robot, as the fleet page loads it).
    pub http_robots_ms_p50: f64,
}

/// What the robot process reports when it ends (one JSON line).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct AgentLoadReport {
    pub state_sent: u64,
    /// How long the robots published, seconds.
    pub publish_s: f64,
    /// Assignment latencies, microseconds.
    pub dispatch_us: Vec<u64>,
    /// Distinct jobs the robots finished.
    pub jobs_done: u64,
    /// Runs of jobs, a job assigned again after a requeue counted each time.
    #[serde(default)]
    pub job_runs: u64,
}

pub(crate) fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

fn rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)).and_then(|kb| kb.parse::<f64>().ok()))
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// The benchmark's program: the shared sample.
pub fn bench_program() -> protocol::ShelfProgram {
    protocol::samples::cereal_boxes_program()
}

/// The coordinator of the benchmark in `data`, with every member enrolled
/// (bundles in `bundles`) when secured, and a viewer token for HTTP.
async fn start_coordinator(
    options: &FleetBenchOptions,
    data: &std::path::Path,
    bundles: &std::path::Path,
) -> Result<(coordinator::server::CoordinatorHandle, String), CoordinatorError> {
    let (link_security, listen) = match options.secure {
        true => (coordinator::config::LinkSecurity::Mtls, "tls/127.0.0.1:0"),
        false => (coordinator::config::LinkSecurity::None, "tcp/127.0.0.1:0"),
    };
    let config = CoordinatorConfig {
        data_dir: data.to_path_buf(),
        listen: vec![listen.into()],
        link_security,
        dispatch_period_ms: 20,
        max_robots: options.robots.max(CoordinatorConfig::default().max_robots),
        http: options.dashboard.then(|| "127.0.0.1:0".into()),
        layouts: (0..options.stores.max(1))
            .map(|s| protocol::StoreLayout::uniform(bench_store(s, options.stores), 40, bench_bays(options.stores), 1, protocol::ShelfGeometry::default()))
            .collect(),
        ..CoordinatorConfig::default()
    };
    let coordinator = coordinator::server::start_with_extra_rules(config, enrol::round_trip_rules()).await?;
    if options.secure {
        enrol::enroll_members(&coordinator, options.robots, options.stores, bundles).await?;
        // The link reopens with the new access control once enrolment settles.
        tokio::time::sleep(Duration::from_millis(1500)).await;
    }
    let request = Request::IssueToken { name: AccessName::new("bench-viewer").expect("valid name"), role: Role::Viewer };
    match coordinator.call(request).await? {
        protocol::messages::coordinator_to_client::Reply::TokenIssued(issued) => Ok((coordinator, issued.token)),
        other => Err(CoordinatorError::Config(format!("bench token refused: {other:?}"))),
    }
}

/// Runs the benchmark: coordinator here, robots in `agent_exe` (this
/// binary's `bench-agents`).
pub async fn run_bench(options: FleetBenchOptions, agent_exe: std::path::PathBuf) -> Result<FleetBenchReport, CoordinatorError> {
    let data = std::env::temp_dir().join(format!("shelf-bench-{}-{}", std::process::id(), now_ms()));
    let bundles = data.join("bench-credentials");
    let (coordinator, token) = start_coordinator(&options, &data, &bundles).await?;
    let http = coordinator.http_addr;
    let op = fleet_link::open_client(&coordinator.endpoints, coordinator.admin_credentials.as_ref()).await?;
    let program = bench_program();
    fleet_link::request::<ProgramRef>(&op, &Request::UploadProgram(program.clone()), Duration::from_secs(5)).await?;
    let connecting = std::time::Instant::now();
    let child = measure::spawn_load(&agent_exe, &coordinator.endpoints[0], &options, options.secure.then_some(bundles.as_path()))?;
    measure::wait_online(&op, options.robots).await?;
    let connect_s = connecting.elapsed().as_secs_f64();
    let rtts = measure::raw_round_trips(&op, 500).await?;
    // The measured window: state flowing, jobs submitted at a steady rate,
    // one dashboard following the event stream.
    let window = Duration::from_secs_f64(options.seconds);
    let sse = http.map(|http| tokio::spawn(measure::follow_events(http, token.clone(), window)));
    let under_load = tokio::spawn(measure::raw_round_trips_during(op.clone(), window));
    let submitted = measure::submit_steadily(&op, &program, options.jobs_per_s, options.stores, window).await?;
    let (sse_events, sse_bytes) = match sse {
        Some(task) => task.await.unwrap_or((0, 0)),
        None => (0, 0),
    };
    let loaded_rtts = under_load.await.map_err(|e| CoordinatorError::Config(e.to_string()))??;
    let robots_ms = match http {
        Some(http) => measure::time_gets(http, &token, "/api/robots", 20).await?,
        None => Vec::new(),
    };
    // Let assigned jobs finish, then stop the robots.
    tokio::time::sleep(Duration::from_millis(500)).await;
    op.put(STOP, vec![1]).await?;
    let load = measure::load_report(child).await?;
    // States still in flight when the robots stopped.
    tokio::time::sleep(Duration::from_millis(500)).await;
    // Only the bench robots publish state: every message counts.
    let received = Metrics::get(&coordinator.metrics.state_messages);
    let (jobs_assigned, jobs_requeued) = (Metrics::get(&coordinator.metrics.jobs_assigned), Metrics::get(&coordinator.metrics.jobs_requeued));
    let rss = rss_mib();
    let mut dispatch: Vec<f64> = load.dispatch_us.iter().map(|&us| us as f64 / 1000.0).collect();
    dispatch.sort_by(f64::total_cmp);
    let _ = op.close().await;
    coordinator.shutdown().await?;
    let _ = std::fs::remove_dir_all(&data);
    let rtt = percentile(&rtts, 0.5);
    let p50 = percentile(&dispatch, 0.5);
    Ok(FleetBenchReport {
        link: if options.secure { "mtls+acl" } else { "plain" },
        robots: options.robots,
        sessions: if options.secure { options.robots } else { options.sessions },
        connect_s: (connect_s * 100.0).round() / 100.0,
        rate_hz: options.rate_hz,
        seconds: options.seconds,
        state_msgs_per_s: received as f64 / load.publish_s.max(1e-9),
        state_sent: load.state_sent,
        state_received: received,
        dropped: load.state_sent.saturating_sub(received),
        dispatch_ms_p50: p50,
        dispatch_ms_p99: percentile(&dispatch, 0.99),
        dispatches: dispatch.len(),
        jobs_submitted: submitted,
        jobs_completed: load.jobs_done as usize,
        job_runs: load.job_runs,
        jobs_assigned,
        jobs_requeued,
        coordinator_rss_mib: (rss * 10.0).round() / 10.0,
        raw_zenoh_rtt_ms_p50: rtt,
        raw_zenoh_loaded_rtt_ms_p50: percentile(&loaded_rtts, 0.5),
        raw_zenoh_loaded_rtt_ms_p99: percentile(&loaded_rtts, 0.99),
        raw_zenoh_one_way_ms_p50: rtt / 2.0,
        dispatch_overhead_ratio: p50 / (rtt / 2.0),
        sse_events_per_s: sse_events as f64 / options.seconds,
        sse_kib_per_s: sse_bytes as f64 / 1024.0 / options.seconds,
        http_robots_ms_p50: percentile(&robots_ms, 0.5),
    })
}
