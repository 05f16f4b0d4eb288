//! One demo run: start the coordinator and the simulated robots, store the
//! sample programs, submit the jobs, follow them, and stop everything.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use coordinator::config::LinkSecurity;
use coordinator::{CoordinatorConfig, CoordinatorHandle};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::*;
use robot_agent::sim::{SimWorld, SimulatedRobot};
use robot_agent::{AgentConfig, AgentError, AgentSummary};
use serde::Serialize;
use tokio::sync::watch;

use crate::error::DemoError;
use crate::programs::{ensure_program, sample_programs, STORES};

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
            listen: "tls/127.0.0.1:0".into(),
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

type AgentTask = tokio::task::JoinHandle<Result<AgentSummary, AgentError>>;

/// The running parts of a demo.
struct Demo {
    options: DemoOptions,
    coordinator: CoordinatorHandle,
    operator: zenoh::Session,
    agents: Vec<AgentTask>,
    stop_agents: watch::Sender<bool>,
    stores_used: usize,
}

/// Runs the demo until every job has ended (with `exit_when_done`) or until
/// `shutdown` resolves.
pub async fn run_demo(options: DemoOptions, shutdown: impl std::future::Future<Output = ()>) -> Result<DemoReport, DemoError> {
    let started = Instant::now();
    let robots = options.robots;
    let demo = Demo::start(options).await?;
    let submitted = demo.submit_jobs().await?;
    let finished = demo.follow(&submitted, started, shutdown).await;
    demo.stop().await?;
    Ok(DemoReport {
        robots,
        jobs_submitted: submitted.len(),
        jobs_completed: finished.values().filter(|s| matches!(s, JobState::Completed { .. })).count(),
        jobs_failed: finished.values().filter(|s| matches!(s, JobState::Failed { .. })).count(),
        elapsed_s: (started.elapsed().as_secs_f64() * 1000.0).round() / 1000.0,
    })
}

impl Demo {
    /// The coordinator (its fleet link secured by mutual TLS), one enrolled
    /// simulated robot agent per robot (spread over the stores, one
    /// physical world), the operator's session, and an operator and a
    /// viewer token for the dashboard.
    async fn start(options: DemoOptions) -> Result<Self, DemoError> {
        let plain = options.listen.starts_with("tcp/");
        let link_security = if plain { LinkSecurity::None } else { LinkSecurity::Mtls };
        let config = CoordinatorConfig {
            data_dir: options.data_dir.clone(),
            listen: vec![options.listen.clone()],
            http: options.http.clone(),
            link_security,
            ..CoordinatorConfig::default()
        };
        let coordinator = coordinator::start(config).await?;
        let endpoints = coordinator.endpoints.clone();
        println!("coordinator on {} (data in {})", endpoints.join(", "), options.data_dir.display());
        let credentials = options.data_dir.join("credentials");
        let tokens = write_tokens(&coordinator, &credentials).await?;
        if let Some(addr) = coordinator.http_addr {
            println!("dashboard: http://{addr}/ (log in with the token in {})", tokens.display());
        }
        let (stop_agents, agents_stopped) = watch::channel(false);
        let stores_used = STORES.len().min(options.robots.max(1));
        // One physical world: robots of a store see each other's shelves.
        let world = SimWorld::new();
        let mut agents = Vec::new();
        for i in 0..options.robots {
            let robot = RobotId::new(format!("fetch-{}", i + 1)).expect("valid id");
            let store = StoreId::new(STORES[i % stores_used]).expect("valid id");
            let mut config = if plain {
                AgentConfig::new(robot, store, endpoints.clone())
            } else {
                AgentConfig::from_credentials(enroll(&coordinator, robot, store, &credentials).await?).map_err(|e| DemoError::Agent(e.to_string()))?
            };
            config.state_period = Duration::from_millis(250);
            let sim = SimulatedRobot::new(Duration::from_secs_f64(options.seconds_per_item), world.clone(), i as u64 + 1);
            let mut stopped = agents_stopped.clone();
            agents.push(tokio::spawn(robot_agent::run(config, sim, async move {
                let _ = stopped.wait_for(|s| *s).await;
            })));
        }
        let how = if plain { "plain link" } else { "each enrolled on the mutual-TLS link" };
        println!(
            "{} simulated robots in {} store(s), {how}: each perceives the shelf with its head camera and places items with its arm",
            options.robots, stores_used
        );
        let operator = fleet_link::open_client(&endpoints, coordinator.admin_credentials.as_ref()).await?;
        Ok(Demo { options, coordinator, operator, agents, stop_agents, stores_used })
    }

