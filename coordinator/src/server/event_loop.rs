//! The coordinator's event loop: one [`Fleet`], the link's event sources,
//! and the HTTP API's calls, with one method per source. Every event ends
//! with dispatch (when it may have freed work), the live feed, the prior
//! and the commands it produced.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::keys::{Channel, RobotKey};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::messages::robot_to_coordinator::RobotMessage;
use protocol::{now_ms, wire};
use tokio::sync::oneshot;
use zenoh::query::Query;
use zenoh::sample::{Sample, SampleKind};

use super::chain_link::{ChainEvent, ChainLink};
use super::commands::{CommandQueues, ZenohSink};
use super::durability::{Held, HeldAcks, StoreWriter};
use super::link::Link;
use crate::config::CoordinatorConfig;
use crate::error::CoordinatorError;
use crate::fleet::{Fleet, FleetChanges, Metrics, Outbound};
use crate::http::ApiCall;
use crate::security::Security;
use crate::teach::Teaching;

/// How long after an enrolment or revocation the link is reopened, so that
/// several in a row cost one reconnection.
const RELOAD_DELAY: Duration = Duration::from_millis(200);

/// How often the fleet's gauges are taken for the metrics scrape.
const GAUGE_PERIOD: Duration = Duration::from_secs(1);
/// States taken in one pass of the loop: enough to spread the pass's cost,
/// few enough that a command or a reply waits behind at most ~0.1 ms of
/// state handling.
const STATE_BATCH: usize = 64;

/// What the loop waits on.
enum Event {
    Shutdown,
    Tick,
    State(Sample),
    JobUpdate(Sample),
    Report(Query),
    Alive(Sample),
    Http(Request, oneshot::Sender<Reply>),
    Api(Query),
    RobotApi(Query),
    Reload,
    LinkClosed,
    /// The store writer made more writes durable.
    Durable,
    Chain(ChainEvent),
}

impl Event {
    /// The event's kind, as a metrics label.
    fn name(&self) -> &'static str {
        match self {
            Event::Shutdown => "shutdown",
            Event::Tick => "tick",
            Event::State(_) => "state",
            Event::JobUpdate(_) => "job_update",
            Event::Report(_) => "report",
            Event::Alive(_) => "liveliness",
            Event::Http(..) => "http",
            Event::Api(_) => "api",
            Event::RobotApi(_) => "robot_api",
            Event::Reload => "reload",
            Event::LinkClosed => "link_closed",
            Event::Durable => "durable",
            Event::Chain(_) => "chain",
        }
    }
}

/// The loop's state.
pub(super) struct Server {
    pub config: CoordinatorConfig,
    pub link: Option<Link>,
    /// The chain link, when this site shares with others.
    pub chain: Option<ChainLink>,
    pub fleet: Fleet,
    pub metrics: Arc<Metrics>,
    pub security: Arc<Security>,
    pub teaching: Arc<Teaching>,
    pub changes: tokio::sync::broadcast::Sender<Arc<FleetChanges>>,
    /// Commands the current event produced.
    outbound: Vec<Outbound>,
    /// Where commands wait for their robots (one per link session).
    commands: CommandQueues<ZenohSink>,
    /// Flushes the fleet's group-committed writes.
    writer: StoreWriter,
    /// Replies, acknowledgements and commands waiting for their writes to
    /// be on disk.
    held: HeldAcks,
    /// Whether the event may have made a job assignable.
    dispatch: bool,
    /// When to reopen the link with a new access control.
    reload_at: Option<tokio::time::Instant>,
    /// Whether that reload is for a site (the chain router's access
    /// control) too.
    reload_chain: bool,
    /// When the current event reached the loop (for the latency metrics).
    event_started: Instant,
    /// When the gauges were last taken.
    gauges_at: Option<Instant>,
}

impl Server {
    pub fn new(
        config: CoordinatorConfig,
        link: Link,
        chain: Option<ChainLink>,
        fleet: Fleet,
        security: Arc<Security>,
        teaching: Arc<Teaching>,
        changes: tokio::sync::broadcast::Sender<Arc<FleetChanges>>,
    ) -> Self {
        let metrics = fleet.metrics().clone();
        let commands = CommandQueues::new(ZenohSink(link.session.clone()), metrics.clone());
        let writer = StoreWriter::start(fleet.storage(), metrics.clone());
        Server {
            config,
            link: Some(link),
            chain,
            fleet,
            metrics,
            security,
            teaching,
            changes,
            outbound: Vec::new(),
            commands,
            writer,
            held: HeldAcks::default(),
            dispatch: false,
            reload_at: None,
            reload_chain: false,
            event_started: Instant::now(),
            gauges_at: None,
        }
    }

