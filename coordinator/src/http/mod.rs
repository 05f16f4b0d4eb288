//! The HTTP API, its OpenAPI document, the live event stream and the
//! dashboard, served by the coordinator itself.
//!
//! [`app`] builds the router from an [`AppState`], so the API is tested
//! without a socket. Every fleet handler turns the HTTP request into the
//! same [`Request`] the Zenoh API takes and sends it to the coordinator's
//! event loop, so both APIs share one code path (validation, store writes,
//! dispatch, the fleet's rules). Teaching handlers forward steps to the
//! robot hosting the session ([`crate::teach`]). Routes are registered
//! through `utoipa-axum`, so the document at `/api/openapi.json` is
//! generated from the handlers themselves.
//!
//! One file per resource group: [`robots`], [`jobs`], [`shelves`], [`programs`],
//! [`catalog`] (priors, products, layouts), [`events`] (the stream) and
//! [`teach`]; [`error`] holds the error responses and [`extract`] the path
//! parameters, validated once.

mod audit;
pub mod auth;
mod catalog;
mod chain;
mod error;
mod events;
mod extract;
mod jobs;
mod programs;
pub mod prometheus;
mod robots;
pub mod serve;
mod shelves;
mod stores;
mod teach;
mod tokens;

use std::sync::Arc;
use std::time::Duration;

use axum::extract::DefaultBodyLimit;
use axum::http::header;
use axum::response::Html;
use axum::routing::get;
use axum::{Json, Router};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{FromReply, Reply};
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub use error::{ApiError, ErrorBody};
pub use events::{EVENT_BUFFER, EVENT_FLUSH};

use crate::bundle::MAX_BUNDLE_BYTES;
use crate::fleet::FleetChanges;
use crate::security::Security;
use crate::teach::Teaching;

/// The largest request body, but for a program bundle's.
pub const MAX_BODY_BYTES: usize = 1 << 20;
/// API requests served at once; more are shed with 503 and Retry-After,
/// so a burst costs a retry, not the latency of everyone (or memory).
/// The event stream, long-lived, is bounded per token instead.
pub const MAX_IN_FLIGHT: usize = 64;

/// A request for the event loop and where to send its reply.
pub type ApiCall = (Request, oneshot::Sender<Reply>);

/// What the handlers share: the channel into the coordinator's loop, the
/// change feed, the teaching link, the shutdown signal, the tokens and the
/// audit log.
#[derive(Clone)]
pub struct AppState {
    calls: mpsc::Sender<ApiCall>,
    changes: broadcast::Sender<Arc<FleetChanges>>,
    stopping: watch::Receiver<bool>,
    teaching: Arc<Teaching>,
    access: Arc<auth::Access>,
    storage: Arc<dyn skill_store::Storage>,
    metrics: Arc<crate::fleet::Metrics>,
    registry: Arc<prometheus_client::registry::Registry>,
    in_flight: Arc<tokio::sync::Semaphore>,
}

impl AppState {
    /// The counters the server adds to.
    pub fn metrics(&self) -> &Arc<crate::fleet::Metrics> {
        &self.metrics
    }

    /// An app on the loop behind `calls`, with no change feed, no link to
    /// robots (teaching answers 503) and no token (every API call is 401).
    pub fn new(calls: mpsc::Sender<ApiCall>) -> Self {
        let (changes, _) = broadcast::channel(1);
        let (_, stopping) = watch::channel(false);
        let storage: Arc<dyn skill_store::Storage> = Arc::new(skill_store::MemoryStorage::new());
        let security = Arc::new(Security::plain(storage.clone()).expect("an empty memory storage loads"));
        let teaching = Arc::new(Teaching::new(None, Duration::from_secs(1)));
        Self::connected(calls, changes, stopping, teaching, security, storage, Arc::default())
    }

