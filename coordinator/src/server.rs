//! The coordinator process: one Zenoh router session, the store, and the
//! [`Fleet`] driven by one event loop.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use protocol::keys::{Channel, RobotKey, COORDINATOR_API, FLEET_PRIOR};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::messages::robot_to_coordinator::RobotMessage;
use protocol::{now_ms, wire};
use skill_store::{SledStorage, Storage};
use tokio::sync::oneshot;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::config::CoordinatorConfig;
use crate::error::CoordinatorError;
use crate::fleet::{Fleet, FleetChanges, FleetRules, Metrics, Outbound};
use crate::http::{ApiCall, AppState};
use crate::teach::Teaching;

/// A running coordinator, for tests and the demo.
pub struct CoordinatorHandle {
    /// The endpoints it listens on (free ports resolved).
    pub endpoints: Vec<String>,
    /// Where the HTTP API and dashboard listen, if configured.
    pub http_addr: Option<std::net::SocketAddr>,
    pub metrics: Arc<Metrics>,
    app_state: AppState,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<(), CoordinatorError>>,
}

impl CoordinatorHandle {
    /// The HTTP API bound to this coordinator, without a socket (for tests
    /// and embedding).
    pub fn app(&self) -> axum::Router {
        crate::http::app(self.app_state.clone())
    }

    /// Stops the coordinator gracefully and waits for it.
    pub async fn shutdown(mut self) -> Result<(), CoordinatorError> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        self.task.await.unwrap_or_else(|e| Err(CoordinatorError::Config(format!("coordinator task: {e}"))))
    }
}

/// Opens the store and the Zenoh session, then serves in the background.
pub async fn start(mut config: CoordinatorConfig) -> Result<CoordinatorHandle, CoordinatorError> {
    config.check()?;
    config.resolve_free_ports()?;
    let store: Arc<dyn Storage> = Arc::new(SledStorage::open(&config.data_dir)?);
    let metrics = Arc::new(Metrics::default());
    let session = zenoh::open(config.zenoh_config()?).await?;
    let (stop, stopped) = oneshot::channel();
    let endpoints = config.listen.clone();
    let task_metrics = metrics.clone();
    let (calls_tx, calls_rx) = tokio::sync::mpsc::channel::<ApiCall>(256);
    let (http_stop_tx, http_stop_rx) = tokio::sync::watch::channel(false);
    let (changes_tx, _) = tokio::sync::broadcast::channel(crate::http::EVENT_BUFFER);
    let teaching = Arc::new(Teaching::new(Some(session.clone()), Duration::from_millis(config.teach_timeout_ms)));
    let app_state = AppState::connected(calls_tx.clone(), changes_tx.clone(), http_stop_rx.clone(), teaching);
    let http_addr = match &config.http {
        Some(addr) => {
            let listener = tokio::net::TcpListener::bind(addr.as_str()).await.map_err(|e| CoordinatorError::Config(format!("http {addr}: {e}")))?;
            let local = listener.local_addr().map_err(|e| CoordinatorError::Config(e.to_string()))?;
            let app = crate::http::app(app_state.clone());
            let mut stop_rx = http_stop_rx;
            tokio::spawn(async move {
                let shutdown = async move {
                    let _ = stop_rx.wait_for(|s| *s).await;
                };
                if let Err(e) = axum::serve(listener, app).with_graceful_shutdown(shutdown).await {
                    tracing::error!(error = %e, "http server failed");
                }
            });
            Some(local)
        }
        None => None,
    };
    let task = tokio::spawn(async move {
        let result = serve(session, store, config, task_metrics, calls_rx, changes_tx, async {
            let _ = stopped.await;
        })
        .await;
        let _ = http_stop_tx.send(true);
        result
    });
    Ok(CoordinatorHandle { endpoints, http_addr, metrics, app_state, stop: Some(stop), task })
}

/// Runs the coordinator until `shutdown` resolves.
pub async fn run(config: CoordinatorConfig, shutdown: impl Future<Output = ()> + Send + 'static) -> Result<(), CoordinatorError> {
    let handle = start(config).await?;
    tracing::info!(endpoints = ?handle.endpoints, http = ?handle.http_addr, "coordinator listening");
    shutdown.await;
    handle.shutdown().await
}

