//! The agent runtime: liveliness, periodic state, commands, job execution
//! and progress reports, over one Zenoh client session.
//!
//! [`run`] declares the robot's keys and then loops over its event
//! sources; the loop's state is an [`Agent`], with one method per source:
//! the state timer, commands, fleet prior updates, teaching queries, the
//! running job's events and the report deliveries.
//!
//! - [`job`]: one job attempt (program, plan, items).
//! - [`reports`]: reports delivered in order, acknowledged by the
//!   coordinator, retried across outages.
//! - [`settings`]: the agent's settings file and its defaults.
//!
//! The battery is the robot's ([`crate::devices::PowerSystem`], from the
//! executor): the runtime reports it and sends the robot to the dock when
//! the coordinator says so; it models nothing itself.

pub mod job;
pub mod reports;
pub mod settings;

use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use protocol::keys::{Channel, RobotKey, FLEET_PRIOR};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{FleetPrior, Reply};
use protocol::messages::coordinator_to_robot::{Command, TeachRequest};
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport, RobotMessage, TeachErrorKind, TeachReply};
use protocol::teach::TeachStep;
use protocol::{now_ms, wire, JobId, Progress, RestockJob, RobotId, RobotState, RobotStatus, StoreId};
use tokio::sync::{mpsc, watch};

use crate::error::AgentError;
use crate::executor::JobExecutor;
use job::{Control, JobContext, ProgramCache};
use reports::{deliver_reports, queue_report};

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
    /// Fencing: before the next item, an attempt whose ownership the
    /// coordinator last confirmed longer ago than this is confirmed again,
    /// and the robot holds until it is (or stops if it is not). Shorter
    /// than the link lease, so a robot cut off long enough for its job to
    /// be re-queued never places another item for it.
    pub fence_period: Duration,
    /// The aisle the robot waits in when idle.
    pub home_aisle: u16,
    /// What the robot can do (advertised with its state).
    pub capabilities: protocol::Capabilities,
    /// The robot's credentials for a secured link (`None`: plain TCP).
    pub credentials: Option<fleet_link::Credentials>,
}

impl AgentConfig {
    pub fn new(robot: RobotId, store: StoreId, connect: Vec<String>) -> Self {
        let mut config = AgentConfig {
            robot,
            store,
            connect,
            state_period: Duration::ZERO,
            request_timeout: Duration::ZERO,
            give_up_after: Duration::ZERO,
            fence_period: Duration::ZERO,
            home_aisle: 0,
            capabilities: protocol::Capabilities::fetch(),
            credentials: None,
        };
        config.apply(&settings::AgentSettings::default());
        config
    }

    /// Takes the timers and the home aisle from `settings`.
    pub fn apply(&mut self, settings: &settings::AgentSettings) {
        self.state_period = settings.state_period();
        self.request_timeout = settings.request_timeout();
        self.give_up_after = settings.give_up_after();
        self.fence_period = settings.fence_period();
        self.home_aisle = settings.home_aisle;
    }

    /// The configuration of the robot a credential bundle names: its id,
    /// store and the coordinator's endpoints.
    pub fn from_credentials(credentials: fleet_link::Credentials) -> Result<Self, AgentError> {
        let fleet_link::Identity::Robot { robot, store } = credentials.info.identity.clone() else {
            return Err(AgentError::Config(format!("the credentials in {} are not a robot's", credentials.dir.display())));
        };
        let mut config = AgentConfig::new(robot, store, credentials.info.endpoints.clone());
        config.credentials = Some(credentials);
        Ok(config)
    }

