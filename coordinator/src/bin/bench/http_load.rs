//! `coordinator bench-http`: `GET /api/jobs` at a fixed rate against a
//! coordinator holding many jobs, from a second process on loopback.
//!
//! The coordinator runs in this process on a store seeded with `--jobs`
//! finished jobs (kept in `--data` for the next run). The load comes from a
//! child process (`coordinator bench-http-load`) in open loop: request k
//! is due at t0 + k/rate on one of many keep-alive connections, and its
//! latency counts from when it was due, so a slow server cannot hide its
//! queue (no coordinated omission). Served requests (200) and shed ones
//! (503) are counted apart; this process samples its own RSS meanwhile.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use protocol::*;
use serde::{Deserialize, Serialize};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use coordinator::config::{CoordinatorConfig, LinkSecurity};
use coordinator::error::CoordinatorError;

#[derive(Debug, Clone)]
pub struct HttpBenchOptions {
    pub jobs: usize,
    /// Shelf locations the jobs are spread over.
    pub shelves: usize,
    pub rate: f64,
    pub seconds: f64,
    pub connections: usize,
    /// The path and query requested.
    pub path: String,
    /// A data folder to seed (or reuse); a temporary one if `None`.
    pub data: Option<PathBuf>,
    /// Robots reporting state at `robot_rate` Hz meanwhile, from
    /// bench-fleet's robot process.
    pub robots: usize,
    pub robot_rate: f64,
}

/// What the load process measured.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct LoadReport {
    pub sent: u64,
    pub served: u64,
    pub shed: u64,
    pub other: u64,
    pub errors: u64,
    pub served_ms_p50: f64,
    pub served_ms_p99: f64,
    pub served_ms_max: f64,
    pub achieved_rate: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct HttpBenchReport {
    pub jobs_in_store: usize,
    /// Shelf locations the coordinator holds records of.
    pub shelves_in_store: usize,
    pub path: String,
    pub rate: f64,
    pub seconds: f64,
    pub connections: usize,
    #[serde(flatten)]
    pub load: LoadReport,
    pub coordinator_rss_mib_start: f64,
    pub coordinator_rss_mib_max: f64,
    pub seed_seconds: f64,
    pub robots: usize,
    pub robot_rate_hz: f64,
    /// Robot states sent, and received by the coordinator.
    pub robot_states_sent: u64,
    pub robot_states_received: u64,
}

/// Job `n` of a store with `shelves` locations: 4 boards a bay, 10 bays an
/// aisle, jobs going round the locations.
fn finished_job(n: usize, shelves: usize) -> JobRecord {
    let s = n % shelves.max(1);
    let job = RestockJob {
        id: JobId::new(format!("job-{n:07}")).expect("a valid id"),
        store: StoreId::new(super::BENCH_STORE).expect("a valid id"),
        shelf: ShelfLocation { aisle: (s / 40 + 1) as u16, bay: (s / 4 % 10 + 1) as u16, board: (s % 4 + 1) as u8, geometry: ShelfGeometry::default() },
        program: ProgramRef { id: ProgramId::new("cereal-boxes").expect("a valid id"), version: 1 },
        quantity: Quantity::Fill,
        priority: 5,
        created_ms: 1_000 + n as u64,
        not_before_ms: None,
        deadline_ms: None,
    };
    let mut record = JobRecord::queued(job, 1_000 + n as u64);
    let robot = RobotId::new(format!("fetch-{}", n % 50)).expect("a valid id");
    for state in [
        JobState::Assigned { robot: robot.clone(), attempt: 1 },
        JobState::Running { robot: robot.clone(), attempt: 1 },
        JobState::Completed { robot, attempt: 1 },
    ] {
        record.history.push(JobTransition { at_ms: 2_000 + n as u64, state: state.clone() });
        record.state = state;
    }
    record.attempt = 1;
    record.progress = Progress { placed: 3, total: 3 };
    record
}

/// Puts the jobs' program and finished jobs into the store in `dir` until
/// it holds `count` (the coordinator makes the shelf records from them
/// when it loads the store).
fn seed(dir: &std::path::Path, count: usize, shelves: usize) -> Result<(), CoordinatorError> {
    use skill_store::Storage;
    let store = skill_store::SledStorage::open(dir)?;
    let program = super::bench_program();
    if store.program(&program.id, program.version)?.is_none() {
        store.put_program(&program)?;
    }
    let have = store.job_count();
    for n in have..count {
        store.put_job(&finished_job(n, shelves))?;
    }
    Ok(())
}

