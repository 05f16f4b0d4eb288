//! Request bodies through the coordinator's real HTTP router
//! (`coordinator::http::app`), signed in as an admin, in front of a real
//! fleet on a memory store: a body reaches the same extractors, checks and
//! fleet intake as on a running coordinator. The first byte picks the
//! route; the rest is the body.

use std::sync::{Arc, OnceLock};
use std::time::Duration;

use axum::body::Body;
use axum::http::{Method, Request as HttpRequest};
use coordinator::fleet::{Fleet, FleetRules, Metrics};
use coordinator::http::{app, ApiCall, AppState};
use coordinator::security::Security;
use coordinator::teach::Teaching;
use skill_store::{MemoryStorage, Storage};
use tokio::sync::{broadcast, mpsc, watch};
use tower::ServiceExt;

/// Every route that takes a body.
const ROUTES: &[(Method, &str)] = &[
    (Method::POST, "/api/jobs"),
    (Method::POST, "/api/programs/import"),
    (Method::POST, "/api/layout"),
    (Method::PUT, "/api/stores/store-a/layout"),
    (Method::POST, "/api/scans"),
    (Method::POST, "/api/tokens"),
    (Method::POST, "/api/teach"),
    (Method::POST, "/api/teach/s-1/demonstrate"),
    (Method::POST, "/api/teach/s-1/specify"),
    (Method::POST, "/api/teach/s-1/unspecify"),
    (Method::POST, "/api/teach/s-1/select"),
    (Method::POST, "/api/teach/s-1/action"),
    (Method::POST, "/api/teach/s-1/confirm"),
];

/// A fleet is started afresh after this many requests, so that what the
/// fuzzer submits cannot grow without bound.
const REQUESTS_PER_FLEET: u64 = 2_000;

struct Harness {
    runtime: tokio::runtime::Runtime,
    router: axum::Router,
    token: String,
}

fn fresh_fleet() -> Fleet {
    let storage: Arc<dyn Storage> = Arc::new(MemoryStorage::new());
    let config = coordinator::CoordinatorConfig::default();
    let layout = protocol::StoreLayout::uniform(protocol::StoreId::new("store-a").expect("a store id"), 4, 4, 3, protocol::ShelfGeometry::default());
    storage.put_layout(&layout).expect("a memory store takes a layout");
    storage.put_program(&protocol::samples::cereal_boxes_program()).expect("a memory store takes a program");
    Fleet::load(storage, FleetRules::from_config(&config), Arc::default(), protocol::now_ms()).expect("a memory store loads")
}

/// The fleet loop's stand-in: one fleet answering every call in turn.
async fn answer(mut calls: mpsc::Receiver<ApiCall>) {
    let mut fleet = fresh_fleet();
    let mut served = 0u64;
    while let Some((request, reply)) = calls.recv().await {
        served += 1;
        if served.is_multiple_of(REQUESTS_PER_FLEET) {
            fleet = fresh_fleet();
        }
        let (answer, _outbound) = fleet.handle_request(request, protocol::now_ms());
        let _ = reply.send(answer);
    }
}

fn harness() -> &'static Harness {
    static HARNESS: OnceLock<Harness> = OnceLock::new();
    HARNESS.get_or_init(|| {
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("a runtime");
        let storage: Arc<dyn Storage> = Arc::new(MemoryStorage::new());
        let security = Arc::new(Security::plain(storage.clone()).expect("an empty memory store loads"));
        let admin = protocol::AccessName::new("fuzz").expect("a name");
        let token = security.tokens.issue(admin, protocol::Role::Admin, 1).expect("a token").token;
        let (calls, loop_calls) = mpsc::channel(64);
        let (changes, _) = broadcast::channel(1);
        let (_, stopping) = watch::channel(false);
        let teaching = Arc::new(Teaching::new(None, Duration::from_millis(50)));
        let metrics: Arc<Metrics> = Arc::default();
        runtime.spawn(answer(loop_calls));
        let router = app(AppState::connected(calls, changes, stopping, teaching, security, storage, metrics));
        Harness { runtime, router, token }
    })
}

/// One request body to one route; any answer but a server error is fine.
pub fn body(data: &[u8]) {
    let Some((&route, body)) = data.split_first() else { return };
    let (method, path) = &ROUTES[route as usize % ROUTES.len()];
    let h = harness();
    let request = HttpRequest::builder()
        .method(method.clone())
        .uri(*path)
        .header("authorization", format!("Bearer {}", h.token))
        .header("content-type", "application/json")
        .body(Body::from(body.to_vec()))
        .expect("a request builds");
    let response = h.runtime.block_on(h.router.clone().oneshot(request)).expect("the router answers");
    let status = response.status();
    // 503 is the teaching link's (none here); 500 would be a defect.
    assert!(status != axum::http::StatusCode::INTERNAL_SERVER_ERROR, "{method} {path} answered 500");
}
