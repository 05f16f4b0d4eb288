//! The robot process of the benchmark: many lightweight robots that
//! publish state and take jobs, timing each assignment's arrival.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::keys::{Channel, RobotKey};
use protocol::messages::coordinator_to_robot::Command;
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport, RobotMessage};
use protocol::*;

use super::{AgentLoadReport, PING, PONG, STOP};
use coordinator::error::CoordinatorError;

struct BenchRobot {
    id: RobotId,
    store: StoreId,
    state: zenoh::pubsub::Publisher<'static>,
    event_key: String,
    seq: u64,
    busy: Option<(JobId, u32)>,
}

/// Robots publish on their own clocks, not all at once: each period is cut
/// into this many phases and a robot publishes in its own (robot `i` in
/// phase `i % PHASES`), as a fleet whose clocks are not aligned would. At
/// 10 Hz that is a tick a millisecond. With 10 phases a hundred robots
/// published together every 10 ms, which no real fleet does, and the
/// secured dispatch p99 swung from run to run between 0.8 and 2.3 ms; over
/// 100 phases it stayed within 0.9–1.4 ms (BENCHMARKS.md).
pub(super) const PHASES: usize = 100;

/// An assignment as a robot received it: which robot, the latency (µs), the
/// job and its attempt.
type Received = (usize, u64, JobId, u32);

/// The robots of the process and what they listen on.
struct LoadFleet {
    /// The benchmark's round trip and stop signal.
    control: zenoh::Session,
    sessions: Vec<zenoh::Session>,
    robots: Vec<BenchRobot>,
    // Held for the robots' lifetime.
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _echo: zenoh::pubsub::Subscriber<()>,
    stop: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    assignments: tokio::sync::mpsc::UnboundedReceiver<Received>,
}

impl LoadFleet {
    /// `robots` robots over `sessions` Zenoh sessions, each with its
    /// liveliness token, state publisher and command subscriber; an echo
    /// for the raw round trip.
    async fn open(endpoints: &[String], robots: usize, sessions: usize, stores: usize, credentials: Option<&Path>) -> Result<Self, CoordinatorError> {
        let (control, opened) = open_sessions(endpoints, robots, sessions, credentials).await?;
        let echo_session = control.clone();
        let echo = control
            .declare_subscriber(PING)
            .callback(move |sample| {
                let s = echo_session.clone();
                let payload = sample.payload().to_bytes().into_owned();
                tokio::spawn(async move {
                    let _ = s.put(PONG, payload).await;
                });
            })
            .await?;
        let stop = control.declare_subscriber(STOP).await?;
        let (assign_tx, assignments) = tokio::sync::mpsc::unbounded_channel::<Received>();
        let (mut fleet, mut tokens, mut subscribers) = (Vec::with_capacity(robots), Vec::with_capacity(robots), Vec::with_capacity(robots));
        for i in 0..robots {
            let session = &opened[i % opened.len()];
            let id = bench_robot(i);
            let store = super::bench_store(i, stores);
            let key = |c| RobotKey::new(&store, &id, c).to_string();
            tokens.push(session.liveliness().declare_token(key(Channel::Alive)).await?);
            let tx = assign_tx.clone();
            let on_command = move |sample: zenoh::sample::Sample| {
                let received = now_us();
                if let Ok(Command::Assign { job, attempt, assigned_at_us }) = wire::decode_valid::<Command>(&sample.payload().to_bytes()) {
                    let _ = tx.send((i, received.saturating_sub(assigned_at_us), job.id, attempt));
                }
            };
            subscribers.push(session.declare_subscriber(key(Channel::Command)).callback(on_command).await?);
            let state = session.declare_publisher(key(Channel::State)).await?;
            let event_key = key(Channel::Event);
            fleet.push(BenchRobot { id, store, state, event_key, seq: 0, busy: None });
        }
        Ok(LoadFleet { control, sessions: opened, robots: fleet, _tokens: tokens, _subscribers: subscribers, _echo: echo, stop, assignments })
    }

