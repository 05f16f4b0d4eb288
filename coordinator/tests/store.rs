//! The store commands as an operator runs them against the binary: a
//! damaged data folder makes `serve` refuse with a clear message (and
//! `--accept-rollback` start), `store verify` names the damage, and a
//! backup taken while the coordinator serves restores every acknowledged
//! job, which the restored coordinator says it was.

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use protocol::messages::client_to_coordinator::Request;
use protocol::*;

use protocol::samples::{fill_spec, SAMPLE_STORE};
use test_support::{free_endpoint, within};

fn run(args: &[&str]) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_coordinator"));
    command.args(args);
    test_support::run(command, Duration::from_secs(60))
}

fn text(out: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

fn serve(data: &Path, endpoint: &str, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_coordinator"))
        .args(["serve", "--data", data.to_str().unwrap(), "--listen", endpoint, "--link-security", "none"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("coordinator starts")
}

/// Serves `data`, queues `jobs` jobs (no robots: they stay queued), backs
/// the store up while serving when `backup` is given, then kills it.
async fn queue_jobs(data: &Path, jobs: u16, backup: Option<&Path>) -> Vec<JobId> {
    let endpoint = free_endpoint();
    let mut child = serve(data, &endpoint, &[]);
    let endpoints = vec![endpoint.clone()];
    let op = within(20, "operator", fleet_link::open_client(&endpoints, None)).await.unwrap();
    let program = protocol::samples::cereal_boxes_program();
    let call = Duration::from_secs(5);
    within(20, "program", fleet_link::request::<ProgramRef>(&op, &Request::UploadProgram(program.clone()), call)).await.unwrap();
    let layout = Request::PutLayout(protocol::samples::sample_layout(SAMPLE_STORE));
    within(20, "layout", fleet_link::request::<protocol::LayoutSummary>(&op, &layout, call)).await.unwrap();
    let mut ids = Vec::new();
    for aisle in 1..=jobs {
        ids.push(within(15, "submit", fleet_link::request::<JobId>(&op, &Request::SubmitJob(fill_spec(SAMPLE_STORE, &program, aisle)), call)).await.unwrap());
    }
    if let Some(dest) = backup {
        let args = ["store", "backup", data.to_str().unwrap(), dest.to_str().unwrap(), "--connect", &endpoint];
        let out = tokio::task::spawn_blocking({
            let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
            move || run(&args.iter().map(String::as_str).collect::<Vec<_>>())
        })
        .await
        .unwrap();
        assert!(out.status.success(), "backup while serving: {}", text(&out));
        assert!(text(&out).contains("running coordinator"), "{}", text(&out));
        // Acknowledged after the backup: not in it.
        within(15, "submit", fleet_link::request::<JobId>(&op, &Request::SubmitJob(fill_spec(SAMPLE_STORE, &program, 499)), call)).await.unwrap();
    }
    op.close().await.unwrap();
    child.kill().unwrap();
    child.wait().unwrap();
    ids
}

/// `serve` on a damaged folder exits with the refusal on stderr.
fn assert_serve_refuses(data: &Path) {
    let mut child = serve(data, &free_endpoint(), &[]);
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(start.elapsed() < Duration::from_secs(30), "serve started on a damaged store");
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("damaged or older than what was acknowledged") && stderr.contains(&data.display().to_string()), "{stderr}");
    assert!(stderr.contains("store restore") && stderr.contains("--accept-rollback"), "{stderr}");
    let verify = run(&["store", "verify", data.to_str().unwrap()]);
    assert!(!verify.status.success(), "verify calls a damaged store sound: {}", text(&verify));
    assert!(text(&verify).contains("DAMAGED") || text(&verify).contains("damaged"), "{}", text(&verify));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serve_refuses_a_damaged_store_and_verify_names_the_damage() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    queue_jobs(&data, 10, None).await;
    let sound = run(&["store", "verify", data.to_str().unwrap()]);
    assert!(sound.status.success(), "{}", text(&sound));
    assert!(text(&sound).contains("sound"), "{}", text(&sound));

    // sled preallocates its file: "half" is half of what it wrote.
    let db = data.join("db");
    let used = std::fs::read(&db).unwrap().iter().rposition(|b| *b != 0).map_or(0, |i| i + 1);
    std::fs::OpenOptions::new().write(true).open(&db).unwrap().set_len(used as u64 / 2).unwrap();
    assert_serve_refuses(&data);

    // Accepted on purpose: it starts, and the log says what it accepted.
    let mut command = Command::new(env!("CARGO_BIN_EXE_coordinator"));
    command.args(["serve", "--data", data.to_str().unwrap(), "--listen", &free_endpoint(), "--link-security", "none", "--accept-rollback"]);
    let mut child = test_support::Spawned::start(command);
    let started = Instant::now();
    while !child.stderr().contains("ROLLED BACK") {
        assert!(child.try_status().is_none(), "--accept-rollback did not start: {}", child.stderr());
        assert!(started.elapsed() < Duration::from_secs(30), "no ROLLED BACK line within 30 s: {}", child.stderr());
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(child.try_status().is_none(), "--accept-rollback stopped: {}", child.stderr());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_backup_taken_while_serving_restores_every_acknowledged_job() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let file = dir.path().join("fleet.backup");
    let ids = queue_jobs(&data, 12, Some(&file)).await;

    let restored = dir.path().join("restored");
    let out = run(&["store", "restore", file.to_str().unwrap(), restored.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out));
    let verify = run(&["store", "verify", restored.to_str().unwrap(), "--json"]);
    assert!(verify.status.success(), "{}", text(&verify));

    let endpoint = free_endpoint();
    let mut child = serve(&restored, &endpoint, &[]);
    let op = within(20, "operator", fleet_link::open_client(std::slice::from_ref(&endpoint), None)).await.unwrap();
    let page =
        within(20, "jobs", fleet_link::request::<JobPage>(&op, &Request::ListJobs(JobQuery::page(0, MAX_JOB_PAGE)), Duration::from_secs(5))).await.unwrap();
    // Listed newest first.
    let got: Vec<JobId> = page.jobs.iter().rev().map(|r| r.job.id.clone()).collect();
    assert_eq!(got, ids, "the backup holds exactly the jobs acknowledged before it");
    op.close().await.unwrap();
    child.kill().unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("restored backup"), "the restored coordinator says so: {stderr}");
}
