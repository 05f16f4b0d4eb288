//! The one robot loop as the fleet runs it: a slot someone else fills is
//! skipped, not fatal; a panic in the executor fails the attempt and the
//! robot goes on; the robot's state keeps flowing while the arm moves; the
//! battery is the simulated robot's own.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use protocol::keys::{Channel, RobotKey};
use protocol::*;
use robot_agent::executor::{ExecError, JobExecutor, Step};
use robot_agent::AgentConfig;
use robot_sim::{ShortcutRobot, SimWorld};

use crate::support::*;

fn config(robot: &str, endpoints: &[String]) -> AgentConfig {
    AgentConfig::new(RobotId::new(robot).unwrap(), StoreId::new("store-a").unwrap(), endpoints.to_vec())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_planned_slot_filled_by_someone_else_is_skipped_and_the_job_completes() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let world = SimWorld::new();
    let agent = Agent::spawn("fetch-1", "store-a", &coordinator.endpoints, Duration::from_millis(100), &world);
    let op = operator(&coordinator.endpoints).await;
    let program = cans_program();
    call(&op, protocol::messages::client_to_coordinator::Request::UploadProgram(program.clone())).await.unwrap();
    let spec = spec("store-a", &program, Quantity::Fill, 1);
    let key = (spec.store.clone(), spec.shelf.aisle, spec.shelf.bay, spec.shelf.board);
    let slots = program.goal.slots(&program.product, &spec.shelf.geometry).unwrap();
    let id = submit(&op, spec).await;
    within(30, "the robot places its first items", async {
        while job(&op, &id).await.progress.placed < 3 {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    // A clerk stocks the last five slots of the robot's plan meanwhile.
    let clerk = &slots[slots.len() - 5..];
    for slot in clerk {
        world.put(&key, *slot);
    }
    let record = wait_all_ended(&op, &[id], 60).await.remove(0);
    assert!(matches!(record.state, JobState::Completed { .. }), "{:?}", record.state);
    assert_eq!(record.progress.placed as usize, slots.len() - clerk.len(), "{:?}", record.progress);
    assert_eq!(record.outcome.skipped.len(), clerk.len(), "{:?}", record.outcome);
    assert!(record.outcome.skipped.iter().all(|s| s.reason.contains("filled by someone else")), "{:?}", record.outcome);
    assert_eq!(record.outcome.verified, Some(record.progress.placed), "the final look saw every item the robot placed");
    let placed_by_robot = agent.stop().await.items_placed;
    assert_eq!(placed_by_robot as usize, slots.len() - clerk.len(), "no slot filled twice");
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

/// A robot whose software panics on its first placement, then works.
struct PanicsOnce {
    inner: ShortcutRobot,
    panicked: Arc<AtomicBool>,
}

impl JobExecutor for PanicsOnce {
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        self.inner.plan(job, program)
    }

    fn place_next(&mut self, job: &RestockJob, program: &ShelfProgram, todo: &[Slot]) -> Result<Step, ExecError> {
        if !self.panicked.swap(true, Ordering::SeqCst) {
            panic!("index out of bounds in the grasp planner");
        }
        self.inner.place_next(job, program, todo)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_executor_that_panics_fails_the_attempt_and_the_robot_takes_the_next_job() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let panicked = Arc::new(AtomicBool::new(false));
    let robot = PanicsOnce { inner: ShortcutRobot::new(Duration::from_millis(5), SimWorld::new()), panicked: panicked.clone() };
    let agent = Agent::spawn_executor(config("fetch-1", &coordinator.endpoints), robot);
    let op = operator(&coordinator.endpoints).await;
    let program = boxes_program();
    call(&op, protocol::messages::client_to_coordinator::Request::UploadProgram(program.clone())).await.unwrap();
    let first = submit(&op, spec("store-a", &program, Quantity::Fill, 1)).await;
    let second = submit(&op, spec("store-a", &program, Quantity::Fill, 1)).await;
    let records = wait_all_ended(&op, &[first, second], 60).await;
    assert!(panicked.load(Ordering::SeqCst));
    let faults: Vec<&str> = records[0]
        .history
        .iter()
        .filter_map(|t| match &t.state {
            JobState::Failed { reason, .. } => Some(reason.as_str()),
            _ => None,
        })
        .collect();
    assert_eq!(faults.len(), 1, "{:?}", records[0].history);
    assert!(faults[0].contains("robot software fault") && faults[0].contains("grasp planner"), "{faults:?}");
    for record in &records {
        assert!(matches!(&record.state, JobState::Completed { robot, .. } if robot.as_str() == "fetch-1"), "{:?}", record.state);
        assert_eq!(record.progress.placed, record.progress.total);
    }
    let summary = agent.stop().await;
    assert_eq!((summary.jobs_failed, summary.jobs_completed), (1, 2));
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

/// A robot whose every placement takes the arm five seconds.
struct SlowArm(ShortcutRobot);

impl JobExecutor for SlowArm {
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        self.0.plan(job, program)
    }

    fn place_next(&mut self, job: &RestockJob, program: &ShelfProgram, todo: &[Slot]) -> Result<Step, ExecError> {
        std::thread::sleep(Duration::from_secs(5));
        self.0.place_next(job, program, todo)
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_robots_state_keeps_flowing_while_the_arm_moves() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    // The agent's runtime has one worker thread: a motion on it would stop
    // everything else the robot does.
    let agent = Agent::spawn_executor(config("fetch-9", &coordinator.endpoints), SlowArm(ShortcutRobot::new(Duration::ZERO, SimWorld::new())));
    let op = operator(&coordinator.endpoints).await;
    let states = Arc::new(AtomicUsize::new(0));
    let counter = states.clone();
    let key = RobotKey::new(&StoreId::new("store-a").unwrap(), &RobotId::new("fetch-9").unwrap(), Channel::State).to_string();
    let _subscriber = op
        .declare_subscriber(key)
        .callback(move |_| {
            counter.fetch_add(1, Ordering::SeqCst);
        })
        .await
        .unwrap();
    let program = boxes_program();
    call(&op, protocol::messages::client_to_coordinator::Request::UploadProgram(program.clone())).await.unwrap();
    let id = submit(&op, spec("store-a", &program, Quantity::Items(1), 1)).await;
    within(30, "the job starts", async {
        while job(&op, &id).await.progress.total == 0 {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
    // Within the five-second motion, four seconds of states.
    let before = states.load(Ordering::SeqCst);
    tokio::time::sleep(Duration::from_secs(4)).await;
    let during = states.load(Ordering::SeqCst) - before;
    assert!(during >= 20, "{during} states in 4 s of arm motion (at least 5 Hz expected, 10 Hz configured)");
    assert_eq!(job(&op, &id).await.progress.placed, 0, "still in the motion");
    let record = wait_all_ended(&op, &[id], 30).await.remove(0);
    assert!(matches!(record.state, JobState::Completed { .. }), "{:?}", record.state);
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}

/// The battery is the simulated robot's, not the runtime's: a robot that
/// starts low is sent to the dock by the coordinator, reports Charging,
/// leaves the dock charged and takes a job, which drains it again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_low_robot_charges_on_its_own_battery_and_goes_back_to_work() {
    let dir = tempfile::tempdir().unwrap();
    let coordinator = start_coordinator(dir.path()).await;
    let model = EnergyModel { charge_per_s: 0.5, ..EnergyModel::default() };
    let robot = robot_sim::SimulatedRobot::new(Duration::ZERO, SimWorld::new(), 1).with_battery(model, 0.1);
    let battery = robot.battery().clone();
    let agent = Agent::spawn_executor(config("fetch-7", &coordinator.endpoints), robot);
    let op = operator(&coordinator.endpoints).await;
    let state = |op: zenoh::Session| async move {
        match call(&op, protocol::messages::client_to_coordinator::Request::ListRobots).await.unwrap() {
            protocol::messages::coordinator_to_client::Reply::Robots(robots) => robots.into_iter().find(|r| r.robot.as_str() == "fetch-7"),
            other => panic!("{other:?}"),
        }
    };
    within(20, "sent to charge", async {
        while !state(op.clone()).await.is_some_and(|s| s.status == RobotStatus::Charging) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    within(20, "charged and back", async {
        while !state(op.clone()).await.is_some_and(|s| s.status == RobotStatus::Idle && s.battery >= robot_sim::battery::FULL) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await;
    use robot_agent::devices::PowerSystem;
    let charged = battery.charge();
    let program = boxes_program();
    call(&op, protocol::messages::client_to_coordinator::Request::UploadProgram(program.clone())).await.unwrap();
    let id = submit(&op, spec("store-a", &program, Quantity::Items(2), 1)).await;
    let record = wait_all_ended(&op, &[id], 60).await.remove(0);
    assert!(matches!(record.state, JobState::Completed { .. }), "{:?}", record.state);
    let spent = charged - battery.charge();
    let expected = EnergyModel::metres_between(0, record.job.shelf.aisle) * model.per_metre + 2.0 * model.per_item;
    assert!((spent - expected).abs() < 1e-4, "driving there and two items cost {expected}, the battery lost {spent}");
    agent.stop().await;
    within(10, "shutdown", coordinator.shutdown()).await.unwrap();
}
