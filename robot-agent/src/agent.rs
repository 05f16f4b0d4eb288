//! The agent runtime: liveliness, periodic state, commands, job execution
//! and progress reports, over one Zenoh client session.

use std::collections::HashMap;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

use protocol::keys::{Channel, RobotKey};
use protocol::messages::client_to_coordinator::Request;
use protocol::keys::FLEET_PRIOR;
use protocol::messages::coordinator_to_client::{FleetPrior, Reply};
use protocol::messages::coordinator_to_robot::{Command, TeachRequest};
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport, RobotMessage, SlotIndex, TeachErrorKind, TeachReply};
use protocol::{now_ms, wire, JobId, ProgramRef, Progress, RestockJob, RobotId, RobotState, RobotStatus, ShelfProgram, StoreId};
use tokio::sync::{mpsc, watch};

use crate::error::AgentError;
use crate::executor::JobExecutor;
use crate::transport;

/// How an agent runs.
#[derive(Debug, Clone)]
pub struct AgentConfig {
    pub robot: RobotId,
    pub store: StoreId,
    /// Zenoh endpoints of the coordinator, e.g. `tcp/127.0.0.1:7447`.
    pub connect: Vec<String>,
    /// How often the state is published (and on every change).
    pub state_period: Duration,
    /// How long to wait for the coordinator's reply to a request.
    pub request_timeout: Duration,
    /// A job whose coordinator has been unreachable this long is given up
    /// (reported failed once contact returns), since the coordinator will
    /// have handed it to another robot by then.
    pub give_up_after: Duration,
    /// The aisle the robot waits in when idle.
    pub home_aisle: u16,
    /// What the robot can do (advertised with its state).
    pub capabilities: protocol::Capabilities,
}

impl AgentConfig {
    pub fn new(robot: RobotId, store: StoreId, connect: Vec<String>) -> Self {
        AgentConfig {
            robot,
            store,
            connect,
            state_period: Duration::from_millis(500),
            request_timeout: Duration::from_secs(5),
            give_up_after: Duration::from_secs(30),
            home_aisle: 1,
            capabilities: protocol::Capabilities::fetch(),
        }
    }
}

/// What an agent did, returned when it shuts down.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AgentSummary {
    pub jobs_completed: u32,
    pub jobs_failed: u32,
    pub jobs_cancelled: u32,
    pub items_placed: u64,
    /// Commands that failed to decode or validate, and were dropped.
    pub rejected_commands: u64,
    /// Report deliveries that had to be retried (coordinator unreachable).
    pub report_retries: u64,
    /// Reports still undelivered when the agent stopped.
    pub reports_undelivered: usize,
    /// The newest fleet prior received (teaching sessions on this robot
    /// rank with it).
    pub prior: Option<FleetPrior>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Control {
    cancel: bool,
    paused: bool,
    give_up: bool,
}

/// The job being executed.
struct Current {
    job: JobId,
    attempt: u32,
    progress: Progress,
    next_seq: u32,
    control: watch::Sender<Control>,
    task: tokio::task::JoinHandle<()>,
}

type ProgramCache = Arc<Mutex<HashMap<ProgramRef, ShelfProgram>>>;