/// The event loop's state: the fleet's decisions and the link that
/// carries them out, with one method per event source.
struct Server {
    session: zenoh::Session,
    fleet: Fleet,
    metrics: Arc<Metrics>,
    changes: tokio::sync::broadcast::Sender<Arc<FleetChanges>>,
    /// Commands the current event produced.
    outbound: Vec<Outbound>,
    /// Whether the event may have made a job assignable.
    dispatch: bool,
}

async fn serve(
    session: zenoh::Session,
    store: Arc<dyn Storage>,
    config: CoordinatorConfig,
    metrics: Arc<Metrics>,
    mut http_calls: tokio::sync::mpsc::Receiver<ApiCall>,
    changes: tokio::sync::broadcast::Sender<Arc<FleetChanges>>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), CoordinatorError> {
    let rules = FleetRules {
        max_attempts: config.max_attempts,
        assign_timeout_ms: config.assign_timeout_ms,
        restart_grace_ms: config.restart_grace_ms,
        prior_strength: config.prior_strength,
    };
    let fleet = Fleet::load(store.clone(), rules, metrics.clone(), now_ms())?;
    let states = session.declare_subscriber(Channel::State.all_robots()).await?;
    let events = session.declare_subscriber(Channel::Event.all_robots()).await?;
    let alive = session.liveliness().declare_subscriber(Channel::Alive.all_robots()).history(true).await?;
    let api = session.declare_queryable(COORDINATOR_API).await?;
    // Agents deliver job reports as queries so that each one is acknowledged
    // (and retried until it is); puts on the event key are handled alike.
    let report_queries = session.declare_queryable(Channel::Event.all_robots()).await?;
    let mut ticker = tokio::time::interval(Duration::from_millis(config.dispatch_period_ms));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(shutdown);
    tracing::info!(data = %config.data_dir.display(), endpoints = ?config.listen, "coordinator serving");
    let mut server = Server { session: session.clone(), fleet, metrics, changes, outbound: Vec::new(), dispatch: false };
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = ticker.tick() => server.on_tick(),
            sample = states.recv_async() => match sample {
                Ok(sample) => server.on_state(&sample),
                Err(_) => break,
            },
            sample = events.recv_async() => match sample {
                Ok(sample) => server.on_event(&sample),
                Err(_) => break,
            },
            query = report_queries.recv_async() => match query {
                Ok(query) => server.on_report_query(query).await,
                Err(_) => break,
            },
            sample = alive.recv_async() => match sample {
                Ok(sample) => server.on_liveliness(&sample),
                Err(_) => break,
            },
            Some((request, reply_to)) = http_calls.recv() => server.on_http_call(request, reply_to),
            query = api.recv_async() => match query {
                Ok(query) => server.on_api_query(query).await,
                Err(_) => break,
            },
        }
        server.after_event().await;
    }
    tracing::info!("coordinator shutting down");
    store.flush()?;
    let _ = session.close().await;
    Ok(())
}

impl Server {
    fn on_tick(&mut self) {
        self.fleet.tick(now_ms());
        self.dispatch = true;
    }

    fn on_state(&mut self, sample: &zenoh::sample::Sample) {
        match decode_robot_message(sample, Channel::State, &self.metrics) {
            Some((key, RobotMessage::State(state))) => self.outbound = self.fleet.on_state(&key.store, &key.robot, state, now_ms()),
            Some((key, RobotMessage::Job(_))) => {
                Metrics::bump(&self.metrics.rejected_messages);
                tracing::warn!(key = %key, "job report on a state key rejected");
            }
            None => {}
        }
    }

    fn on_event(&mut self, sample: &zenoh::sample::Sample) {
        match decode_robot_message(sample, Channel::Event, &self.metrics) {
            Some((key, RobotMessage::Job(report))) => {
                self.fleet.on_report(&key.robot, report, now_ms());
                self.dispatch = true;
            }
            Some((key, RobotMessage::State(_))) => {
                Metrics::bump(&self.metrics.rejected_messages);
                tracing::warn!(key = %key, "state on an event key rejected");
            }
            None => {}
        }
    }