    /// Runs until `shutdown` resolves or the link closes for good.
    pub async fn run(mut self, mut http_calls: tokio::sync::mpsc::Receiver<ApiCall>, shutdown: impl Future<Output = ()>) -> Result<(), CoordinatorError> {
        let mut ticker = tokio::time::interval(Duration::from_millis(self.config.dispatch_period_ms));
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        tokio::pin!(shutdown);
        tracing::info!(data = %self.config.data_dir.display(), endpoints = ?self.config.listen, "coordinator serving");
        loop {
            let event = {
                let link = self.link.as_ref().expect("the link is open between events");
                let chain = async {
                    match self.chain.as_mut() {
                        Some(chain) => chain.next().await,
                        None => std::future::pending().await,
                    }
                };
                let reload = async {
                    match self.reload_at {
                        Some(at) => tokio::time::sleep_until(at).await,
                        None => std::future::pending().await,
                    }
                };
                tokio::select! {
                    _ = &mut shutdown => Event::Shutdown,
                    _ = ticker.tick() => Event::Tick,
                    _ = reload => Event::Reload,
                    s = link.states.recv_async() => s.map_or(Event::LinkClosed, Event::State),
                    s = link.events.recv_async() => s.map_or(Event::LinkClosed, Event::JobUpdate),
                    q = link.reports.recv_async() => q.map_or(Event::LinkClosed, Event::Report),
                    s = link.alive.recv_async() => s.map_or(Event::LinkClosed, Event::Alive),
                    Some((request, reply_to)) = http_calls.recv() => Event::Http(request, reply_to),
                    q = link.api.recv_async() => q.map_or(Event::LinkClosed, Event::Api),
                    q = link.robot_api.recv_async() => q.map_or(Event::LinkClosed, Event::RobotApi),
                    Ok(()) = self.writer.durable.changed(), if !self.held.is_empty() => Event::Durable,
                    event = chain => Event::Chain(event),
                }
            };
            self.event_started = Instant::now();
            let kind = event.name();
            match event {
                Event::Shutdown | Event::LinkClosed => break,
                Event::Tick => self.on_tick(),
                Event::State(sample) => self.on_states(&sample),
                Event::JobUpdate(sample) => self.on_event(&sample),
                Event::Report(query) => self.on_report_query(query),
                Event::Alive(sample) => self.on_liveliness(&sample),
                Event::Http(request, reply_to) => self.on_http_call(request, reply_to),
                Event::Api(query) => self.on_api_query(query),
                Event::RobotApi(query) => self.on_robot_api_query(query),
                Event::Reload => self.reload_link().await?,
                Event::Durable => {}
                Event::Chain(event) => self.on_chain(event),
            }
            self.after_event().await;
            self.metrics.loop_seconds.get_or_create(&[("event", kind)]).observe(self.event_started.elapsed().as_secs_f64());
        }
        tracing::info!("coordinator shutting down");
        // What was applied is flushed and acknowledged before the link goes.
        let durable = self.writer.flush_now();
        self.release(durable);
        if let Some(link) = self.link.take() {
            link.close().await;
        }
        if let Some(chain) = self.chain.take() {
            chain.close().await;
        }
        Ok(())
    }

    fn on_tick(&mut self) {
        self.fleet.tick(now_ms());
        self.dispatch = true;
        if self.gauges_at.is_none_or(|at| at.elapsed() >= GAUGE_PERIOD) {
            self.gauges_at = Some(Instant::now());
            self.metrics.set_gauges(self.fleet.gauges());
        }
    }

    /// A state, and those already waiting behind it (up to
    /// [`STATE_BATCH`]): at 100,000 states a second one pass through the
    /// loop's `select!` and its after-event work per state cost more than
    /// the states themselves.
    fn on_states(&mut self, first: &Sample) {
        self.on_state(first);
        for _ in 1..STATE_BATCH {
            let Some(next) = self.link.as_ref().and_then(|link| link.states.try_recv().ok().flatten()) else { break };
            self.on_state(&next);
        }
    }

    fn on_state(&mut self, sample: &Sample) {
        match decode_robot_message(sample, Channel::State, &self.metrics) {
            Some((key, RobotMessage::State(state))) => {
                let out = self.fleet.on_state(&key.store, &key.robot, state, now_ms());
                self.outbound.extend(out);
            }
            Some((key, RobotMessage::Job(_))) => self.metrics.refuse(&self.metrics.rejected_messages, &key.to_string(), "job report on a state key", &""),
            None => {}
        }
    }

