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
use robot_agent::{AgentConfig, AgentError, AgentSummary};
use robot_sim::{Fidelity, SimWorld, SimulatedRobot, StoreTally};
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
    /// Items shoppers take per minute in each store (0: none).
    pub shoppers_per_min: f64,
    /// How often the demo's store manager scans every store's shelves.
    pub audit_every: Duration,
    /// Stop after this long, whatever the jobs are doing.
    pub exit_after: Option<Duration>,
    /// The simulated robots release and push items in the rigid-body
    /// world (items can tip, slide and fall) rather than kinematically.
    pub physics: bool,
    /// The stores the robots work in, round robin.
    pub stores: Vec<String>,
    /// The one store the coordinator serves (a store of a chain).
    pub site: Option<String>,
    /// The coordinator's chain link; with it the sample programs are not
    /// uploaded here but awaited from the chain (headquarters has them).
    pub chain: Option<coordinator::config::ChainConfig>,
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
            shoppers_per_min: 0.0,
            audit_every: Duration::from_secs(30),
            exit_after: None,
            physics: false,
            stores: STORES.iter().map(|s| s.to_string()).collect(),
            site: None,
            chain: None,
        }
    }
}

/// The demo's final line.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct DemoReport {
    pub robots: usize,
    pub jobs_submitted: usize,
    /// Jobs an earlier run on the same data folder left unfinished, which
    /// this run followed instead of submitting new ones.
    pub jobs_resumed: usize,
    /// Of the jobs submitted or resumed.
    pub jobs_completed: usize,
    pub jobs_failed: usize,
    pub elapsed_s: f64,
    /// Items shoppers took and the audits scored against the simulator's
    /// truth (its fields, flattened into the JSON line).
    #[serde(flatten)]
    pub store: StoreTally,
    /// `missing_detected / missing_true` and `false_missing / slots_audited`.
    pub detection_rate: f64,
    /// `missing_detected / (missing_true - missing_hidden)`: of the missing
    /// items the camera could see, the share found.
    pub visible_detection_rate: f64,
    pub false_missing_rate: f64,
    /// Restocking jobs the coordinator queued from audits, and how many
    /// of them completed.
    pub restock_jobs_from_audits: usize,
    pub restock_jobs_from_audits_completed: usize,
    /// Items standing on the simulated shelves at the end (kept in the
    /// data folder for the next run).
    pub items_on_shelves: usize,
    /// A saved world that could not be read was set aside (1) and the run
    /// started on empty shelves.
    pub saved_world_rejected: usize,
}

type AgentTask = tokio::task::JoinHandle<Result<AgentSummary, AgentError>>;

/// The running parts of a demo (one store's, in a chain demo).
pub(crate) struct Demo {
    options: DemoOptions,
    pub(crate) coordinator: CoordinatorHandle,
    pub(crate) operator: zenoh::Session,
    agents: Vec<AgentTask>,
    /// Shoppers and the audit round.
    store_loops: Vec<tokio::task::JoinHandle<()>>,
    stop_agents: watch::Sender<bool>,
    stores_used: usize,
    world: SimWorld,
    /// Writes the world to the data folder while the demo runs.
    saver: Option<tokio::task::JoinHandle<Option<String>>>,
    saved_world_rejected: bool,
}

/// Runs the demo until every job has ended (with `exit_when_done`) or until
/// `shutdown` resolves.
pub async fn run_demo(options: DemoOptions, shutdown: impl std::future::Future<Output = ()>) -> Result<DemoReport, DemoError> {
    let started = Instant::now();
    let robots = options.robots;
    let mut demo = Demo::start(options).await?;
    // A data folder whose last run left jobs unfinished goes on with them
    // (on the shelves that run left) rather than adding more.
    demo.set_up_stores().await?;
    let resumed = demo.unfinished_jobs().await;
    let submitted = if resumed.is_empty() {
        demo.submit_jobs().await?
    } else {
        println!("resuming {} unfinished job(s) from the last run on this data folder; submitting none", resumed.len());
        Vec::new()
    };
    let followed: Vec<JobId> = resumed.iter().chain(&submitted).cloned().collect();
    demo.start_store_loops();
    let finished = demo.follow(&followed, started, shutdown).await;
    let _ = demo.stop_agents.send(true);
    let (from_audits, from_audits_completed) = demo.jobs_from_audits().await;
    let tally = demo.world.tally();
    let saved_world_rejected = usize::from(demo.saved_world_rejected);
    let world = demo.world.clone();
    demo.stop().await?;
    let round = |v: f64| (v * 1000.0).round() / 1000.0;
    Ok(DemoReport {
        robots,
        jobs_submitted: submitted.len(),
        jobs_resumed: resumed.len(),
        jobs_completed: followed.iter().filter(|id| matches!(finished.get(*id), Some(JobState::Completed { .. }))).count(),
        jobs_failed: followed.iter().filter(|id| matches!(finished.get(*id), Some(JobState::Failed { .. }))).count(),
        elapsed_s: round(started.elapsed().as_secs_f64()),
        detection_rate: round(tally.detection_rate()),
        visible_detection_rate: round(tally.visible_detection_rate()),
        false_missing_rate: round(tally.false_missing_rate()),
        store: tally,
        restock_jobs_from_audits: from_audits,
        restock_jobs_from_audits_completed: from_audits_completed,
        items_on_shelves: world.items_on_shelves(),
        saved_world_rejected,
    })
}