    /// Stores the sample programs and submits the jobs over them.
    async fn submit_jobs(&self) -> Result<Vec<JobId>, DemoError> {
        let mut programs = Vec::new();
        for program in sample_programs() {
            let reference = ensure_program(&self.operator, &program).await?;
            println!("program {reference}: {} as {}", program.product.name, program.goal);
            programs.push(reference);
        }
        let mut submitted = Vec::new();
        for j in 0..self.options.jobs {
            let program = &programs[j % programs.len()];
            let spec = JobSpec {
                store: StoreId::new(STORES[j % self.stores_used]).expect("valid id"),
                shelf: ShelfLocation { aisle: (j % 5 + 1) as u16, bay: (j / 5 + 1) as u16, board: 2, geometry: ShelfGeometry::default() },
                program: program.id.clone(),
                program_version: Some(program.version),
                quantity: Quantity::Fill,
                priority: (j % 3) as u8 * 3,
                not_before_ms: None,
                deadline_ms: None,
            };
            submitted.push(fleet_link::request::<JobId>(&self.operator, &Request::SubmitJob(spec), Duration::from_secs(5)).await?);
        }
        println!("submitted {} restocking jobs", submitted.len());
        Ok(submitted)
    }

    /// Prints each job's changes until every job has ended (with
    /// `exit_when_done`), the timeout, or `shutdown`; returns the jobs that
    /// ended.
    async fn follow(&self, submitted: &[JobId], started: Instant, shutdown: impl std::future::Future<Output = ()>) -> BTreeMap<JobId, JobState> {
        tokio::pin!(shutdown);
        let mut last_line: BTreeMap<JobId, String> = BTreeMap::new();
        let mut finished: BTreeMap<JobId, JobState> = BTreeMap::new();
        let mut poll = tokio::time::interval(Duration::from_millis(250));
        loop {
            tokio::select! {
                _ = &mut shutdown => break,
                _ = poll.tick() => {}
            }
            for id in submitted {
                if finished.contains_key(id) {
                    continue;
                }
                let Ok(record) = fleet_link::request::<JobRecord>(&self.operator, &Request::GetJob(id.clone()), Duration::from_secs(5)).await else { continue };
                let robot = record.state.robot().map(|r| format!(" on {r}")).unwrap_or_default();
                let line = format!(
                    "{id} {} {} {}{robot}: {}/{} placed",
                    record.job.store,
                    record.job.program,
                    record.state.name(),
                    record.progress.placed,
                    record.progress.total
                );
                if last_line.get(id) != Some(&line) {
                    println!("{line}");
                    last_line.insert(id.clone(), line);
                }
                if record.state.is_terminal() {
                    finished.insert(id.clone(), record.state);
                }
            }
            if self.options.exit_when_done && finished.len() == submitted.len() {
                break;
            }
            if self.options.exit_when_done && started.elapsed() > self.options.timeout {
                eprintln!("demo timed out with {} of {} jobs ended", finished.len(), submitted.len());
                break;
            }
        }
        finished
    }

    async fn stop(self) -> Result<(), DemoError> {
        let _ = self.stop_agents.send(true);
        for agent in self.agents {
            match tokio::time::timeout(Duration::from_secs(10), agent).await {
                Ok(Ok(Ok(_summary))) => {}
                Ok(Ok(Err(e))) => tracing::warn!(error = %e, "agent ended with an error"),
                _ => tracing::warn!("agent did not stop in time"),
            }
        }
        let _ = self.operator.close().await;
        self.coordinator.shutdown().await?;
        Ok(())
    }
}

/// Enrols `robot` of `store` on the coordinator's link and writes its
/// bundle under `credentials/robots/`.
async fn enroll(coordinator: &CoordinatorHandle, robot: RobotId, store: StoreId, credentials: &std::path::Path) -> Result<fleet_link::Credentials, DemoError> {
    let dir = credentials.join("robots").join(robot.as_str());
    let (csr, key) = coordinator::security::pki::new_request()?;
    let member = Member::Robot { robot, store };
    match coordinator.call(Request::Enroll { member, csr_pem: csr }).await? {
        Reply::Enrolled(enrolment) => Ok(coordinator::security::write_bundle(&dir, &enrolment, &key)?),
        other => Err(DemoError::Agent(format!("enrolment refused: {other:?}"))),
    }
}

/// Issues the demo's operator and viewer tokens and writes them to
/// `credentials/{operator,viewer}.token` (owner-only); returns the
/// operator's path.
async fn write_tokens(coordinator: &CoordinatorHandle, credentials: &std::path::Path) -> Result<std::path::PathBuf, DemoError> {
    std::fs::create_dir_all(credentials).map_err(|e| DemoError::Agent(format!("{}: {e}", credentials.display())))?;
    let mut operator_path = credentials.join("operator.token");
    for (name, role) in [("demo-operator", Role::Operator), ("demo-viewer", Role::Viewer)] {
        let request = Request::IssueToken { name: AccessName::new(name).expect("a valid name"), role };
        let Reply::TokenIssued(issued) = coordinator.call(request).await? else { return Err(DemoError::Agent("token refused".into())) };
        let path = credentials.join(format!("{}.token", role.as_str()));
        fleet_link::credentials::write_private(&path, &format!("{}\n", issued.token)).map_err(|e| DemoError::Agent(format!("{}: {e}", path.display())))?;
        if role == Role::Operator {
            operator_path = path;
        }
    }
    Ok(operator_path)
}