    fn on_event(&mut self, sample: &Sample) {
        match decode_robot_message(sample, Channel::Event, &self.metrics) {
            Some((key, RobotMessage::Job(report))) => {
                self.fleet.on_report_in(&key.store, &key.robot, report, now_ms());
                self.dispatch = true;
            }
            Some((key, RobotMessage::State(_))) => self.metrics.refuse(&self.metrics.rejected_messages, &key.to_string(), "state on an event key", &""),
            None => {}
        }
    }

    /// A report delivered as a query: acknowledged only once persisted
    /// (`on_report` wrote the job through).
    fn on_report_query(&mut self, query: Query) {
        let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let reply = match decode_robot_payload(query.key_expr().as_str(), &bytes, Channel::Event, &self.metrics) {
            Some((key, RobotMessage::Job(report))) => {
                self.fleet.on_report_in(&key.store, &key.robot, report, now_ms());
                self.dispatch = true;
                Reply::Done
            }
            Some((key, RobotMessage::State(_))) => {
                self.metrics.refuse(&self.metrics.rejected_messages, &key.to_string(), "state on an event key", &"");
                Reply::Error { kind: ErrorKind::BadRequest, message: "state on an event key".into() }
            }
            None => Reply::Error { kind: ErrorKind::BadRequest, message: "malformed report".into() },
        };
        // Acknowledged once on disk (the report's writes are).
        self.hold(Held::Answer { query, reply, report: Some(self.event_started) });
    }

    fn on_liveliness(&mut self, sample: &Sample) {
        match RobotKey::parse(sample.key_expr().as_str()) {
            Ok(key) if key.channel == Channel::Alive => {
                let joined = sample.kind() == SampleKind::Put;
                self.fleet.on_liveliness(key.store, key.robot, joined, now_ms());
                // A robot that left may have freed a job for another; one
                // that joined can work only once its first state is in (the
                // next tick's dispatch), so ten thousand joins cost no
                // dispatch passes over the whole fleet.
                self.dispatch |= !joined;
            }
            _ => self.metrics.refuse(&self.metrics.rejected_messages, sample.key_expr().as_str(), "malformed liveliness key", &""),
        }
    }

    /// One request, from an operator (Zenoh or HTTP) or the process itself:
    /// access requests to [`Security`], everything else to the fleet. A
    /// change is audited as `who` (HTTP calls are audited by the HTTP layer,
    /// which knows the token).
    fn handle(&mut self, request: Request, who: Option<&str>) -> Reply {
        let now = now_ms();
        let action = request_action(&request);
        if let Some(reason) = self.fleet.outside_site(&request) {
            let reply = Reply::Error { kind: ErrorKind::BadRequest, message: reason };
            if let (Some(action), Some(who)) = (action, who) {
                self.security.audit(who, action, outcome(&reply), now);
            }
            return reply;
        }
        if let Some((reply, access_changed)) = self.security.handle(&request, now) {
            if access_changed {
                self.access_changed(&request, now);
            }
            if let (Some(action), Some(who)) = (action, who) {
                self.security.audit(who, action, outcome(&reply), now);
            }
            return reply;
        }
        let (reply, out) = self.fleet.handle_request(request, now);
        self.outbound = out;
        self.dispatch = true;
        if let (Some(action), Some(who)) = (action, who) {
            self.security.audit(who, action, outcome(&reply), now);
        }
        reply
    }

    /// A member was enrolled or revoked: reopen the link with the new
    /// access control shortly; a revoked robot is refused and offline at
    /// once (before the link reopens).
    fn access_changed(&mut self, request: &Request, now: protocol::TimestampMs) {
        self.reload_at = Some(tokio::time::Instant::now() + RELOAD_DELAY);
        self.reload_chain |= matches!(request, Request::Revoke(protocol::Member::Site(_)) | Request::Enroll { member: protocol::Member::Site(_), .. });
        match request {
            Request::Revoke(protocol::Member::Robot { robot, store }) => self.fleet.set_admitted(store, robot, false, now),
            Request::Enroll { member: protocol::Member::Robot { robot, store }, .. } => self.fleet.set_admitted(store, robot, true, now),
            _ => {}
        }
        self.dispatch = true;
    }