impl Demo {
    /// The coordinator (its fleet link secured by mutual TLS), one enrolled
    /// simulated robot agent per robot (spread over the stores, one
    /// physical world), the operator's session, and an operator and a
    /// viewer token for the dashboard.
    pub(crate) async fn start(options: DemoOptions) -> Result<Self, DemoError> {
        let plain = options.listen.starts_with("tcp/");
        let link_security = if plain { LinkSecurity::None } else { LinkSecurity::Mtls };
        let config = CoordinatorConfig {
            data_dir: options.data_dir.clone(),
            listen: vec![options.listen.clone()],
            http: options.http.clone(),
            link_security,
            // The charts fill within a first visit (10 s a sample, the
            // last 8 hours kept).
            history_interval_ms: 10_000,
            history_samples: 2880,
            site: options.site.clone(),
            chain: options.chain.clone(),
            ..CoordinatorConfig::default()
        };
        let coordinator = coordinator::start(config).await?;
        let endpoints = coordinator.endpoints.clone();
        println!("coordinator on {} (data in {})", endpoints.join(", "), options.data_dir.display());
        let credentials = options.data_dir.join("credentials");
        let tokens = write_tokens(&coordinator, &credentials).await?;
        if let Some(addr) = coordinator.http_addr {
            println!(
                "dashboard: http://{addr}/ (sign in with the operator token in {}, or the read-only viewer token in {})",
                tokens.display(),
                credentials.join("viewer.token").display()
            );
        }
        if coordinator.admin_credentials.is_some() {
            println!("operator CLI: coordinator job list --data {} (its credential: {})", options.data_dir.display(), credentials.join("admin").display());
        }
        let (stop_agents, agents_stopped) = watch::channel(false);
        if options.stores.is_empty() {
            return Err(DemoError::Agent("a demo needs a store".into()));
        }
        let stores_used = options.stores.len().min(options.robots.max(1));
        // One physical world: robots of a store see each other's shelves;
        // kept in the data folder, so a restart finds it as it was left.
        let (world, saved_text, saved_world_rejected) = crate::world_file::load_world(&options.data_dir);
        let world_handle = world.clone();
        let mut agents = Vec::new();
        for i in 0..options.robots {
            let robot = RobotId::new(format!("fetch-{}", i + 1)).expect("valid id");
            let store = StoreId::new(options.stores[i % stores_used].clone()).map_err(|e| DemoError::Agent(e.to_string()))?;
            let mut config = if plain {
                AgentConfig::new(robot, store, endpoints.clone())
            } else {
                AgentConfig::from_credentials(enroll(&coordinator, robot, store, &credentials).await?).map_err(|e| DemoError::Agent(e.to_string()))?
            };
            config.state_period = Duration::from_millis(250);
            let sim = SimulatedRobot::new(Duration::from_secs_f64(options.seconds_per_item), world.clone(), i as u64 + 1)
                .with_fidelity(Fidelity::physics_if(options.physics));
            let mut stopped = agents_stopped.clone();
            agents.push(tokio::spawn(robot_agent::run(config, sim, async move {
                let _ = stopped.wait_for(|s| *s).await;
            })));
        }
        let how = if plain { "plain link" } else { "each enrolled on the mutual-TLS link" };
        let world_kind = if options.physics { ", in a rigid-body world" } else { "" };
        println!(
            "{} simulated robots in {} store(s), {how}: each perceives the shelf with its head camera and places items with its arm{world_kind}",
            options.robots, stores_used
        );
        let operator = fleet_link::open_client(&endpoints, coordinator.admin_credentials.as_ref()).await?;
        let saver = Some(tokio::spawn(crate::world_file::keep_saving(world_handle.clone(), options.data_dir.clone(), saved_text, agents_stopped.clone())));
        Ok(Demo { options, coordinator, operator, agents, store_loops: Vec::new(), stop_agents, stores_used, world: world_handle, saver, saved_world_rejected })
    }