/// Runs the agent until `shutdown` resolves. A malformed command is logged,
/// counted and dropped; it never stops the agent.
pub async fn run<E: JobExecutor>(config: AgentConfig, executor: E, shutdown: impl Future<Output = ()>) -> Result<AgentSummary, AgentError> {
    let session = transport::open_client(&config.connect).await?;
    let key = |channel| RobotKey::new(&config.store, &config.robot, channel).to_string();
    let token = session.liveliness().declare_token(key(Channel::Alive)).await?;
    let commands = session.declare_subscriber(key(Channel::Command)).await?;
    let state_pub = session.declare_publisher(key(Channel::State)).await?;
    let prior_updates = session.declare_subscriber(FLEET_PRIOR).await?;
    let teach_queries = session.declare_queryable(key(Channel::Teach)).await?;
    let mut teaching = crate::teaching::TeachingHost::default();
    let (outbox, outbox_rx) = mpsc::unbounded_channel::<JobReport>();
    let (delivered_tx, mut delivered_rx) = mpsc::unbounded_channel::<(JobId, u32, u32)>();
    let delivery = tokio::spawn(deliver_reports(session.clone(), key(Channel::Event), config.request_timeout, outbox_rx, delivered_tx));
    // A finished job whose last report the coordinator has not acknowledged
    // yet: the state keeps claiming it, so that the coordinator never sees
    // an idle robot "holding" a job whose completion is still in flight.
    let mut finishing: Option<(JobId, u32, u32)> = None;
    tracing::info!(robot = %config.robot, store = %config.store, "agent online");

    let executor = Arc::new(Mutex::new(executor));
    let programs: ProgramCache = Arc::default();
    let (events_tx, mut events_rx) = mpsc::channel::<(JobId, u32, JobEvent)>(64);
    let mut summary = AgentSummary::default();
    // The current prior on connect; later changes arrive on FLEET_PRIOR.
    match transport::request(&session, &Request::GetPrior, config.request_timeout).await {
        Ok(Reply::Prior(prior)) => summary.prior = accept_prior(prior, None),
        Ok(other) => tracing::warn!(?other, "unexpected reply to the prior request"),
        Err(error) => tracing::warn!(%error, "no fleet prior yet; using Table I"),
    }
    let mut current: Option<Current> = None;
    let mut paused = false;
    let mut battery: f32 = 1.0;
    let mut seq: u64 = 0;
    let mut last_contact = Instant::now();
    // Where the robot is: its home aisle, or the aisle of the job it runs.
    let mut aisle = config.home_aisle;
    let mut ticker = tokio::time::interval(config.state_period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);

    loop {
        let mut publish_state = false;
        tokio::select! {
            _ = &mut shutdown => break,
            _ = ticker.tick() => {
                if current.is_none() {
                    battery = (battery + 0.002).min(1.0);
                }
                // Contact with the coordinator: a job held through a long
                // outage has been re-queued there, so stop it here.
                if session.info().routers_zid().await.next().is_some() {
                    last_contact = Instant::now();
                } else if let Some(cur) = current.as_ref().filter(|_| last_contact.elapsed() > config.give_up_after) {
                    tracing::warn!(robot = %config.robot, job = %cur.job, "coordinator unreachable; giving the job up");
                    cur.control.send_modify(|c| c.give_up = true);
                }
                publish_state = true;
            }
            sample = commands.recv_async() => {
                let Ok(sample) = sample else { break };
                match wire::decode_valid::<Command>(&sample.payload().to_bytes()) {
                    Err(error) => {
                        summary.rejected_commands += 1;
                        tracing::warn!(robot = %config.robot, %error, "rejected command");
                    }
                    Ok(Command::Assign { job, attempt, .. }) => {
                        if let Some(cur) = &current {
                            if cur.job == job.id && cur.attempt == attempt {
                                continue; // duplicate delivery
                            }
                            let reason = format!("robot busy with job {} (attempt {})", cur.job, cur.attempt);
                            queue_report(&outbox, &config.robot, &job.id, attempt, 1, JobEvent::Failed { reason, placed: 0 });
                            continue;
                        }
                        if job.store != config.store {
                            let reason = format!("job is for store {}, robot is in {}", job.store, config.store);
                            queue_report(&outbox, &config.robot, &job.id, attempt, 1, JobEvent::Failed { reason, placed: 0 });
                            continue;
                        }
                        tracing::info!(robot = %config.robot, job = %job.id, attempt, "job assigned");
                        let (control_tx, control_rx) = watch::channel(Control { cancel: false, paused, give_up: false });
                        let task = tokio::spawn(execute(
                            job.clone(), attempt, session.clone(), config.request_timeout, executor.clone(), programs.clone(), control_rx, events_tx.clone(),
                        ));
                        aisle = job.shelf.aisle;
                        current = Some(Current { job: job.id, attempt, progress: Progress::default(), next_seq: 1, control: control_tx, task });
                        publish_state = true;
                    }
                    Ok(Command::Cancel { job, attempt }) => {
                        if let Some(cur) = current.as_ref().filter(|c| c.job == job && c.attempt <= attempt) {
                            cur.control.send_modify(|c| c.cancel = true);
                        }
                    }
                    Ok(Command::Pause) => {
                        paused = true;
                        if let Some(cur) = &current { cur.control.send_modify(|c| c.paused = true); }
                        publish_state = true;
                    }
                    Ok(Command::Resume) => {
                        paused = false;
                        if let Some(cur) = &current { cur.control.send_modify(|c| c.paused = false); }
                        publish_state = true;
                    }
                }
            }
            sample = prior_updates.recv_async() => {
                let Ok(sample) = sample else { break };
                match wire::decode_valid::<Reply>(&sample.payload().to_bytes()) {
                    Ok(Reply::Prior(prior)) => {
                        if let Some(p) = accept_prior(prior, summary.prior.as_ref()) {
                            tracing::info!(robot = %config.robot, revision = p.revision, learned = p.programs_learned, "fleet prior updated");
                            summary.prior = Some(p);
                        }
                    }
                    _ => tracing::warn!(robot = %config.robot, "malformed prior update dropped"),
                }
            }
            query = teach_queries.recv_async() => {
                let Ok(query) = query else { break };
                let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                let reply = match wire::decode_valid::<TeachRequest>(&bytes) {
                    Ok(request) => teaching.handle(request, summary.prior.as_ref(), Instant::now()),
                    Err(error) => {
                        summary.rejected_commands += 1;
                        tracing::warn!(robot = %config.robot, %error, "rejected teaching request");
                        TeachReply::Error { kind: TeachErrorKind::Refused, message: error.to_string() }
                    }
                };
                if let Err(error) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
                    tracing::warn!(robot = %config.robot, %error, "teaching reply not sent");
                }
            }
            Some((job, attempt, event)) = events_rx.recv() => {
                let Some(cur) = current.as_mut().filter(|c| c.job == job && c.attempt == attempt) else { continue };
                let seq_now = cur.next_seq;
                cur.next_seq += 1;
                let terminal = match &event {
                    JobEvent::Started { total } => { cur.progress = Progress { placed: 0, total: *total }; false }
                    JobEvent::Placed { placed, total, .. } => {
                        cur.progress = Progress { placed: *placed, total: *total };
                        summary.items_placed += 1;
                        battery = (battery - 0.004).max(0.05);
                        false
                    }
                    JobEvent::Completed { .. } => { summary.jobs_completed += 1; true }
                    JobEvent::Failed { .. } => { summary.jobs_failed += 1; true }
                    JobEvent::Cancelled { .. } => { summary.jobs_cancelled += 1; true }
                };
                queue_report(&outbox, &config.robot, &job, attempt, seq_now, event);
                if terminal {
                    current = None;
                    finishing = Some((job, attempt, seq_now));
                }
                publish_state = true;
            }
            Some((job, attempt, seq)) = delivered_rx.recv() => {
                if finishing.as_ref().is_some_and(|(j, a, s)| *j == job && *a == attempt && seq >= *s) {
                    finishing = None;
                    publish_state = true;
                }
            }
        }
        if publish_state {
            seq += 1;
            let busy = current.is_some() || finishing.is_some();
            let status = match (busy, paused) {
                (_, true) => RobotStatus::Paused,
                (true, false) => RobotStatus::Working,
                (false, false) => RobotStatus::Idle,
            };
            let claimed = current.as_ref().map(|c| (c.job.clone(), c.attempt)).or_else(|| finishing.as_ref().map(|(j, a, _)| (j.clone(), *a)));
            let state = RobotState {
                robot: config.robot.clone(),
                store: config.store.clone(),
                status,
                battery,
                current_job: claimed,
                progress: current.as_ref().map(|c| c.progress).unwrap_or_default(),
                seq,
                at_ms: now_ms(),
                aisle,
                capabilities: config.capabilities.clone(),
            };
            if let Err(error) = state_pub.put(wire::encode(&RobotMessage::State(state))).await {
                tracing::warn!(robot = %config.robot, %error, "state not published");
            }
        }
    }

    if let Some(cur) = current.take() {
        cur.task.abort();
    }
    drop(outbox);
    // Give queued reports a moment to reach the coordinator.
    match tokio::time::timeout(config.request_timeout, delivery).await {
        Ok(Ok(stats)) => {
            summary.report_retries = stats.retries;
            summary.reports_undelivered = stats.undelivered;
        }
        _ => tracing::warn!(robot = %config.robot, "report delivery did not finish"),
    }
    drop(token);
    let _ = session.close().await;
    tracing::info!(robot = %config.robot, ?summary, "agent stopped");
    Ok(summary)
}