    fn on_http_call(&mut self, request: Request, reply_to: oneshot::Sender<Reply>) {
        let reply = match protocol::Validate::validate(&request) {
            Ok(()) => match request {
                Request::BackupStore { dest } => {
                    let backup = self.backup_beside_the_loop(dest);
                    tokio::spawn(async move {
                        let _ = reply_to.send(backup.await);
                    });
                    return;
                }
                request => self.handle(request, None),
            },
            Err(e) => Reply::Error { kind: ErrorKind::BadRequest, message: e.to_string() },
        };
        self.hold(Held::Reply(reply_to, reply));
    }

    /// A store backup, run beside the loop: it reads every record, seconds
    /// on a large store, and dispatch goes on meanwhile (acknowledged
    /// writes wait only while the records are copied).
    fn backup_beside_the_loop(&self, dest: String) -> impl Future<Output = Reply> + Send + 'static {
        let storage = self.fleet.storage();
        async move {
            let backup = tokio::task::spawn_blocking(move || crate::fleet::backup_store(storage.as_ref(), &dest));
            backup.await.unwrap_or_else(|e| Reply::Error { kind: ErrorKind::Internal, message: format!("the backup stopped: {e}") })
        }
    }

    fn on_api_query(&mut self, query: Query) {
        let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let reply = match wire::decode_valid::<Request>(&bytes) {
            Ok(Request::BackupStore { dest }) => {
                let (backup, security) = (self.backup_beside_the_loop(dest), self.security.clone());
                tokio::spawn(async move {
                    let reply = backup.await;
                    security.audit("operator link", "store backup", outcome(&reply), now_ms());
                    if let Err(e) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
                        tracing::warn!(error = %e, "reply not sent");
                    }
                });
                return;
            }
            Ok(request) => self.handle(request, Some("operator link")),
            Err(e) => {
                self.metrics.refuse(&self.metrics.rejected_requests, query.key_expr().as_str(), "malformed request", &e);
                Reply::Error { kind: ErrorKind::BadRequest, message: e.to_string() }
            }
        };
        self.hold(Held::Answer { query, reply, report: None });
    }

    /// A robot's own request, on its key: programs and the prior only.
    fn on_robot_api_query(&mut self, query: Query) {
        let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let reply = match wire::decode_valid::<Request>(&bytes) {
            Ok(request @ (Request::GetProgram { .. } | Request::GetPrior)) => self.fleet.handle_request(request, now_ms()).0,
            Ok(Request::ConfirmAttempt { job, attempt }) => match RobotKey::parse(query.key_expr().as_str()) {
                Ok(key) => self.fleet.confirm_attempt(&key.robot, &job, attempt),
                Err(e) => Reply::Error { kind: ErrorKind::BadRequest, message: e.to_string() },
            },
            Ok(_) => {
                self.metrics.refuse(&self.metrics.rejected_requests, query.key_expr().as_str(), "a robot asked for more than programs and the prior", &"");
                Reply::Error { kind: ErrorKind::BadRequest, message: "a robot may ask only for programs, the prior and its own attempts".into() }
            }
            Err(e) => {
                self.metrics.refuse(&self.metrics.rejected_requests, query.key_expr().as_str(), "malformed request", &e);
                Reply::Error { kind: ErrorKind::BadRequest, message: e.to_string() }
            }
        };
        self.hold(Held::Answer { query, reply, report: None });
    }

    /// Reopens the router session with the access control valid now.
    async fn reload_link(&mut self) -> Result<(), CoordinatorError> {
        self.reload_at = None;
        if let Some(old) = self.link.take() {
            old.close().await;
        }
        let link = super::link::Link::open(&self.config, &self.security).await?;
        self.teaching.set_link(Some(link.session.clone()));
        self.commands = CommandQueues::new(ZenohSink(link.session.clone()), self.metrics.clone());
        self.link = Some(link);
        self.fleet.link_restarted(now_ms());
        tracing::info!("fleet link reopened with the new access control");
        if std::mem::take(&mut self.reload_chain) {
            self.reopen_chain().await?;
        }
        Ok(())
    }

    /// After every event: dispatch if it may have freed work, queue the
    /// commands (first: a robot waits on them), then feed the dashboard and
    /// publish a changed prior. Nothing here waits on a robot's link.
    async fn after_event(&mut self) {
        let mut outbound = std::mem::take(&mut self.outbound);
        if std::mem::take(&mut self.dispatch) {
            outbound.extend(self.fleet.dispatch(now_ms()));
        }
        let sent = !outbound.is_empty();
        if sent {
            // Commands leave at once, before their writes are on disk: a
            // robot places its first item only after confirming the attempt
            // (`ConfirmAttempt`), which is answered once durable, so a crash
            // before the flush costs a robot a wasted start, never an item
            // placed for an assignment the store forgot. The flush is asked
            // for now, as for anything held.
            self.commands.send(outbound);
            self.metrics.dispatch_seconds.observe(self.event_started.elapsed().as_secs_f64());
            if self.writer.applied() > *self.writer.durable.borrow() {
                self.writer.request_flush();
            }
        }
        let durable = *self.writer.durable.borrow_and_update();
        let released = self.release(durable);
        // The live feed of the dashboard; nothing is kept when nobody watches.
        let changed = self.fleet.take_changes();
        if !changed.is_empty() && self.changes.receiver_count() > 0 {
            let _ = self.changes.send(Arc::new(changed));
        }
        if let Some(prior) = self.fleet.take_prior_update() {
            self.commands.publish_prior(prior);
        }
        self.publish_chain_versions();
        if released || sent {
            // The tasks that carry commands and answers out were woken on
            // this worker: let them run now, not after the next burst of
            // states (at 50,000 a second the loop seldom waits on its own,
            // and a command waited 3–4 ms).
            tokio::task::yield_now().await;
        }
    }
}

