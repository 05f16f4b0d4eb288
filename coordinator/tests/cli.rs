//! The `coordinator` binary as a user runs it: serving, crashing and
//! restarting, the operator commands, the fleet benchmark, and clear errors
//! (never a panic) for bad command-line input. The agents here are the
//! simulator's shortcut robots (a dev-dependency: the coordinator itself
//! does not depend on the robot's code).

use std::process::{Command, Output};
use std::time::Duration;

fn coordinator(args: &[&str], timeout: Duration) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_coordinator"));
    command.args(args);
    test_support::run(command, timeout)
}

#[test]
fn bad_command_lines_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let not_a_folder = dir.path().join("file");
    std::fs::write(&not_a_folder, b"x").unwrap();
    let bad_config = dir.path().join("bad.json5");
    std::fs::write(&bad_config, b"{ lease_ms: \"soon\" }").unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["serve", "--data", not_a_folder.to_str().unwrap(), "--listen", "tcp/127.0.0.1:0", "--link-security", "none"], "not a folder"),
        (vec!["serve", "--listen", "tcp/127.0.0.1:0"], "takes tls/"),
        (vec!["serve", "--link-security", "maybe"], "mtls or none"),
        (vec!["serve", "--config", bad_config.to_str().unwrap()], "lease_ms"),
        (vec!["serve", "--listen", "udp/1.2.3.4:5"], "takes tls/"),
        (vec!["frobnicate"], "unrecognized subcommand"),
    ];
    for (args, expected) in cases {
        let out = coordinator(&args, Duration::from_secs(30));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(expected), "{args:?}: stderr lacks {expected:?}:\n{stderr}");
        assert!(!stderr.contains("panicked"), "{args:?} panicked:\n{stderr}");
    }
}

/// Every subcommand's every flag and argument has a help line.
#[test]
fn every_flag_has_a_help_line() {
    let commands: &[&[&str]] = &[
        &["serve"],
        &["store", "verify"],
        &["store", "backup"],
        &["store", "restore"],
        &["job", "submit"],
        &["job", "list"],
        &["job", "show"],
        &["job", "cancel"],
        &["job", "retry"],
        &["layout", "import"],
        &["layout", "show"],
        &["layout", "list"],
        &["robots"],
        &["shelves"],
        &["shelf"],
        &["scan"],
        &["robot", "pause"],
        &["robot", "resume"],
        &["robot", "enroll"],
        &["robot", "revoke"],
        &["program", "list"],
        &["program", "show"],
        &["program", "export"],
        &["program", "import"],
        &["token", "issue"],
        &["token", "revoke"],
        &["token", "list"],
        &["audit"],
        &["priors"],
        &["bench-fleet"],
        &["bench-http"],
        &["bench-http-load"],
        &["bench-agents"],
    ];
    let mut missing = Vec::new();
    for command in commands {
        let mut args = command.to_vec();
        args.push("--help");
        let out = coordinator(&args, Duration::from_secs(30));
        assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        let help = String::from_utf8_lossy(&out.stdout).into_owned();
        let mut in_list = false;
        for line in help.lines() {
            if line == "Options:" || line == "Arguments:" {
                in_list = true;
                continue;
            }
            if !line.starts_with(' ') {
                in_list = false;
                continue;
            }
            let entry = line.trim_start();
            let is_entry = in_list && (entry.starts_with('-') || entry.starts_with('<') || entry.starts_with('['));
            // The entry's spec, then two spaces, then its help.
            if is_entry && !entry.contains("  ") {
                missing.push(format!("{}: {entry}", command.join(" ")));
            }
        }
    }
    assert!(missing.is_empty(), "flags without a help line:\n{}", missing.join("\n"));
}

mod crash {
    //! The coordinator process killed with SIGKILL in the middle of a run
    //! of 30 jobs, then restarted on the same data folder and port.

    use std::path::Path;
    use std::process::{Child, Command, Stdio};
    use std::time::Duration;

    use protocol::messages::client_to_coordinator::Request;
    use protocol::*;
    use robot_agent::AgentConfig;
    use robot_sim::{ShortcutRobot, SimWorld};
    use tokio::sync::watch;

