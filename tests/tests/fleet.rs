//! Cross-crate integration tests: the coordinator and simulated agents on
//! real Zenoh sessions over loopback TCP (fresh port, no scouting), every
//! await bounded.

mod audits;
mod browser;
mod flood;
mod http_api;
mod robot_loop;
mod security;
mod support;

use std::sync::atomic::Ordering;
use std::time::Duration;

use fleet_link::LinkError;
use protocol::keys::{Channel, RobotKey, COORDINATOR_API};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::messages::robot_to_coordinator::RobotMessage;
use protocol::*;
use robot_sim::SimWorld;
use support::*;

const PER_ITEM: Duration = Duration::from_millis(5);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn jobs_complete_on_two_agents_in_two_stores() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let a = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, PER_ITEM, &world);
    let b = Agent::spawn("fetch-2", "store-b", &coordinator.endpoints, PER_ITEM, &world);
    let op = operator(&coordinator.endpoints).await;
    for program in [cans_program(), boxes_program()] {
        assert!(matches!(call(&op, Request::UploadProgram(program)).await.unwrap(), Reply::ProgramStored(_)));
    }
    let mut ids = Vec::new();
    for (i, store) in ["store-a", "store-b", "store-a", "store-b"].iter().enumerate() {
        let program = if i % 2 == 0 { cans_program() } else { boxes_program() };
        ids.push(submit(&op, spec(store, &program, Quantity::Fill, 1)).await);
    }
    let records = wait_all_ended(&op, &ids, 60).await;
    for record in &records {
        assert!(matches!(record.state, JobState::Completed { .. }), "{:?}", record.state);
        assert!(record.progress.total > 0 && record.progress.placed == record.progress.total, "{:?}", record.progress);
        let names: Vec<&str> = record.history.iter().map(|t| t.state.name()).collect();
        assert_eq!(names, ["queued", "assigned", "running", "completed"]);
        // Jobs run in the job's store only.
        let robot = record.state.robot().unwrap().as_str();
        assert_eq!(robot == "fetch-1", record.job.store.as_str() == "store-a");
    }
    // Tin cans fill the 0.4 m deep default shelf: 5 rows × 3 columns × 2 stacks.
    assert_eq!(records[0].progress.total, 30);
    let summary_a = a.stop().await;
    let summary_b = b.stop().await;
    assert_eq!(summary_a.jobs_completed + summary_b.jobs_completed, 4);
    assert_eq!(summary_a.items_placed, 60);
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_messages_on_robot_keys_are_rejected_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, PER_ITEM, &world);
    let op = operator(&coordinator.endpoints).await;
    call(&op, Request::UploadProgram(boxes_program())).await.unwrap();

    let state_key = RobotKey::new(&StoreId::new("store-a").unwrap(), &RobotId::new("fetch-1").unwrap(), Channel::State).to_string();
    let event_key = RobotKey::new(&StoreId::new("store-a").unwrap(), &RobotId::new("fetch-1").unwrap(), Channel::Event).to_string();
    // Garbage, a foreign header, trailing bytes, and a valid state whose
    // payload claims to be another robot than its key.
    let mut trailing = encode(&RobotMessage::State(impostor_state("fetch-1")));
    trailing.push(0);
    let bad: Vec<(String, Vec<u8>)> = vec![
        (state_key.clone(), b"\xff\xff\xff garbage".to_vec()),
        (event_key.clone(), vec![]),
        (state_key.clone(), trailing),
        (state_key.clone(), encode(&RobotMessage::State(impostor_state("fetch-9")))),
        ("shelf/store-a/robot/fetch-1/bogus".into(), b"x".to_vec()),
    ];
    for (key, payload) in bad {
        within(5, "put", op.put(&key, payload)).await.unwrap();
    }
    // A malformed API request gets a BadRequest reply, not silence.
    let replies = within(5, "get", op.get(COORDINATOR_API).payload(b"nonsense".to_vec()).timeout(Duration::from_secs(5))).await.unwrap();
    let reply = within(6, "reply", replies.recv_async()).await.unwrap().into_result().unwrap();
    let reply: Reply = decode(&reply.payload().to_bytes()).unwrap();
    assert!(matches!(reply, Reply::Error { kind: ErrorKind::BadRequest, .. }), "{reply:?}");

    within(10, "rejections counted", async {
        while coordinator.metrics.rejected_messages.load(Ordering::Relaxed) < 4 {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    assert_eq!(coordinator.metrics.rejected_requests.load(Ordering::Relaxed), 1);

    // The fleet is undisturbed: a job still completes on the real robot.
    let id = submit(&op, spec("store-a", &boxes_program(), Quantity::Items(2), 1)).await;
    let records = wait_all_ended(&op, &[id], 30).await;
    assert!(matches!(records[0].state, JobState::Completed { .. }), "{:?}", records[0].state);
    let robots = match call(&op, Request::ListRobots).await.unwrap() {
        Reply::Robots(r) => r,
        other => panic!("{other:?}"),
    };
    assert_eq!(robots.iter().map(|r| r.robot.as_str()).collect::<Vec<_>>(), ["fetch-1"], "the impostor was not recorded");
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

fn impostor_state(robot: &str) -> RobotState {
    RobotState {
        robot: RobotId::new(robot).unwrap(),
        store: StoreId::new("store-a").unwrap(),
        status: RobotStatus::Idle,
        battery: 1.0,
        current_job: None,
        progress: Progress::default(),
        seq: u64::MAX,
        at_ms: 0,
        aisle: 1,
        capabilities: Capabilities::fetch(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn restarted_coordinator_keeps_programs_and_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let ids = {
        let coordinator = start_coordinator(dir.path()).await;
        let op = operator(&coordinator.endpoints).await;
        call(&op, Request::UploadProgram(cans_program())).await.unwrap();
        let mut v2 = cans_program();
        v2.version = 2;
        v2.provenance.parent_version = Some(1);
        v2.goal.stacks = 1;
        call(&op, Request::UploadProgram(v2)).await.unwrap();
        // No robot in this store yet: the jobs stay queued.
        let ids = vec![
            submit(&op, spec("store-a", &cans_program(), Quantity::Items(3), 1)).await,
            submit(&op, spec("store-a", &cans_program(), Quantity::Items(4), 2)).await,
        ];
        let _ = within(5, "close", op.close()).await;
        within(10, "shutdown", coordinator.shutdown()).await.unwrap();
        ids
    };

    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let op = operator(&coordinator.endpoints).await;
    match call(&op, Request::GetProgram { id: cans_program().id, version: None }).await.unwrap() {
        Reply::Program(p) => assert_eq!((p.version, p.goal.stacks), (2, 1)),
        other => panic!("{other:?}"),
    }
    match call(&op, Request::GetProgram { id: cans_program().id, version: Some(1) }).await.unwrap() {
        Reply::Program(p) => assert_eq!(p, cans_program_with_time(&p)),
        other => panic!("{other:?}"),
    }
    for id in &ids {
        assert_eq!(job(&op, id).await.state, JobState::Queued);
    }
    // New job ids never collide with the old ones.
    let new_id = submit(&op, spec("store-a", &cans_program(), Quantity::Items(1), 0)).await;
    assert!(!ids.contains(&new_id));

    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, PER_ITEM, &world);
    let mut all = ids.clone();
    all.push(new_id);
    let records = wait_all_ended(&op, &all, 60).await;
    assert!(records.iter().all(|r| matches!(r.state, JobState::Completed { .. })));
    // Submitted with program_version None: pinned to the newest (v2) at intake.
    assert!(records.iter().all(|r| r.job.program.version == 2));
    assert_eq!(records.iter().map(|r| r.progress.placed).collect::<Vec<_>>(), [3, 4, 1]);
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

/// The stored v1 equals the uploaded one except for the teaching time,
/// which `sample_programs` stamps with the current clock.
fn cans_program_with_time(stored: &ShelfProgram) -> ShelfProgram {
    let mut p = cans_program();
    p.provenance.taught_at_ms = stored.provenance.taught_at_ms;
    p
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_clear_errors_and_change_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let op = operator(&coordinator.endpoints).await;
    let refused = |r: Result<Reply, LinkError>| match r {
        Err(LinkError::Refused { kind, message }) => (kind, message),
        other => panic!("expected a refusal, got {other:?}"),
    };
    // Unknown program, unknown job, wrong version, duplicate version.
    let (kind, _) = refused(call(&op, Request::GetProgram { id: ProgramId::new("nope").unwrap(), version: None }).await);
    assert_eq!(kind, ErrorKind::NotFound);
    let (kind, _) = refused(call(&op, Request::GetJob(JobId::new("job-404").unwrap())).await);
    assert_eq!(kind, ErrorKind::NotFound);
    let (kind, _) = refused(call(&op, Request::SubmitJob(spec("store-a", &cans_program(), Quantity::Fill, 1))).await);
    assert_eq!(kind, ErrorKind::NotFound);
    call(&op, Request::UploadProgram(cans_program())).await.unwrap();
    let (kind, _) = refused(call(&op, Request::UploadProgram(cans_program())).await);
    assert_eq!(kind, ErrorKind::Conflict);
    // An invalid program (8 columns) is refused before it reaches the store.
    let mut invalid = cans_program();
    invalid.version = 2;
    invalid.goal.columns = 8;
    let (kind, message) = refused(call(&op, Request::UploadProgram(invalid)).await);
    assert_eq!(kind, ErrorKind::BadRequest);
    assert!(message.contains("columns"), "{message}");
    // A board too small for the goal is refused at intake (its size is
    // the store layout's).
    let narrow = ShelfGeometry { width_m: 0.1, ..ShelfGeometry::default() };
    let layout = protocol::StoreLayout::uniform(StoreId::new("store-d").unwrap(), 1, 1, 1, narrow);
    assert!(matches!(call(&op, Request::PutLayout(layout)).await.unwrap(), Reply::LayoutStored(_)));
    let mut tiny = spec("store-d", &cans_program(), Quantity::Fill, 1);
    (tiny.shelf.aisle, tiny.shelf.bay, tiny.shelf.board) = (1, 1, 1);
    let (kind, message) = refused(call(&op, Request::SubmitJob(tiny)).await);
    assert_eq!(kind, ErrorKind::BadRequest);
    assert!(message.contains("width"), "{message}");
    match call(&op, Request::ListJobs(JobQuery::page(0, 10))).await.unwrap() {
        Reply::Jobs(page) => assert_eq!(page.total, 0),
        other => panic!("{other:?}"),
    }
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn robot_killed_mid_job_has_its_job_completed_by_another_each_slot_once() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let op = operator(&coordinator.endpoints).await;
    call(&op, Request::UploadProgram(cans_program())).await.unwrap();
    let first = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, Duration::from_millis(150), &world);
    let id = submit(&op, spec("store-a", &cans_program(), Quantity::Fill, 1)).await;
    within(30, "two items placed", async {
        while job(&op, &id).await.progress.placed < 2 {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    first.kill();
    let killed_at = std::time::Instant::now();
    // The coordinator notices within the lease and re-queues the job.
    within(10, "job re-queued", async {
        while job(&op, &id).await.state != JobState::Queued {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    assert!(killed_at.elapsed() <= Duration::from_secs(4), "lost robot noticed after {:?}", killed_at.elapsed());
    let record = job(&op, &id).await;
    let placed_by_first = world.placed(&record.job);
    assert!(placed_by_first >= 2);
    let second = Agent::spawn("fetch-2", "store-a", &coordinator.endpoints, PER_ITEM, &world);
    let record = wait_all_ended(&op, std::slice::from_ref(&id), 30).await.remove(0);
    assert_eq!(record.state, JobState::Completed { robot: RobotId::new("fetch-2").unwrap(), attempt: 2 });
    let names: Vec<&str> = record.history.iter().map(|t| t.state.name()).collect();
    assert_eq!(names, ["queued", "assigned", "running", "queued", "assigned", "running", "completed"]);
    // Every slot filled once: the 30 slots are full, and the second robot
    // placed exactly what the first left empty.
    assert_eq!(world.placed(&record.job), 30);
    let summary = second.stop().await;
    assert_eq!(summary.items_placed as usize, 30 - placed_by_first, "{summary:?}");
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn high_priority_job_submitted_last_is_served_first() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let op = operator(&coordinator.endpoints).await;
    call(&op, Request::UploadProgram(boxes_program())).await.unwrap();
    let low_1 = submit(&op, spec("store-a", &boxes_program(), Quantity::Fill, 1)).await;
    let low_2 = submit(&op, spec("store-a", &boxes_program(), Quantity::Fill, 1)).await;
    let high = submit(&op, spec("store-a", &boxes_program(), Quantity::Fill, 9)).await;
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, PER_ITEM, &world);
    let records = wait_all_ended(&op, &[low_1.clone(), low_2.clone(), high.clone()], 30).await;
    let assigned_at = |r: &JobRecord| r.history.iter().find(|t| t.state.name() == "assigned").unwrap().at_ms;
    let mut order: Vec<(u64, JobId)> = records.iter().map(|r| (assigned_at(r), r.job.id.clone())).collect();
    order.sort();
    assert_eq!(order.into_iter().map(|(_, id)| id).collect::<Vec<_>>(), [high, low_1, low_2]);
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn program_taught_in_store_a_is_executed_by_a_robot_in_store_b() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let op = operator(&coordinator.endpoints).await;
    let program = cans_program();
    assert_eq!(program.provenance.store.as_str(), "store-a");
    call(&op, Request::UploadProgram(program.clone())).await.unwrap();
    let agent = Agent::spawn("fetch-9", "store-b", &coordinator.endpoints, PER_ITEM, &world);
    let id = submit(&op, spec("store-b", &program, Quantity::Items(4), 1)).await;
    let record = wait_all_ended(&op, &[id], 30).await.remove(0);
    assert_eq!(record.state, JobState::Completed { robot: RobotId::new("fetch-9").unwrap(), attempt: 1 });
    assert_eq!(world.placed(&record.job), 4);
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn agents_receive_the_fleet_prior_on_connect_and_when_it_changes() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let op = operator(&coordinator.endpoints).await;
    call(&op, Request::UploadProgram(cans_program())).await.unwrap();
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, PER_ITEM, &world);
    // Wait for the agent to be online, then teach a second program.
    within(10, "robot online", async {
        loop {
            if let Ok(Reply::Robots(r)) = call(&op, Request::ListRobots).await {
                if !r.is_empty() {
                    break;
                }
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    call(&op, Request::UploadProgram(boxes_program())).await.unwrap();
    let Reply::Prior(current) = call(&op, Request::GetPrior).await.unwrap() else { panic!() };
    assert_eq!(current.programs_learned, 2);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let summary = agent.stop().await;
    assert_eq!(summary.prior.expect("agent has the prior"), current);
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cancelling_a_running_job_stops_its_robot_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let op = operator(&coordinator.endpoints).await;
    call(&op, Request::UploadProgram(cans_program())).await.unwrap();
    let waiting = submit(&op, spec("store-a", &cans_program(), Quantity::Fill, 1)).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(job(&op, &waiting).await.waiting.as_deref(), Some("no robot in store store-a"));
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, Duration::from_millis(100), &world);
    within(20, "job running", async {
        while job(&op, &waiting).await.progress.placed < 2 {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    assert_eq!(call(&op, Request::CancelJob(waiting.clone())).await.unwrap(), Reply::Done);
    // The robot stops after its current item and takes the next job.
    let next = submit(&op, spec("store-a", &boxes_program_uploaded(&op).await, Quantity::Fill, 1)).await;
    let records = wait_all_ended(&op, &[waiting.clone(), next], 30).await;
    assert!(matches!(records[0].state, JobState::Cancelled { .. }));
    assert!(matches!(records[1].state, JobState::Completed { .. }));
    let placed = world.placed(&records[0].job);
    assert!((2..30).contains(&placed), "cancelled job kept placing: {placed}");
    let summary = agent.stop().await;
    assert_eq!(summary.jobs_cancelled, 1);
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

async fn boxes_program_uploaded(op: &zenoh::Session) -> ShelfProgram {
    call(op, Request::UploadProgram(boxes_program())).await.unwrap();
    boxes_program()
}

/// Regression: an agent used to publish "idle" before its `Completed` report
/// reached the coordinator; for a job longer than the reconcile grace, the
/// coordinator then re-queued the finished job and ignored the late report.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_long_job_completes_once_although_idle_state_races_its_last_report() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let op = operator(&coordinator.endpoints).await;
    call(&op, Request::UploadProgram(cans_program())).await.unwrap();
    // 30 items × 120 ms = 3.6 s, longer than the 3 s reconcile grace.
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, Duration::from_millis(120), &world);
    let id = submit(&op, spec("store-a", &cans_program(), Quantity::Fill, 1)).await;
    let record = wait_all_ended(&op, std::slice::from_ref(&id), 30).await.remove(0);
    // Let a few more state messages arrive: nothing may re-open the job.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let record_later = job(&op, &id).await;
    assert_eq!(record, record_later);
    let names: Vec<&str> = record.history.iter().map(|t| t.state.name()).collect();
    assert_eq!(names, ["queued", "assigned", "running", "completed"]);
    assert_eq!(record.progress, Progress { placed: 30, total: 30 });
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