impl Server {
    /// Holds `held` until the writes applied so far are durable (at once
    /// when they already are), asking the writer for a flush.
    fn hold(&mut self, held: Held) {
        let generation = self.writer.applied();
        self.held.hold(generation, held);
        if generation > *self.writer.durable.borrow() {
            self.writer.request_flush();
        }
    }

    /// Sends what `durable` covers: replies, acknowledgements, commands;
    /// whether there was any.
    fn release(&mut self, durable: u64) -> bool {
        let mut released = false;
        for held in self.held.release(durable) {
            released = true;
            match held {
                Held::Reply(reply_to, reply) => {
                    let _ = reply_to.send(reply);
                }
                Held::Answer { query, reply, report } => {
                    if let Some(started) = report {
                        self.metrics.report_seconds.observe(started.elapsed().as_secs_f64());
                    }
                    tokio::spawn(async move {
                        if let Err(e) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
                            tracing::warn!(error = %e, "reply not sent");
                        }
                    });
                }
            }
        }
        released
    }
}

/// The audit log's name for a request that changes something; `None` for
/// reads.
fn request_action(request: &Request) -> Option<&'static str> {
    Some(match request {
        Request::UploadProgram(_) => "program upload",
        Request::SubmitJob(_) => "job submit",
        Request::Scan(_) => "shelf scan",
        Request::CancelJob(_) => "job cancel",
        Request::RetryJob(_) => "job retry",
        Request::PutLayout(_) => "layout import",
        Request::PauseRobot(_) => "robot pause",
        Request::ResumeRobot(_) => "robot resume",
        Request::ImportPrograms(_) => "program import",
        Request::StoreTaught(_) => "program taught",
        Request::Enroll { .. } => "link enroll",
        Request::Revoke(_) => "link revoke",
        Request::IssueToken { .. } => "token issue",
        Request::RevokeToken(_) => "token revoke",
        Request::BackupStore { .. } => "store backup",
        _ => return None,
    })
}

fn outcome(reply: &Reply) -> &'static str {
    match reply {
        Reply::Error { kind: ErrorKind::BadRequest, .. } => "refused: bad request",
        Reply::Error { kind: ErrorKind::NotFound, .. } => "refused: not found",
        Reply::Error { kind: ErrorKind::Conflict, .. } => "refused: conflict",
        Reply::Error { kind: ErrorKind::Internal, .. } => "failed",
        _ => "done",
    }
}

/// Decodes a message on a robot key; anything malformed is counted, logged
/// and dropped.
fn decode_robot_message(sample: &Sample, channel: Channel, metrics: &Metrics) -> Option<(RobotKey, RobotMessage)> {
    decode_robot_payload(sample.key_expr().as_str(), &sample.payload().to_bytes(), channel, metrics)
}

fn decode_robot_payload(key_text: &str, payload: &[u8], channel: Channel, metrics: &Metrics) -> Option<(RobotKey, RobotMessage)> {
    let reject = |reason: &'static str, detail: &dyn std::fmt::Display| {
        metrics.refuse(&metrics.rejected_messages, key_text, reason, detail);
        None
    };
    let key = match RobotKey::parse(key_text) {
        Ok(key) if key.channel == channel => key,
        Ok(_) => return reject("wrong channel", &""),
        Err(e) => return reject("malformed key", &e),
    };
    match wire::decode_valid::<RobotMessage>(payload) {
        Ok(message) => Some((key, message)),
        Err(e) => reject("malformed message", &e),
    }
}