    /// The full app of a running coordinator.
    pub fn connected(
        calls: mpsc::Sender<ApiCall>,
        changes: broadcast::Sender<Arc<FleetChanges>>,
        stopping: watch::Receiver<bool>,
        teaching: Arc<Teaching>,
        security: Arc<Security>,
        storage: Arc<dyn skill_store::Storage>,
        metrics: Arc<crate::fleet::Metrics>,
    ) -> Self {
        let registry = Arc::new(prometheus::registry(metrics.clone(), storage.clone(), calls.clone()));
        let in_flight = Arc::new(tokio::sync::Semaphore::new(MAX_IN_FLIGHT));
        AppState { calls, changes, stopping, teaching, access: Arc::new(auth::Access::new(security)), storage, metrics, registry, in_flight }
    }

    pub(crate) fn storage(&self) -> &Arc<dyn skill_store::Storage> {
        &self.storage
    }

    /// Sends one request to the event loop; its reply typed as the value
    /// the request calls for, a refusal as its HTTP error.
    async fn call<T: FromReply>(&self, request: Request) -> Result<T, ApiError> {
        let (tx, rx) = oneshot::channel();
        // A full queue sheds the request (503, Retry-After) instead of
        // queueing without bound.
        self.calls.try_send((request, tx)).map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => {
                crate::fleet::Metrics::bump(&self.metrics.shed_requests);
                ApiError::unavailable("the coordinator is busy; retry shortly")
            }
            mpsc::error::TrySendError::Closed(_) => ApiError::unavailable("the coordinator is shutting down"),
        })?;
        match rx.await.map_err(|_| ApiError::unavailable("the coordinator is shutting down"))? {
            Reply::Error { kind, message } => Err(ApiError::from_kind(kind, message)),
            reply => T::from_reply(reply).map_err(ApiError::unexpected),
        }
    }
}

/// The bearer-token scheme, declared for every operation.
struct BearerScheme;

impl utoipa::Modify for BearerScheme {
    fn modify(&self, openapi: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{HttpAuthScheme, HttpBuilder, SecurityRequirement, SecurityScheme};
        let components = openapi.components.get_or_insert_with(Default::default);
        let scheme =
            HttpBuilder::new().scheme(HttpAuthScheme::Bearer).description(Some("An API token: viewer, operator or admin (`coordinator token issue`)")).build();
        components.add_security_scheme("bearer", SecurityScheme::Http(scheme));
        openapi.security = Some(vec![SecurityRequirement::new("bearer", Vec::<String>::new())]);
    }
}

#[derive(OpenApi)]
#[openapi(
    modifiers(&BearerScheme),
    info(title = "shelf-fleet coordinator", description = "Robots, restocking jobs, shelf programs, the fleet prior, teaching sessions and the live event stream."),
    tags(
        (name = "robots", description = "The fleet's robots and their state"),
        (name = "jobs", description = "Restocking jobs: the queue, submission, cancellation"),
        (name = "shelves", description = "Shelf locations: program, goal slots, what was last seen filled"),
        (name = "programs", description = "The shelf-program library, versions and bundles"),
        (name = "teach", description = "Teaching sessions hosted by robots (Fig. 7 of the paper)"),
        (name = "fleet", description = "Priors, products, layouts and the event stream"),
    )
)]
struct ApiDoc;

fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(robots::list_robots))
        .routes(routes!(robots::one_robot))
        .routes(routes!(robots::pause_robot))
        .routes(routes!(robots::resume_robot))
        .routes(routes!(jobs::list_jobs, jobs::submit_job))
        .routes(routes!(jobs::one_job))
        .routes(routes!(jobs::cancel_job))
        .routes(routes!(jobs::retry_job))
        .routes(routes!(stores::list_stores))
        .routes(routes!(stores::list_sites))
        .routes(routes!(chain::chain_status))
        .routes(routes!(stores::store_layout, stores::put_store_layout))
        .routes(routes!(shelves::list_shelves))
        .routes(routes!(shelves::one_shelf))
        .routes(routes!(shelves::shelf_history))
        .routes(routes!(stores::fleet_history))
        .routes(routes!(shelves::scan))
        .routes(routes!(programs::list_programs))
        .routes(routes!(programs::export_programs))
        // A bundle may be large; every other body is small.
        .merge(OpenApiRouter::new().routes(routes!(programs::import_programs)).layer(DefaultBodyLimit::max(MAX_BUNDLE_BYTES)))
        .routes(routes!(programs::one_program))
        .routes(routes!(programs::program_versions))
        .routes(routes!(catalog::priors))
        .routes(routes!(catalog::products))
        .routes(routes!(catalog::layout))
        .routes(routes!(events::events))
        .routes(routes!(teach::start_teaching))
        .routes(routes!(teach::teaching_view, teach::close_teaching))
        .routes(routes!(teach::demonstrate))
        .routes(routes!(teach::perceive))
        .routes(routes!(teach::undo))
        .routes(routes!(teach::specify))
        .routes(routes!(teach::unspecify))
        .routes(routes!(teach::select))
        .routes(routes!(teach::confirm))
        .routes(routes!(teach::add_action))
        .routes(routes!(programs::program_reach))
        .routes(routes!(audit::whoami))
        .routes(routes!(audit::audit_log))
        .routes(routes!(tokens::list_tokens, tokens::issue_token))
        .routes(routes!(tokens::revoke_token))
}

/// The OpenAPI document of the HTTP API, built from the route handlers.
pub fn openapi() -> utoipa::openapi::OpenApi {
    api_router().split_for_parts().1
}

/// The router: JSON API under `/api` (every route behind a token), the
/// dashboard at `/` and the OpenAPI document open.
pub fn app(state: AppState) -> Router {
    let (router, api) = api_router().split_for_parts();
    let api = Arc::new(api);
    let router = router
        .route("/metrics", get(prometheus::scrape))
        .route_layer(axum::middleware::from_fn_with_state(state.clone(), auth::authorize))
        .route_layer(axum::middleware::from_fn_with_state(state.clone(), shed_load))
        .route_layer(axum::middleware::from_fn_with_state(state.clone(), prometheus::count_requests))
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .route("/api/openapi.json", get(move || async move { Json(api.as_ref().clone()) }))
        .route("/", get(|| async { Html(include_str!("../../web/index.html")) }));
    // The page and its scripts are open (added after the token check's
    // layer): signing in happens in them.
    let router = WEB_SCRIPTS.iter().fold(router, |router, &(name, text)| {
        router.route(&format!("/{name}"), get(move || async move { ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], text) }))
    });
    router
        .route("/app.css", get(|| async { ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], include_str!("../../web/app.css")) }))
        .fallback(|| async { ApiError::not_found("no such route") })
        .layer(axum::middleware::map_response(security_headers))
        .with_state(state)
}

/// The dashboard's ES modules, served at `/{name}`: index.html loads
/// app.js, which imports the others.
const WEB_SCRIPTS: [(&str, &str); 11] = [
    ("core.js", include_str!("../../web/core.js")),
    ("teach.js", include_str!("../../web/teach.js")),
    ("session.js", include_str!("../../web/session.js")),
    ("pictures.js", include_str!("../../web/pictures.js")),
    ("app.js", include_str!("../../web/app.js")),
    ("follow-up.js", include_str!("../../web/follow-up.js")),
    ("store-pages.js", include_str!("../../web/store-pages.js")),
    ("shelves-page.js", include_str!("../../web/shelves-page.js")),
    ("charts.js", include_str!("../../web/charts.js")),
    ("teach-keys.js", include_str!("../../web/teach-keys.js")),
    ("chain-page.js", include_str!("../../web/chain-page.js")),
];

