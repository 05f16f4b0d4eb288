//! The coordinator process: the storage, the fleet link (one Zenoh router
//! session, mutual TLS and access control when secured), the HTTP API, and
//! the [`crate::fleet::Fleet`] driven by one event loop.
//!
//! - [`link`]: the router session and what the coordinator declares on it.
//! - [`chain_link`]: the chain's own router session, and what the site
//!   shares over it with the chain's other sites.
//! - [`event_loop`]: the loop's state, one method per event source.
//! - [`commands`]: commands and the prior on their way out, one bounded
//!   queue per robot, so that no robot's link holds up the loop.
//! - [`durability`]: group commit, the writer thread and the
//!   acknowledgements held until their writes are on disk.

mod chain_link;
mod commands;
mod durability;
mod event_loop;
mod link;

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use fleet_link::Credentials;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::{now_ms, AccessName};
use skill_store::{OpenOptions, OpenVerdict, SledStorage, Storage};
use tokio::sync::oneshot;

use crate::config::{CoordinatorConfig, HttpTls, LinkSecurity};
use crate::error::CoordinatorError;
use crate::fleet::{Fleet, FleetRules, Metrics};
use crate::http::{ApiCall, AppState};
use crate::security::{ExtraRule, Security, ADMIN_NAME};
use crate::teach::Teaching;

/// A running coordinator, for tests and the demo.
pub struct CoordinatorHandle {
    /// The endpoints it listens on (free ports resolved).
    pub endpoints: Vec<String>,
    /// The endpoints its chain router listens on (free ports resolved).
    pub chain_endpoints: Vec<String>,
    /// Where the HTTP API and dashboard listen, if configured.
    pub http_addr: Option<std::net::SocketAddr>,
    /// Whether that is HTTPS.
    pub https: bool,
    pub metrics: Arc<Metrics>,
    /// The operator credential of this host's tools (secured links only).
    pub admin_credentials: Option<Credentials>,
    pub security: Arc<Security>,
    app_state: AppState,
    calls: tokio::sync::mpsc::Sender<ApiCall>,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<Result<(), CoordinatorError>>,
}

impl CoordinatorHandle {
    /// The HTTP API bound to this coordinator, without a socket (for tests
    /// and embedding).
    pub fn app(&self) -> axum::Router {
        crate::http::app(self.app_state.clone())
    }

    /// Acknowledged writes in the store so far.
    pub fn storage_generation(&self) -> u64 {
        self.app_state.storage().generation()
    }

    /// Sends one request to the event loop, as the process itself (the demo
    /// enrols its robots this way).
    pub async fn call(&self, request: Request) -> Result<Reply, CoordinatorError> {
        let (tx, rx) = oneshot::channel();
        let closed = || CoordinatorError::Config("the coordinator has stopped".into());
        self.calls.send((request, tx)).await.map_err(|_| closed())?;
        rx.await.map_err(|_| closed())
    }

    /// Stops the coordinator gracefully and waits for it.
    pub async fn shutdown(mut self) -> Result<(), CoordinatorError> {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        self.task.await.unwrap_or_else(|e| Err(CoordinatorError::Config(format!("coordinator task: {e}"))))
    }
}

/// The link's security for `config`: the CA and the router's certificate,
/// and this host's operator credential, when secured.
fn open_security(
    config: &CoordinatorConfig,
    storage: Arc<dyn Storage>,
    extra_rules: Vec<ExtraRule>,
) -> Result<(Security, Option<Credentials>), CoordinatorError> {
    match config.link_security {
        LinkSecurity::None => Ok((Security::plain(storage)?, None)),
        LinkSecurity::Mtls => {
            let chain_endpoints = config.chain.as_ref().map(|c| c.listen.clone()).unwrap_or_default();
            let security = Security::mutual_tls(storage, &config.pki_dir(), &config.tls_names, config.listen.clone())?
                .with_extra_rules(extra_rules)
                .with_chain_endpoints(chain_endpoints);
            let admin = AccessName::new(ADMIN_NAME).expect("a valid name");
            let credentials = security.ensure_operator(&admin, &config.admin_credentials_dir(), now_ms())?;
            Ok((security, Some(credentials)))
        }
    }
}

/// Serves the HTTP API and dashboard on `addr` (HTTPS with `tls`) until
/// `stop` says so, under `limits` (`http::serve`).
async fn serve_http(
    addr: &str,
    tls: Option<&HttpTls>,
    limits: crate::http::serve::ServeLimits,
    app_state: AppState,
    stop: tokio::sync::watch::Receiver<bool>,
) -> Result<std::net::SocketAddr, CoordinatorError> {
    let listener = std::net::TcpListener::bind(addr).map_err(|e| CoordinatorError::Config(format!("http {addr}: {e}")))?;
    listener.set_nonblocking(true).map_err(|e| CoordinatorError::Config(e.to_string()))?;
    let local = listener.local_addr().map_err(|e| CoordinatorError::Config(e.to_string()))?;
    let metrics = app_state.metrics().clone();
    let app = crate::http::app(app_state);
    let acceptor = match tls {
        None => None,
        Some(tls) => {
            let unreadable =
                |e: std::io::Error| CoordinatorError::Config(format!("http_tls: {} / {}: {e}", tls.certificate.display(), tls.private_key.display()));
            let rustls = axum_server::tls_rustls::RustlsConfig::from_pem_file(&tls.certificate, &tls.private_key).await.map_err(unreadable)?;
            // HTTP/1.1 only: the connections run under hyper's header deadline.
            let mut config = (*rustls.get_inner()).clone();
            config.alpn_protocols = vec![b"http/1.1".to_vec()];
            Some(tokio_rustls::TlsAcceptor::from(std::sync::Arc::new(config)))
        }
    };
    let listener = tokio::net::TcpListener::from_std(listener).map_err(|e| CoordinatorError::Config(e.to_string()))?;
    tokio::spawn(crate::http::serve::serve(listener, app, acceptor, limits, metrics, stop));
    Ok(local)
}