/// Keeps a prior only if it is for our hypothesis space and newer than the
/// one held.
fn accept_prior(prior: FleetPrior, held: Option<&FleetPrior>) -> Option<FleetPrior> {
    use crate::inference::prior::{FLEET_SPACE, FLEET_SPACE_LEN};
    if prior.space != FLEET_SPACE || prior.probabilities.len() != FLEET_SPACE_LEN {
        tracing::warn!(space = prior.space, len = prior.probabilities.len(), "prior for another hypothesis space ignored");
        return None;
    }
    match held {
        Some(h) if h.revision >= prior.revision => None,
        _ => Some(prior),
    }
}

fn queue_report(outbox: &mpsc::UnboundedSender<JobReport>, robot: &RobotId, job: &JobId, attempt: u32, seq: u32, event: JobEvent) {
    let report = JobReport { robot: robot.clone(), job: job.clone(), attempt, seq, event };
    if outbox.send(report).is_err() {
        tracing::error!(%robot, %job, "report outbox closed");
    }
}

#[derive(Debug, Default)]
struct DeliveryStats {
    retries: u64,
    undelivered: usize,
}

/// Delivers job reports in order, each as a query that the coordinator
/// acknowledges; an unacknowledged report is retried with backoff (100 ms
/// doubling to 2 s) and everything behind it waits, so reports buffered
/// during an outage are replayed in order once the coordinator is back.
async fn deliver_reports(
    session: zenoh::Session,
    key: String,
    timeout: Duration,
    mut inbox: mpsc::UnboundedReceiver<JobReport>,
    delivered: mpsc::UnboundedSender<(JobId, u32, u32)>,
) -> DeliveryStats {
    let mut queue: VecDeque<JobReport> = VecDeque::new();
    let mut stats = DeliveryStats::default();
    let mut backoff = Duration::from_millis(100);
    let mut closed = false;
    loop {
        if queue.is_empty() {
            if closed {
                break;
            }
            match inbox.recv().await {
                Some(report) => queue.push_back(report),
                None => break,
            }
        }
        while let Ok(report) = inbox.try_recv() {
            queue.push_back(report);
        }
        let front = queue.front().expect("queue is not empty");
        let payload = wire::encode(&RobotMessage::Job(front.clone()));
        match acknowledged(&session, &key, payload, timeout).await {
            Ok(()) => {
                if let Some(done) = queue.pop_front() {
                    let _ = delivered.send((done.job, done.attempt, done.seq));
                }
                backoff = Duration::from_millis(100);
            }
            Err(why) => {
                stats.retries += 1;
                tracing::debug!(%key, why, "report not acknowledged; retrying");
                // After shutdown, stop retrying once the inbox is closed and a
                // round of attempts failed.
                if inbox.is_closed() && closed {
                    break;
                }
                closed = inbox.is_closed();
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(2));
            }
        }
    }
    stats.undelivered = queue.len();
    stats
}

