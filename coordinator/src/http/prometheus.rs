//! `GET /metrics`: the coordinator's metrics in the Prometheus text
//! format (OpenMetrics), behind a viewer token like every read.
//!
//! Counters and gauges are read at scrape time from [`Metrics`], the
//! fleet's gauges (taken by the loop once a second), the store and the
//! loop's queue; histograms and the HTTP counter live in the registry.

use std::sync::Arc;

use axum::extract::{MatchedPath, Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use prometheus_client::collector::Collector;
use prometheus_client::encoding::{DescriptorEncoder, EncodeMetric};
use prometheus_client::metrics::counter::ConstCounter;
use prometheus_client::metrics::gauge::ConstGauge;
use prometheus_client::metrics::MetricType;
use prometheus_client::registry::Registry;

use super::{ApiError, AppState};
use crate::fleet::Metrics;

/// The content type Prometheus asks for and gets.
pub const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// What the collector reads at scrape time.
#[derive(Debug)]
struct FleetCollector {
    metrics: Arc<Metrics>,
    storage: StorageProbe,
    queue: QueueProbe,
}

/// The store's size and generation (a `Debug` wrapper for the collector).
struct StorageProbe(Arc<dyn skill_store::Storage>);

impl std::fmt::Debug for StorageProbe {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("StorageProbe")
    }
}

/// The HTTP bridge's queue into the loop: depth and capacity.
#[derive(Debug)]
struct QueueProbe(tokio::sync::mpsc::Sender<super::ApiCall>);

fn counter(encoder: &mut DescriptorEncoder, name: &str, help: &str, value: u64) -> Result<(), std::fmt::Error> {
    let metric = ConstCounter::new(value);
    metric.encode(encoder.encode_descriptor(name, help, None, metric.metric_type())?)
}

fn gauge(encoder: &mut DescriptorEncoder, name: &str, help: &str, value: i64) -> Result<(), std::fmt::Error> {
    let metric = ConstGauge::new(value);
    metric.encode(encoder.encode_descriptor(name, help, None, metric.metric_type())?)
}

/// One metric with a value per label.
fn labelled(
    encoder: &mut DescriptorEncoder,
    name: &str,
    help: &str,
    kind: MetricType,
    label: &'static str,
    values: &[(&str, u64)],
) -> Result<(), std::fmt::Error> {
    let mut family = encoder.encode_descriptor(name, help, None, kind)?;
    for (value, n) in values {
        let labels = [(label, *value)];
        let metric = family.encode_family(&labels)?;
        match kind {
            MetricType::Counter => ConstCounter::new(*n).encode(metric)?,
            _ => ConstGauge::new(*n as i64).encode(metric)?,
        }
    }
    Ok(())
}