pub async fn run_http_bench(options: HttpBenchOptions, exe: PathBuf) -> Result<HttpBenchReport, CoordinatorError> {
    let temp = tempfile_dir()?;
    let data = options.data.clone().unwrap_or_else(|| temp.join("data"));
    let seeding = Instant::now();
    let (dir, count, shelves) = (data.clone(), options.jobs, options.shelves);
    tokio::task::spawn_blocking(move || seed(&dir, count, shelves)).await.map_err(|e| CoordinatorError::Config(e.to_string()))??;
    let seed_seconds = seeding.elapsed().as_secs_f64();
    let config = CoordinatorConfig {
        data_dir: data,
        listen: vec!["tcp/127.0.0.1:0".into()],
        link_security: LinkSecurity::None,
        http: Some("127.0.0.1:0".into()),
        max_robots: options.robots.max(CoordinatorConfig::default().max_robots),
        ..CoordinatorConfig::default()
    };
    let coordinator = coordinator::server::start(config).await?;
    let robots = match options.robots {
        0 => None,
        n => Some(ReportingRobots::start(&coordinator, &exe, n, options.robot_rate).await?),
    };
    let listing = messages::client_to_coordinator::Request::ListShelves(ShelfQuery { limit: 1, ..Default::default() });
    let shelves_in_store = match coordinator.call(listing).await? {
        messages::coordinator_to_client::Reply::Shelves(page) => page.total as usize,
        _ => 0,
    };
    let token = coordinator.security.tokens.issue(AccessName::new("bench-http").expect("a valid name"), Role::Viewer, now_ms())?.token;
    let addr = coordinator.http_addr.ok_or_else(|| CoordinatorError::Config("no HTTP address".into()))?;
    let rss_start = super::rss_mib();
    let child = tokio::process::Command::new(exe)
        .args(["bench-http-load", "--addr", &addr.to_string(), "--token", &token, "--path", &options.path])
        .args(["--rate", &options.rate.to_string(), "--seconds", &options.seconds.to_string(), "--connections", &options.connections.to_string()])
        .stdout(std::process::Stdio::piped())
        .kill_on_drop(true)
        .spawn()
        .map_err(|e| CoordinatorError::Config(format!("starting the load process: {e}")))?;
    let output = child.wait_with_output();
    tokio::pin!(output);
    let mut rss_max = rss_start;
    let output = loop {
        tokio::select! {
            out = &mut output => break out.map_err(|e| CoordinatorError::Config(e.to_string()))?,
            _ = tokio::time::sleep(Duration::from_millis(100)) => rss_max = rss_max.max(super::rss_mib()),
        }
    };
    let text = String::from_utf8_lossy(&output.stdout);
    let load: LoadReport =
        serde_json::from_str(text.lines().last().unwrap_or_default()).map_err(|e| CoordinatorError::Config(format!("load report: {e}: {text}")))?;
    let (robot_states_sent, robot_states_received) = match robots {
        Some(r) => r.stop(&coordinator).await?,
        None => (0, 0),
    };
    coordinator.shutdown().await?;
    let _ = std::fs::remove_dir_all(&temp);
    Ok(HttpBenchReport {
        jobs_in_store: options.jobs,
        shelves_in_store,
        path: options.path,
        rate: options.rate,
        seconds: options.seconds,
        connections: options.connections,
        load,
        coordinator_rss_mib_start: rss_start,
        coordinator_rss_mib_max: rss_max,
        seed_seconds,
        robots: options.robots,
        robot_rate_hz: options.robot_rate,
        robot_states_sent,
        robot_states_received,
    })
}

/// bench-fleet's robot process, reporting state while the HTTP load runs.
struct ReportingRobots {
    op: zenoh::Session,
    child: tokio::process::Child,
}

