//! Table II through the product's path: each run is a restocking job that
//! a coordinator (in this process, on a loopback Zenoh link) stores and
//! dispatches to an agent running the same runtime and executor a robot
//! runs ([`robot_agent::run`] over the [`FetchExecutor`]), on the bench's
//! simulated Fetch. The bench keeps a handle on the executor, so it can
//! judge the world the job left.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use coordinator::{CoordinatorConfig, CoordinatorHandle};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::messages::robot_to_coordinator::AuditFindings;
use protocol::teach::Placement;
use protocol::{JobRecord, JobSpec, JobState, Product, Quantity, RestockJob, RobotId, ShelfGeometry, ShelfProgram, Slot};
use robot_agent::executor::{ExecError, JobExecutor, Step};
use robot_agent::AgentConfig;

use super::task_outcome::{FailureKind, RunFailure};
use super::tasks_bench::bench_site;

/// How long one job may take before the run fails.
const JOB_TIMEOUT: Duration = Duration::from_secs(600);

/// An executor the bench and the agent share: the agent runs jobs on it,
/// the bench looks at its world afterwards and counts the actions its
/// placements used.
pub struct Shared<E> {
    robot: Arc<Mutex<E>>,
    actions_used: Arc<Mutex<BTreeMap<String, usize>>>,
}

