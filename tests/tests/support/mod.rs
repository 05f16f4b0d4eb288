//! Test harness: a coordinator on a fresh loopback port in a temporary
//! folder, simulated agents, and an operator session. Every await is bounded.

#![allow(dead_code)]

use std::path::Path;
use std::time::Duration;

use coordinator::{CoordinatorConfig, CoordinatorHandle};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::*;
use robot_agent::{AgentConfig, AgentSummary};
use robot_sim::{ShortcutRobot, SimWorld};
use tokio::sync::watch;

pub use test_support::within;

/// Coordinator settings for tests: a free loopback port, quick timers.
pub fn test_config(data: &Path) -> CoordinatorConfig {
    CoordinatorConfig {
        data_dir: data.to_path_buf(),
        listen: vec!["tcp/127.0.0.1:0".into()],
        link_security: coordinator::config::LinkSecurity::None,
        restart_grace_ms: 2_000,
        assign_timeout_ms: 5_000,
        dispatch_period_ms: 20,
        // The charts fill within a test (the browser tests draw them).
        history_interval_ms: 250,
        layouts: TEST_STORES.iter().map(|s| protocol::samples::sample_layout(s)).collect(),
        ..CoordinatorConfig::default()
    }
}

/// The stores the tests' coordinators know (each of
/// [`protocol::samples::sample_layout`]'s size).
pub const TEST_STORES: [&str; 5] = ["store-a", "store-b", "store-c", "store-d", "store-manager"];

pub async fn start_coordinator(data: &Path) -> CoordinatorHandle {
    within(20, "coordinator start", coordinator::start(test_config(data))).await.expect("coordinator starts")
}

/// A simulated agent running on a runtime of its own, so that killing it
/// ends every task it spawned at once, as a crash of the robot would.
pub struct Agent {
    stop: watch::Sender<bool>,
    task: Option<tokio::task::JoinHandle<Result<AgentSummary, robot_agent::AgentError>>>,
    runtime: Option<tokio::runtime::Runtime>,
}

impl Agent {
    /// An agent whose robot acts in `world` (shared by the robots of a test).
    pub fn spawn(robot: &str, store: &str, endpoints: &[String], per_item: Duration, world: &SimWorld) -> Agent {
        Self::spawn_with(AgentConfig::new(RobotId::new(robot).unwrap(), StoreId::new(store).unwrap(), endpoints.to_vec()), per_item, world)
    }

    /// An agent of `config` (its link and credentials) whose robot acts in
    /// `world`.
    pub fn spawn_with(config: AgentConfig, per_item: Duration, world: &SimWorld) -> Agent {
        Self::spawn_executor(config, ShortcutRobot::new(per_item, world.clone()))
    }

    /// An agent of `config` running `executor` (a test's own robot).
    pub fn spawn_executor(mut config: AgentConfig, executor: impl robot_agent::executor::JobExecutor) -> Agent {
        config.state_period = Duration::from_millis(100);
        let (stop, mut stopped) = watch::channel(false);
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
        let task = runtime.spawn(robot_agent::run(config, executor, async move {
            let _ = stopped.wait_for(|s| *s).await;
        }));
        Agent { stop, task: Some(task), runtime: Some(runtime) }
    }

    /// Stops the agent gracefully and returns what it did.
    pub async fn stop(mut self) -> AgentSummary {
        let _ = self.stop.send(true);
        let task = self.task.take().unwrap();
        within(15, "agent stop", task).await.expect("agent task").expect("agent ran")
    }

    /// Kills the agent without a goodbye: every task of its runtime ends.
    /// A step the executor is in the middle of (on its blocking thread)
    /// runs to its end first, as the arm of a robot whose computer died
    /// would finish the motion it was sent: the world holds what the robot
    /// did once this returns.
    pub fn kill(mut self) {
        if let Some(runtime) = self.runtime.take() {
            tokio::task::block_in_place(|| runtime.shutdown_timeout(Duration::from_secs(10)));
        }
    }
}

impl Drop for Agent {
    fn drop(&mut self) {
        // Dropping a runtime inside async code panics; this does not block.
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_background();
        }
    }
}

/// A new API token of `role` on `coordinator`.
pub async fn issue_token(coordinator: &CoordinatorHandle, name: &str, role: Role) -> String {
    let request = Request::IssueToken { name: AccessName::new(name).unwrap(), role };
    match coordinator.call(request).await.expect("coordinator running") {
        Reply::TokenIssued(issued) => issued.token,
        other => panic!("token not issued: {other:?}"),
    }
}

pub async fn operator(endpoints: &[String]) -> zenoh::Session {
    within(20, "operator session", fleet_link::open_client(endpoints, None)).await.expect("operator connects")
}

pub async fn call(session: &zenoh::Session, request: Request) -> Result<Reply, fleet_link::LinkError> {
    within(15, "api request", fleet_link::request_reply(session, &request, Duration::from_secs(10))).await
}

pub fn cans_program() -> ShelfProgram {
    fleet_demo::sample_programs().into_iter().find(|p| p.id.as_str() == "tin-cans").unwrap()
}

pub fn boxes_program() -> ShelfProgram {
    fleet_demo::sample_programs().into_iter().find(|p| p.id.as_str() == "cereal-boxes").unwrap()
}

/// A job spec at a shelf location of its own (a fresh aisle per call), so
/// jobs never find their shelf already filled by another job.
pub fn spec(store: &str, program: &ShelfProgram, quantity: Quantity, priority: u8) -> JobSpec {
    static NEXT_AISLE: std::sync::atomic::AtomicU16 = std::sync::atomic::AtomicU16::new(1);
    let aisle = NEXT_AISLE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    JobSpec {
        store: StoreId::new(store).unwrap(),
        shelf: ShelfLocation { aisle, bay: 1, board: 1, geometry: ShelfGeometry::default() },
        program: program.id.clone(),
        program_version: None,
        quantity,
        priority,
        not_before_ms: None,
        deadline_ms: None,
    }
}

pub async fn submit(session: &zenoh::Session, spec: JobSpec) -> JobId {
    match call(session, Request::SubmitJob(spec)).await.expect("job accepted") {
        Reply::JobAccepted(id) => id,
        other => panic!("unexpected reply {other:?}"),
    }
}

pub async fn job(session: &zenoh::Session, id: &JobId) -> JobRecord {
    match call(session, Request::GetJob(id.clone())).await.expect("job found") {
        Reply::Job(record) => record,
        other => panic!("unexpected reply {other:?}"),
    }
}

/// Polls until every job has ended; returns their records.
pub async fn wait_all_ended(session: &zenoh::Session, ids: &[JobId], secs: u64) -> Vec<JobRecord> {
    within(secs, "jobs to end", async {
        loop {
            let mut records = Vec::new();
            for id in ids {
                records.push(job(session, id).await);
            }
            if records.iter().all(|r| r.state.is_terminal()) {
                return records;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await
}
