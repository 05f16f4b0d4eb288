//! The secured fleet link through real Zenoh sessions over TLS on loopback:
//! who cannot connect, what an enrolled robot cannot do on another's
//! behalf, and revocation without a restart.

use super::*;
use coordinator::config::LinkSecurity;
use fleet_link::{Credentials, LinkError};
use protocol::messages::robot_to_coordinator::{JobEvent, JobReport};
use robot_agent::AgentConfig;

/// A coordinator with a mutual-TLS link on a free loopback port.
async fn start_secured(data: &std::path::Path) -> coordinator::CoordinatorHandle {
    let config = coordinator::CoordinatorConfig { listen: vec!["tls/127.0.0.1:0".into()], link_security: LinkSecurity::Mtls, ..test_config(data) };
    within(20, "coordinator start", coordinator::start(config)).await.expect("a secured coordinator starts")
}

/// Enrols `robot` of `store` and writes its bundle under `dir`.
async fn enroll(coordinator: &coordinator::CoordinatorHandle, robot: &str, store: &str, dir: &std::path::Path) -> Credentials {
    let (csr, key) = coordinator::security::pki::new_request().unwrap();
    let member = Member::Robot { robot: RobotId::new(robot).unwrap(), store: StoreId::new(store).unwrap() };
    match coordinator.call(Request::Enroll { member, csr_pem: csr }).await.unwrap() {
        Reply::Enrolled(e) => coordinator::security::write_bundle(&dir.join(robot), &e, &key).unwrap(),
        other => panic!("enrolment refused: {other:?}"),
    }
}

fn robot_config(credentials: Credentials) -> AgentConfig {
    AgentConfig::from_credentials(credentials).unwrap()
}

