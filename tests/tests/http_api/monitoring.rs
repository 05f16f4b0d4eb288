//! The monitoring shipped for the ecosystem (coordinator/monitoring/):
//! Prometheus alerting rules, checked and unit-tested with Debian's
//! `promtool`, and a Grafana dashboard; both name only metrics the
//! coordinator's `/metrics` serves.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use super::metrics::{parse_with_prometheus, scrape};
use super::*;

fn monitoring() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../coordinator/monitoring")
}

/// `promtool` (Debian's `prometheus` package); `None`, loudly, without it,
/// a failure when `CI` is set.
fn promtool() -> Option<&'static str> {
    if Command::new("promtool").arg("--version").output().is_ok_and(|o| o.status.success()) {
        return Some("promtool");
    }
    assert!(std::env::var_os("CI").is_none(), "CI: promtool is missing (apt-get install prometheus)");
    eprintln!("SKIPPED: promtool is not installed (apt-get install prometheus)");
    None
}

#[test]
fn the_alerting_rules_pass_promtool_and_their_unit_tests() {
    let Some(promtool) = promtool() else { return };
    for args in [["check", "rules", "shelf-fleet.rules.yml"], ["test", "rules", "shelf-fleet.rules.test.yml"]] {
        let out = Command::new(promtool).args(args).current_dir(monitoring()).output().unwrap();
        assert!(out.status.success(), "promtool {args:?}: {}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    }
}

/// Every `shelf_…` name in `text` (a PromQL expression or a whole file).
fn metric_names(text: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    let bytes = text.as_bytes();
    let mut i = 0;
    while let Some(at) = text[i..].find("shelf_") {
        let start = i + at;
        let boundary = start == 0 || !(bytes[start - 1].is_ascii_alphanumeric() || bytes[start - 1] == b'_' || bytes[start - 1] == b'-');
        let end = text[start..].find(|c: char| !(c.is_ascii_alphanumeric() || c == '_')).map_or(text.len(), |e| start + e);
        if boundary {
            names.insert(text[start..end].to_string());
        }
        i = end;
    }
    names
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_and_the_rules_name_only_served_metrics() {
    let dashboard: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(monitoring().join("grafana-dashboard.json")).unwrap()).unwrap();
    assert_eq!(dashboard["uid"], "shelf-fleet");
    let panels = dashboard["panels"].as_array().unwrap();
    assert!(panels.len() >= 8, "{} panels", panels.len());
    let mut exprs = Vec::new();
    for panel in panels {
        assert!(panel["title"].as_str().is_some_and(|t| !t.is_empty()), "a panel without a title: {panel}");
        let targets = panel["targets"].as_array().unwrap_or_else(|| panic!("{} has no queries", panel["title"]));
        exprs.extend(targets.iter().map(|t| t["expr"].as_str().unwrap().to_string()));
    }
    let rules = std::fs::read_to_string(monitoring().join("shelf-fleet.rules.yml")).unwrap();
    let named: BTreeSet<String> = exprs.iter().flat_map(|e| metric_names(e)).chain(metric_names(&rules)).collect();
    assert!(named.contains("shelf_shelves_to_restock") && named.contains("shelf_dispatch_seconds_bucket"), "{named:?}");

    // What the coordinator serves, as Prometheus reads it.
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let viewer = issue_token(&coordinator, "scraper", Role::Viewer).await;
    // One API request, so the per-route family has a series.
    let (status, _) = send(&Api { app: coordinator.app(), token: Some(viewer.clone()) }, Method::GET, "/api/robots", None).await;
    assert_eq!(status, StatusCode::OK);
    tokio::time::sleep(Duration::from_millis(1500)).await; // the loop's gauges, taken once a second
    let (status, _, text) = scrape(&coordinator.app(), Some(&viewer)).await;
    assert_eq!(status, StatusCode::OK);
    let Some(families) = parse_with_prometheus(&text) else { return };
    let served: BTreeSet<String> = families
        .as_object()
        .unwrap()
        .iter()
        .flat_map(|(family, f)| {
            let kind = f["type"].as_str().unwrap_or_default();
            let names: Vec<String> = match kind {
                "counter" => vec![format!("{family}_total")],
                "histogram" => ["_bucket", "_sum", "_count"].iter().map(|s| format!("{family}{s}")).collect(),
                _ => vec![family.clone()],
            };
            names.into_iter().chain([family.clone()])
        })
        .collect();
    let unknown: Vec<&String> = named.iter().filter(|n| !served.contains(*n)).collect();
    assert!(unknown.is_empty(), "the dashboard or the rules name metrics /metrics does not serve: {unknown:?}; served: {served:?}");
    // Each test store's layout is a series of its own, at 0: the alert clears.
    assert!(
        families["shelf_shelves_to_restock"]["samples"].as_array().unwrap().iter().any(|s| s[1]["store"] == "store-a" && s[2] == 0.0),
        "{}",
        families["shelf_shelves_to_restock"]
    );
}
