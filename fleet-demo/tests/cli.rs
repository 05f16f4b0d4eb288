//! The `fleet-demo` binary as a user runs it: the demo's JSON summary, a
//! second run on the same data folder, and clear errors for bad input.

use std::process::{Command, Output};
use std::time::Duration;

fn demo(args: &[&str], timeout: Duration) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_fleet-demo"));
    command.args(args);
    test_support::run(command, timeout)
}

#[test]
fn demo_completes_every_job_and_prints_a_json_summary_last() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demo");
    let out = demo(
        // One job per store (two in parallel): the simulated Fetch plans every
        // item with perception and collision checks, about 1.3 s an item in
        // the test profile, so more jobs only lengthen the suite.
        &["--robots", "2", "--jobs", "2", "--exit-when-done", "--seconds-per-item", "0.02", "--http", "127.0.0.1:0", "--data", data.to_str().unwrap()],
        Duration::from_secs(240),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{}", String::from_utf8_lossy(&out.stderr));
    let last = stdout.lines().last().expect("some output");
    let summary: serde_json::Value = serde_json::from_str(last).expect("last line is JSON");
    assert_eq!(summary["robots"], 2);
    assert!(stdout.contains("dashboard: http://127.0.0.1:"), "{stdout}");
    assert_eq!(summary["jobs_submitted"], 2);
    assert_eq!(summary["jobs_completed"], 2, "{stdout}");
    assert_eq!(summary["jobs_failed"], 0);
    assert!(summary["elapsed_s"].as_f64().unwrap() > 0.0);
    // The data folder is a real sled store that a second run reuses.
    let again = demo(
        &["--robots", "1", "--jobs", "1", "--exit-when-done", "--seconds-per-item", "0.02", "--http", "off", "--data", data.to_str().unwrap()],
        Duration::from_secs(240),
    );
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
    let last = String::from_utf8_lossy(&again.stdout).lines().last().unwrap().to_string();
    assert_eq!(serde_json::from_str::<serde_json::Value>(&last).unwrap()["jobs_completed"], 1);
}

/// A demo stopped in the middle of a fill and started again on the same
/// data folder continues on the shelves it left: it follows the unfinished
/// job rather than submitting new ones, and the 30-slot tin-can shelf ends
/// with 30 items on it, not 30 more.
#[test]
fn a_restarted_demo_keeps_its_world() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demo");
    let data = data.to_str().unwrap();
    let common = ["--listen", "tcp/127.0.0.1:0", "--robots", "1", "--jobs", "1", "--http", "off", "--data", data];
    let first = demo(&[&common[..], &["--seconds-per-item", "0.4", "--exit-after-s", "8"]].concat(), Duration::from_secs(120));
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(first.status.success(), "stdout:\n{stdout}\nstderr:\n{}", String::from_utf8_lossy(&first.stderr));
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    let left = summary["items_on_shelves"].as_u64().unwrap();
    assert!((1..30).contains(&left), "the first run stops in the middle of the fill: {left} items\n{stdout}");
    assert_eq!(summary["jobs_completed"], 0, "{stdout}");
    assert!(std::path::Path::new(data).join("sim-world.json").exists());

    let second = demo(&[&common[..], &["--seconds-per-item", "0.02", "--exit-when-done"]].concat(), Duration::from_secs(240));
    let stdout = String::from_utf8_lossy(&second.stdout);
    assert!(second.status.success(), "stdout:\n{stdout}\nstderr:\n{}", String::from_utf8_lossy(&second.stderr));
    assert!(stdout.contains(&format!("as the last run left them: {left} items")), "{stdout}");
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!((summary["jobs_resumed"].as_u64(), summary["jobs_submitted"].as_u64()), (Some(1), Some(0)), "{stdout}");
    assert_eq!(summary["jobs_completed"], 1, "{stdout}");
    assert_eq!(summary["items_on_shelves"], 30, "a 30-slot shelf holds 30 items: {stdout}");
    let done = stdout.lines().rfind(|l| l.contains(" completed")).unwrap_or_default();
    assert!(done.contains("30/30 placed"), "{stdout}");

    // A corrupt world file is set aside, said so, and the run goes on.
    std::fs::write(std::path::Path::new(data).join("sim-world.json"), "{ half a world").unwrap();
    let third = demo(&[&common[..], &["--seconds-per-item", "0.02", "--exit-when-done"]].concat(), Duration::from_secs(240));
    assert!(third.status.success(), "{}", String::from_utf8_lossy(&third.stderr));
    assert!(String::from_utf8_lossy(&third.stderr).contains("cannot be read"), "{}", String::from_utf8_lossy(&third.stderr));
    let summary: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&third.stdout).lines().last().unwrap()).unwrap();
    assert_eq!(summary["saved_world_rejected"], 1);
    let aside = std::fs::read_dir(std::path::Path::new(data)).unwrap().filter_map(Result::ok).any(|e| e.file_name().to_string_lossy().contains("rejected-"));
    assert!(aside, "the unreadable file is kept beside");
}