/// What the dashboard may load and run: only the coordinator's own
/// scripts, styles and connections (no inline script or style, nothing
/// from elsewhere), never framed.
pub const CONTENT_SECURITY_POLICY: &str =
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'";

/// Every answer carries the policy, and is never sniffed into another type.
async fn security_headers(mut response: axum::response::Response) -> axum::response::Response {
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_SECURITY_POLICY, header::HeaderValue::from_static(CONTENT_SECURITY_POLICY));
    headers.insert(header::X_CONTENT_TYPE_OPTIONS, header::HeaderValue::from_static("nosniff"));
    headers.insert(header::REFERRER_POLICY, header::HeaderValue::from_static("no-referrer"));
    headers.insert(header::X_FRAME_OPTIONS, header::HeaderValue::from_static("DENY"));
    response
}

/// Load shedding: past [`MAX_IN_FLIGHT`] requests in progress, answers
/// 503 with `Retry-After` at once and counts it.
async fn shed_load(
    axum::extract::State(s): axum::extract::State<AppState>,
    request: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    use axum::response::IntoResponse;
    if request.uri().path() == "/api/events" {
        return next.run(request).await;
    }
    let Ok(_permit) = s.in_flight.clone().try_acquire_owned() else {
        crate::fleet::Metrics::bump(&s.metrics.shed_requests);
        return ApiError::unavailable("the coordinator is busy; retry shortly").into_response();
    };
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::body::Body;
    use tower::ServiceExt;

    /// Every operation of the OpenAPI document is served (none falls to the
    /// "no such route" fallback or a wrong method), so the document cannot
    /// promise what the router does not do.
    #[tokio::test]
    async fn every_documented_operation_is_routed() {
        let (calls, _) = mpsc::channel(1);
        let app = app(AppState::new(calls));
        let doc = serde_json::to_value(openapi()).unwrap();
        let mut operations = 0;
        for (path, item) in doc["paths"].as_object().unwrap() {
            let uri = path.replace("{id}", "x").replace("{session}", "1").replace("{store}", "x").replace("{name}", "x");
            let uri = ["{aisle}", "{bay}", "{board}"].iter().fold(uri, |u, p| u.replace(p, "1"));
            for method in item.as_object().unwrap().keys().filter(|m| ["get", "post", "put", "delete"].contains(&m.as_str())) {
                let request = axum::http::Request::builder().method(method.to_uppercase().as_str()).uri(&uri).body(Body::empty()).unwrap();
                let response = app.clone().oneshot(request).await.unwrap();
                let status = response.status();
                let body = axum::body::to_bytes(response.into_body(), 1 << 20).await.unwrap();
                let text = String::from_utf8_lossy(&body);
                assert!(!text.contains("no such route") && status != axum::http::StatusCode::METHOD_NOT_ALLOWED, "{method} {path}: {status} {text}");
                operations += 1;
            }
        }
        assert_eq!(operations, 45);
    }

    /// The dashboard and the API answer under a Content-Security-Policy
    /// that allows no inline script or style and nothing from elsewhere.
    #[tokio::test]
    async fn the_dashboard_is_served_under_a_strict_content_security_policy() {
        let (calls, _) = mpsc::channel(1);
        let app = app(AppState::new(calls));
        let scripts = WEB_SCRIPTS.map(|(name, _)| format!("/{name}"));
        for path in ["/", "/app.css", "/api/robots"].into_iter().chain(scripts.iter().map(String::as_str)) {
            let response = app.clone().oneshot(axum::http::Request::builder().uri(path).body(Body::empty()).unwrap()).await.unwrap();
            let csp = response.headers().get("content-security-policy").map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
            assert!(csp.contains("script-src 'self'") && csp.contains("style-src 'self'") && !csp.contains("unsafe-inline"), "{path}: {csp:?}");
            assert_eq!(response.headers().get("x-content-type-options").map(|v| v.to_str().unwrap()), Some("nosniff"), "{path}");
            assert_eq!(response.headers().get("x-frame-options").map(|v| v.to_str().unwrap()), Some("DENY"), "{path}");
            assert_eq!(response.headers().get("referrer-policy").map(|v| v.to_str().unwrap()), Some("no-referrer"), "{path}");
            assert!(csp.contains("frame-ancestors 'none'"), "{path}: {csp:?}");
            // The page and its files load without a token (signing in
            // happens in them); the API does not.
            let open = !path.starts_with("/api/");
            assert_eq!(response.status().is_success(), open, "{path}: {}", response.status());
        }
        // Nothing in the page needs inline style or script.
        // The page loads one module; every module another imports is
        // served, and every one served is imported.
        let index = include_str!("../../web/index.html");
        let loaded: Vec<&str> = index.split("<script ").skip(1).filter_map(|rest| rest.split('>').next()).collect();
        assert_eq!(loaded, [r#"type="module" src="/app.js""#], "index.html loads app.js as a module, and nothing else");
        let served: std::collections::BTreeSet<&str> = WEB_SCRIPTS.iter().map(|(name, _)| *name).collect();
        let mut imported = std::collections::BTreeSet::from(["app.js"]);
        for (name, text) in WEB_SCRIPTS {
            for line in text.lines().filter(|l| l.starts_with("import ")) {
                let module = line.rsplit("from './").next().and_then(|rest| rest.split('\'').next()).unwrap_or_default();
                assert!(served.contains(module), "{name} imports {module:?}, which is not served");
                imported.insert(module);
            }
            assert!(!text.contains("'use strict'"), "{name}: modules are strict already");
        }
        assert_eq!(imported, served, "every module served is imported");
        let files = std::iter::once(("index.html", index)).chain(WEB_SCRIPTS);
        for (file, text) in files {
            assert!(!text.contains("style=\"") && !text.contains("<script>") && !text.contains(" onclick=\""), "{file} has inline style or script");
        }
    }

    /// Past the in-flight limit a request is shed at once with 503 and
    /// Retry-After, and counted; nothing queues without bound.
    #[tokio::test]
    async fn requests_past_the_in_flight_limit_are_shed() {
        let (calls, _loop_that_never_answers) = mpsc::channel(MAX_IN_FLIGHT * 2);
        let queue = calls.clone();
        let storage: Arc<dyn skill_store::Storage> = Arc::new(skill_store::MemoryStorage::new());
        let security = Arc::new(Security::plain(storage.clone()).unwrap());
        let token = security.tokens.issue(protocol::AccessName::new("viewer").unwrap(), protocol::Role::Viewer, 1).unwrap().token;
        let (changes, _) = broadcast::channel(1);
        let (_, stopping) = watch::channel(false);
        let teaching = Arc::new(Teaching::new(None, Duration::from_secs(1)));
        let metrics: Arc<crate::fleet::Metrics> = Arc::default();
        let app = app(AppState::connected(calls, changes, stopping, teaching, security, storage, metrics.clone()));
        let get = || axum::http::Request::builder().uri("/api/robots").header("authorization", format!("Bearer {token}")).body(Body::empty()).unwrap();
        let waiting: Vec<_> = (0..MAX_IN_FLIGHT).map(|_| tokio::spawn(app.clone().oneshot(get()))).collect();
        // Every permit is held by a request waiting on the loop.
        while queue.max_capacity() - queue.capacity() < MAX_IN_FLIGHT {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let response = tokio::time::timeout(Duration::from_secs(5), app.clone().oneshot(get())).await.expect("shed at once").unwrap();
        assert_eq!(response.status(), axum::http::StatusCode::SERVICE_UNAVAILABLE);
        assert_eq!(response.headers()["retry-after"], "1");
        assert_eq!(crate::fleet::Metrics::get(&metrics.shed_requests), 1);
        for w in waiting {
            w.abort();
        }
    }
}