    /// The stores the demo's robots work in.
    fn stores(&self) -> Vec<StoreId> {
        self.options.stores[..self.stores_used].iter().filter_map(|s| StoreId::new(s.clone()).ok()).collect()
    }

    /// Starts the shoppers (with `--shoppers`) and the audit round that
    /// finds what they took.
    pub(crate) fn start_store_loops(&mut self) {
        if self.options.shoppers_per_min <= 0.0 {
            return;
        }
        let stop = self.stop_agents.subscribe();
        println!(
            "shoppers take {} items a minute in each store; every {} s the store manager scans its shelves",
            self.options.shoppers_per_min,
            self.options.audit_every.as_secs_f64()
        );
        let shoppers = crate::shoppers::shop(self.world.clone(), self.operator.clone(), self.stores(), self.options.shoppers_per_min, 7, stop.clone());
        self.store_loops.push(tokio::spawn(shoppers));
        self.store_loops.push(tokio::spawn(crate::shoppers::audit_round(self.operator.clone(), self.stores(), self.options.audit_every, stop)));
    }

    /// Restocking jobs queued by audits, and those completed.
    async fn jobs_from_audits(&self) -> (usize, usize) {
        let (mut queued, mut completed, mut offset) = (0, 0, 0);
        loop {
            let list = Request::ListJobs(JobQuery::page(offset, MAX_JOB_PAGE));
            let Ok(page) = fleet_link::request::<JobPage>(&self.operator, &list, Duration::from_secs(5)).await else { break };
            for record in page.jobs.iter().filter(|r| r.cause.is_some()) {
                queued += 1;
                completed += usize::from(matches!(record.state, JobState::Completed { .. }));
            }
            offset += page.jobs.len() as u32;
            if page.jobs.is_empty() || offset >= page.total {
                break;
            }
        }
        (queued, completed)
    }

    /// Gives the coordinator each store's layout (again, on a kept data
    /// folder: the demo's stores are always built the same).
    pub(crate) async fn set_up_stores(&self) -> Result<(), DemoError> {
        for store in self.stores() {
            let layout = crate::programs::demo_layout(store.as_str(), self.options.jobs);
            let stored = fleet_link::request::<LayoutSummary>(&self.operator, &Request::PutLayout(layout), Duration::from_secs(5)).await?;
            println!("store {}: {} aisles, {} boards", stored.store, stored.aisles, stored.boards);
        }
        Ok(())
    }

    /// The jobs not yet ended (an earlier run's, on this data folder).
    async fn unfinished_jobs(&self) -> Vec<JobId> {
        let mut unfinished = Vec::new();
        let mut offset = 0;
        loop {
            let list = Request::ListJobs(JobQuery::page(offset, MAX_JOB_PAGE));
            let Ok(page) = fleet_link::request::<JobPage>(&self.operator, &list, Duration::from_secs(5)).await else { break };
            unfinished.extend(page.jobs.iter().filter(|r| !r.state.is_terminal()).map(|r| r.job.id.clone()));
            offset += page.jobs.len() as u32;
            if page.jobs.is_empty() || offset >= page.total {
                break;
            }
        }
        unfinished
    }

