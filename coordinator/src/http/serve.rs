//! The HTTP server's own loop, so that idle and hostile clients cannot
//! hold it: hyper's HTTP/1.1 connections with a deadline for each
//! request's headers (which also ends a keep-alive connection left idle,
//! hyper ≥ 1.6), a deadline for the TLS handshake, and caps on connections
//! in total and per client address. A connection past a cap is closed at
//! once and counted. Each request carries its peer's address
//! (`ConnectInfo`), which the failed-sign-in throttle keys on.

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::extract::connect_info::ConnectInfo;
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::TcpListener;

use crate::fleet::Metrics;

/// What the server allows a client.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServeLimits {
    /// From a connection's first byte (or the end of its last request)
    /// to the end of a request's headers, and for a TLS handshake.
    pub header_timeout: Duration,
    pub max_connections: usize,
    pub connections_per_client: usize,
}

/// Connections open, in total and per client address.
#[derive(Default)]
struct Open {
    total: usize,
    per_client: HashMap<IpAddr, usize>,
}

/// One accepted connection's place; given back when it closes.
struct Slot {
    open: Arc<Mutex<Open>>,
    client: IpAddr,
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        open.total = open.total.saturating_sub(1);
        if let Some(n) = open.per_client.get_mut(&self.client) {
            *n -= 1;
            if *n == 0 {
                open.per_client.remove(&self.client);
            }
        }
    }
}

fn admit(open: &Arc<Mutex<Open>>, client: IpAddr, limits: &ServeLimits) -> Option<Slot> {
    let mut state = open.lock().unwrap_or_else(|p| p.into_inner());
    let of_client = state.per_client.get(&client).copied().unwrap_or(0);
    if state.total >= limits.max_connections || of_client >= limits.connections_per_client {
        return None;
    }
    state.total += 1;
    *state.per_client.entry(client).or_insert(0) += 1;
    Some(Slot { open: open.clone(), client })
}

/// Serves `app` on `listener` (over TLS with `tls`) until `stop` is true;
/// connections in progress then get a graceful end.
pub async fn serve(
    listener: TcpListener,
    app: Router,
    tls: Option<tokio_rustls::TlsAcceptor>,
    limits: ServeLimits,
    metrics: Arc<Metrics>,
    mut stop: tokio::sync::watch::Receiver<bool>,
) {
    let open = Arc::new(Mutex::new(Open::default()));
    let mut accept_errors = 0u64;
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(accepted) => accepted,
                Err(e) => {
                    // Out of descriptors, most likely: wait a moment, and
                    // say so once in a while rather than per attempt.
                    accept_errors += 1;
                    if accept_errors.is_power_of_two() {
                        tracing::warn!(error = %e, times = accept_errors, "http accept failed");
                    }
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = stopped(&mut stop) => return,
        };
        let Some(slot) = admit(&open, peer.ip(), &limits) else {
            Metrics::bump(&metrics.http_connections_refused);
            drop(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        let (app, tls, mut stop) = (app.clone(), tls.clone(), stop.clone());
        tokio::spawn(async move {
            let _slot = slot;
            match tls {
                None => connection(stream, peer, app, limits, &mut stop).await,
                Some(acceptor) => match tokio::time::timeout(limits.header_timeout, acceptor.accept(stream)).await {
                    Ok(Ok(stream)) => connection(stream, peer, app, limits, &mut stop).await,
                    Ok(Err(e)) => tracing::debug!(%peer, error = %e, "tls handshake failed"),
                    Err(_) => tracing::debug!(%peer, "tls handshake timed out"),
                },
            }
        });
    }
}

/// One HTTP/1.1 connection, its headers under the deadline.
async fn connection<S>(stream: S, peer: SocketAddr, app: Router, limits: ServeLimits, stop: &mut tokio::sync::watch::Receiver<bool>)
where
    S: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    let service = hyper::service::service_fn(move |mut request: hyper::Request<hyper::body::Incoming>| {
        request.extensions_mut().insert(ConnectInfo(peer));
        let app = app.clone();
        async move { tower::ServiceExt::oneshot(app, request.map(axum::body::Body::new)).await }
    });
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder.timer(TokioTimer::new()).header_read_timeout(limits.header_timeout).keep_alive(true);
    let conn = builder.serve_connection(TokioIo::new(stream), service).with_upgrades();
    tokio::pin!(conn);
    tokio::select! {
        result = conn.as_mut() => {
            if let Err(e) = result {
                tracing::debug!(%peer, error = %e, "http connection ended");
            }
        }
        _ = stopped(stop) => {
            conn.as_mut().graceful_shutdown();
            let _ = tokio::time::timeout(Duration::from_secs(2), conn).await;
        }
    }
}

/// Resolves once `stop` is true (its guard is not held across an await).
async fn stopped(stop: &mut tokio::sync::watch::Receiver<bool>) {
    let _ = stop.wait_for(|s| *s).await;
}