async fn robot_state(op: &zenoh::Session, robot: &str) -> Option<RobotState> {
    match call(op, Request::ListRobots).await {
        Ok(Reply::Robots(list)) => list.into_iter().find(|r| r.robot.as_str() == robot),
        _ => None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_peer_without_the_fleets_credentials_cannot_open_a_session() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_secured(&dir.path().join("data")).await;
    let endpoints = coordinator.endpoints.clone();
    let timeout = Duration::from_secs(2);
    // No credentials at all: a plain client on the TLS port.
    let plain = within(10, "plain open", fleet_link::open_client_within(&endpoints, timeout, None)).await;
    assert!(plain.is_err(), "a client without credentials opened a session");
    // A certificate of another CA.
    let other = start_secured(&dir.path().join("other")).await;
    let stranger = enroll(&other, "fetch-9", "store-a", &dir.path().join("strangers")).await;
    let foreign = within(10, "foreign open", fleet_link::open_client_within(&endpoints, timeout, Some(&stranger))).await;
    assert!(foreign.is_err(), "a certificate of another CA opened a session");
    // The fleet's own operator credential does.
    let admin = coordinator.admin_credentials.clone().expect("serve writes its operator credential");
    let session = within(10, "admin open", fleet_link::open_client_within(&endpoints, timeout, Some(&admin))).await.expect("the admin connects");
    let reply = within(10, "admin request", fleet_link::request_reply(&session, &Request::ListRobots, Duration::from_secs(5))).await;
    assert!(matches!(reply, Ok(Reply::Robots(_))), "{reply:?}");
    let _ = session.close().await;
    within(10, "shutdown", other.shutdown()).await.unwrap();
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

/// A client holding fetch-1's credentials cannot change fetch-2's state,
/// complete fetch-2's job, command it, or read its commands; what reaches
/// the coordinator on fetch-1's own keys is refused and counted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_enrolled_robot_speaks_only_for_itself() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_secured(&dir.path().join("data")).await;
    let bundles = dir.path().join("bundles");
    let fetch1 = enroll(&coordinator, "fetch-1", "store-a", &bundles).await;
    let fetch2 = enroll(&coordinator, "fetch-2", "store-a", &bundles).await;
    let admin = coordinator.admin_credentials.clone().unwrap();
    let op = within(20, "operator", fleet_link::open_client(&coordinator.endpoints, Some(&admin))).await.unwrap();
    call(&op, Request::UploadProgram(cans_program())).await.unwrap();
    let world = SimWorld::new();
    // 30 cans × 200 ms: fetch-2 works for 6 s.
    let victim = Agent::spawn_with(robot_config(fetch2), Duration::from_millis(200), &world);
    let job = submit(&op, spec("store-a", &cans_program(), Quantity::Fill, 1)).await;
    within(20, "fetch-2 running", async {
        while !matches!(job_record(&op, &job).await.state, JobState::Running { .. }) {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    let attacker = within(20, "attacker", fleet_link::open_client(&coordinator.endpoints, Some(&fetch1))).await.expect("fetch-1's credentials connect");
    let store = StoreId::new("store-a").unwrap();
    let (robot1, robot2) = (RobotId::new("fetch-1").unwrap(), RobotId::new("fetch-2").unwrap());
    let key = |robot: &RobotId, channel| RobotKey::new(&store, robot, channel).to_string();
    let mut forged = robot_state(&op, "fetch-2").await.expect("fetch-2 known");
    forged.seq += 1_000_000;
    forged.aisle = 99;
    forged.status = RobotStatus::Idle;
    // Which commands does fetch-2 get? The attacker would like to know (a
    // session of its own: a session sees its own publications).
    let listener = within(20, "listener", fleet_link::open_client(&coordinator.endpoints, Some(&fetch1))).await.unwrap();
    let eavesdrop = listener.declare_subscriber(key(&robot2, Channel::Command)).await.unwrap();
    let everything = listener.declare_subscriber("shelf/**").await.unwrap();
    let rejected = coordinator.metrics.rejected_messages.load(Ordering::Relaxed);
    let stale = coordinator.metrics.stale_reports.load(Ordering::Relaxed);
    // Zenoh's access control reports denials as trace lines only; the
    // coordinator's binary counts them with this layer (a test process may
    // have one global subscriber: the first test to install it wins).
    {
        use tracing_subscriber::layer::SubscriberExt;
        use tracing_subscriber::util::SubscriberInitExt;
        let _ = tracing_subscriber::registry().with(coordinator::security::link_refusals::AccessControlDenials::layer()).try_init();
    }
    let denied = coordinator::security::link_refusals::access_control_denials();
    // 1. On fetch-2's keys: the link drops it.
    attacker.put(key(&robot2, Channel::State), wire::encode(&RobotMessage::State(forged.clone()))).await.unwrap();
    let completed = |robot: &RobotId| {
        RobotMessage::Job(JobReport { robot: robot.clone(), job: job.clone(), attempt: 1, seq: 99, event: JobEvent::Completed { placed: 30 } })
    };
    let on_victim_key = fleet_link::query::<Reply>(&attacker, &key(&robot2, Channel::Event), wire::encode(&completed(&robot2)), Duration::from_secs(2)).await;
    assert!(matches!(on_victim_key, Err(LinkError::NoReply(_) | LinkError::NoResponder(_))), "{on_victim_key:?}");
    attacker.put(key(&robot2, Channel::Command), wire::encode(&protocol::messages::coordinator_to_robot::Command::Pause)).await.unwrap();
    // 2. On its own keys, naming fetch-2 or fetch-2's job: the coordinator refuses and counts.
    attacker.put(key(&robot1, Channel::State), wire::encode(&RobotMessage::State(forged))).await.unwrap();
    let on_own_key = fleet_link::query::<Reply>(&attacker, &key(&robot1, Channel::Event), wire::encode(&completed(&robot1)), Duration::from_secs(5)).await;
    assert_eq!(on_own_key, Ok(Reply::Done), "the report is acknowledged and ignored");
    // 3. Asking the operators' API, or for more than programs on its own key.
    let api = fleet_link::request_reply(&attacker, &Request::ListRobots, Duration::from_secs(2)).await;
    assert!(matches!(api, Err(LinkError::NoReply(_))), "{api:?}");
    let own_api = fleet_link::request_reply_on(&attacker, &key(&robot1, Channel::Api), &Request::CancelJob(job.clone()), Duration::from_secs(5)).await;
    assert!(matches!(own_api, Err(LinkError::Refused { .. })), "{own_api:?}");
    within(10, "refusals counted", async {
        while coordinator.metrics.rejected_messages.load(Ordering::Relaxed) < rejected + 1
            || coordinator.metrics.stale_reports.load(Ordering::Relaxed) < stale + 1
            || coordinator::security::link_refusals::access_control_denials() < denied + 1
        {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    // fetch-2 is as it was, finishes its job, and nothing of it reached the attacker.
    let state = robot_state(&op, "fetch-2").await.unwrap();
    assert!(state.aisle != 99 && state.status == RobotStatus::Working, "{state:?}");
    let record = wait_all_ended(&op, std::slice::from_ref(&job), 30).await.remove(0);
    assert!(matches!(&record.state, JobState::Completed { robot, .. } if robot == &robot2), "{record:?}");
    assert_eq!(record.progress.placed, 30);
    assert!(eavesdrop.try_recv().unwrap().is_none(), "fetch-1 read fetch-2's commands");
    assert!(everything.try_recv().unwrap().is_none(), "fetch-1 read the fleet's keys");
    victim.stop().await;
    let _ = attacker.close().await;
    let _ = listener.close().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

async fn job_record(op: &zenoh::Session, id: &JobId) -> JobRecord {
    job(op, id).await
}

/// A robot enrolled while the fleet works joins without a restart; a
/// revoked one is cut off within 5 s, its certificate can no longer open a
/// TLS session, its job goes to another robot, and the other robots keep
/// working.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn enrolment_and_revocation_need_no_restart_and_revocation_cuts_off_within_5_s() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_secured(&dir.path().join("data")).await;
    let bundles = dir.path().join("bundles");
    let admin = coordinator.admin_credentials.clone().unwrap();
    let op = within(20, "operator", fleet_link::open_client(&coordinator.endpoints, Some(&admin))).await.unwrap();
    call(&op, Request::UploadProgram(cans_program())).await.unwrap();
    let world = SimWorld::new();
    let fetch1 = enroll(&coordinator, "fetch-1", "store-a", &bundles).await;
    let first = Agent::spawn_with(robot_config(fetch1.clone()), Duration::from_millis(150), &world);
    let job = submit(&op, spec("store-a", &cans_program(), Quantity::Fill, 1)).await;
    within(20, "fetch-1 running", async {
        while !matches!(job_record(&op, &job).await.state, JobState::Running { .. }) {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    // Enrolled while fetch-1 works: it joins, and fetch-1 keeps working.
    let second = Agent::spawn_with(robot_config(enroll(&coordinator, "fetch-3", "store-a", &bundles).await), Duration::from_millis(20), &world);
    within(20, "fetch-3 online", async {
        while robot_state(&op, "fetch-3").await.is_none_or(|s| s.status != RobotStatus::Idle) {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    assert!(
        matches!(job_record(&op, &job).await.state, JobState::Running { ref robot, .. } if robot.as_str() == "fetch-1"),
        "fetch-1 kept its job across the enrolment"
    );
    // Revoked: offline at once, its state no longer arrives, its job moves.
    let revoked_at = std::time::Instant::now();
    let member = Member::Robot { robot: RobotId::new("fetch-1").unwrap(), store: StoreId::new("store-a").unwrap() };
    assert_eq!(coordinator.call(Request::Revoke(member)).await.unwrap(), Reply::Done);
    within(5, "fetch-1 cut off", async {
        while robot_state(&op, "fetch-1").await.is_none_or(|s| s.status != RobotStatus::Offline) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    assert!(revoked_at.elapsed() <= Duration::from_secs(5));
    let cut_off = robot_state(&op, "fetch-1").await.unwrap();
    tokio::time::sleep(Duration::from_secs(3)).await;
    assert_eq!(robot_state(&op, "fetch-1").await.unwrap(), cut_off, "nothing of the revoked robot arrives any more");
    // The revoked certificate (valid to 2050) fails the TLS handshake: the
    // CA's revocation list is in the router's verifier, and the refusal is
    // counted for /metrics.
    let refused_before = coordinator::security::link_refusals::refused_tls_handshakes();
    let revoked = within(10, "revoked open", fleet_link::open_client_within(&coordinator.endpoints, Duration::from_secs(2), Some(&fetch1))).await;
    assert!(revoked.is_err(), "a revoked certificate opened a session");
    assert!(coordinator::security::link_refusals::refused_tls_handshakes() > refused_before, "the refused handshake is counted");
    let record = wait_all_ended(&op, std::slice::from_ref(&job), 30).await.remove(0);
    assert!(matches!(&record.state, JobState::Completed { robot, .. } if robot.as_str() == "fetch-3"), "{record:?}");
    assert_eq!(world.placed(&record.job), 30, "no item twice");
    // Re-enrolling gets a new generation; the old credential stays dead.
    let again = enroll(&coordinator, "fetch-1", "store-a", &dir.path().join("again")).await;
    assert!(again.info.common_name.ends_with(".g2"), "{}", again.info.common_name);
    second.stop().await;
    first.kill();
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
