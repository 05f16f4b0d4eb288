//! Teach to run (`bench-journeys`): arrangements taught through the HTTP
//! teach API exactly as the teach page sends them (demonstrate one item,
//! specify rows, columns and stacks, select the first suggestion,
//! confirm), then scheduled as fill jobs and run by a simulated Fetch with
//! an arm (perception, the fill loop, motion) over loopback Zenoh.
//!
//! Each case ends one of three ways: completed with every slot placed;
//! refused at confirm with the unreachable slots named (the journey then
//! saves it as partial and runs it, to check the job skips exactly those
//! slots and completes); or failed, which is what this measures against.

use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Method, Request as HttpRequest, StatusCode};
use coordinator::CoordinatorHandle;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::{AccessName, Arrangement, Gap, JobRecord, JobState, Product, Role, Rows, ShelfGeometry};
use robot_agent::runtime::AgentConfig;
use robot_sim::{SimWorld, SimulatedRobot};
use serde::Serialize;
use tower::ServiceExt;

const STORE: &str = "journeys";
const ROBOT: &str = "journey-fetch";
/// The longest one fill may take.
const JOB_TIMEOUT: Duration = Duration::from_secs(900);

/// One arrangement on one shelf.
#[derive(Debug, Clone)]
pub struct Case {
    pub product: Product,
    pub columns: u8,
    pub stacks: u8,
    pub fill_depth: bool,
    pub shelf: ShelfGeometry,
}

impl Case {
    pub fn name(&self) -> String {
        let rows = if self.fill_depth { "fill depth" } else { "one row" };
        let s = &self.shelf;
        format!("{}: {rows} × {} × {} on {:.2} × {:.2} × {:.2} m", self.product.name, self.columns, self.stacks, s.width_m, s.depth_m, s.clearance_m)
    }

    fn goal(&self) -> Arrangement {
        let rows = if self.fill_depth { Rows::FillDepth } else { Rows::Count(1) };
        Arrangement { rows, columns: self.columns, stacks: self.stacks, row_gap: Gap::TOUCHING, column_gap: Gap::TOUCHING, ..Arrangement::default() }
    }
}

/// The shelves the matrix teaches on: a standard board section, and a
/// deeper, narrower one whose back rows are beyond the arm.
pub fn shelves() -> [ShelfGeometry; 2] {
    [ShelfGeometry::default(), ShelfGeometry { width_m: 0.8, depth_m: 0.55, clearance_m: 0.40 }]
}

/// The full matrix: every Table II product; 1 to 4 columns, 1 to 3 stacks
/// (where the product stacks and fits), one row and fill depth; both
/// shelves. `small`: the few cases the test command runs.
pub fn matrix(small: bool) -> Vec<Case> {
    let products = protocol::product::table_ii_products();
    let arrangements: &[(u8, u8, bool)] = if small { &[(2, 1, false), (1, 1, true)] } else { &[(1, 1, false), (2, 2, false), (4, 1, true), (3, 3, true)] };
    let mut cases = Vec::new();
    for shelf in shelves() {
        for product in &products {
            if small && product.name != "toothpaste" {
                continue;
            }
            let fit = ((shelf.clearance_m / product.height_m).floor() as u8).max(1);
            for &(columns, stacks, fill_depth) in arrangements {
                let stacks = if product.shape.stackable() { stacks.min(fit) } else { 1 };
                let case = Case { product: product.clone(), columns, stacks, fill_depth, shelf };
                if !cases.iter().any(|c: &Case| c.name() == case.name()) {
                    cases.push(case);
                }
            }
            if small {
                break;
            }
        }
    }
    cases
}

/// How one case ended.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Outcome {
    Completed {
        placed: u16,
        total: u16,
        verified: Option<u16>,
        seconds: f64,
    },
    /// Refused at confirm; then saved as partial and run.
    Refused {
        slots: u16,
        unreached: Vec<String>,
        partial_run: Box<Outcome>,
    },
    Failed {
        placed: u16,
        total: u16,
        reason: String,
    },
    /// The teach page itself refused a step (not a confirmation).
    TeachError {
        status: u16,
        message: String,
    },
}

