//! The demo fleet: a coordinator, simulated robot agents in two stores,
//! sample shelf programs and a batch of restocking jobs, all in one process
//! on localhost. Each agent has its own Zenoh client session to the
//! coordinator's router, exactly as a separate robot would.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::*;
use robot_agent::sim::{SimWorld, SimulatedRobot};
use robot_agent::{transport, AgentConfig, AgentError};
use serde::Serialize;
use tokio::sync::watch;

use crate::config::CoordinatorConfig;
use crate::error::CoordinatorError;

#[derive(Debug, Clone)]
pub struct DemoOptions {
    pub robots: usize,
    pub jobs: usize,
    pub exit_when_done: bool,
    pub data_dir: PathBuf,
    pub listen: String,
    pub seconds_per_item: f64,
    /// Give up waiting for jobs after this long (with `exit_when_done`).
    pub timeout: Duration,
    /// Address of the dashboard and HTTP API; `None`: none.
    pub http: Option<String>,
}

impl Default for DemoOptions {
    fn default() -> Self {
        DemoOptions {
            robots: 3,
            jobs: 6,
            exit_when_done: false,
            data_dir: PathBuf::from("./demo-data"),
            listen: "tcp/127.0.0.1:0".into(),
            seconds_per_item: 0.5,
            timeout: Duration::from_secs(600),
            http: Some("127.0.0.1:8080".into()),
        }
    }
}

/// The demo's final line.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DemoReport {
    pub robots: usize,
    pub jobs_submitted: usize,
    pub jobs_completed: usize,
    pub jobs_failed: usize,
    pub elapsed_s: f64,
}

pub const STORES: [&str; 2] = ["store-a", "store-b"];

/// The two sample programs of the demo: tin cans stacked two high, rows to
/// the shelf's depth (Table II-like), and cereal boxes in a spaced row.
pub fn sample_programs() -> Vec<ShelfProgram> {
    let provenance = Provenance {
        robot: RobotId::new("fetch-1").expect("valid id"),
        store: StoreId::new(STORES[0]).expect("valid id"),
        taught_at_ms: now_ms(),
        parent_version: None,
    };
    let program = |id: &str, product: Product, goal: Arrangement| ShelfProgram {
        id: ProgramId::new(id).expect("valid id"),
        version: 1,
        actions: crate::teach::standard_actions(&product, &goal),
        product,
        goal,
        provenance: provenance.clone(),
    };
    vec![
        program("tin-cans", Product::new("tin can", Shape::Cylinder, 0.075, 0.075, 0.11).expect("valid product"), robot_agent::sim::demo_tin_cans()),
        program(
            "cereal-boxes",
            Product::new("cereal box", Shape::Box, 0.19, 0.07, 0.28).expect("valid product"),
            Arrangement { rows: Rows::Count(1), columns: 3, column_gap: Gap(0.01), label: LabelOrientation::Front, ..Arrangement::default() },
        ),
    ]
}

/// Uploads `program` unless a version with that id already exists (a demo
/// run on a kept data folder reuses what it taught before, and what users
/// taught since). A stored version with the same product and goal but
/// actions of an older release gets a new version with today's actions:
/// its poses were made for another gripper model and no longer plan.
pub async fn ensure_program(session: &zenoh::Session, program: &ShelfProgram) -> Result<ProgramRef, AgentError> {
    let timeout = Duration::from_secs(5);
    let mut program = program.clone();
    match transport::request(session, &Request::GetProgram { id: program.id.clone(), version: None }, timeout).await {
        Ok(Reply::Program(existing)) => {
            let Some(refreshed) = refreshed_sample(&existing, &program) else { return Ok(existing.reference()) };
            tracing::info!(program = %existing.reference(), "the stored demo program has an older release's actions: storing a new version");
            program = refreshed;
        }
        Err(AgentError::Refused { kind: ErrorKind::NotFound, .. }) => {}
        Ok(other) => return Err(AgentError::BadReply(format!("{other:?}"))),
        Err(e) => return Err(e),
    }
    match transport::request(session, &Request::UploadProgram(program.clone()), timeout).await? {
        Reply::ProgramStored(reference) => Ok(reference),
        other => Err(AgentError::BadReply(format!("{other:?}"))),
    }
}

/// The next version of a stored demo program when it is `sample` with an
/// older release's actions (same product and goal); `None` keeps `stored`
/// (the same actions, or a program users have changed).
pub fn refreshed_sample(stored: &ShelfProgram, sample: &ShelfProgram) -> Option<ShelfProgram> {
    let stale = stored.product == sample.product && stored.goal == sample.goal && stored.actions != sample.actions;
    stale.then(|| ShelfProgram {
        version: stored.version + 1,
        provenance: Provenance { parent_version: Some(stored.version), ..sample.provenance.clone() },
        ..sample.clone()
    })
}