/// Opens the storage, the security and the link, then serves in the
/// background.
pub async fn start(config: CoordinatorConfig) -> Result<CoordinatorHandle, CoordinatorError> {
    start_with_extra_rules(config, Vec::new()).await
}

/// [`start`], with access rules every operator credential also gets on a
/// secured link (the fleet benchmark's round-trip keys).
pub async fn start_with_extra_rules(mut config: CoordinatorConfig, extra_rules: Vec<ExtraRule>) -> Result<CoordinatorHandle, CoordinatorError> {
    config.check()?;
    config.resolve_free_ports()?;
    let store = open_store(&config)?;
    // The fleet's writes are group-committed (the loop never waits for the
    // disk; acknowledgements wait for their flush); everything else (the
    // HTTP layer's audit log, tools) writes through and is durable on return.
    let fleet_storage: Arc<dyn Storage> = Arc::new(store.group_commit());
    let storage: Arc<dyn Storage> = Arc::new(store);
    let metrics = Arc::new(Metrics::default());
    let (security, admin_credentials) = open_security(&config, storage.clone(), extra_rules)?;
    let security = Arc::new(security);
    let link = link::Link::open(&config, &security).await?;
    let (stop, stopped) = oneshot::channel();
    let (calls, calls_rx) = tokio::sync::mpsc::channel::<ApiCall>(256);
    let (http_stop_tx, http_stop_rx) = tokio::sync::watch::channel(false);
    let (changes, _) = tokio::sync::broadcast::channel(crate::http::EVENT_BUFFER);
    let teaching = Arc::new(Teaching::new(Some(link.session.clone()), Duration::from_millis(config.teach_timeout_ms)));
    let app_state =
        AppState::connected(calls.clone(), changes.clone(), http_stop_rx.clone(), teaching.clone(), security.clone(), storage.clone(), metrics.clone());
    let http_addr = match &config.http {
        Some(addr) => {
            let limits = crate::http::serve::ServeLimits {
                header_timeout: Duration::from_millis(config.http_header_timeout_ms),
                max_connections: config.http_max_connections,
                connections_per_client: config.http_connections_per_client,
            };
            Some(serve_http(addr, config.http_tls.as_ref(), limits, app_state.clone(), http_stop_rx).await?)
        }
        None => None,
    };
    let rules = FleetRules::from_config(&config);
    let mut fleet = Fleet::load(fleet_storage, rules, metrics.clone(), now_ms())?;
    for layout in config.startup_layouts()? {
        let store = layout.store.clone();
        fleet.set_layout(layout).map_err(|e| crate::CoordinatorError::Config(format!("the layout of store {store}: {e}")))?;
    }
    if security.is_secured() {
        fleet.admit_only(security.enrolled_robots()?);
    }
    let chain = match &config.chain {
        Some(chain_config) => {
            let chain = chain_link::ChainLink::open(chain_config, config.chain_site(), config.lease_ms, &security).await?;
            fleet.set_chain_linked();
            tracing::info!(site = %config.chain_site(), listen = ?chain_config.listen, connect = ?chain_config.connect, "chain link open");
            Some(chain)
        }
        None => None,
    };
    let chain_endpoints = config.chain.as_ref().map(|c| c.listen.clone()).unwrap_or_default();
    let endpoints = config.listen.clone();
    let https = config.http_tls.is_some();
    let server = event_loop::Server::new(config, link, chain, fleet, security.clone(), teaching, changes);
    let task = tokio::spawn(async move {
        let result = server
            .run(calls_rx, async {
                let _ = stopped.await;
            })
            .await;
        let _ = http_stop_tx.send(true);
        if let Err(e) = storage.flush() {
            tracing::error!(error = %e, "final flush failed");
        }
        result
    });
    Ok(CoordinatorHandle { endpoints, chain_endpoints, http_addr, https, metrics, admin_credentials, security, app_state, calls, stop: Some(stop), task })
}

/// Opens the data folder's store, refusing a damaged or rolled-back one
/// unless the configuration accepts it, and says how it found the store.
fn open_store(config: &CoordinatorConfig) -> Result<SledStorage, CoordinatorError> {
    let store = SledStorage::open_with(&config.data_dir, OpenOptions { accept_rollback: config.accept_rollback, witness_dir: config.witness_dir.clone() })?;
    let data = config.data_dir.display().to_string();
    match store.verdict() {
        OpenVerdict::RolledBack { .. } => tracing::error!(data, verdict = %store.verdict(), "store opened"),
        OpenVerdict::Restored { .. } | OpenVerdict::Adopted { .. } => tracing::warn!(data, verdict = %store.verdict(), "store opened"),
        _ => tracing::info!(data, verdict = %store.verdict(), "store opened"),
    }
    Ok(store)
}

/// Runs the coordinator until `shutdown` resolves.
pub async fn run(config: CoordinatorConfig, shutdown: impl Future<Output = ()> + Send + 'static) -> Result<(), CoordinatorError> {
    let handle = start(config).await?;
    tracing::info!(endpoints = ?handle.endpoints, http = ?handle.http_addr, "coordinator listening");
    shutdown.await;
    handle.shutdown().await
}