#[derive(Debug, Clone, Serialize)]
pub struct CaseReport {
    pub case: String,
    #[serde(flatten)]
    pub outcome: Outcome,
    /// Requests the journey sent to the teach API.
    pub teach_requests: u32,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub cases: Vec<CaseReport>,
    pub completed: usize,
    pub refused: usize,
    pub failed: usize,
    /// Refused cases whose partial program then completed, skipping
    /// exactly the slots named at confirm.
    pub partial_runs_consistent: usize,
    /// Fills that ended Failed with nothing placed (never acceptable).
    pub failed_with_nothing_placed: usize,
}

/// The teach API as the page calls it.
struct Api {
    app: axum::Router,
    token: String,
    requests: u32,
}

impl Api {
    async fn send(&mut self, method: Method, uri: &str, body: Option<serde_json::Value>) -> Result<(StatusCode, serde_json::Value), String> {
        self.requests += 1;
        let mut request = HttpRequest::builder().method(method).uri(uri).header("authorization", format!("Bearer {}", self.token));
        if body.is_some() {
            request = request.header("content-type", "application/json");
        }
        let request = request.body(body.map(|b| Body::from(b.to_string())).unwrap_or_else(Body::empty)).map_err(|e| e.to_string())?;
        let response = self.app.clone().oneshot(request).await.map_err(|e| e.to_string())?;
        let status = response.status();
        let bytes = axum::body::to_bytes(response.into_body(), 16 << 20).await.map_err(|e| e.to_string())?;
        Ok((status, serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null)))
    }

    async fn ok(&mut self, method: Method, uri: &str, body: Option<serde_json::Value>) -> Result<serde_json::Value, Outcome> {
        match self.send(method, uri, body).await {
            Ok((status, body)) if status.is_success() => Ok(body),
            Ok((status, body)) => Err(Outcome::TeachError { status: status.as_u16(), message: body["error"].as_str().unwrap_or("").to_string() }),
            Err(e) => Err(Outcome::TeachError { status: 0, message: e }),
        }
    }
}

/// Runs `cases` on one coordinator and one simulated Fetch with an arm.
pub fn run(cases: &[Case]) -> Result<Report, String> {
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().map_err(|e| e.to_string())?;
    let data = std::env::temp_dir().join(format!("shelf-journeys-{}-{}", std::process::id(), protocol::now_us()));
    let result = runtime.block_on(run_on(cases, &data));
    let _ = std::fs::remove_dir_all(&data);
    result
}

async fn run_on(cases: &[Case], data: &std::path::Path) -> Result<Report, String> {
    let coordinator = coordinator::start(crate::fleet_path::bench_coordinator(data)).await.map_err(|e| format!("the journeys' coordinator: {e}"))?;
    let token = match coordinator.call(Request::IssueToken { name: AccessName::new("journeys").expect("a valid name"), role: Role::Operator }).await {
        Ok(Reply::TokenIssued(issued)) => issued.token,
        other => return Err(format!("no token: {other:?}")),
    };
    // The store as its admin set it up: aisle 1, one bay per case, each
    // bay's board of the case's shelf.
    let bays = cases
        .iter()
        .enumerate()
        .map(|(i, case)| protocol::BayLayout { bay: i as u16 + 1, boards: vec![protocol::BoardLayout { board: 1, geometry: case.shelf }] })
        .collect();
    let layout = protocol::StoreLayout { store: protocol::StoreId::new(STORE).expect("valid"), aisles: vec![protocol::AisleLayout { aisle: 1, bays }] };
    match coordinator.call(Request::PutLayout(layout)).await {
        Ok(Reply::LayoutStored(_)) => {}
        other => return Err(format!("the journeys' store layout was not stored: {other:?}")),
    }
    let robot = SimulatedRobot::new(Duration::ZERO, SimWorld::new(), 1);
    let mut agent_config =
        AgentConfig::new(protocol::RobotId::new(ROBOT).expect("valid"), protocol::StoreId::new(STORE).expect("valid"), coordinator.endpoints.clone());
    agent_config.state_period = Duration::from_millis(100);
    let (stop, mut stopped) = tokio::sync::watch::channel(false);
    let agent = tokio::spawn(robot_agent::run(agent_config, robot, async move {
        let _ = stopped.wait_for(|s| *s).await;
    }));
    let mut api = Api { app: coordinator.app(), token, requests: 0 };
    wait_for_robot(&mut api).await?;
    let mut reports = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        api.requests = 0;
        let outcome = journey(&mut api, case, i).await.unwrap_or_else(|o| o);
        tracing::info!(case = case.name(), ?outcome, "journey");
        reports.push(CaseReport { case: case.name(), outcome, teach_requests: api.requests });
    }
    let _ = stop.send(true);
    let _ = agent.await;
    shutdown(coordinator).await;
    Ok(summarize(reports))
}

