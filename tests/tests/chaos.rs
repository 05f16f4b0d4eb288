//! Chaos on loopback, every part a process of its own: the coordinator,
//! agents (`robot-agent run --sim --shared-world`, shortcut robots on one
//! world file) and a TCP proxy the test controls between one agent and the
//! router. The coordinator is killed with SIGKILL and restarted, agents are
//! stopped (SIGSTOP) longer and shorter than the link lease, one is killed
//! for good, and the proxy cuts one agent off. Afterwards every job
//! completed exactly once and the world holds exactly the items asked for:
//! none twice, none missing, no two robots on one slot.

use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::messages::client_to_coordinator::Request;
use protocol::*;
use robot_sim::SharedWorld;
use test_support::{free_port, within, workspace_binary, Spawned};
use tokio::sync::watch;

fn serve(data: &Path, endpoint: &str) -> Spawned {
    let mut command = Command::new(workspace_binary("coordinator"));
    command.args(["serve", "--data", data.to_str().unwrap(), "--listen", endpoint, "--link-security", "none"]);
    Spawned::start(command)
}

fn agent(robot: &str, endpoint: &str, world: &Path) -> Spawned {
    let mut command = Command::new(workspace_binary("robot-agent"));
    command
        .args(["run", "--robot", robot, "--store", "store-a", "--connect", endpoint, "--sim", "--shared-world", world.to_str().unwrap()])
        .args(["--seconds-per-item", "0.25", "--state-period-ms", "100"])
        .env("RUST_LOG", "warn");
    Spawned::start(command)
}

/// A TCP proxy to `target`; while `cut` is true every connection through
/// it is dropped and new ones are closed at once (a network cut).
async fn proxy(target: String, cut: watch::Receiver<bool>) -> u16 {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move {
        while let Ok((mut inbound, _)) = listener.accept().await {
            if *cut.borrow() {
                continue; // dropped: closed at once
            }
            let target = target.clone();
            let mut cut = cut.clone();
            tokio::spawn(async move {
                let Ok(mut outbound) = tokio::net::TcpStream::connect(&target).await else { return };
                tokio::select! {
                    _ = tokio::io::copy_bidirectional(&mut inbound, &mut outbound) => {}
                    _ = cut.wait_for(|c| *c) => {}
                }
            });
        }
    });
    port
}

async fn jobs(op: &zenoh::Session) -> Vec<JobRecord> {
    match tokio::time::timeout(
        Duration::from_secs(6),
        fleet_link::request::<JobPage>(op, &Request::ListJobs(JobQuery::page(0, MAX_JOB_PAGE)), Duration::from_secs(3)),
    )
    .await
    {
        Ok(Ok(page)) => page.jobs,
        _ => Vec::new(), // the coordinator is restarting
    }
}

async fn robot_working(op: &zenoh::Session, robot: &str) -> bool {
    match tokio::time::timeout(Duration::from_secs(6), fleet_link::request::<Vec<RobotState>>(op, &Request::ListRobots, Duration::from_secs(3))).await {
        Ok(Ok(robots)) => robots.iter().any(|r| r.robot.as_str() == robot && r.current_job.is_some() && r.progress.placed >= 1),
        _ => false,
    }
}

async fn completed(op: &zenoh::Session) -> usize {
    jobs(op).await.iter().filter(|r| matches!(r.state, JobState::Completed { .. })).count()
}

/// Submits `count` fill jobs, one shelf each (3 slots: the bench program).
async fn submit(op: &zenoh::Session, count: u16) -> Vec<JobId> {
    let program = protocol::samples::cereal_boxes_program();
    within(20, "program", fleet_link::request::<ProgramRef>(op, &Request::UploadProgram(program.clone()), Duration::from_secs(5))).await.unwrap();
    let layout = Request::PutLayout(protocol::samples::sample_layout("store-a"));
    within(20, "layout", fleet_link::request::<protocol::LayoutSummary>(op, &layout, Duration::from_secs(5))).await.unwrap();
    let mut ids = Vec::new();
    for aisle in 1..=count {
        ids.push(
            within(
                15,
                "submit",
                fleet_link::request::<JobId>(op, &Request::SubmitJob(protocol::samples::fill_spec("store-a", &program, aisle)), Duration::from_secs(5)),
            )
            .await
            .unwrap(),
        );
    }
    ids
}

