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

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::keys::{Channel, RobotKey};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_robot::Command;
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport, RobotMessage};
use protocol::*;
use serde::{Deserialize, Serialize};

use crate::config::CoordinatorConfig;
use crate::error::CoordinatorError;
use crate::fleet::Metrics;

const PING: &str = "shelf/bench/ping";
const PONG: &str = "shelf/bench/pong";
const STOP: &str = "shelf/bench/stop";
const BENCH_STORE: &str = "bench-store";

#[derive(Debug, Clone)]
pub struct FleetBenchOptions {
    pub robots: usize,
    pub rate_hz: f64,
    pub seconds: f64,
    /// Jobs submitted per second during the run.
    pub jobs_per_s: f64,
    /// Zenoh sessions the robots share in the child process.
    pub sessions: usize,
    /// Serve HTTP and follow the event stream as one dashboard would.
    pub dashboard: bool,
}

/// The benchmark's result line.
#[derive(Debug, Clone, Serialize)]
pub struct FleetBenchReport {
    pub robots: usize,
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
    pub jobs_completed: usize,
    pub coordinator_rss_mib: f64,
    pub raw_zenoh_rtt_ms_p50: f64,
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
    pub jobs_done: u64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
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

/// The program the benchmark's jobs run: cereal boxes in a spaced row.
/// The benchmark's robots are load generators that report items without
/// moving an arm, so its one action is a bare pick at the station and a
/// release at the slot (no demonstrated offsets); the coordinator stores
/// and dispatches it like any program.
pub fn bench_program() -> protocol::ShelfProgram {
    use protocol::*;
    let step = |landmark, gripper| ActionStep { landmark, pose: nalgebra::Isometry3::identity(), gripper };
    ShelfProgram {
        id: ProgramId::new("cereal-boxes").expect("a valid id"),
        version: 1,
        product: Product::new("cereal box", Shape::Box, 0.19, 0.07, 0.28).expect("a valid product"),
        goal: Arrangement { rows: Rows::Count(1), columns: 3, column_gap: Gap(0.01), label: LabelOrientation::Front, ..Arrangement::default() },
        actions: vec![Action {
            name: "place from the front".into(),
            primitives: vec![Primitive::Pick, Primitive::PlaceFront],
            steps: vec![step(Landmark::PickStation, GripperState::Closed), step(Landmark::Shelf, GripperState::Open)],
        }],
        provenance: Provenance { robot: RobotId::new("bench").expect("a valid id"), store: StoreId::new(BENCH_STORE).expect("a valid id"), taught_at_ms: 0, parent_version: None },
    }
}

/// Runs the benchmark: coordinator here, robots in `agent_command` (this
/// binary's `bench-agents`).
pub async fn run_bench(options: FleetBenchOptions, agent_exe: std::path::PathBuf) -> Result<FleetBenchReport, CoordinatorError> {
    let data = std::env::temp_dir().join(format!("shelf-bench-{}-{}", std::process::id(), now_ms()));
    let config = CoordinatorConfig {
        data_dir: data.clone(),
        listen: vec!["tcp/127.0.0.1:0".into()],
        dispatch_period_ms: 20,
        http: options.dashboard.then(|| "127.0.0.1:0".into()),
        ..CoordinatorConfig::default()
    };
    let coordinator = crate::server::start(config).await?;
    let http = coordinator.http_addr;
    let endpoint = coordinator.endpoints[0].clone();
    let op = fleet_link::open_client(&coordinator.endpoints).await?;
    let program = bench_program();
    fleet_link::request::<protocol::ProgramRef>(&op, &Request::UploadProgram(program.clone()), Duration::from_secs(5)).await?;

    let child = tokio::process::Command::new(agent_exe)
        .args([
            "bench-agents",
            "--connect",
            &endpoint,
            "--robots",
            &options.robots.to_string(),
            "--rate",
            &options.rate_hz.to_string(),
            "--seconds",
            &options.seconds.to_string(),
            "--sessions",
            &options.sessions.to_string(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .kill_on_drop(true)
        .spawn()
        .map_err(|e| CoordinatorError::Config(format!("cannot start the robot process: {e}")))?;

    // Wait until every robot is online and has reported.
    let started_wait = Instant::now();
    loop {
        if let Ok(r) = fleet_link::request::<Vec<protocol::RobotState>>(&op, &Request::ListRobots, Duration::from_secs(5)).await {
            if r.iter().filter(|s| s.status == RobotStatus::Idle).count() >= options.robots {
                break;
            }
        }
        if started_wait.elapsed() > Duration::from_secs(60) {
            return Err(CoordinatorError::Config("robots did not come online within 60 s".into()));
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }

    // Raw Zenoh round trip to the robot process and back.
    let pongs = op.declare_subscriber(PONG).await?;
    let mut rtts = Vec::new();
    for i in 0..500u32 {
        let t = Instant::now();
        op.put(PING, i.to_le_bytes().to_vec()).await?;
        if tokio::time::timeout(Duration::from_secs(2), pongs.recv_async()).await.is_ok() {
            rtts.push(t.elapsed().as_secs_f64() * 1000.0);
        }
    }
    rtts.sort_by(f64::total_cmp);

    // The measured window: state flowing, jobs submitted at a steady rate,
    // one dashboard following the event stream.
    let window = Duration::from_secs_f64(options.seconds);
    let sse = http.map(|http| tokio::spawn(follow_events(http, window)));
    let t0 = Instant::now();
    let mut submitted = 0usize;
    let mut aisle = 0u16;
    while t0.elapsed() < window {
        let due = (t0.elapsed().as_secs_f64() * options.jobs_per_s) as usize;
        while submitted < due {
            aisle = aisle.wrapping_add(1);
            let spec = JobSpec {
                store: StoreId::new(BENCH_STORE).expect("valid id"),
                shelf: ShelfLocation { aisle, bay: (submitted / 65535) as u16, board: 1, geometry: ShelfGeometry::default() },
                program: program.id.clone(),
                program_version: None,
                quantity: Quantity::Fill,
                priority: 1,
                not_before_ms: None,
                deadline_ms: None,
            };
            fleet_link::request::<protocol::JobId>(&op, &Request::SubmitJob(spec), Duration::from_secs(5)).await?;
            submitted += 1;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let (sse_events, sse_bytes) = match sse {
        Some(task) => task.await.unwrap_or((0, 0)),
        None => (0, 0),
    };
    let mut robots_ms = Vec::new();
    if let Some(http) = http {
        for _ in 0..20 {
            let t = Instant::now();
            http_get(http, "/api/robots").await?;
            robots_ms.push(t.elapsed().as_secs_f64() * 1000.0);
        }
    }
    robots_ms.sort_by(f64::total_cmp);
    // Let assigned jobs finish, then stop the robots.
    tokio::time::sleep(Duration::from_millis(500)).await;
    op.put(STOP, vec![1]).await?;
    let output = tokio::time::timeout(Duration::from_secs(60), child.wait_with_output())
        .await
        .map_err(|_| CoordinatorError::Config("robot process did not finish".into()))?
        .map_err(|e| CoordinatorError::Config(e.to_string()))?;
    // States still in flight when the robots stopped.
    tokio::time::sleep(Duration::from_millis(500)).await;
    // Only the bench robots publish state: every message counts.
    let received = Metrics::get(&coordinator.metrics.state_messages);
    let rss = rss_mib();
    let text = String::from_utf8_lossy(&output.stdout);
    let load: AgentLoadReport = serde_json::from_str(text.lines().last().unwrap_or("{}"))
        .map_err(|e| CoordinatorError::Config(format!("robot process output: {e}: {text}")))?;
    let completed = load.jobs_done as usize;
    let mut dispatch: Vec<f64> = load.dispatch_us.iter().map(|&us| us as f64 / 1000.0).collect();
    dispatch.sort_by(f64::total_cmp);
    let _ = op.close().await;
    coordinator.shutdown().await?;
    let _ = std::fs::remove_dir_all(&data);
    let rtt = percentile(&rtts, 0.5);
    let p50 = percentile(&dispatch, 0.5);
    Ok(FleetBenchReport {
        robots: options.robots,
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
        jobs_completed: completed,
        coordinator_rss_mib: (rss * 10.0).round() / 10.0,
        raw_zenoh_rtt_ms_p50: rtt,
        raw_zenoh_one_way_ms_p50: rtt / 2.0,
        dispatch_overhead_ratio: p50 / (rtt / 2.0),
        sse_events_per_s: sse_events as f64 / options.seconds,
        sse_kib_per_s: sse_bytes as f64 / 1024.0 / options.seconds,
        http_robots_ms_p50: percentile(&robots_ms, 0.5),
    })
}

/// Reads the event stream for `window` as a browser would; returns the
/// `fleet` events and bytes received.
async fn follow_events(http: std::net::SocketAddr, window: Duration) -> (u64, u64) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let Ok(mut stream) = tokio::net::TcpStream::connect(http).await else { return (0, 0) };
    let request = format!("GET /api/events HTTP/1.1\r\nHost: {http}\r\nAccept: text/event-stream\r\n\r\n");
    if stream.write_all(request.as_bytes()).await.is_err() {
        return (0, 0);
    }
    let (mut events, mut bytes) = (0u64, 0u64);
    let mut buf = vec![0u8; 1 << 16];
    let deadline = tokio::time::Instant::now() + window;
    while let Ok(Ok(n)) = tokio::time::timeout_at(deadline, stream.read(&mut buf)).await {
        if n == 0 {
            break;
        }
        bytes += n as u64;
        events += buf[..n].windows(12).filter(|w| w == b"event: fleet").count() as u64;
    }
    (events, bytes)
}

/// One HTTP/1.1 GET with `Connection: close`; the body length.
async fn http_get(http: std::net::SocketAddr, path: &str) -> Result<usize, CoordinatorError> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let io = |e: std::io::Error| CoordinatorError::Config(format!("http {path}: {e}"));
    let mut stream = tokio::net::TcpStream::connect(http).await.map_err(io)?;
    stream.write_all(format!("GET {path} HTTP/1.1\r\nHost: {http}\r\nConnection: close\r\n\r\n").as_bytes()).await.map_err(io)?;
    let mut body = Vec::new();
    stream.read_to_end(&mut body).await.map_err(io)?;
    if !body.starts_with(b"HTTP/1.1 200") {
        return Err(CoordinatorError::Config(format!("http {path}: {}", String::from_utf8_lossy(&body[..body.len().min(80)]))));
    }
    Ok(body.len())
}

struct BenchRobot {
    id: RobotId,
    state: zenoh::pubsub::Publisher<'static>,
    event_key: String,
    seq: u64,
    busy: Option<(JobId, u32)>,
}

/// The robot process of the benchmark: `robots` lightweight robots over
/// `sessions` Zenoh sessions, state at `rate_hz` until the benchmark says
/// stop (or `seconds` × 3 + 120 s at the most).
pub async fn run_agents(endpoints: Vec<String>, robots: usize, rate_hz: f64, seconds: f64, sessions: usize) -> Result<AgentLoadReport, CoordinatorError> {
    let store = StoreId::new(BENCH_STORE).expect("valid id");
    let mut opened = Vec::new();
    for _ in 0..sessions.max(1) {
        opened.push(fleet_link::open_client(&endpoints).await?);
    }
    // Echo for the raw round trip.
    let echo_session = opened[0].clone();
    let _echo = opened[0]
        .declare_subscriber(PING)
        .callback(move |sample| {
            let s = echo_session.clone();
            let payload = sample.payload().to_bytes().into_owned();
            tokio::spawn(async move {
                let _ = s.put(PONG, payload).await;
            });
        })
        .await?;
    let stop = opened[0].declare_subscriber(STOP).await?;
    let (assign_tx, mut assign_rx) = tokio::sync::mpsc::unbounded_channel::<(usize, u64, JobId, u32)>();
    let mut fleet: Vec<BenchRobot> = Vec::with_capacity(robots);
    let mut tokens = Vec::with_capacity(robots);
    let mut subscribers = Vec::with_capacity(robots);
    for i in 0..robots {
        let session = &opened[i % opened.len()];
        let id = RobotId::new(format!("bench-{i:05}")).expect("valid id");
        let key = |c| RobotKey::new(&store, &id, c).to_string();
        tokens.push(session.liveliness().declare_token(key(Channel::Alive)).await?);
        let tx = assign_tx.clone();
        subscribers.push(
            session
                .declare_subscriber(key(Channel::Command))
                .callback(move |sample| {
                    let received = now_us();
                    if let Ok(Command::Assign { job, attempt, assigned_at_us }) = wire::decode_valid::<Command>(&sample.payload().to_bytes()) {
                        let _ = tx.send((i, received.saturating_sub(assigned_at_us), job.id, attempt));
                    }
                })
                .await?,
        );
        let state = session.declare_publisher(key(Channel::State)).await?;
        let event_key = key(Channel::Event);
        fleet.push(BenchRobot { id, state, event_key, seq: 0, busy: None });
    }
    let latencies = Arc::new(Mutex::new(Vec::new()));
    let done = Arc::new(AtomicU64::new(0));
    let (finished_tx, mut finished_rx) = tokio::sync::mpsc::unbounded_channel::<usize>();
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let start = Instant::now();
    let mut sent = 0u64;
    let mut in_flight: HashMap<usize, tokio::task::JoinHandle<()>> = HashMap::new();
    let limit = Duration::from_secs_f64(seconds * 3.0 + 120.0);
    while start.elapsed() < limit {
        tokio::select! {
            _ = stop.recv_async() => break,
            _ = ticker.tick() => {
                for robot in fleet.iter_mut() {
                    robot.seq += 1;
                    let state = RobotState {
                        robot: robot.id.clone(),
                        store: store.clone(),
                        status: if robot.busy.is_some() { RobotStatus::Working } else { RobotStatus::Idle },
                        battery: 0.9,
                        current_job: robot.busy.clone(),
                        progress: Progress::default(),
                        seq: robot.seq,
                        at_ms: now_ms(),
                        aisle: 1,
                        capabilities: Capabilities::fetch(),
                    };
                    if robot.state.put(wire::encode(&RobotMessage::State(state))).await.is_ok() {
                        sent += 1;
                    }
                }
            }
            Some((i, latency, job, attempt)) = assign_rx.recv() => {
                latencies.lock().unwrap_or_else(|p| p.into_inner()).push(latency);
                let robot = &mut fleet[i];
                robot.busy = Some((job.clone(), attempt));
                let session = opened[i % opened.len()].clone();
                let (key, id, done, finished) = (robot.event_key.clone(), robot.id.clone(), done.clone(), finished_tx.clone());
                in_flight.insert(i, tokio::spawn(async move {
                    for (seq, event) in [(1, JobEvent::Started { total: 3 }), (2, JobEvent::Completed { placed: 3 })] {
                        let report = RobotMessage::Job(JobReport { robot: id.clone(), job: job.clone(), attempt, seq, event });
                        if let Ok(replies) = session.get(&key).payload(wire::encode(&report)).timeout(Duration::from_secs(5)).await {
                            let _ = replies.recv_async().await;
                        }
                    }
                    done.fetch_add(1, Ordering::Relaxed);
                    let _ = finished.send(i);
                }));
            }
            Some(i) = finished_rx.recv() => {
                fleet[i].busy = None;
                in_flight.remove(&i);
            }
        }
    }
    let publish_s = start.elapsed().as_secs_f64();
    for (_, task) in in_flight {
        let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
    }
    drop(subscribers);
    drop(tokens);
    for s in opened {
        let _ = s.close().await;
    }
    let dispatch_us = std::mem::take(&mut *latencies.lock().unwrap_or_else(|p| p.into_inner()));
    Ok(AgentLoadReport { state_sent: sent, publish_s, dispatch_us, jobs_done: done.load(Ordering::Relaxed) })
}