    /// One state message from every robot of `phase` (of [`PHASES`]);
    /// returns how many were sent.
    async fn publish_states(&mut self, phase: usize) -> u64 {
        let mut sent = 0;
        for robot in self.robots.iter_mut().skip(phase).step_by(PHASES) {
            robot.seq += 1;
            let state = RobotState {
                robot: robot.id.clone(),
                store: robot.store.clone(),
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
        sent
    }

    /// Robot `i` works on `job`: reports Started and Completed as
    /// acknowledged queries, then tells `finished`.
    fn work(
        &mut self,
        i: usize,
        job: JobId,
        attempt: u32,
        done: &Arc<Mutex<Done>>,
        finished: &tokio::sync::mpsc::UnboundedSender<usize>,
    ) -> tokio::task::JoinHandle<()> {
        let robot = &mut self.robots[i];
        robot.busy = Some((job.clone(), attempt));
        let session = self.sessions[i % self.sessions.len()].clone();
        let (key, id, done, finished) = (robot.event_key.clone(), robot.id.clone(), done.clone(), finished.clone());
        tokio::spawn(async move {
            // As a robot reports: each item placed, then the completion
            // (which the fleet checks against the placements).
            let placed = |column: u8| JobEvent::Placed {
                slot: protocol::messages::robot_to_coordinator::SlotIndex { row: 0, column, stack: 0 },
                placed: u16::from(column) + 1,
                total: 3,
            };
            let events = [JobEvent::Started { total: 3 }, placed(0), placed(1), placed(2), JobEvent::Completed { placed: 3 }];
            for (seq, event) in (1u32..).zip(events) {
                let report = RobotMessage::Job(JobReport { robot: id.clone(), job: job.clone(), attempt, seq, event });
                if let Ok(replies) = session.get(&key).payload(wire::encode(&report)).timeout(Duration::from_secs(5)).await {
                    let _ = replies.recv_async().await;
                }
            }
            done.lock().unwrap_or_else(|p| p.into_inner()).record(job);
            let _ = finished.send(i);
        })
    }
}

/// The control session (the benchmark's round trip and stop) and the
/// robots' sessions. On a plain link `sessions` sessions, the first also
/// the control; with `credentials` (a folder of bundles from
/// [`super::enrol`]) one session per robot as that robot, and the control
/// as the load's operator credential, since each identity may use only its
/// own keys.
async fn open_sessions(
    endpoints: &[String],
    robots: usize,
    sessions: usize,
    credentials: Option<&Path>,
) -> Result<(zenoh::Session, Vec<zenoh::Session>), CoordinatorError> {
    let Some(dir) = credentials else {
        let mut opened = Vec::new();
        for _ in 0..sessions.max(1) {
            opened.push(fleet_link::open_client(endpoints, None).await?);
        }
        return Ok((opened[0].clone(), opened));
    };
    let bundle = |d: PathBuf| fleet_link::Credentials::load(&d).map_err(CoordinatorError::from);
    let control = fleet_link::open_client(endpoints, Some(&bundle(super::enrol::load_dir(dir))?)).await?;
    let mut opened = Vec::with_capacity(robots);
    // TLS handshakes a few dozen at a time: a whole fleet connecting.
    for chunk in (0..robots).collect::<Vec<_>>().chunks(50) {
        let mut batch = Vec::new();
        for &i in chunk {
            let credentials = bundle(super::enrol::robot_dir(dir, &bench_robot(i)))?;
            batch.push(async move { fleet_link::open_client(endpoints, Some(&credentials)).await });
        }
        for session in futures::future::join_all(batch).await {
            opened.push(session?);
        }
    }
    Ok((control, opened))
}

/// The benchmark's robot number `i`.
pub(super) fn bench_robot(i: usize) -> RobotId {
    RobotId::new(format!("bench-{i:05}")).expect("valid id")
}

/// The robot process of the benchmark: `robots` lightweight robots over
/// `sessions` Zenoh sessions (one each with `credentials`), state at
/// `rate_hz` until the benchmark says stop (or `seconds` × 3 + 120 s at the
/// most).
pub async fn run_agents(
    endpoints: Vec<String>,
    robots: usize,
    rate_hz: f64,
    seconds: f64,
    sessions: usize,
    stores: usize,
    credentials: Option<PathBuf>,
) -> Result<AgentLoadReport, CoordinatorError> {
    let mut fleet = LoadFleet::open(&endpoints, robots, sessions, stores, credentials.as_deref()).await?;
    let latencies = Arc::new(Mutex::new(Vec::new()));
    let done = Arc::new(Mutex::new(Done::default()));
    let (finished_tx, mut finished_rx) = tokio::sync::mpsc::unbounded_channel::<usize>();
    let mut ticker = tokio::time::interval(Duration::from_secs_f64(1.0 / rate_hz / PHASES as f64));
    let mut phase = 0usize;
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
    let start = Instant::now();
    let mut sent = 0u64;
    let mut in_flight: HashMap<usize, tokio::task::JoinHandle<()>> = HashMap::new();
    let limit = Duration::from_secs_f64(seconds * 3.0 + 120.0);
    while start.elapsed() < limit {
        tokio::select! {
            _ = fleet.stop.recv_async() => break,
            _ = ticker.tick() => {
                sent += fleet.publish_states(phase).await;
                phase = (phase + 1) % PHASES;
            }
            Some((i, latency, job, attempt)) = fleet.assignments.recv() => {
                latencies.lock().unwrap_or_else(|p| p.into_inner()).push(latency);
                in_flight.insert(i, fleet.work(i, job, attempt, &done, &finished_tx));
            }
            Some(i) = finished_rx.recv() => {
                fleet.robots[i].busy = None;
                in_flight.remove(&i);
            }
        }
    }
    let publish_s = start.elapsed().as_secs_f64();
    for (_, task) in in_flight {
        let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
    }
    // Closing a session discards what its transmit queue still holds: let
    // the last states go out first, or the close itself counts as a drop.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut sessions = std::mem::take(&mut fleet.sessions);
    sessions.push(fleet.control.clone());
    drop(fleet);
    for s in sessions {
        let _ = s.close().await;
    }
    let dispatch_us = std::mem::take(&mut *latencies.lock().unwrap_or_else(|p| p.into_inner()));
    let done = std::mem::take(&mut *done.lock().unwrap_or_else(|p| p.into_inner()));
    Ok(AgentLoadReport { state_sent: sent, publish_s, dispatch_us, jobs_done: done.jobs.len() as u64, job_runs: done.runs })
}

/// The work the load's robots finished: distinct jobs, and runs of them
/// (a job the coordinator requeued and assigned again runs twice).
#[derive(Default)]
struct Done {
    jobs: std::collections::HashSet<JobId>,
    runs: u64,
}

impl Done {
    fn record(&mut self, job: JobId) {
        self.jobs.insert(job);
        self.runs += 1;
    }
}