async fn shutdown(coordinator: CoordinatorHandle) {
    if let Err(e) = coordinator.shutdown().await {
        tracing::warn!(error = %e, "the journeys' coordinator did not stop cleanly");
    }
}

async fn wait_for_robot(api: &mut Api) -> Result<(), String> {
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(30) {
        if let Ok((StatusCode::OK, body)) = api.send(Method::GET, &format!("/api/robots/{ROBOT}"), None).await {
            if body["status"] != "Offline" {
                return Ok(());
            }
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    Err("the journeys' robot did not come online".into())
}

/// One case: teach as the page does, then run what was stored.
async fn journey(api: &mut Api, case: &Case, index: usize) -> Result<Outcome, Outcome> {
    let started = api.ok(Method::POST, "/api/teach", Some(serde_json::json!({ "robot": ROBOT, "product": case.product, "shelf": case.shelf }))).await?;
    let session = started["session"].as_u64().unwrap_or_default();
    let step = |name: &str| format!("/api/teach/{session}/{name}");
    // One item dragged to the front-left slot of the intended goal.
    let goal = case.goal();
    let slots = goal.slots(&case.product, &case.shelf).map_err(|e| Outcome::TeachError { status: 0, message: e.to_string() })?;
    let corner = slots.iter().filter(|s| s.stack == 0).min_by(|a, b| (a.y, a.x).partial_cmp(&(b.y, b.x)).unwrap_or(std::cmp::Ordering::Equal));
    let corner = corner.ok_or_else(|| Outcome::TeachError { status: 0, message: "the goal has no slot".into() })?;
    api.ok(Method::POST, &step("demonstrate"), Some(serde_json::json!({ "x": corner.x, "y": corner.y, "theta": 0.0, "stack": 0 }))).await?;
    let rows = if case.fill_depth { serde_json::json!({ "Rows": "Fill" }) } else { serde_json::json!({ "Rows": "One" }) };
    for (parameter, value) in
        [("Rows", rows), ("Columns", serde_json::json!({ "Count": case.columns })), ("Stacks", serde_json::json!({ "Count": case.stacks }))]
    {
        api.ok(Method::POST, &step("specify"), Some(serde_json::json!({ "parameter": parameter, "value": value }))).await?;
    }
    api.ok(Method::POST, &step("select"), Some(serde_json::json!({ "index": 0 }))).await?;
    let program = format!("journey-{index}");
    let (status, body) = api.send(Method::POST, &step("confirm"), Some(serde_json::json!({ "program": program }))).await.map_err(teach_error)?;
    match status {
        StatusCode::OK => Ok(run_fill(api, case, &program, index).await.0),
        StatusCode::UNPROCESSABLE_ENTITY => {
            let reach = &body["reach"];
            let unreached: Vec<String> = reach["unreached"]
                .as_array()
                .map(|list| list.iter().map(|u| format!("r{}c{}s{}", u["row"], u["column"], u["stack"])).collect())
                .unwrap_or_default();
            let slots = reach["slots"].as_u64().unwrap_or_default() as u16;
            let partial = format!("{program}-partial");
            api.ok(Method::POST, &step("confirm"), Some(serde_json::json!({ "program": partial, "accept_partial": true }))).await?;
            let (mut partial_run, job) = run_fill(api, case, &partial, index).await;
            if let Outcome::Completed { .. } = partial_run {
                partial_run = check_skipped(api, &partial_run, &unreached, &job).await;
            }
            Ok(Outcome::Refused { slots, unreached, partial_run: Box::new(partial_run) })
        }
        status => Err(Outcome::TeachError { status: status.as_u16(), message: body["error"].as_str().unwrap_or("").to_string() }),
    }
}

fn teach_error(e: String) -> Outcome {
    Outcome::TeachError { status: 0, message: e }
}

/// `job`'s fill skipped exactly `unreached`: otherwise the run is
/// reported failed with the difference.
async fn check_skipped(api: &mut Api, run: &Outcome, unreached: &[String], job: &str) -> Outcome {
    let Ok((_, body)) = api.send(Method::GET, &format!("/api/jobs/{job}"), None).await else { return run.clone() };
    let record: Option<JobRecord> = serde_json::from_value(body).ok();
    let skipped: Vec<String> =
        record.map(|r| r.outcome.skipped.iter().map(|s| format!("r{}c{}s{}", s.slot.row, s.slot.column, s.slot.stack)).collect()).unwrap_or_default();
    let mut a = skipped.clone();
    let mut b = unreached.to_vec();
    a.sort();
    b.sort();
    if a == b {
        return run.clone();
    }
    let (placed, total) = match run {
        Outcome::Completed { placed, total, .. } => (*placed, *total),
        _ => (0, 0),
    };
    Outcome::Failed { placed, total, reason: format!("skipped {skipped:?}, the check named {unreached:?}") }
}

/// Schedules a fill of `program` at a shelf of the case's geometry (as
/// the page's "schedule" does) and waits for it to end; the outcome and
/// the job's id.
async fn run_fill(api: &mut Api, case: &Case, program: &str, index: usize) -> (Outcome, String) {
    let bay = u16::try_from(index + 1).unwrap_or(u16::MAX);
    let spec = serde_json::json!({
        "store": STORE,
        "shelf": { "aisle": 1, "bay": bay, "board": 1, "geometry": case.shelf },
        "program": program,
        "quantity": "Fill",
        "priority": 1,
    });
    let body = match api.ok(Method::POST, "/api/jobs", Some(spec)).await {
        Ok(body) => body,
        Err(outcome) => return (outcome, String::new()),
    };
    let job = body["job"].as_str().unwrap_or_default().to_string();
    let started = Instant::now();
    loop {
        if let Ok((StatusCode::OK, body)) = api.send(Method::GET, &format!("/api/jobs/{job}"), None).await {
            if let Ok(record) = serde_json::from_value::<JobRecord>(body) {
                if record.state.is_terminal() {
                    let (placed, total) = (record.progress.placed, record.progress.total);
                    let outcome = match record.state {
                        JobState::Completed { .. } => {
                            Outcome::Completed { placed, total, verified: record.outcome.verified, seconds: started.elapsed().as_secs_f64() }
                        }
                        other => Outcome::Failed { placed, total, reason: other.to_string() },
                    };
                    return (outcome, job);
                }
            }
        }
        if started.elapsed() > JOB_TIMEOUT {
            let reason = format!("job {job} did not end within {JOB_TIMEOUT:?}");
            return (Outcome::Failed { placed: 0, total: 0, reason }, job);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

fn summarize(cases: Vec<CaseReport>) -> Report {
    let count = |f: &dyn Fn(&Outcome) -> bool| cases.iter().filter(|c| f(&c.outcome)).count();
    let full = |o: &Outcome| matches!(o, Outcome::Completed { placed, total, .. } if placed == total);
    let nothing = |o: &Outcome| matches!(o, Outcome::Failed { placed: 0, .. });
    Report {
        completed: count(&full),
        refused: count(&|o| matches!(o, Outcome::Refused { .. })),
        failed: count(&|o| !full(o) && !matches!(o, Outcome::Refused { .. })),
        partial_runs_consistent: count(&|o| matches!(o, Outcome::Refused { partial_run, .. } if matches!(**partial_run, Outcome::Completed { .. }))),
        failed_with_nothing_placed: count(&|o| nothing(o) || matches!(o, Outcome::Refused { partial_run, .. } if nothing(partial_run))),
        cases,
    }
}