impl Collector for FleetCollector {
    fn encode(&self, mut e: DescriptorEncoder) -> Result<(), std::fmt::Error> {
        let m = &self.metrics;
        counter(&mut e, "state_messages", "Robot state messages received", Metrics::get(&m.state_messages))?;
        counter(&mut e, "rejected_messages", "Messages on robot keys refused (malformed, forged, unknown robot)", Metrics::get(&m.rejected_messages))?;
        counter(&mut e, "rejected_requests", "API requests refused (malformed, not the caller's)", Metrics::get(&m.rejected_requests))?;
        counter(&mut e, "stale_reports", "Job reports of an old attempt, a finished job or another robot's job", Metrics::get(&m.stale_reports))?;
        counter(&mut e, "jobs_assigned", "Job assignments sent", Metrics::get(&m.jobs_assigned))?;
        counter(&mut e, "jobs_requeued", "Jobs taken back and queued again", Metrics::get(&m.jobs_requeued))?;
        counter(&mut e, "audits", "Shelf audits reported", Metrics::get(&m.audits))?;
        counter(&mut e, "jobs_from_audits", "Restocking jobs queued by audits", Metrics::get(&m.jobs_from_audits))?;
        counter(&mut e, "store_flush_failures", "Flushes of the fleet's writes that failed (tried again)", Metrics::get(&m.store_flush_failures))?;
        counter(
            &mut e,
            "commands_dropped",
            "Commands dropped because their robot's queue was full (a stalled link); the fleet repeats them",
            Metrics::get(&m.commands_dropped),
        )?;
        counter(&mut e, "shed_requests", "HTTP requests answered 503 because the fleet loop's queue was full", Metrics::get(&m.shed_requests))?;
        counter(&mut e, "chain_adopted", "Program versions taken from other sites of the chain", Metrics::get(&m.chain_adopted))?;
        counter(&mut e, "chain_siblings", "Versions another site made with other content under a version held (conflicts)", Metrics::get(&m.chain_siblings))?;
        counter(
            &mut e,
            "chain_rejected",
            "Chain messages refused: malformed, invalid, in another site's name or past the library's bounds",
            Metrics::get(&m.chain_rejected),
        )?;
        counter(
            &mut e,
            "http_connections_refused",
            "HTTP connections closed at once, past the total or the per-client cap",
            Metrics::get(&m.http_connections_refused),
        )?;
        counter(&mut e, "failed_sign_ins", "API requests with a missing, unknown or revoked token", Metrics::get(&m.failed_sign_ins))?;
        counter(&mut e, "throttled_sign_ins", "Failed sign-ins answered 429: their address failed too often", Metrics::get(&m.throttled_sign_ins))?;
        counter(
            &mut e,
            "refused_tls_handshakes",
            "TLS handshakes the fleet link refused (revoked or foreign certificates, timeouts)",
            crate::security::link_refusals::refused_tls_handshakes(),
        )?;
        counter(
            &mut e,
            "access_control_denials",
            "Messages and declarations Zenoh's access control denied on the fleet link",
            crate::security::link_refusals::access_control_denials(),
        )?;
        counter(&mut e, "refusal_log_lines", "Refusal lines written to the log", Metrics::get(&m.refusal_log_lines))?;
        labelled(&mut e, "refusals", "Refusals of messages and requests, by reason", MetricType::Counter, "reason", &m.refusals_by_reason())?;
        let gauges = m.gauges();
        labelled(&mut e, "jobs", "Jobs by state", MetricType::Gauge, "state", &gauges.jobs_by_state)?;
        labelled(&mut e, "robots", "Robots by status", MetricType::Gauge, "status", &gauges.robots_by_status)?;
        gauge(&mut e, "queue_depth", "Jobs waiting for a robot", gauges.queue_depth as i64)?;
        let stores: Vec<(&str, u64)> = gauges.shelves_to_restock.iter().map(|(s, n)| (s.as_str(), *n)).collect();
        labelled(&mut e, "shelves_to_restock", "Shelves below their store's restock_below with no job open, by store", MetricType::Gauge, "store", &stores)?;
        let (capacity, free) = (self.queue.0.max_capacity(), self.queue.0.capacity());
        gauge(&mut e, "loop_queue_depth", "HTTP requests waiting for the fleet loop", (capacity - free) as i64)?;
        gauge(&mut e, "loop_queue_capacity", "Room in the queue into the fleet loop", capacity as i64)?;
        gauge(&mut e, "store_bytes", "Bytes the store takes on disk", self.storage.0.size_on_disk() as i64)?;
        gauge(&mut e, "store_generation", "Acknowledged writes in the store", self.storage.0.generation() as i64)?;
        counter(&mut e, "store_corrupt_records", "Store records that failed their checksum or decoding", self.storage.0.corrupt_records())?;
        Ok(())
    }
}

/// The registry served at `/metrics`, prefixed `shelf_`.
pub fn registry(metrics: Arc<Metrics>, storage: Arc<dyn skill_store::Storage>, calls: tokio::sync::mpsc::Sender<super::ApiCall>) -> Registry {
    let mut registry = Registry::with_prefix("shelf");
    registry.register(
        "dispatch_seconds",
        "From an event reaching the loop to the commands it caused being queued for their robots (sent before their writes are on disk; a robot confirms its attempt, answered once durable, before its first item)",
        metrics.dispatch_seconds.clone(),
    );
    registry.register("report_seconds", "From a robot's report reaching the loop to its acknowledgement", metrics.report_seconds.clone());
    registry.register("store_flush_seconds", "One flush of the fleet's group-committed writes", metrics.store_flush_seconds.clone());
    registry.register("loop_seconds", "One iteration of the fleet loop, by event", metrics.loop_seconds.clone());
    registry.register("http_requests", "HTTP requests by route, method and status", metrics.http_requests.clone());
    registry.register_collector(Box::new(FleetCollector { metrics, storage: StorageProbe(storage), queue: QueueProbe(calls) }));
    registry
}

/// `GET /metrics`.
pub async fn scrape(State(state): State<AppState>) -> Result<Response, ApiError> {
    let mut body = String::new();
    prometheus_client::encoding::text::encode(&mut body, &state.registry)
        .map_err(|_| ApiError::with_status(axum::http::StatusCode::INTERNAL_SERVER_ERROR, "metrics encoding failed"))?;
    Ok(([(header::CONTENT_TYPE, CONTENT_TYPE)], body).into_response())
}

/// Counts every HTTP request by its route (the pattern, not the path, so
/// made-up paths cannot grow the label set), method and status.
pub async fn count_requests(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let route = request.extensions().get::<MatchedPath>().map_or_else(|| "(unmatched)".to_string(), |p| p.as_str().to_string());
    let method = request.method().as_str().to_string();
    let response = next.run(request).await;
    state.metrics.http_requests.get_or_create(&[("route", route), ("method", method), ("status", response.status().as_u16().to_string())]).inc();
    response
}