impl ReportingRobots {
    async fn start(coordinator: &coordinator::CoordinatorHandle, exe: &std::path::Path, robots: usize, rate_hz: f64) -> Result<Self, CoordinatorError> {
        let op = fleet_link::open_client(&coordinator.endpoints, None).await?;
        let options = super::FleetBenchOptions {
            robots,
            rate_hz,
            seconds: 600.0,
            jobs_per_s: 0.0,
            sessions: robots.div_ceil(250),
            stores: 1,
            dashboard: false,
            secure: false,
        };
        let child = super::measure::spawn_load(exe, &coordinator.endpoints[0], &options, None)?;
        super::measure::wait_online(&op, robots).await?;
        Ok(ReportingRobots { op, child })
    }

    /// Stops the robots: (states they sent, states the coordinator got).
    async fn stop(self, coordinator: &coordinator::CoordinatorHandle) -> Result<(u64, u64), CoordinatorError> {
        self.op.put(super::STOP, vec![1]).await?;
        let load = super::measure::load_report(self.child).await?;
        tokio::time::sleep(Duration::from_millis(500)).await;
        // Only these robots publish state: every message counts.
        let received = coordinator::fleet::Metrics::get(&coordinator.metrics.state_messages);
        let _ = self.op.close().await;
        Ok((load.state_sent, received))
    }
}

fn tempfile_dir() -> Result<PathBuf, CoordinatorError> {
    let dir = std::env::temp_dir().join(format!("shelf-bench-http-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| CoordinatorError::Config(e.to_string()))?;
    Ok(dir)
}

/// One response: its status, after reading the whole body.
async fn exchange(stream: &mut tokio::net::TcpStream, request: &[u8], buf: &mut Vec<u8>) -> std::io::Result<u16> {
    stream.write_all(request).await?;
    buf.clear();
    let mut chunk = [0u8; 16384];
    let (head_end, status, length) = loop {
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&buf[..end]).to_ascii_lowercase();
            let status = head.split_whitespace().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
            let length = head.lines().find_map(|l| l.strip_prefix("content-length:")).and_then(|v| v.trim().parse::<usize>().ok()).unwrap_or(0);
            break (end + 4, status, length);
        }
    };
    while buf.len() < head_end + length {
        let n = stream.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
    Ok(status)
}

/// The load process: `connections` keep-alive connections share the
/// schedule round robin.
pub async fn run_load(addr: String, token: String, path: String, rate: f64, seconds: f64, connections: usize) -> Result<LoadReport, CoordinatorError> {
    let total = (rate * seconds).round() as u64;
    let request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {token}\r\n\r\n").into_bytes();
    let t0 = tokio::time::Instant::now() + Duration::from_millis(200);
    let mut tasks = Vec::new();
    for c in 0..connections as u64 {
        let (addr, request) = (addr.clone(), request.clone());
        tasks.push(tokio::spawn(async move {
            let mut out = (Vec::new(), 0u64, 0u64, 0u64, 0u64); // served latencies, shed, other, errors, sent
            let mut stream = None;
            let mut buf = Vec::new();
            for k in (c..total).step_by(connections) {
                let due = t0 + Duration::from_secs_f64(k as f64 / rate);
                tokio::time::sleep_until(due).await;
                out.4 += 1;
                if stream.is_none() {
                    stream = tokio::net::TcpStream::connect(&addr).await.ok();
                }
                let Some(s) = stream.as_mut() else {
                    out.3 += 1;
                    continue;
                };
                match exchange(s, &request, &mut buf).await {
                    Ok(200) => out.0.push(due.elapsed().as_secs_f64() * 1000.0),
                    Ok(503) => out.1 += 1,
                    Ok(_) => out.2 += 1,
                    Err(_) => {
                        out.3 += 1;
                        stream = None;
                    }
                }
            }
            out
        }));
    }
    let mut report = LoadReport::default();
    let mut served = Vec::new();
    for task in tasks {
        let (lat, shed, other, errors, sent) = task.await.map_err(|e| CoordinatorError::Config(e.to_string()))?;
        served.extend(lat);
        report.shed += shed;
        report.other += other;
        report.errors += errors;
        report.sent += sent;
    }
    let elapsed = t0.elapsed().as_secs_f64();
    served.sort_by(f64::total_cmp);
    report.served = served.len() as u64;
    report.served_ms_p50 = super::percentile(&served, 0.5);
    report.served_ms_p99 = super::percentile(&served, 0.99);
    report.served_ms_max = served.last().copied().unwrap_or(f64::NAN);
    report.achieved_rate = report.sent as f64 / elapsed.max(1e-9);
    Ok(report)
}
