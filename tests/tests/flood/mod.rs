//! Hostile load on a plain link: 20,000 states from made-up robots, each
//! with a valid message and no liveliness token. They must add no robot,
//! no store write and only a few log lines a second; the real robot keeps
//! working throughout.

use super::*;
use coordinator::fleet::Metrics;
use protocol::wire::encode;

fn made_up_state(n: u32) -> RobotState {
    RobotState {
        robot: RobotId::new(format!("made-up-{n}")).unwrap(),
        store: StoreId::new("store-a").unwrap(),
        status: RobotStatus::Idle,
        battery: 1.0,
        current_job: None,
        progress: Progress::default(),
        seq: 1,
        at_ms: 0,
        aisle: 1,
        capabilities: Capabilities::fetch(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_thousand_made_up_robots_add_nothing_and_barely_log() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let op = operator(&coordinator.endpoints).await;
    let world = SimWorld::new();
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, Duration::from_millis(5), &world);
    call(&op, Request::UploadProgram(cans_program())).await.unwrap();
    within(15, "the real robot online", async {
        while !matches!(call(&op, Request::ListRobots).await, Ok(Reply::Robots(r)) if r.len() == 1 && r[0].status == RobotStatus::Idle) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    let generation = coordinator.storage_generation();
    let metrics = coordinator.metrics.clone();
    let (states, lines) = (Metrics::get(&metrics.state_messages), Metrics::get(&metrics.refusal_log_lines));
    let started = std::time::Instant::now();

    const FLOOD: u32 = 20_000;
    for n in 0..FLOOD {
        let key = RobotKey::new(&StoreId::new("store-a").unwrap(), &RobotId::new(format!("made-up-{n}")).unwrap(), Channel::State).to_string();
        op.put(key, encode(&RobotMessage::State(made_up_state(n)))).congestion_control(zenoh::qos::CongestionControl::Block).await.unwrap();
    }
    within(60, "every flood state seen", async {
        while Metrics::get(&metrics.state_messages) < states + u64::from(FLOOD) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    let seconds = started.elapsed().as_secs_f64();
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(coordinator.storage_generation(), generation, "the flood wrote to the store");

    // The real robot still works.
    let job = submit(&op, spec("store-a", &cans_program(), Quantity::Items(2), 1)).await;
    let records = wait_all_ended(&op, &[job], 30).await;
    assert!(matches!(records[0].state, JobState::Completed { .. }), "{:?}", records[0].state);

    let robots = match call(&op, Request::ListRobots).await.unwrap() {
        Reply::Robots(r) => r,
        other => panic!("{other:?}"),
    };
    assert_eq!(robots.iter().map(|r| r.robot.as_str()).collect::<Vec<_>>(), ["fetch-1"], "a made-up robot was kept");
    assert!(
        metrics.refusals_by_reason().iter().any(|(reason, n)| reason.contains("not online") && *n >= u64::from(FLOOD)),
        "{:?}",
        metrics.refusals_by_reason()
    );
    let logged = Metrics::get(&metrics.refusal_log_lines) - lines;
    assert!(logged as f64 <= 5.0 * (seconds + 1.0), "{logged} refusal lines in {seconds:.1} s");
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
    let store = skill_store::SledStorage::open(dir.path()).unwrap();
    assert_eq!(skill_store::Storage::robots(&store).unwrap().len(), 1, "only the real robot is stored");
}