    /// A report delivered as a query: acknowledged only once persisted
    /// (`on_report` wrote the job through).
    async fn on_report_query(&mut self, query: zenoh::query::Query) {
        let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let reply = match decode_robot_payload(query.key_expr().as_str(), &bytes, Channel::Event, &self.metrics) {
            Some((key, RobotMessage::Job(report))) => {
                self.fleet.on_report(&key.robot, report, now_ms());
                self.dispatch = true;
                Reply::Done
            }
            Some((key, RobotMessage::State(_))) => {
                Metrics::bump(&self.metrics.rejected_messages);
                tracing::warn!(key = %key, "state on an event key rejected");
                Reply::Error { kind: ErrorKind::BadRequest, message: "state on an event key".into() }
            }
            None => Reply::Error { kind: ErrorKind::BadRequest, message: "malformed report".into() },
        };
        if let Err(e) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
            tracing::warn!(error = %e, "report ack not sent");
        }
    }

    fn on_liveliness(&mut self, sample: &zenoh::sample::Sample) {
        match RobotKey::parse(sample.key_expr().as_str()) {
            Ok(key) if key.channel == Channel::Alive => {
                self.fleet.on_liveliness(key.store, key.robot, sample.kind() == SampleKind::Put, now_ms());
                self.dispatch = true;
            }
            _ => {
                Metrics::bump(&self.metrics.rejected_messages);
                tracing::warn!(key = %sample.key_expr(), "malformed liveliness key");
            }
        }
    }

    fn handle(&mut self, request: Request) -> Reply {
        let (reply, out) = self.fleet.handle_request(request, now_ms());
        self.outbound = out;
        self.dispatch = true;
        reply
    }

    fn on_http_call(&mut self, request: Request, reply_to: oneshot::Sender<Reply>) {
        let reply = match protocol::Validate::validate(&request) {
            Ok(()) => self.handle(request),
            Err(e) => Reply::Error { kind: ErrorKind::BadRequest, message: e.to_string() },
        };
        let _ = reply_to.send(reply);
    }

    async fn on_api_query(&mut self, query: zenoh::query::Query) {
        let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let reply = match wire::decode_valid::<Request>(&bytes) {
            Ok(request) => self.handle(request),
            Err(e) => {
                Metrics::bump(&self.metrics.rejected_requests);
                tracing::warn!(error = %e, "malformed request rejected");
                Reply::Error { kind: ErrorKind::BadRequest, message: e.to_string() }
            }
        };
        if let Err(e) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
            tracing::warn!(error = %e, "reply not sent");
        }
    }

    /// After every event: dispatch if it may have freed work, feed the
    /// dashboard, publish a changed prior and send the commands.
    async fn after_event(&mut self) {
        let mut outbound = std::mem::take(&mut self.outbound);
        if std::mem::take(&mut self.dispatch) {
            outbound.extend(self.fleet.dispatch(now_ms()));
        }
        // The live feed of the dashboard; nothing is kept when nobody watches.
        let changed = self.fleet.take_changes();
        if !changed.is_empty() && self.changes.receiver_count() > 0 {
            let _ = self.changes.send(Arc::new(changed));
        }
        if let Some(prior) = self.fleet.take_prior_update() {
            if let Err(e) = self.session.put(FLEET_PRIOR, wire::encode(&Reply::Prior(prior))).congestion_control(CongestionControl::Block).await {
                tracing::warn!(error = %e, "prior not published");
            }
        }
        for Outbound { store, robot, command } in outbound {
            let key = RobotKey::new(&store, &robot, Channel::Command).to_string();
            if let Err(e) = self.session.put(&key, wire::encode(&command)).congestion_control(CongestionControl::Block).await {
                tracing::warn!(%key, error = %e, "command not sent");
            }
        }
    }
}

/// Decodes a message on a robot key; anything malformed is counted, logged
/// and dropped.
fn decode_robot_message(sample: &zenoh::sample::Sample, channel: Channel, metrics: &Metrics) -> Option<(RobotKey, RobotMessage)> {
    decode_robot_payload(sample.key_expr().as_str(), &sample.payload().to_bytes(), channel, metrics)
}

fn decode_robot_payload(key_text: &str, payload: &[u8], channel: Channel, metrics: &Metrics) -> Option<(RobotKey, RobotMessage)> {
    let reject = |why: String| {
        Metrics::bump(&metrics.rejected_messages);
        tracing::warn!(key = key_text, why, "message rejected");
        None
    };
    let key = match RobotKey::parse(key_text) {
        Ok(key) if key.channel == channel => key,
        Ok(_) => return reject("wrong channel".into()),
        Err(e) => return reject(e.to_string()),
    };
    match wire::decode_valid::<RobotMessage>(payload) {
        Ok(message) => Some((key, message)),
        Err(e) => reject(e.to_string()),
    }
}