async fn acknowledged(session: &zenoh::Session, key: &str, payload: Vec<u8>, timeout: Duration) -> Result<(), String> {
    let replies = session.get(key).payload(payload).timeout(timeout).await.map_err(|e| e.to_string())?;
    let reply = match tokio::time::timeout(timeout + Duration::from_millis(200), replies.recv_async()).await {
        Ok(Ok(reply)) => reply,
        _ => return Err("no reply".into()),
    };
    let sample = reply.into_result().map_err(|_| "error reply".to_string())?;
    match wire::decode_valid::<Reply>(&sample.payload().to_bytes()) {
        Ok(Reply::Done) => Ok(()),
        // A refusal is final: retrying the same bytes cannot help.
        Ok(Reply::Error { kind, message }) => {
            tracing::error!(?kind, message, "coordinator refused a report");
            Ok(())
        }
        Ok(other) => Err(format!("unexpected reply {other:?}")),
        Err(e) => Err(e.to_string()),
    }
}

/// Fetches a program version, from the cache or the coordinator.
async fn fetch_program(session: &zenoh::Session, timeout: Duration, cache: &ProgramCache, reference: &ProgramRef) -> Result<ShelfProgram, String> {
    if let Some(p) = cache.lock().unwrap_or_else(|p| p.into_inner()).get(reference) {
        return Ok(p.clone());
    }
    let request = Request::GetProgram { id: reference.id.clone(), version: Some(reference.version) };
    match transport::request(session, &request, timeout).await {
        Ok(Reply::Program(program)) if program.reference() == *reference => {
            cache.lock().unwrap_or_else(|p| p.into_inner()).insert(reference.clone(), program.clone());
            Ok(program)
        }
        Ok(other) => Err(format!("unexpected reply to program request: {other:?}")),
        Err(e) => Err(format!("cannot fetch program {reference}: {e}")),
    }
}