    /// The key the robot asks the coordinator on.
    pub fn api_key(&self) -> String {
        RobotKey::new(&self.store, &self.robot, Channel::Api).to_string()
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

/// The job being executed.
struct Current {
    job: JobId,
    attempt: u32,
    progress: Progress,
    next_seq: u32,
    control: watch::Sender<Control>,
    task: tokio::task::JoinHandle<()>,
}

/// The runtime loop's state.
struct Agent<E> {
    config: AgentConfig,
    session: zenoh::Session,
    executor: Arc<Mutex<E>>,
    programs: ProgramCache,
    teaching: Arc<std::sync::Mutex<crate::teaching::TeachingHost>>,
    /// The robot's kinematic model for checking confirmed goals (none: it
    /// reaches every slot unchecked), and the checks allowed at once.
    reach: Option<crate::reach::ReachModel>,
    reach_checks: Arc<tokio::sync::Semaphore>,
    outbox: mpsc::UnboundedSender<JobReport>,
    events: mpsc::Sender<(JobId, u32, JobEvent)>,
    summary: AgentSummary,
    current: Option<Current>,
    /// A finished job whose last report the coordinator has not acknowledged
    /// yet: the state keeps claiming it, so that the coordinator never sees
    /// an idle robot "holding" a job whose completion is still in flight.
    finishing: Option<(JobId, u32, u32)>,
    paused: bool,
    /// The robot's battery (`None`: its driver reports none).
    power: Option<Arc<dyn crate::devices::PowerSystem>>,
    /// Whether the robot was charging at the last state tick.
    was_charging: bool,
    seq: u64,
    last_contact: Instant,
    /// Where the robot is: its home aisle, or the aisle of the job it runs.
    aisle: u16,
}

/// Goal checks a robot runs at once (each plans every slot of a goal).
pub const MAX_REACH_CHECKS: usize = 2;

/// How long a stopping agent waits for the job's step in flight (an arm
/// motion under way) to end and be reported.
const STOP_GRACE: Duration = Duration::from_secs(30);

/// Runs the agent until `shutdown` resolves. A malformed command is logged,
/// counted and dropped; it never stops the agent.
pub async fn run<E: JobExecutor>(config: AgentConfig, executor: E, shutdown: impl Future<Output = ()>) -> Result<AgentSummary, AgentError> {
    let session = fleet_link::open_client(&config.connect, config.credentials.as_ref()).await?;
    let key = |channel| RobotKey::new(&config.store, &config.robot, channel).to_string();
    let token = session.liveliness().declare_token(key(Channel::Alive)).await?;
    let commands = session.declare_subscriber(key(Channel::Command)).await?;
    let state_pub = session.declare_publisher(key(Channel::State)).await?;
    let prior_updates = session.declare_subscriber(FLEET_PRIOR).await?;
    let teach_queries = session.declare_queryable(key(Channel::Teach)).await?;
    let (outbox, outbox_rx) = mpsc::unbounded_channel::<JobReport>();
    let (delivered_tx, mut delivered_rx) = mpsc::unbounded_channel::<(JobId, u32, u32)>();
    let delivery = tokio::spawn(deliver_reports(session.clone(), key(Channel::Event), config.request_timeout, outbox_rx, delivered_tx));
    let (events, mut events_rx) = mpsc::channel::<(JobId, u32, JobEvent)>(64);
    tracing::info!(robot = %config.robot, store = %config.store, "agent online");
    let mut agent = Agent {
        aisle: config.home_aisle,
        power: executor.power(),
        was_charging: false,
        config,
        session: session.clone(),
        reach: executor.reach_model(),
        reach_checks: Arc::new(tokio::sync::Semaphore::new(MAX_REACH_CHECKS)),
        executor: Arc::new(Mutex::new(executor)),
        programs: ProgramCache::default(),
        teaching: Arc::new(std::sync::Mutex::new(crate::teaching::TeachingHost::default())),
        outbox,
        events,
        summary: AgentSummary::default(),
        current: None,
        finishing: None,
        paused: false,
        seq: 0,
        last_contact: Instant::now(),
    };
    agent.fetch_prior().await;
    let mut ticker = tokio::time::interval(agent.config.state_period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    loop {
        let publish = tokio::select! {
            _ = &mut shutdown => break,
            _ = ticker.tick() => agent.on_tick().await,
            sample = commands.recv_async() => match sample {
                Ok(sample) => agent.on_command(&sample.payload().to_bytes()),
                Err(_) => break,
            },
            sample = prior_updates.recv_async() => match sample {
                Ok(sample) => agent.on_prior(&sample.payload().to_bytes()),
                Err(_) => break,
            },
            query = teach_queries.recv_async() => match query {
                Ok(query) => agent.on_teach_query(query).await,
                Err(_) => break,
            },
            Some((job, attempt, event)) = events_rx.recv() => agent.on_job_event(job, attempt, event),
            Some((job, attempt, seq)) = delivered_rx.recv() => agent.on_delivered(&job, attempt, seq),
        };
        if publish {
            agent.publish_state(&state_pub).await;
        }
    }
    let summary = agent.stop(delivery, &mut events_rx).await;
    drop(token);
    let _ = session.close().await;
    tracing::info!(?summary, "agent stopped");
    Ok(summary)
}

impl<E: JobExecutor> Agent<E> {
    /// The current prior on connect; later changes arrive on FLEET_PRIOR.
    async fn fetch_prior(&mut self) {
        match fleet_link::request_on::<FleetPrior>(&self.session, &self.config.api_key(), &Request::GetPrior, self.config.request_timeout).await {
            Ok(prior) => self.summary.prior = accept_prior(prior, None),
            Err(error) => tracing::warn!(%error, "no fleet prior yet; using Table I"),
        }
    }

    /// The state timer: battery, contact with the coordinator (a job held
    /// through a long outage has been re-queued there, so stop it here).
    async fn on_tick(&mut self) -> bool {
        let charging = self.charging();
        if self.was_charging && !charging {
            tracing::info!(robot = %self.config.robot, charge = self.charge(), "charged; back to work");
        }
        self.was_charging = charging;
        if self.session.info().routers_zid().await.next().is_some() {
            self.last_contact = Instant::now();
        } else if let Some(cur) = self.current.as_ref().filter(|_| self.last_contact.elapsed() > self.config.give_up_after) {
            tracing::warn!(robot = %self.config.robot, job = %cur.job, "coordinator unreachable; giving the job up");
            cur.control.send_modify(|c| c.give_up = true);
        }
        true
    }

    fn on_command(&mut self, bytes: &[u8]) -> bool {
        match wire::decode_valid::<Command>(bytes) {
            Err(error) => {
                self.summary.rejected_commands += 1;
                tracing::warn!(robot = %self.config.robot, %error, "rejected command");
                false
            }
            Ok(Command::Assign { job, attempt, .. }) => self.on_assign(job, attempt),
            Ok(Command::Cancel { job, attempt }) => {
                if let Some(cur) = self.current.as_ref().filter(|c| c.job == job && c.attempt <= attempt) {
                    cur.control.send_modify(|c| c.cancel = true);
                }
                false
            }
            Ok(Command::Pause) => self.set_paused(true),
            Ok(Command::Resume) => self.set_paused(false),
            Ok(Command::Charge) => self.go_charge(),
        }
    }

    /// Drives to the dock (aisle 0) and charges until full; a robot with a
    /// job finishes it first (the coordinator sends idle robots only).
    fn go_charge(&mut self) -> bool {
        let Some(power) = self.power.clone() else {
            tracing::warn!(robot = %self.config.robot, "sent to charge, but this robot reports no battery");
            return false;
        };
        if self.current.is_some() || power.charging() {
            return false;
        }
        tracing::info!(robot = %self.config.robot, charge = power.charge(), "going to the dock to charge");
        self.aisle = 0;
        power.dock();
        true
    }

    /// The battery's charge (1 for a robot that reports none).
    fn charge(&self) -> f32 {
        self.power.as_ref().map_or(1.0, |p| p.charge())
    }

    fn charging(&self) -> bool {
        self.power.as_ref().is_some_and(|p| p.charging())
    }

    fn set_paused(&mut self, paused: bool) -> bool {
        self.paused = paused;
        if let Some(cur) = &self.current {
            cur.control.send_modify(|c| c.paused = paused);
        }
        true
    }

    fn refuse(&self, job: &RestockJob, attempt: u32, reason: String) -> bool {
        queue_report(&self.outbox, &self.config.robot, &job.id, attempt, 1, JobEvent::Failed { reason, placed: 0 });
        false
    }

    fn on_assign(&mut self, job: RestockJob, attempt: u32) -> bool {
        if let Some(cur) = &self.current {
            if cur.job == job.id && cur.attempt == attempt {
                return false; // duplicate delivery
            }
            return self.refuse(&job, attempt, format!("robot busy with job {} (attempt {})", cur.job, cur.attempt));
        }
        if job.store != self.config.store {
            return self.refuse(&job, attempt, format!("job is for store {}, robot is in {}", job.store, self.config.store));
        }
        if self.charging() {
            return self.refuse(&job, attempt, format!("robot is charging ({:.0}%)", self.charge() * 100.0));
        }
        tracing::info!(robot = %self.config.robot, job = %job.id, attempt, "job assigned");
        let (control, control_rx) = watch::channel(Control { paused: self.paused, ..Control::default() });
        let context = JobContext {
            api_key: self.config.api_key(),
            session: self.session.clone(),
            timeout: self.config.request_timeout,
            executor: self.executor.clone(),
            programs: self.programs.clone(),
            events: self.events.clone(),
            fence_period: self.config.fence_period,
        };
        self.aisle = job.shelf.aisle;
        let id = job.id.clone();
        let task = tokio::spawn(job::execute(job, attempt, context, control_rx));
        self.current = Some(Current { job: id, attempt, progress: Progress::default(), next_seq: 1, control, task });
        true
    }

    fn on_prior(&mut self, bytes: &[u8]) -> bool {
        match wire::decode_valid::<Reply>(bytes) {
            Ok(Reply::Prior(prior)) => {
                if let Some(p) = accept_prior(prior, self.summary.prior.as_ref()) {
                    tracing::info!(robot = %self.config.robot, revision = p.revision, learned = p.programs_learned, "fleet prior updated");
                    self.summary.prior = Some(p);
                }
            }
            _ => tracing::warn!(robot = %self.config.robot, "malformed prior update dropped"),
        }
        false
    }

    async fn on_teach_query(&mut self, query: zenoh::query::Query) -> bool {
        let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let reply = match wire::decode_valid::<TeachRequest>(&bytes) {
            Ok(TeachRequest::Perceive { session, stocking }) => self.teach_from_shelf(session, stocking).await,
            Ok(TeachRequest::Confirm { session, accept_partial }) if self.reach.is_some() => return self.confirm_checked(session, accept_partial, query),
            Ok(TeachRequest::Step { session, step: TeachStep::Confirm }) if self.reach.is_some() => return self.confirm_checked(session, false, query),
            Ok(request) => self.host().handle(request, self.summary.prior.as_ref(), Instant::now()),
            Err(error) => {
                self.summary.rejected_commands += 1;
                tracing::warn!(robot = %self.config.robot, %error, "rejected teaching request");
                TeachReply::Error { kind: TeachErrorKind::Refused, message: error.to_string() }
            }
        };
        if let Err(error) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
            tracing::warn!(robot = %self.config.robot, %error, "teaching reply not sent");
        }
        false
    }

    fn host(&self) -> std::sync::MutexGuard<'_, crate::teaching::TeachingHost> {
        self.teaching.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Confirms `session` once every slot of its goal is checked with the
    /// robot's kinematics ([`crate::reach`]), answering `query` from a task
    /// of its own: planning every slot takes seconds, and state, commands
    /// and jobs keep flowing meanwhile.
    fn confirm_checked(&mut self, session: u64, accept_partial: bool, query: zenoh::query::Query) -> bool {
        let Some(model) = self.reach.clone() else { return false };
        let teaching = self.teaching.clone();
        let robot = self.config.robot.clone();
        let permit = self.reach_checks.clone().try_acquire_owned();
        tokio::spawn(async move {
            let host = || teaching.lock().unwrap_or_else(|p| p.into_inner());
            let candidate = host().candidate(session, Instant::now());
            let reply = match (permit, candidate) {
                (_, Err(reply)) => *reply,
                (Err(_), Ok(_)) => TeachReply::Error { kind: TeachErrorKind::Busy, message: format!("the robot is already checking {MAX_REACH_CHECKS} goals") },
                (Ok(_permit), Ok(candidate)) => {
                    let checked = candidate.clone();
                    match tokio::task::spawn_blocking(move || checked.check(&model)).await {
                        Ok(Ok(reach)) => host().confirm_checked(candidate, reach, accept_partial, Instant::now()),
                        Ok(Err(why)) => TeachReply::Error { kind: TeachErrorKind::Refused, message: why },
                        Err(e) => TeachReply::Error { kind: TeachErrorKind::Refused, message: format!("robot software fault while checking the goal: {e}") },
                    }
                }
            };
            if let TeachReply::Unreachable { reach, .. } = &reply {
                tracing::info!(%robot, session, unreached = reach.unreached.len(), slots = reach.slots, "confirmation refused: slots out of reach");
            }
            if let Err(error) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
                tracing::warn!(%robot, %error, "teaching reply not sent");
            }
        });
        false
    }

    /// The robot perceives the shelf in front of it and teaches `session`
    /// every product it sees. Not while it works on a job: the head and
    /// the base are the job's.
    async fn teach_from_shelf(&mut self, session: u64, stocking: protocol::teach::Stocking) -> TeachReply {
        let product = self.host().product_of(session);
        let Some(product) = product else {
            return self.host().handle(TeachRequest::View { session }, None, Instant::now());
        };
        if let Some(current) = &self.current {
            return TeachReply::Error { kind: TeachErrorKind::Busy, message: format!("the robot is working on {}", current.job) };
        }
        // On a blocking thread, as a job's steps: the look moves the head.
        let seen = job::on_robot(&self.executor, move |e| e.perceive_shelf(&product)).await;
        match seen {
            Ok(seen) => self.host().demonstrate_seen(session, &seen, stocking, Instant::now()),
            Err(e) => TeachReply::Error { kind: TeachErrorKind::Refused, message: e.to_string() },
        }
    }

    fn on_job_event(&mut self, job: JobId, attempt: u32, event: JobEvent) -> bool {
        let Some(cur) = self.current.as_mut().filter(|c| c.job == job && c.attempt == attempt) else { return false };
        let seq_now = cur.next_seq;
        cur.next_seq += 1;
        let terminal = match &event {
            JobEvent::Started { total } => {
                cur.progress = Progress { placed: 0, total: *total };
                false
            }
            JobEvent::Placed { placed, total, .. } => {
                cur.progress = Progress { placed: *placed, total: *total };
                self.summary.items_placed += 1;
                false
            }
            JobEvent::Audited { .. } | JobEvent::Inspected(_) | JobEvent::Skipped { .. } | JobEvent::Verified { .. } => false,
            JobEvent::Completed { .. } => {
                self.summary.jobs_completed += 1;
                true
            }
            JobEvent::Failed { .. } => {
                self.summary.jobs_failed += 1;
                true
            }
            JobEvent::Cancelled { .. } => {
                self.summary.jobs_cancelled += 1;
                true
            }
        };
        queue_report(&self.outbox, &self.config.robot, &job, attempt, seq_now, event);
        if terminal {
            self.current = None;
            self.finishing = Some((job, attempt, seq_now));
        }
        true
    }

    fn on_delivered(&mut self, job: &JobId, attempt: u32, seq: u32) -> bool {
        if self.finishing.as_ref().is_some_and(|(j, a, s)| j == job && *a == attempt && seq >= *s) {
            self.finishing = None;
            return true;
        }
        false
    }

    async fn publish_state(&mut self, publisher: &zenoh::pubsub::Publisher<'_>) {
        self.seq += 1;
        let busy = self.current.is_some() || self.finishing.is_some();
        let status = match (busy, self.paused, self.charging()) {
            (_, true, _) => RobotStatus::Paused,
            (true, false, _) => RobotStatus::Working,
            (false, false, true) => RobotStatus::Charging,
            (false, false, false) => RobotStatus::Idle,
        };
        let claimed = self.current.as_ref().map(|c| (c.job.clone(), c.attempt)).or_else(|| self.finishing.as_ref().map(|(j, a, _)| (j.clone(), *a)));
        let state = RobotState {
            robot: self.config.robot.clone(),
            store: self.config.store.clone(),
            status,
            battery: self.charge(),
            current_job: claimed,
            progress: self.current.as_ref().map(|c| c.progress).unwrap_or_default(),
            seq: self.seq,
            at_ms: now_ms(),
            aisle: self.aisle,
            capabilities: self.config.capabilities.clone(),
        };
        if let Err(error) = publisher.put(wire::encode(&RobotMessage::State(state))).await {
            tracing::warn!(robot = %self.config.robot, %error, "state not published");
        }
    }

    /// Lets the running job end after its step in flight (so an item the
    /// arm has just put down is reported, not lost), then gives queued
    /// reports a moment to reach the coordinator.
    async fn stop(mut self, delivery: tokio::task::JoinHandle<reports::DeliveryStats>, events: &mut mpsc::Receiver<(JobId, u32, JobEvent)>) -> AgentSummary {
        if let Some(cur) = self.current.as_mut() {
            cur.control.send_modify(|c| c.shut_down = true);
            let mut task = std::mem::replace(&mut cur.task, tokio::spawn(async {}));
            let deadline = tokio::time::Instant::now() + STOP_GRACE;
            loop {
                tokio::select! {
                    _ = &mut task => break,
                    _ = tokio::time::sleep_until(deadline) => {
                        tracing::warn!(robot = %self.config.robot, "the job's step in flight did not end in time; stopped");
                        break;
                    }
                    Some((job, attempt, event)) = events.recv() => {
                        self.on_job_event(job, attempt, event);
                    }
                }
            }
            // Events the task sent just before it ended.
            while let Ok((job, attempt, event)) = events.try_recv() {
                self.on_job_event(job, attempt, event);
            }
            task.abort();
            self.current = None;
        }
        drop(self.outbox);
        match tokio::time::timeout(self.config.request_timeout, delivery).await {
            Ok(Ok(stats)) => {
                self.summary.report_retries = stats.retries;
                self.summary.reports_undelivered = stats.undelivered;
            }
            _ => tracing::warn!(robot = %self.config.robot, "report delivery did not finish"),
        }
        self.summary
    }
}

/// Keeps a prior only if it is for our hypothesis space and newer than the
/// one held.
fn accept_prior(prior: FleetPrior, held: Option<&FleetPrior>) -> Option<FleetPrior> {
    use goal_inference::prior::{FLEET_SPACE, FLEET_SPACE_LEN};
    if prior.space != FLEET_SPACE || prior.probabilities.len() != FLEET_SPACE_LEN {
        tracing::warn!(space = prior.space, len = prior.probabilities.len(), "prior for another hypothesis space ignored");
        return None;
    }
    match held {
        Some(h) if h.revision >= prior.revision => None,
        _ => Some(prior),
    }
}