/// Runs the demo until every job has ended (with `exit_when_done`) or until
/// `shutdown` resolves.
pub async fn run_demo(options: DemoOptions, shutdown: impl std::future::Future<Output = ()>) -> Result<DemoReport, CoordinatorError> {
    let started = Instant::now();
    let config = CoordinatorConfig {
        data_dir: options.data_dir.clone(),
        listen: vec![options.listen.clone()],
        http: options.http.clone(),
        ..CoordinatorConfig::default()
    };
    let coordinator = crate::server::start(config).await?;
    let endpoints = coordinator.endpoints.clone();
    println!("coordinator on {} (data in {})", endpoints.join(", "), options.data_dir.display());
    if let Some(addr) = coordinator.http_addr {
        println!("dashboard: http://{addr}/");
    }

    let (stop_agents, agents_stopped) = watch::channel(false);
    let mut agents = Vec::new();
    let stores_used = STORES.len().min(options.robots.max(1));
    // One physical world: robots of a store see each other's shelves.
    let world = SimWorld::new();
    for i in 0..options.robots {
        let robot = RobotId::new(format!("fetch-{}", i + 1)).expect("valid id");
        let store = StoreId::new(STORES[i % stores_used]).expect("valid id");
        let mut config = AgentConfig::new(robot, store, endpoints.clone());
        config.state_period = Duration::from_millis(250);
        let sim = SimulatedRobot::with_motion(Duration::from_secs_f64(options.seconds_per_item), world.clone(), i as u64 + 1);
        let mut stopped = agents_stopped.clone();
        agents.push(tokio::spawn(robot_agent::run(config, sim, async move {
            let _ = stopped.wait_for(|s| *s).await;
        })));
    }
    println!("{} simulated robots in {} store(s): each perceives the shelf with its head camera and places items with its arm", options.robots, stores_used);

    let operator = transport::open_client(&endpoints).await?;
    let mut programs = Vec::new();
    for program in sample_programs() {
        let reference = ensure_program(&operator, &program).await?;
        println!("program {reference}: {} as {}", program.product.name, program.goal);
        programs.push(reference);
    }

    let mut submitted: Vec<JobId> = Vec::new();
    for j in 0..options.jobs {
        let program = &programs[j % programs.len()];
        let spec = JobSpec {
            store: StoreId::new(STORES[j % stores_used]).expect("valid id"),
            shelf: ShelfLocation { aisle: (j % 5 + 1) as u16, bay: (j / 5 + 1) as u16, board: 2, geometry: ShelfGeometry::default() },
            program: program.id.clone(),
            program_version: Some(program.version),
            quantity: Quantity::Fill,
            priority: (j % 3) as u8 * 3,
            not_before_ms: None,
            deadline_ms: None,
        };
        match transport::request(&operator, &Request::SubmitJob(spec), Duration::from_secs(5)).await? {
            Reply::JobAccepted(id) => submitted.push(id),
            other => return Err(AgentError::BadReply(format!("{other:?}")).into()),
        }
    }
    println!("submitted {} restocking jobs", submitted.len());

    tokio::pin!(shutdown);
    let mut last_line: BTreeMap<JobId, String> = BTreeMap::new();
    let mut finished: BTreeMap<JobId, JobState> = BTreeMap::new();
    let mut poll = tokio::time::interval(Duration::from_millis(250));
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = poll.tick() => {}
        }
        for id in &submitted {
            if finished.contains_key(id) {
                continue;
            }
            let Ok(Reply::Job(record)) = transport::request(&operator, &Request::GetJob(id.clone()), Duration::from_secs(5)).await else { continue };
            let robot = record.state.robot().map(|r| format!(" on {r}")).unwrap_or_default();
            let line = format!(
                "{id} {} {} {}{robot}: {}/{} placed",
                record.job.store, record.job.program, record.state.name(), record.progress.placed, record.progress.total
            );
            if last_line.get(id) != Some(&line) {
                println!("{line}");
                last_line.insert(id.clone(), line);
            }
            if record.state.is_terminal() {
                finished.insert(id.clone(), record.state);
            }
        }
        if options.exit_when_done && finished.len() == submitted.len() {
            break;
        }
        if options.exit_when_done && started.elapsed() > options.timeout {
            eprintln!("demo timed out with {} of {} jobs ended", finished.len(), submitted.len());
            break;
        }
    }

    let _ = stop_agents.send(true);
    for agent in agents {
        match tokio::time::timeout(Duration::from_secs(10), agent).await {
            Ok(Ok(Ok(_summary))) => {}
            Ok(Ok(Err(e))) => tracing::warn!(error = %e, "agent ended with an error"),
            _ => tracing::warn!("agent did not stop in time"),
        }
    }
    let _ = operator.close().await;
    coordinator.shutdown().await?;
    Ok(DemoReport {
        robots: options.robots,
        jobs_submitted: submitted.len(),
        jobs_completed: finished.values().filter(|s| matches!(s, JobState::Completed { .. })).count(),
        jobs_failed: finished.values().filter(|s| matches!(s, JobState::Failed { .. })).count(),
        elapsed_s: (started.elapsed().as_secs_f64() * 1000.0).round() / 1000.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A demo-data folder kept from an older release held demo programs
    /// whose poses no longer planned: every demo job failed.
    #[test]
    fn a_demo_program_with_an_older_releases_actions_gets_a_new_version() {
        let sample = sample_programs().remove(0);
        let mut stored = sample.clone();
        stored.version = 3;
        assert_eq!(refreshed_sample(&stored, &sample), None, "today's actions are kept");
        stored.actions.truncate(1);
        stored.actions[0].steps.pop();
        let refreshed = refreshed_sample(&stored, &sample).expect("older actions are replaced");
        assert_eq!((refreshed.version, refreshed.provenance.parent_version), (4, Some(3)));
        assert_eq!(refreshed.actions, sample.actions);
        refreshed.validate().expect("a valid program");
        let mut taught = stored.clone();
        taught.goal.columns = 5;
        assert_eq!(refreshed_sample(&taught, &sample), None, "a program users changed is theirs");
    }
}
