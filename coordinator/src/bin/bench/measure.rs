//! The benchmark's measurements from the coordinator's side: the robot
//! process started and awaited, the raw Zenoh round trip, jobs submitted at
//! a steady rate, the event stream and timed HTTP requests.

use std::time::{Duration, Instant};

use protocol::messages::client_to_coordinator::Request;
use protocol::*;

use super::{AgentLoadReport, FleetBenchOptions, PING, PONG};
use coordinator::error::CoordinatorError;

/// Starts the robot process (`bench-agents`) against `endpoint`.
/// With `credentials` (the enrolled bundles) each robot connects as itself.
pub(super) fn spawn_load(
    agent_exe: &std::path::Path,
    endpoint: &str,
    options: &FleetBenchOptions,
    credentials: Option<&std::path::Path>,
) -> Result<tokio::process::Child, CoordinatorError> {
    let mut command = tokio::process::Command::new(agent_exe);
    command.args(["bench-agents", "--connect", endpoint]);
    if let Some(dir) = credentials {
        command.arg("--credentials").arg(dir);
    }
    command
        .args(["--robots", &options.robots.to_string(), "--rate", &options.rate_hz.to_string()])
        .args(["--seconds", &options.seconds.to_string(), "--sessions", &options.sessions.to_string()])
        .args(["--stores", &options.stores.to_string()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .kill_on_drop(true)
        .spawn()
        .map_err(|e| CoordinatorError::Config(format!("cannot start the robot process: {e}")))
}

/// Waits until `robots` robots are online and have reported.
pub(super) async fn wait_online(op: &zenoh::Session, robots: usize) -> Result<(), CoordinatorError> {
    let started = Instant::now();
    loop {
        if let Ok(r) = fleet_link::request::<Vec<RobotState>>(op, &Request::ListRobots, Duration::from_secs(5)).await {
            if r.iter().filter(|s| s.status == RobotStatus::Idle).count() >= robots {
                return Ok(());
            }
        }
        if started.elapsed() > Duration::from_secs(60) {
            return Err(CoordinatorError::Config("robots did not come online within 60 s".into()));
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Raw Zenoh round trips every 20 ms during `window`, under the fleet's
/// load (the same run, the same processes), milliseconds, sorted.
pub(super) async fn raw_round_trips_during(op: zenoh::Session, window: Duration) -> Result<Vec<f64>, CoordinatorError> {
    let pongs = op.declare_subscriber(PONG).await?;
    let mut rtts = Vec::new();
    let end = Instant::now() + window;
    let mut i = 1_000_000u32;
    while Instant::now() < end {
        let t = Instant::now();
        op.put(PING, i.to_le_bytes().to_vec()).await?;
        if tokio::time::timeout(Duration::from_secs(2), pongs.recv_async()).await.is_ok() {
            rtts.push(t.elapsed().as_secs_f64() * 1000.0);
        }
        i += 1;
        tokio::time::sleep(Duration::from_millis(20).saturating_sub(t.elapsed())).await;
    }
    rtts.sort_by(f64::total_cmp);
    Ok(rtts)
}

/// Raw Zenoh put → subscriber → put round trips to the robot process and
/// back, milliseconds, sorted.
pub(super) async fn raw_round_trips(op: &zenoh::Session, count: u32) -> Result<Vec<f64>, CoordinatorError> {
    let pongs = op.declare_subscriber(PONG).await?;
    let mut rtts = Vec::new();
    for i in 0..count {
        let t = Instant::now();
        op.put(PING, i.to_le_bytes().to_vec()).await?;
        if tokio::time::timeout(Duration::from_secs(2), pongs.recv_async()).await.is_ok() {
            rtts.push(t.elapsed().as_secs_f64() * 1000.0);
        }
    }
    rtts.sort_by(f64::total_cmp);
    Ok(rtts)
}

/// Submits jobs of `program` at `jobs_per_s` for `window`, each at a shelf
/// of its own in a store of 40 aisles (so drives stay within a charge and
/// one aisle is rarely asked for twice at once); returns how many.
pub(super) async fn submit_steadily(
    op: &zenoh::Session,
    program: &ShelfProgram,
    jobs_per_s: f64,
    stores: usize,
    window: Duration,
) -> Result<usize, CoordinatorError> {
    let t0 = Instant::now();
    let mut submitted = 0usize;
    while t0.elapsed() < window {
        let due = (t0.elapsed().as_secs_f64() * jobs_per_s) as usize;
        while submitted < due {
            // The job's place within its store (job `i` goes to store `i % stores`).
            let k = submitted / stores.max(1);
            let (aisle, bay) = ((k % 40 + 1) as u16, (k / 40 % usize::from(super::bench_bays(stores)) + 1) as u16);
            let mut spec = protocol::samples::fill_spec(super::bench_store(submitted, stores).as_str(), program, aisle);
            spec.shelf.bay = bay;
            fleet_link::request::<JobId>(op, &Request::SubmitJob(spec), Duration::from_secs(5)).await?;
            submitted += 1;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    Ok(submitted)
}

/// The robot process's report, its last line of output.
pub(super) async fn load_report(child: tokio::process::Child) -> Result<AgentLoadReport, CoordinatorError> {
    let output = tokio::time::timeout(Duration::from_secs(60), child.wait_with_output())
        .await
        .map_err(|_| CoordinatorError::Config("robot process did not finish".into()))?
        .map_err(|e| CoordinatorError::Config(e.to_string()))?;
    let text = String::from_utf8_lossy(&output.stdout);
    serde_json::from_str(text.lines().last().unwrap_or("{}")).map_err(|e| CoordinatorError::Config(format!("robot process output: {e}: {text}")))
}

/// `count` timed GETs of `path`, milliseconds, sorted.
pub(super) async fn time_gets(http: std::net::SocketAddr, token: &str, path: &str, count: usize) -> Result<Vec<f64>, CoordinatorError> {
    let mut ms = Vec::with_capacity(count);
    for _ in 0..count {
        let t = Instant::now();
        http_get(http, token, path).await?;
        ms.push(t.elapsed().as_secs_f64() * 1000.0);
    }
    ms.sort_by(f64::total_cmp);
    Ok(ms)
}

/// Reads the event stream for `window` as a browser would; returns the
/// `fleet` events and bytes received.
pub(super) async fn follow_events(http: std::net::SocketAddr, token: String, window: Duration) -> (u64, u64) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let Ok(mut stream) = tokio::net::TcpStream::connect(http).await else { return (0, 0) };
    let request = format!("GET /api/events HTTP/1.1\r\nHost: {http}\r\nAuthorization: Bearer {token}\r\nAccept: text/event-stream\r\n\r\n");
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
async fn http_get(http: std::net::SocketAddr, token: &str, path: &str) -> Result<usize, CoordinatorError> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let io = |e: std::io::Error| CoordinatorError::Config(format!("http {path}: {e}"));
    let mut stream = tokio::net::TcpStream::connect(http).await.map_err(io)?;
    let request = format!("GET {path} HTTP/1.1\r\nHost: {http}\r\nAuthorization: Bearer {token}\r\nConnection: close\r\n\r\n");
    stream.write_all(request.as_bytes()).await.map_err(io)?;
    let mut body = Vec::new();
    stream.read_to_end(&mut body).await.map_err(io)?;
    if !body.starts_with(b"HTTP/1.1 200") {
        return Err(CoordinatorError::Config(format!("http {path}: {}", String::from_utf8_lossy(&body[..body.len().min(80)]))));
    }
    Ok(body.len())
}