    async fn within<T>(secs: u64, what: &str, f: impl std::future::IntoFuture<Output = T>) -> T {
        tokio::time::timeout(Duration::from_secs(secs), f).await.unwrap_or_else(|_| panic!("timed out after {secs} s: {what}"))
    }

    fn serve(data: &Path, endpoint: &str) -> Child {
        Command::new(env!("CARGO_BIN_EXE_coordinator"))
            .args(["serve", "--data", data.to_str().unwrap(), "--listen", endpoint, "--link-security", "none"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("coordinator starts")
    }

    async fn jobs(op: &zenoh::Session) -> Vec<JobRecord> {
        match within(15, "list jobs", fleet_link::request::<JobPage>(op, &Request::ListJobs(JobQuery::page(0, MAX_JOB_PAGE)), Duration::from_secs(5))).await {
            Ok(page) => page.jobs,
            _ => Vec::new(), // coordinator restarting
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn coordinator_killed_during_30_jobs_restarts_and_runs_each_job_once() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut child = serve(&data, &endpoint);
        let endpoints = vec![endpoint.clone()];
        let op = within(20, "operator", fleet_link::open_client(&endpoints, None)).await.unwrap();
        let program = protocol::samples::cereal_boxes_program();
        within(15, "program", fleet_link::request::<ProgramRef>(&op, &Request::UploadProgram(program.clone()), Duration::from_secs(5))).await.unwrap();
        let layout = Request::PutLayout(protocol::samples::sample_layout("store-a"));
        within(15, "layout", fleet_link::request::<protocol::LayoutSummary>(&op, &layout, Duration::from_secs(5))).await.unwrap();

        let world = SimWorld::new();
        let (stop, stopped) = watch::channel(false);
        let mut agents = Vec::new();
        for i in 1..=3 {
            let mut config = AgentConfig::new(RobotId::new(format!("fetch-{i}")).unwrap(), StoreId::new("store-a").unwrap(), endpoints.clone());
            config.state_period = Duration::from_millis(100);
            let mut stopped = stopped.clone();
            agents.push(tokio::spawn(robot_agent::run(config, ShortcutRobot::new(Duration::from_millis(60), world.clone()), async move {
                let _ = stopped.wait_for(|s| *s).await;
            })));
        }
        let mut ids = Vec::new();
        for aisle in 1..=30u16 {
            let spec = protocol::samples::fill_spec("store-a", &program, aisle);
            ids.push(within(15, "submit", fleet_link::request::<JobId>(&op, &Request::SubmitJob(spec), Duration::from_secs(5))).await.unwrap());
        }
        within(60, "some jobs done", async {
            while jobs(&op).await.iter().filter(|r| matches!(r.state, JobState::Completed { .. })).count() < 5 {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
        child.kill().unwrap(); // SIGKILL: no shutdown, no final flush
        child.wait().unwrap();
        let mut child = serve(&data, &endpoint);

        let records = within(120, "all 30 jobs end", async {
            loop {
                let records = jobs(&op).await;
                if records.len() == 30 && records.iter().all(|r| r.state.is_terminal()) {
                    return records;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
        .await;
        for record in &records {
            assert!(matches!(record.state, JobState::Completed { .. }), "{}: {:?}", record.job.id, record.state);
            // An assignment whose command died with the coordinator is
            // re-queued after the restart grace; what must never happen is
            // a job running twice.
            let runs = record.history.iter().filter(|t| t.state.name() == "running").count();
            assert_eq!(runs, 1, "{} ran more than once: {:?}", record.job.id, record.history);
            assert_eq!(world.placed(&record.job), 3, "{}", record.job.id);
        }
        let _ = stop.send(true);
        let mut placed = 0;
        for agent in agents {
            placed += within(15, "agent stop", agent).await.unwrap().unwrap().items_placed;
        }
        assert_eq!(placed, 90, "every slot placed exactly once");
        child.kill().unwrap();
        child.wait().unwrap();
    }
}

mod operator_cli {
    //! `coordinator job|robots|program|priors` against a served coordinator.

    use std::process::{Command, Stdio};
    use std::time::Duration;

    use coordinator::bundle::ProgramBundle;
    use protocol::*;
    use robot_agent::AgentConfig;
    use robot_sim::ShortcutRobot;

    /// The benchmark's cereal-box program and a tin-can one like it.
    fn sample_programs() -> Vec<ShelfProgram> {
        let boxes = protocol::samples::cereal_boxes_program();
        let cans = ShelfProgram {
            id: ProgramId::new("tin-cans").unwrap(),
            product: Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).unwrap(),
            goal: Arrangement { rows: Rows::FillDepth, columns: 3, stacks: 2, ..Arrangement::default() },
            ..boxes.clone()
        };
        vec![cans, boxes]
    }

    /// Runs an operator command; every command's output (tables, JSON,
    /// errors) is checked for Rust's debug formatting on the way.
    fn cli(endpoint: &str, args: &[&str]) -> (bool, String, String) {
        let out = Command::new(env!("CARGO_BIN_EXE_coordinator")).args(args).args(["--connect", endpoint, "--timeout-s", "5"]).output().expect("binary runs");
        let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned());
        for text in [&stdout, &stderr] {
            assert_no_debug_text(args, text);
        }
        (out.status.success(), stdout, stderr)
    }

    /// No `Some(…)`, no id newtypes (`RobotId("…")`), no struct syntax
    /// (`Assigned { robot: … }`): what a person reads is worded.
    fn assert_no_debug_text(args: &[&str], text: &str) {
        for leak in ["Some(", "None,", "Id(\"", "(BadRequest)", "(NotFound)", "(Conflict)"] {
            assert!(!text.contains(leak), "{args:?} printed Rust debug text ({leak}): {text}");
        }
        let words: Vec<&str> = text.split_whitespace().collect();
        for pair in words.windows(2) {
            let capitalised = pair[0].chars().next().is_some_and(char::is_uppercase) && pair[0].chars().all(char::is_alphanumeric);
            assert!(!(capitalised && pair[1] == "{"), "{args:?} printed a struct in debug syntax ({} {{): {text}", pair[0]);
        }
    }

    /// A command's `--json` output: one compact line.
    fn json(endpoint: &str, args: &[&str]) -> serde_json::Value {
        let mut all = args.to_vec();
        all.push("--json");
        let (ok, stdout, stderr) = cli(endpoint, &all);
        assert!(ok, "{args:?}: {stderr}");
        assert_eq!(stdout.trim().lines().count(), 1, "{args:?} --json printed more than one line: {stdout}");
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{args:?}: {e}: {stdout}"))
    }

    fn bad_layout(dir: &tempfile::TempDir) -> std::path::PathBuf {
        dir.path().join("bad-layout.json")
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn operator_commands_manage_programs_jobs_and_robots() {
        let dir = tempfile::tempdir().unwrap();
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut server = Command::new(env!("CARGO_BIN_EXE_coordinator"))
            .args(["serve", "--data", dir.path().join("data").to_str().unwrap(), "--listen", &endpoint, "--link-security", "none"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // Serving once an operator command gets an answer.
        let started = std::time::Instant::now();
        while !cli(&endpoint, &["robots"]).0 {
            assert!(started.elapsed() < Duration::from_secs(30), "the coordinator did not answer within 30 s");
        }

        // Import the sample programs from a bundle; again: nothing new.
        let bundle_path = dir.path().join("samples.json");
        std::fs::write(&bundle_path, ProgramBundle::new(sample_programs()).to_json()).unwrap();
        let imported = json(&endpoint, &["program", "import", bundle_path.to_str().unwrap()]);
        assert_eq!(imported, serde_json::json!({ "stored": 2, "unchanged": 0 }));
        let again = json(&endpoint, &["program", "import", bundle_path.to_str().unwrap()]);
        assert_eq!(again, serde_json::json!({ "stored": 0, "unchanged": 2 }));
        // A conflicting bundle is rejected whole; a malformed file never leaves the machine.
        let mut programs = sample_programs();
        programs[0].goal.columns = 1;
        let mut extra = programs[1].clone();
        extra.id = ProgramId::new("soda-cans").unwrap();
        programs.push(extra);
        let conflict = dir.path().join("conflict.json");
        std::fs::write(&conflict, ProgramBundle::new(programs).to_json()).unwrap();
        let (ok, _, stderr) = cli(&endpoint, &["program", "import", conflict.to_str().unwrap()]);
        assert!(!ok && stderr.contains("differs from the stored version"), "{stderr}");
        let bad = dir.path().join("bad.json");
        std::fs::write(&bad, b"{\"format\": 3}").unwrap();
        let (ok, _, stderr) = cli(&endpoint, &["program", "import", bad.to_str().unwrap()]);
        assert!(!ok && stderr.contains("not a program bundle"), "{stderr}");
        let list = json(&endpoint, &["program", "list"]);
        assert_eq!(list.as_array().unwrap().len(), 2, "the conflicting bundle's new program was not stored");
        let cans = json(&endpoint, &["program", "list", "--product", "CAN"]);
        assert_eq!(cans[0]["id"], "tin-cans");

        // Export round-trips into a bundle with every version.
        let out = dir.path().join("export.json");
        let (ok, _, stderr) = cli(&endpoint, &["program", "export", "--out", out.to_str().unwrap()]);
        assert!(ok, "{stderr}");
        let exported = ProgramBundle::from_json(&std::fs::read_to_string(&out).unwrap()).unwrap();
        assert_eq!(exported.programs.len(), 2);

        // The store's layout, from a file; a job the layout cannot hold is
        // refused with the reason, and the exit code says so.
        let layout_path = dir.path().join("store-a.json");
        std::fs::write(
            &layout_path,
            serde_json::to_string(&protocol::StoreLayout::uniform(StoreId::new("store-a").unwrap(), 3, 2, 2, Default::default())).unwrap(),
        )
        .unwrap();
        let stored = json(&endpoint, &["layout", "import", layout_path.to_str().unwrap()]);
        assert_eq!(
            (&stored["store"], &stored["aisles"], &stored["boards"]),
            (&serde_json::json!("store-a"), &serde_json::json!(3), &serde_json::json!(12)),
            "{stored}"
        );
        assert_eq!(json(&endpoint, &["layout", "list"])[0]["boards"], 12);
        let (ok, table, _) = cli(&endpoint, &["layout", "show", "store-a"]);
        assert!(ok && table.contains("12 board(s) in store store-a"), "{table}");
        std::fs::write(bad_layout(&dir), b"{\"store\": \"x\", \"aisles\": []}").unwrap();
        let (ok, _, stderr) = cli(&endpoint, &["layout", "import", bad_layout(&dir).to_str().unwrap()]);
        assert!(!ok && stderr.contains("not a valid store layout"), "{stderr}");
        for (args, why) in [
            (vec!["--store", "store-zzz"], "no store store-zzz"),
            (vec!["--store", "store-a", "--aisle", "4000"], "store store-a has no aisle 4000 (its aisles: 1–3)"),
            (vec!["--store", "store-a", "--items", "400"], "400 items do not fit"),
        ] {
            let mut all = vec!["job", "submit", "--program", "cereal-boxes"];
            all.extend(args);
            let (ok, _, stderr) = cli(&endpoint, &all);
            assert!(!ok && stderr.contains(why), "{all:?}: {stderr}");
        }
        assert_eq!(json(&endpoint, &["shelves"])["total"], 0, "refused jobs leave no shelf");

        // Jobs: submit, list, show, cancel, retry; a robot completes one.
        let first = json(&endpoint, &["job", "submit", "--store", "store-a", "--program", "cereal-boxes", "--priority", "7"]);
        let second = json(&endpoint, &["job", "submit", "--store", "store-a", "--program", "tin-cans", "--aisle", "2", "--start-in-s", "3600"]);
        let (first, second) = (first["job"].as_str().unwrap().to_string(), second["job"].as_str().unwrap().to_string());
        let (ok, _, stderr) = cli(&endpoint, &["job", "submit", "--store", "store-a", "--program", "nope"]);
        assert!(!ok && stderr.contains("no program nope"), "{stderr}");
        let (ok, _, stderr) = cli(&endpoint, &["job", "submit", "--store", "bad/store", "--program", "tin-cans"]);
        assert!(!ok && stderr.contains("--store"), "{stderr}");

        let (stop, mut stopped) = tokio::sync::watch::channel(false);
        let mut config = AgentConfig::new(RobotId::new("fetch-1").unwrap(), StoreId::new("store-a").unwrap(), vec![endpoint.clone()]);
        config.state_period = Duration::from_millis(100);
        let agent = tokio::spawn(robot_agent::run(config, ShortcutRobot::standalone(Duration::from_millis(5)), async move {
            let _ = stopped.wait_for(|s| *s).await;
        }));
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        loop {
            let record = json(&endpoint, &["job", "show", &first]);
            if record["state"].get("Completed").is_some() {
                break;
            }
            assert!(std::time::Instant::now() < deadline, "job did not complete: {record}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        // The second job waits for its start time; cancel it.
        let (ok, stdout, _) = cli(&endpoint, &["job", "cancel", &second]);
        assert!(ok && stdout.contains("cancelled"), "{stdout}");
        let jobs = json(&endpoint, &["job", "list", "--state", "cancelled"]);
        assert_eq!(jobs.as_array().unwrap().len(), 1);
        let (ok, _, stderr) = cli(&endpoint, &["job", "cancel", &second]);
        assert!(!ok && stderr.contains("already cancelled"), "{stderr}");
        let retried = json(&endpoint, &["job", "retry", &second]);
        assert_eq!(retried["retried"], second.as_str());
        let again = json(&endpoint, &["job", "show", retried["job"].as_str().unwrap()]);
        assert_eq!((&again["job"]["program"]["id"], &again["job"]["shelf"]["aisle"]), (&serde_json::json!("tin-cans"), &serde_json::json!(2)), "{again}");
        assert!(again["state"].get("Cancelled").is_none() && again["state"].get("Failed").is_none(), "a retry starts afresh: {again}");
        let (ok, _, stderr) = cli(&endpoint, &["job", "retry", &first]);
        assert!(!ok && stderr.contains("only a failed or cancelled job is retried"), "{stderr}");
        cli(&endpoint, &["job", "cancel", retried["job"].as_str().unwrap()]);
        let (ok, table, _) = cli(&endpoint, &["job", "list"]);
        assert!(ok && table.contains(&first) && table.contains("completed"), "{table}");
        // Programs addressed by shelf (the first job ran at store-a 1/1/1).
        let at_shelf = json(&endpoint, &["program", "list", "--shelf", "store-a/1/1/1"]);
        assert_eq!(at_shelf.as_array().unwrap().len(), 1);
        assert_eq!(at_shelf[0]["id"], "cereal-boxes");
        let (ok, _, stderr) = cli(&endpoint, &["program", "list", "--shelf", "store-a/1"]);
        assert!(!ok && stderr.contains("STORE/AISLE/BAY/BOARD"), "{stderr}");
        // The shelf the first job filled, with its fill over time: made
        // empty, then each placement up to full.
        let shelf = json(&endpoint, &["shelf", "store-a/1/1/1"]);
        assert_eq!(shelf["shelf"]["product"], "cereal box", "{shelf}");
        let fills: Vec<u64> = shelf["history"].as_array().unwrap().iter().map(|p| p["filled"].as_u64().unwrap()).collect();
        assert_eq!((fills.first(), fills.last()), (Some(&0), Some(&shelf["shelf"]["slots"].as_u64().unwrap())), "{shelf}");
        let (ok, table, _) = cli(&endpoint, &["shelf", "store-a/1/1/1"]);
        assert!(ok && table.contains("recorded, nothing seen yet") && table.contains(&format!("{first} on fetch-1")), "{table}");
        let (ok, _, stderr) = cli(&endpoint, &["shelf", "store-a/1/1/x"]);
        assert!(!ok && stderr.contains("board \"x\" is not a number"), "{stderr}");
        let (ok, _, stderr) = cli(&endpoint, &["shelf", "store-a/9/9/9"]);
        assert!(!ok && stderr.contains("no shelf store-a/9/9/9"), "{stderr}");

        let robots = json(&endpoint, &["robots"]);
        assert_eq!(robots[0]["robot"], "fetch-1");
        // A reader that stops reading (`coordinator robots | head -1`):
        // the command ends quietly, with success.
        let mut reader = Command::new(env!("CARGO_BIN_EXE_coordinator"))
            .args(["robots", "--connect", &endpoint])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(reader.stdout.take());
        let closed = reader.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&closed.stderr);
        assert!(closed.status.success() && !stderr.contains("panicked"), "{:?}: {stderr}", closed.status);
        for args in [vec!["robot", "pause", "fetch-1"], vec!["robot", "resume", "fetch-1"], vec!["job", "show", &first], vec!["shelves", "--order", "urgency"]]
        {
            json(&endpoint, &args);
            let (ok, _, stderr) = cli(&endpoint, &args);
            assert!(ok, "{args:?}: {stderr}");
        }
        let (ok, _, stderr) = cli(&endpoint, &["robot", "pause", "fetch-404"]);
        assert!(!ok && stderr.contains("no robot fetch-404"), "{stderr}");
        let priors = json(&endpoint, &["priors", "--top", "3"]);
        assert_eq!(priors["programs_learned"], 2);
        assert_eq!(priors["top"].as_array().unwrap().len(), 3);

        let _ = stop.send(true);
        let _ = tokio::time::timeout(Duration::from_secs(10), agent).await;
        server.kill().unwrap();
        server.wait().unwrap();
    }
}

/// bench-fleet as a function (not a timing test): its JSON has every field
/// and the robots complete every job submitted.
#[test]
fn bench_fleet_prints_its_report_and_completes_the_jobs() {
    let out = coordinator(
        &["bench-fleet", "--robots", "20", "--rate", "5", "--seconds", "2", "--jobs-per-s", "5", "--sessions", "2", "--json"],
        Duration::from_secs(120),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    for key in ["robots", "state_msgs_per_s", "dropped", "dispatch_ms_p50", "dispatch_ms_p99", "jobs_completed", "coordinator_rss_mib", "raw_zenoh_rtt_ms_p50"]
    {
        assert!(report.get(key).is_some(), "{key} missing in {report}");
    }
    assert_eq!(report["robots"], 20);
    assert!(report["jobs_submitted"].as_u64().unwrap() >= 5);
    assert_eq!(report["jobs_completed"], report["jobs_submitted"], "{report}");
    assert!(report["state_received"].as_u64().unwrap() > 0);
    // The dashboard's stream carried the jobs' progress while they ran.
    assert!(report["sse_events_per_s"].as_f64().unwrap() > 0.0, "{report}");
    assert!(report["http_robots_ms_p50"].as_f64().unwrap() > 0.0, "{report}");
}

mod secured_cli {
    //! `serve` on its default, secured link and the access commands: enrol
    //! a robot whose agent then works with the bundle, revoke it, issue,
    //! list and revoke a token, read the audit log; the tools find the
    //! operator credential `serve` wrote in its data folder.

    use std::process::{Command, Stdio};
    use std::time::Duration;

    use robot_agent::AgentConfig;
    use robot_sim::ShortcutRobot;

    fn cli(data: &std::path::Path, args: &[&str]) -> (bool, String, String) {
        let out = Command::new(env!("CARGO_BIN_EXE_coordinator"))
            .args(args)
            .args(["--data", data.to_str().unwrap(), "--timeout-s", "5"])
            .output()
            .expect("binary runs");
        (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_access_commands_enrol_revoke_and_issue_tokens() {
        let dir = tempfile::tempdir().unwrap();
        let data = dir.path().join("data");
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let endpoint = format!("tls/127.0.0.1:{port}");
        let mut server = Command::new(env!("CARGO_BIN_EXE_coordinator"))
            .args(["serve", "--data", data.to_str().unwrap(), "--listen", &endpoint])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let admin = data.join("credentials").join("admin").join("link.json");
        for _ in 0..100 {
            if admin.exists() {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(data.join("pki").join("ca.key")).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "the CA key is its owner's only");
        }
        let bundle = dir.path().join("fetch-7");
        let (ok, stdout, stderr) = cli(&data, &["robot", "enroll", "fetch-7", "--store", "store-a", "--out", bundle.to_str().unwrap()]);
        assert!(ok, "{stderr}");
        assert!(stdout.contains("robot.store-a.fetch-7.g1"), "{stdout}");
        // The bundle is all a robot needs: it joins and takes a job.
        let config = AgentConfig::from_credentials(fleet_link::Credentials::load(&bundle).unwrap()).unwrap();
        let (stop, mut stopped) = tokio::sync::watch::channel(false);
        let agent = tokio::spawn(robot_agent::run(config, ShortcutRobot::standalone(Duration::from_millis(5)), async move {
            let _ = stopped.wait_for(|s| *s).await;
        }));
        let (ok, stdout, stderr) = cli(&data, &["token", "issue", "--name", "night-shift", "--role", "operator"]);
        assert!(ok && stdout.trim().starts_with("sft_"), "{stdout} {stderr}");
        let (ok, stdout, _) = cli(&data, &["token", "list", "--json"]);
        assert!(ok && stdout.contains("night-shift") && !stdout.contains("sft_"), "the list shows names, never tokens: {stdout}");
        let mut online = false;
        for _ in 0..100 {
            let (_, stdout, _) = cli(&data, &["robots", "--json"]);
            if stdout.contains("\"fetch-7\"") && stdout.contains("Idle") {
                online = true;
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        assert!(online, "the enrolled robot came online");
        // One identity per robot: the id cannot be enrolled in another
        // store while it holds a credential here, unless moved (--replace).
        let other = dir.path().join("fetch-7-b");
        let (ok, _, stderr) = cli(&data, &["robot", "enroll", "fetch-7", "--store", "store-b", "--out", other.to_str().unwrap()]);
        assert!(!ok && stderr.contains("robot fetch-7 is enrolled in store-a") && stderr.contains("--replace"), "{stderr}");
        let (_, robots, _) = cli(&data, &["robots", "--json"]);
        assert!(robots.contains("\"fetch-7\"") && robots.contains("store-a"), "{robots}");
        let (ok, _, stderr) = cli(&data, &["robot", "enroll", "fetch-7", "--store", "store-b", "--replace", "--out", other.to_str().unwrap()]);
        assert!(ok && stderr.contains("revoked fetch-7's credential in store-a"), "{stderr}");
        let (ok, _, stderr) = cli(&data, &["robot", "revoke", "fetch-7"]);
        assert!(ok, "{stderr}");
        let (ok, _, stderr) = cli(&data, &["robot", "revoke", "fetch-7"]);
        assert!(!ok && stderr.contains("no valid credential"), "{stderr}");
        let (ok, _, _) = cli(&data, &["token", "revoke", "night-shift"]);
        assert!(ok);
        let (ok, stdout, stderr) = cli(&data, &["audit", "--json"]);
        assert!(ok, "{stderr}");
        let audit: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
        let actions: Vec<&str> = audit["entries"].as_array().unwrap().iter().map(|e| e["action"].as_str().unwrap()).collect();
        for action in ["link enroll", "token issue", "link revoke", "token revoke"] {
            assert!(actions.contains(&action), "{action} missing from {actions:?}");
        }
        // Without the credentials, the tools cannot reach a secured coordinator.
        let out = Command::new(env!("CARGO_BIN_EXE_coordinator"))
            .args(["robots", "--connect", &endpoint, "--data", "/nonexistent", "--timeout-s", "2"])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let _ = stop.send(true);
        let _ = tokio::time::timeout(Duration::from_secs(10), agent).await;
        server.kill().unwrap();
        server.wait().unwrap();
    }
}