impl<E: JobExecutor> Shared<E> {
    fn lock(&self) -> std::sync::MutexGuard<'_, E> {
        self.robot.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl<E: JobExecutor> JobExecutor for Shared<E> {
    fn plan(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<Vec<Slot>, ExecError> {
        self.lock().plan(job, program)
    }

    fn place_next(&mut self, job: &RestockJob, program: &ShelfProgram, todo: &[Slot]) -> Result<Step, ExecError> {
        let step = self.lock().place_next(job, program, todo);
        if let Ok(Step::Placed { action, .. }) = &step {
            *self.actions_used.lock().unwrap_or_else(|p| p.into_inner()).entry(action.clone()).or_insert(0) += 1;
        }
        step
    }

    fn perceive_shelf(&mut self, product: &Product) -> Result<Vec<Placement>, ExecError> {
        self.lock().perceive_shelf(product)
    }

    fn audit(&mut self, job: &RestockJob, program: &ShelfProgram) -> Result<AuditFindings, ExecError> {
        self.lock().audit(job, program)
    }

    fn reach_model(&self) -> Option<robot_agent::reach::ReachModel> {
        self.lock().reach_model()
    }
}

/// What one job of the fleet path did.
pub struct FleetRun {
    pub record: JobRecord,
    /// Placements the robot made (a retry counts again).
    pub placements: u64,
    /// The actions those placements used.
    pub actions_used: BTreeMap<String, usize>,
    /// From the submission to the job's end.
    pub wall_s: f64,
}

/// The coordinator every run of a bench submits to, and its data folder.
pub struct FleetPath {
    runtime: tokio::runtime::Runtime,
    coordinator: Option<CoordinatorHandle>,
    data: PathBuf,
    runs: u32,
}

impl FleetPath {
    /// A coordinator on a free loopback port, its store in a fresh
    /// temporary folder; one attempt per job (a bench run is judged on its
    /// first).
    pub fn start() -> Result<Self, String> {
        let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| e.to_string())?;
        let data = std::env::temp_dir().join(format!("shelf-bench-fleet-{}-{}", std::process::id(), protocol::now_us()));
        let coordinator = runtime.block_on(coordinator::start(bench_coordinator(&data))).map_err(|e| format!("the bench's coordinator: {e}"))?;
        Ok(FleetPath { runtime, coordinator: Some(coordinator), data, runs: 0 })
    }

    /// Runs `program` as a fill job at the bench site, the board of
    /// `geometry` (the shelf it was taught on), on `robot`, through the
    /// coordinator and a robot agent of its own.
    pub fn run_job<E: JobExecutor>(&mut self, program: &ShelfProgram, geometry: ShelfGeometry, robot: Arc<Mutex<E>>) -> Result<FleetRun, RunFailure> {
        self.runs += 1;
        let run = self.runs;
        let coordinator = self.coordinator.as_ref().expect("running until dropped");
        let device = |e: String| RunFailure::new(FailureKind::Device, e);
        self.runtime.block_on(async move {
            let mut program = program.clone();
            program.id = protocol::ProgramId::new(format!("{}-run-{run}", program.id)).map_err(|e| device(e.to_string()))?;
            match coordinator.call(Request::UploadProgram(program.clone())).await {
                Ok(Reply::ProgramStored(_)) => {}
                other => return Err(device(format!("program not stored: {other:?}"))),
            }
            let site = bench_site();
            let mut config =
                AgentConfig::new(RobotId::new(format!("bench-fetch-{run}")).expect("a valid id"), site.store.clone(), coordinator.endpoints.clone());
            config.state_period = Duration::from_millis(100);
            config.home_aisle = site.shelf.aisle;
            let (stop, mut stopped) = tokio::sync::watch::channel(false);
            let actions_used = Arc::new(Mutex::new(BTreeMap::new()));
            let shared = Shared { robot, actions_used: actions_used.clone() };
            let agent = tokio::spawn(robot_agent::run(config, shared, async move {
                let _ = stopped.wait_for(|s| *s).await;
            }));
            // The bench store is the one board, of the shelf the program
            // was taught on.
            let (s, board) = (&site.shelf, protocol::BoardLayout { board: site.shelf.board, geometry });
            let bay = protocol::BayLayout { bay: s.bay, boards: vec![board] };
            let layout = protocol::StoreLayout { store: site.store.clone(), aisles: vec![protocol::AisleLayout { aisle: s.aisle, bays: vec![bay] }] };
            match coordinator.call(Request::PutLayout(layout)).await {
                Ok(Reply::LayoutStored(_)) => {}
                other => return Err(device(format!("store layout not stored: {other:?}"))),
            }
            let spec = JobSpec {
                store: site.store.clone(),
                shelf: protocol::ShelfLocation { geometry, ..site.shelf.clone() },
                program: program.id.clone(),
                program_version: Some(program.version),
                quantity: Quantity::Fill,
                priority: 1,
                not_before_ms: None,
                deadline_ms: None,
            };
            let started = Instant::now();
            let id = match coordinator.call(Request::SubmitJob(spec)).await {
                Ok(Reply::JobAccepted(id)) => id,
                other => return Err(device(format!("job not accepted: {other:?}"))),
            };
            let record = loop {
                match coordinator.call(Request::GetJob(id.clone())).await {
                    Ok(Reply::Job(record)) if record.state.is_terminal() => break record,
                    Ok(Reply::Job(_)) => {}
                    other => return Err(device(format!("job {id}: {other:?}"))),
                }
                if started.elapsed() > JOB_TIMEOUT {
                    return Err(device(format!("job {id} did not end within {JOB_TIMEOUT:?}")));
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            };
            let wall_s = started.elapsed().as_secs_f64();
            let _ = stop.send(true);
            let summary = agent.await.map_err(|e| device(e.to_string()))?.map_err(|e| device(e.to_string()))?;
            let actions_used = std::mem::take(&mut *actions_used.lock().unwrap_or_else(|p| p.into_inner()));
            Ok(FleetRun { record, placements: summary.items_placed, actions_used, wall_s })
        })
    }
}

impl Drop for FleetPath {
    fn drop(&mut self) {
        if let Some(coordinator) = self.coordinator.take() {
            let _ = self.runtime.block_on(coordinator.shutdown());
        }
        let _ = std::fs::remove_dir_all(&self.data);
    }
}

/// A failed job as the bench counts it, from its reason.
pub fn failure_of(record: &JobRecord) -> RunFailure {
    let reason = match &record.state {
        JobState::Failed { reason, .. } => reason.clone(),
        other => format!("the job ended {other}"),
    };
    let kind = if reason.contains("the arm hit something") {
        FailureKind::Collision
    } else if reason.contains("nothing between the fingers") {
        FailureKind::EmptyGrasp
    } else if reason.contains("unreachable") || reason.contains("no goal slot is reachable") || reason.contains("lay out") {
        FailureKind::Unreachable
    } else if reason.contains("cannot see") {
        FailureKind::Perception
    } else {
        FailureKind::Device
    };
    RunFailure::new(kind, reason)
}

/// The coordinator an evaluation runs its jobs on: loopback, a plain link,
/// one attempt per job (a failure is the figure, not a retry), and a fast
/// dispatch so the run measures the robot rather than the timer.
pub fn bench_coordinator(data: &std::path::Path) -> CoordinatorConfig {
    CoordinatorConfig {
        data_dir: data.to_path_buf(),
        listen: vec!["tcp/127.0.0.1:0".into()],
        link_security: coordinator::config::LinkSecurity::None,
        max_attempts: 1,
        dispatch_period_ms: 20,
        ..CoordinatorConfig::default()
    }
}