/// Waits for every job to end, then checks each completed exactly once and
/// the world holds exactly three items per shelf, none on a taken slot.
async fn assert_exact(op: &zenoh::Session, ids: &[JobId], world: &Path, secs: u64) -> Vec<JobRecord> {
    let records = within(secs, "every job ends", async {
        loop {
            let records = jobs(op).await;
            if records.len() == ids.len() && records.iter().all(|r| r.state.is_terminal()) {
                return records;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    })
    .await;
    // Listed newest first.
    let got: Vec<&JobId> = records.iter().rev().map(|r| &r.job.id).collect();
    assert_eq!(got, ids.iter().collect::<Vec<_>>(), "an acknowledged job was lost");
    for r in &records {
        assert!(matches!(r.state, JobState::Completed { .. }), "{} ended {:?}", r.job.id, r.state);
        let ends = r.history.iter().filter(|t| t.state.is_terminal()).count();
        assert_eq!(ends, 1, "{} ended {ends} times: {:?}", r.job.id, r.history);
    }
    let world = SharedWorld::read(world).unwrap();
    assert!(world.conflicts.is_empty(), "two robots on one slot: {:?}", world.conflicts);
    assert_eq!(world.items(), 3 * ids.len(), "items in the world");
    assert_eq!(world.placements.len(), 3 * ids.len(), "placements");
    for (shelf, slots) in &world.shelves {
        assert_eq!(slots.len(), 3, "shelf {shelf}: {slots:?}");
    }
    records
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_robot_stopped_longer_than_its_lease_places_nothing_more() {
    let dir = tempfile::tempdir().unwrap();
    let (data, world) = (dir.path().join("data"), dir.path().join("world.json"));
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let _coordinator = serve(&data, &endpoint);
    let op = within(20, "operator", fleet_link::open_client(std::slice::from_ref(&endpoint), None)).await.unwrap();
    let agents: Vec<Spawned> = (1..=3).map(|i| agent(&format!("fetch-{i}"), &endpoint, &world)).collect();
    let ids = submit(&op, 10).await;
    within(60, "fetch-1 places an item", async {
        while !robot_working(&op, "fetch-1").await {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    agents[0].signal("STOP"); // 6 s: twice the 3 s lease
    tokio::time::sleep(Duration::from_secs(6)).await;
    agents[0].signal("CONT");
    let records = assert_exact(&op, &ids, &world, 90).await;
    assert!(records.iter().any(|r| r.attempt >= 2), "no job was re-queued: the stop did not outlast the lease");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thirty_jobs_survive_crashes_stops_a_dead_robot_and_a_network_cut() {
    let dir = tempfile::tempdir().unwrap();
    let (data, world) = (dir.path().join("data"), dir.path().join("world.json"));
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut coordinator = serve(&data, &endpoint);
    let op = within(20, "operator", fleet_link::open_client(std::slice::from_ref(&endpoint), None)).await.unwrap();
    let (cut, cut_rx) = watch::channel(false);
    let cut = Arc::new(cut);
    let proxied = format!("tcp/127.0.0.1:{}", proxy(format!("127.0.0.1:{port}"), cut_rx).await);
    let mut agents: Vec<Option<Spawned>> = (1..=3).map(|i| Some(agent(&format!("fetch-{i}"), &endpoint, &world))).collect();
    agents.push(Some(agent("fetch-4", &proxied, &world)));
    let ids = submit(&op, 30).await;
    let started = Instant::now();
    let until = |n: usize| {
        let op = &op;
        async move {
            within(90, &format!("{n} jobs completed"), async {
                while completed(op).await < n {
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            })
            .await
        }
    };

    until(3).await;
    drop(coordinator); // SIGKILL: no shutdown, no final flush
    coordinator = serve(&data, &endpoint);
    until(6).await;
    agents[0].as_ref().unwrap().signal("STOP"); // longer than the lease
    agents[1].as_ref().unwrap().signal("STOP"); // shorter
    tokio::time::sleep(Duration::from_millis(1200)).await;
    agents[1].as_ref().unwrap().signal("CONT");
    tokio::time::sleep(Duration::from_millis(4800)).await;
    agents[0].as_ref().unwrap().signal("CONT");
    until(10).await;
    cut.send_replace(true); // fetch-4 cut off from the router for 5 s
    tokio::time::sleep(Duration::from_secs(5)).await;
    cut.send_replace(false);
    until(14).await;
    agents[2] = None; // fetch-3 killed for good
    drop(coordinator);
    let _coordinator = serve(&data, &endpoint);
    assert_exact(&op, &ids, &world, 150).await;
    assert!(started.elapsed() < Duration::from_secs(170), "bounded: {:?}", started.elapsed());
}
