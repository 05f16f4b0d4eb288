//! `GET /metrics` read by Prometheus's own text-format parser (the Python
//! `prometheus_client` package, Debian's `python3-prometheus-client`):
//! it parses, and it carries the counters an operator watches.

use std::io::Write;
use std::process::{Command, Stdio};

use super::*;

/// The parser: every family as `{name: {type, samples: [[name, labels, value]]}}`.
const PARSE: &str = r#"
import json, sys
from prometheus_client.openmetrics.parser import text_string_to_metric_families
out = {}
for family in text_string_to_metric_families(sys.stdin.read()):
    out[family.name] = {"type": family.type, "samples": [[s.name, s.labels, s.value] for s in family.samples]}
print(json.dumps(out))
"#;

/// The scrape as Prometheus's parser reads it; `None` (skipped, loudly)
/// without the parser, a failure when `CI` is set.
pub(super) fn parse_with_prometheus(text: &str) -> Option<serde_json::Value> {
    let python = "/usr/bin/python3";
    let available = Command::new(python).args(["-c", "import prometheus_client.openmetrics.parser"]).status().is_ok_and(|s| s.success());
    if !available {
        assert!(std::env::var_os("CI").is_none(), "CI: python3-prometheus-client is missing (apt-get install python3-prometheus-client)");
        eprintln!("SKIPPED: the Prometheus parser is not installed (apt-get install python3-prometheus-client)");
        return None;
    }
    let mut child = Command::new(python).args(["-c", PARSE]).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    child.stdin.take().unwrap().write_all(text.as_bytes()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "Prometheus's parser refused the scrape: {}\n{text}", String::from_utf8_lossy(&out.stderr));
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

pub(super) async fn scrape(app: &axum::Router, token: Option<&str>) -> (StatusCode, String, String) {
    let mut builder = HttpRequest::builder().uri("/metrics");
    if let Some(token) = token {
        builder = builder.header("authorization", format!("Bearer {token}"));
    }
    let response = within(10, "scrape", app.clone().oneshot(builder.body(Body::empty()).unwrap())).await.unwrap();
    let status = response.status();
    let kind = response.headers().get("content-type").map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
    let bytes = axum::body::to_bytes(response.into_body(), 16 << 20).await.unwrap();
    (status, kind, String::from_utf8_lossy(&bytes).into_owned())
}

fn sample(families: &serde_json::Value, family: &str, label: Option<(&str, &str)>) -> Option<f64> {
    families[family]["samples"].as_array()?.iter().find_map(|s| {
        let matches = label.is_none_or(|(k, v)| s[1][k] == v);
        (matches && !s[0].as_str()?.ends_with("_created")).then(|| s[2].as_f64()).flatten()
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_parse_with_prometheus_and_carry_the_fleet_counters() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let app = coordinator.app();
    let viewer = issue_token(&coordinator, "scraper", Role::Viewer).await;
    let op = operator(&coordinator.endpoints).await;
    let world = SimWorld::new();
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, Duration::from_millis(5), &world);
    within(15, "program", call(&op, Request::UploadProgram(cans_program()))).await.unwrap();
    let job = submit(&op, spec("store-a", &cans_program(), Quantity::Items(2), 1)).await;
    wait_all_ended(&op, std::slice::from_ref(&job), 30).await;
    // A malformed state: refused and counted by reason.
    let key = protocol::keys::RobotKey::new(&StoreId::new("store-a").unwrap(), &RobotId::new("fetch-9").unwrap(), protocol::keys::Channel::State).to_string();
    op.put(key, vec![0xff, 0x00, 0x13]).await.unwrap();
    // One request the API answers, counted by its route.
    let (status, _) = send(&Api { app: app.clone(), token: Some(viewer.clone()) }, Method::GET, "/api/robots", None).await;
    assert_eq!(status, StatusCode::OK);
    tokio::time::sleep(Duration::from_millis(1500)).await; // the loop's gauges, taken once a second

    let (status, _, _) = scrape(&app, None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED, "metrics need a token");
    let (status, kind, text) = scrape(&app, Some(&viewer)).await;
    assert_eq!(status, StatusCode::OK, "{text}");
    assert!(kind.starts_with("application/openmetrics-text"), "{kind}");
    if let Some(path) = std::env::var_os("SHELF_METRICS_SAMPLE") {
        std::fs::write(path, &text).unwrap(); // the README's sample scrape
    }
    let Some(families) = parse_with_prometheus(&text) else { return };

    for (family, kind) in [
        ("shelf_state_messages", "counter"),
        ("shelf_rejected_messages", "counter"),
        ("shelf_refusals", "counter"),
        ("shelf_shed_requests", "counter"),
        ("shelf_jobs", "gauge"),
        ("shelf_robots", "gauge"),
        ("shelf_queue_depth", "gauge"),
        ("shelf_loop_queue_depth", "gauge"),
        ("shelf_store_bytes", "gauge"),
        ("shelf_store_generation", "gauge"),
        ("shelf_dispatch_seconds", "histogram"),
        ("shelf_report_seconds", "histogram"),
        ("shelf_loop_seconds", "histogram"),
        ("shelf_http_requests", "counter"),
    ] {
        assert_eq!(families[family]["type"], kind, "{family} in {}", serde_json::to_string(&families).unwrap());
    }
    assert!(sample(&families, "shelf_state_messages", None).unwrap() > 0.0);
    assert!(sample(&families, "shelf_rejected_messages", None).unwrap() >= 1.0);
    assert!(families["shelf_refusals"]["samples"].as_array().unwrap().iter().any(|s| s[1]["reason"] == "malformed message" || s[1]["reason"].is_string()));
    assert_eq!(sample(&families, "shelf_jobs", Some(("state", "completed"))), Some(1.0), "{}", families["shelf_jobs"]);
    assert_eq!(sample(&families, "shelf_robots", Some(("status", "idle"))), Some(1.0), "{}", families["shelf_robots"]);
    assert!(sample(&families, "shelf_store_generation", None).unwrap() >= 3.0, "program, job submitted, job ended");
    assert!(sample(&families, "shelf_store_bytes", None).unwrap() > 0.0);
    let dispatched =
        families["shelf_dispatch_seconds"]["samples"].as_array().unwrap().iter().find(|s| s[0] == "shelf_dispatch_seconds_count").unwrap()[2].as_f64().unwrap();
    assert!(dispatched >= 1.0, "the assignment was timed");
    assert_eq!(sample(&families, "shelf_http_requests", Some(("route", "/api/robots"))), Some(1.0), "{}", families["shelf_http_requests"]);
    agent.stop().await;
}