/// The same fleet with every robot releasing and pushing in the
/// rigid-body world: its jobs still complete.
#[test]
fn demo_on_physics_completes_its_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demo");
    let args = ["--physics", "--listen", "tcp/127.0.0.1:0", "--robots", "2", "--jobs", "2", "--exit-when-done", "--seconds-per-item", "0.02", "--http", "off"];
    let out = demo(&[&args[..], &["--data", data.to_str().unwrap()]].concat(), Duration::from_secs(300));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("in a rigid-body world"), "{stdout}");
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().expect("some output")).expect("last line is JSON");
    assert_eq!(summary["jobs_submitted"], 2);
    assert_eq!(summary["jobs_completed"], 2, "{stdout}");
    assert_eq!(summary["jobs_failed"], 0, "{stdout}");
}

/// The store loop on its own: shoppers empty the shelves, the audit round
/// finds it and the audits' restocking jobs refill them. The audits are
/// scored against the simulator's truth.
#[test]
fn shoppers_audits_and_restocking_close_the_loop() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demo");
    // On the demo's mutual-TLS link, under the load of the store loop: with
    // Zenoh's unpatched TLS link, once in five debug runs this process died
    // of SIGILL in rustls on a `tx` thread (eclipse-zenoh/zenoh#2557, which
    // vendor/zenoh-link-tls fixes).
    let args = [
        "--robots",
        "2",
        "--jobs",
        "2",
        "--shoppers",
        "30",
        "--audit-every-s",
        "8",
        "--exit-after-s",
        "70",
        "--seconds-per-item",
        "0.02",
        "--http",
        "off",
        "--data",
        data.to_str().unwrap(),
    ];
    let out = demo(&args, Duration::from_secs(200));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "stdout:\n{stdout}\nstderr:\n{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().expect("some output")).expect("last line is JSON");
    let count = |key: &str| summary[key].as_u64().unwrap_or_else(|| panic!("{key} missing: {summary}"));
    assert!(count("items_taken") > 0, "{summary}");
    assert!(count("audits") > 0 && count("missing_true") > 0, "{summary}");
    assert!(count("restock_jobs_from_audits_completed") >= 1, "no audit led to a completed restocking: {summary}\n{stdout}");
    // A missing item is found, or said to be out of the camera's sight
    // (behind the full stacks beside and in front of it): never claimed
    // there. Of those in sight, at least 95 % are found.
    let (missing, found, hidden) = (count("missing_true") as f64, count("missing_detected") as f64, count("missing_hidden") as f64);
    assert!(found + hidden >= 0.97 * missing, "missing items claimed on the shelf: {summary}");
    assert!(found >= 0.95 * (missing - hidden), "{summary}");
    assert!(count("false_missing") as f64 <= 0.02 * count("slots_audited") as f64, "{summary}");
    assert!(stdout.contains("restock (queued by audit job-"), "the restocking job names its audit:\n{stdout}");
}

#[test]
fn bad_command_lines_give_clear_errors() {
    for (args, expected) in [
        (vec!["--robots", "0"], "--robots"),
        (vec!["--robots", "many"], "invalid value"),
        (vec!["--seconds-per-item", "NaN"], "--seconds-per-item"),
        (vec!["--shoppers", "1000"], "--shoppers"),
        (vec!["--exit-after-s", "0"], "--exit-after-s"),
    ] {
        let out = demo(&args, Duration::from_secs(30));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(expected), "{args:?}: stderr lacks {expected:?}:\n{stderr}");
        assert!(!stderr.contains("panicked"), "{args:?} panicked:\n{stderr}");
    }
}