    /// Stores the sample programs (or, in a chain, waits for them to come
    /// from headquarters) and submits the jobs over them.
    pub(crate) async fn submit_jobs(&self) -> Result<Vec<JobId>, DemoError> {
        let mut programs = Vec::new();
        for program in sample_programs() {
            let reference = match &self.options.chain {
                None => ensure_program(&self.operator, &program).await?,
                Some(_) => crate::chain::await_program(&self.operator, &program.id, Duration::from_secs(60)).await?,
            };
            println!("program {reference}: {} as {}", program.product.name, program.goal);
            programs.push(reference);
        }
        let stores = self.stores();
        let mut submitted = Vec::new();
        for j in 0..self.options.jobs {
            // Each store gets both products in turn.
            let program = &programs[(j + j / self.stores_used) % programs.len()];
            let spec = JobSpec {
                store: stores[j % stores.len()].clone(),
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

    /// Prints each job's changes (the submitted ones, and those audits and
    /// the audit round add) until every submitted job has ended (with
    /// `exit_when_done`), `exit_after`, the timeout, or `shutdown`; returns
    /// the jobs that ended.
    async fn follow(&self, submitted: &[JobId], started: Instant, shutdown: impl std::future::Future<Output = ()>) -> BTreeMap<JobId, JobState> {
        tokio::pin!(shutdown);
        let mut last_line: BTreeMap<JobId, String> = BTreeMap::new();
        let mut finished: BTreeMap<JobId, JobState> = BTreeMap::new();
        let mut followed: Vec<JobId> = submitted.to_vec();
        // Jobs are listed in id order, new ones last.
        let mut listed = 0u32;
        let mut poll = tokio::time::interval(Duration::from_millis(250));
        for round in 0u64.. {
            tokio::select! {
                _ = &mut shutdown => break,
                _ = poll.tick() => {}
            }
            if self.options.shoppers_per_min > 0.0 && round % 4 == 0 {
                listed = self.discover(listed, &mut followed).await;
            }
            for id in &followed {
                if finished.contains_key(id) {
                    continue;
                }
                let Ok(record) = fleet_link::request::<JobRecord>(&self.operator, &Request::GetJob(id.clone()), Duration::from_secs(5)).await else { continue };
                let robot = record.state.robot().map(|r| format!(" on {r}")).unwrap_or_default();
                let what = match (&record.job.quantity, &record.cause) {
                    (Quantity::Audit, _) => "audit".to_string(),
                    (_, Some(cause)) => format!("restock ({cause})"),
                    _ => format!("{}/{} placed", record.progress.placed, record.progress.total),
                };
                let line = format!("{id} {} {} {} {}{robot}: {what}", record.job.store, record.job.shelf, record.job.program, record.state.name());
                if last_line.get(id) != Some(&line) {
                    println!("{line}");
                    last_line.insert(id.clone(), line);
                }
                if record.state.is_terminal() {
                    finished.insert(id.clone(), record.state);
                    last_line.remove(id);
                }
            }
            if let Some(limit) = self.options.exit_after {
                if started.elapsed() >= limit {
                    break;
                }
                continue;
            }
            if self.options.exit_when_done && submitted.iter().all(|id| finished.contains_key(id)) {
                break;
            }
            if self.options.exit_when_done && started.elapsed() > self.options.timeout {
                eprintln!("demo timed out with {} of {} jobs ended", finished.len(), submitted.len());
                break;
            }
        }
        finished
    }

    /// Adds the jobs created since there were `listed` to `followed`;
    /// returns how many there are now. Jobs are listed newest first, and
    /// never removed: the new ones are the first `total - listed`.
    async fn discover(&self, listed: u32, followed: &mut Vec<JobId>) -> u32 {
        let mut offset = 0u32;
        loop {
            let list = Request::ListJobs(JobQuery::page(offset, MAX_JOB_PAGE));
            let Ok(page) = fleet_link::request::<JobPage>(&self.operator, &list, Duration::from_secs(5)).await else { return listed };
            let new = page.total.saturating_sub(listed);
            for record in page.jobs.iter().take(new.saturating_sub(offset) as usize) {
                if !followed.contains(&record.job.id) {
                    followed.push(record.job.id.clone());
                }
            }
            offset += page.jobs.len() as u32;
            if page.jobs.is_empty() || offset >= new {
                return page.total;
            }
        }
    }

    pub(crate) async fn stop(self) -> Result<(), DemoError> {
        let _ = self.stop_agents.send(true);
        for task in self.store_loops {
            let _ = tokio::time::timeout(Duration::from_secs(10), task).await;
        }
        for agent in self.agents {
            match tokio::time::timeout(Duration::from_secs(10), agent).await {
                Ok(Ok(Ok(_summary))) => {}
                Ok(Ok(Err(e))) => tracing::warn!(error = %e, "agent ended with an error"),
                _ => tracing::warn!("agent did not stop in time"),
            }
        }
        // The agents have stopped: the world is as they left it.
        if let Some(saver) = self.saver {
            let last = tokio::time::timeout(Duration::from_secs(10), saver).await.ok().and_then(Result::ok).flatten();
            crate::world_file::save_now(&self.world, &self.options.data_dir, last.as_deref());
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
pub(crate) async fn write_tokens(coordinator: &CoordinatorHandle, credentials: &std::path::Path) -> Result<std::path::PathBuf, DemoError> {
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