/// Runs one job attempt, sending events to the runtime loop.
#[allow(clippy::too_many_arguments)]
async fn execute<E: JobExecutor>(
    job: RestockJob,
    attempt: u32,
    session: zenoh::Session,
    timeout: Duration,
    executor: Arc<Mutex<E>>,
    programs: ProgramCache,
    mut control: watch::Receiver<Control>,
    events: mpsc::Sender<(JobId, u32, JobEvent)>,
) {
    let send = |event| {
        let events = events.clone();
        let id = job.id.clone();
        async move {
            let _ = events.send((id, attempt, event)).await;
        }
    };
    let program = match fetch_program(&session, timeout, &programs, &job.program).await {
        Ok(p) => p,
        Err(reason) => return send(JobEvent::Failed { reason, placed: 0 }).await,
    };
    let lock = || executor.lock().unwrap_or_else(|p| p.into_inner());
    let plan = lock().plan(&job, &program);
    let slots = match plan {
        Ok(slots) => slots,
        Err(e) => return send(JobEvent::Failed { reason: e.to_string(), placed: 0 }).await,
    };
    let total = slots.len() as u16;
    send(JobEvent::Started { total }).await;
    let mut placed = 0u16;
    for slot in &slots {
        // Pause holds the job between items; cancel ends it there.
        loop {
            let c = *control.borrow_and_update();
            if c.give_up {
                return send(JobEvent::Failed { reason: "lost contact with the coordinator".into(), placed }).await;
            }
            if c.cancel {
                return send(JobEvent::Cancelled { placed }).await;
            }
            if !c.paused {
                break;
            }
            if control.changed().await.is_err() {
                return;
            }
        }
        let outcome = lock().place(&job, &program, slot);
        match outcome {
            Ok(took) => tokio::time::sleep(took).await,
            Err(e) => return send(JobEvent::Failed { reason: e.to_string(), placed }).await,
        }
        placed += 1;
        send(JobEvent::Placed { slot: SlotIndex { row: slot.row, column: slot.column, stack: slot.stack }, placed, total }).await;
    }
    send(JobEvent::Completed { placed }).await;
}
