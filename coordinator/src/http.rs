//! The HTTP API, its OpenAPI document, the live event stream and the
//! dashboard, served by the coordinator itself.
//!
//! [`app`] builds the router from an [`AppState`], so the API is tested
//! without a socket. Every fleet handler turns the HTTP request into the
//! same [`Request`] the Zenoh API takes and sends it to the coordinator's
//! event loop, so both APIs share one code path (validation, store writes,
//! dispatch). Teaching handlers forward steps to the robot hosting the
//! session ([`crate::teach`]). Errors are JSON `{"error": "..."}` with 400
//! (bad input), 404 (unknown id), 409 (conflict), 503 (robot unreachable)
//! or 500. Routes are registered through `utoipa-axum`, so the document at
//! `/api/openapi.json` is generated from the handlers themselves.

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use futures::Stream;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, FleetPrior, ProgramSummary, Reply};
use protocol::messages::coordinator_to_robot::TeachRequest;
use protocol::messages::robot_to_coordinator::{TeachErrorKind, TeachReply};
use protocol::teach::{Parameter, Placement, TeachStep, TeachView, Value};
use protocol::{
    now_ms, Arrangement, JobId, JobRecord, Product, ProgramId, ProgramRef, Provenance, RobotId, RobotState, RobotStatus, ShelfGeometry, ShelfProgram, Slot,
    StoreId, Validate,
};
use serde::{Deserialize, Serialize};
use tokio::sync::{broadcast, mpsc, oneshot, watch};
use utoipa::{IntoParams, OpenApi, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use crate::bundle::ProgramBundle;
use crate::fleet::FleetChanges;
use crate::teach::{LinkError, TeachMeta, Teaching};

/// A request for the event loop and where to send its reply.
pub type ApiCall = (Request, oneshot::Sender<Reply>);

/// How often the event stream flushes what changed: every page updates
/// within a second, and 1,000 robots at 10 Hz become 4 messages a second.
pub const EVENT_FLUSH: Duration = Duration::from_millis(250);
/// Changes buffered per event-stream client before it must resynchronize.
pub const EVENT_BUFFER: usize = 8192;

/// What the handlers share: the channel into the coordinator's loop, the
/// change feed, the teaching link and the shutdown signal.
#[derive(Clone)]
pub struct AppState {
    calls: mpsc::Sender<ApiCall>,
    changes: broadcast::Sender<Arc<FleetChanges>>,
    stopping: watch::Receiver<bool>,
    teaching: Arc<Teaching>,
}

impl AppState {
    /// An app on the loop behind `calls`, with no change feed and no link to
    /// robots (teaching answers 503).
    pub fn new(calls: mpsc::Sender<ApiCall>) -> Self {
        let (changes, _) = broadcast::channel(1);
        let (_, stopping) = watch::channel(false);
        AppState { calls, changes, stopping, teaching: Arc::new(Teaching::new(None, Duration::from_secs(1))) }
    }

    /// The full app of a running coordinator.
    pub fn connected(calls: mpsc::Sender<ApiCall>, changes: broadcast::Sender<Arc<FleetChanges>>, stopping: watch::Receiver<bool>, teaching: Arc<Teaching>) -> Self {
        AppState { calls, changes, stopping, teaching }
    }

    async fn call(&self, request: Request) -> Result<Reply, ApiError> {
        let (tx, rx) = oneshot::channel();
        self.calls.send((request, tx)).await.map_err(|_| ApiError::unavailable("the coordinator is shutting down"))?;
        match rx.await.map_err(|_| ApiError::unavailable("the coordinator is shutting down"))? {
            Reply::Error { kind, message } => Err(ApiError::from_kind(kind, message)),
            reply => Ok(reply),
        }
    }

    async fn robots(&self) -> Result<Vec<RobotState>, ApiError> {
        match self.call(Request::ListRobots).await? {
            Reply::Robots(robots) => Ok(robots),
            other => Err(unexpected(other)),
        }
    }
}

/// The body of every error response.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    pub error: String,
}

/// A JSON error with its status.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    message: String,
}

impl ApiError {
    fn bad_request(message: impl Into<String>) -> Self {
        ApiError { status: StatusCode::BAD_REQUEST, message: message.into() }
    }

    fn not_found(message: impl Into<String>) -> Self {
        ApiError { status: StatusCode::NOT_FOUND, message: message.into() }
    }

    fn conflict(message: impl Into<String>) -> Self {
        ApiError { status: StatusCode::CONFLICT, message: message.into() }
    }

    fn unavailable(message: impl Into<String>) -> Self {
        ApiError { status: StatusCode::SERVICE_UNAVAILABLE, message: message.into() }
    }

    fn from_kind(kind: ErrorKind, message: String) -> Self {
        let status = match kind {
            ErrorKind::BadRequest => StatusCode::BAD_REQUEST,
            ErrorKind::NotFound => StatusCode::NOT_FOUND,
            ErrorKind::Conflict => StatusCode::CONFLICT,
            ErrorKind::Internal => StatusCode::INTERNAL_SERVER_ERROR,
        };
        ApiError { status, message }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, Json(ErrorBody { error: self.message })).into_response()
    }
}

impl From<JsonRejection> for ApiError {
    fn from(rejection: JsonRejection) -> Self {
        ApiError::bad_request(format!("invalid JSON body: {}", rejection.body_text()))
    }
}

impl From<QueryRejection> for ApiError {
    fn from(rejection: QueryRejection) -> Self {
        ApiError::bad_request(rejection.body_text())
    }
}

impl From<LinkError> for ApiError {
    fn from(e: LinkError) -> Self {
        match e {
            LinkError::BadAnswer(_) => ApiError { status: StatusCode::BAD_GATEWAY, message: e.to_string() },
            _ => ApiError::unavailable(e.to_string()),
        }
    }
}

type ApiResult = Result<Response, ApiError>;

fn json<T: Serialize>(value: T) -> ApiResult {
    Ok(Json(value).into_response())
}

fn unexpected(reply: Reply) -> ApiError {
    ApiError { status: StatusCode::INTERNAL_SERVER_ERROR, message: format!("unexpected reply {reply:?}") }
}

fn robot_id(id: String) -> Result<RobotId, ApiError> {
    RobotId::new(id).map_err(|e| ApiError::bad_request(e.to_string()))
}

fn job_id(id: String) -> Result<JobId, ApiError> {
    JobId::new(id).map_err(|e| ApiError::bad_request(e.to_string()))
}

fn program_id(id: String) -> Result<ProgramId, ApiError> {
    ProgramId::new(id).map_err(|e| ApiError::bad_request(e.to_string()))
}

#[derive(OpenApi)]
#[openapi(
    info(title = "shelf-fleet coordinator", description = "Robots, restocking jobs, shelf programs, the fleet prior, teaching sessions and the live event stream."),
    tags(
        (name = "robots", description = "The fleet's robots and their state"),
        (name = "jobs", description = "Restocking jobs: the queue, submission, cancellation"),
        (name = "programs", description = "The shelf-program library, versions and bundles"),
        (name = "teach", description = "Teaching sessions hosted by robots (Fig. 7 of the paper)"),
        (name = "fleet", description = "Priors, products, layouts and the event stream"),
    )
)]
struct ApiDoc;

fn api_router() -> OpenApiRouter<AppState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .routes(routes!(list_robots))
        .routes(routes!(one_robot))
        .routes(routes!(pause_robot))
        .routes(routes!(resume_robot))
        .routes(routes!(list_jobs, submit_job))
        .routes(routes!(one_job))
        .routes(routes!(cancel_job))
        .routes(routes!(list_programs))
        .routes(routes!(export_programs))
        .routes(routes!(import_programs))
        .routes(routes!(one_program))
        .routes(routes!(program_versions))
        .routes(routes!(priors))
        .routes(routes!(products))
        .routes(routes!(layout))
        .routes(routes!(events))
        .routes(routes!(start_teaching))
        .routes(routes!(teaching_view, close_teaching))
        .routes(routes!(demonstrate))
        .routes(routes!(undo))
        .routes(routes!(specify))
        .routes(routes!(unspecify))
        .routes(routes!(select))
        .routes(routes!(confirm))
}

/// The OpenAPI document of the HTTP API, built from the route handlers.
pub fn openapi() -> utoipa::openapi::OpenApi {
    api_router().split_for_parts().1
}

/// The router: JSON API under `/api`, the dashboard at `/`.
pub fn app(state: AppState) -> Router {
    let (router, api) = api_router().split_for_parts();
    let api = Arc::new(api);
    router
        .route("/api/openapi.json", get(move || async move { Json(api.as_ref().clone()) }))
        .route("/", get(|| async { Html(include_str!("../web/index.html")) }))
        .route("/app.js", get(|| async { ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], include_str!("../web/app.js")) }))
        .route("/app.css", get(|| async { ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], include_str!("../web/app.css")) }))
        .fallback(|| async { ApiError::not_found("no such route") })
        .with_state(state)
}

// ---------------------------------------------------------------- robots

/// Every robot the coordinator knows, online or not.
#[utoipa::path(get, path = "/api/robots", tag = "robots", responses((status = 200, body = Vec<RobotState>)))]
async fn list_robots(State(s): State<AppState>) -> ApiResult {
    json(s.robots().await?)
}

/// One robot.
#[utoipa::path(get, path = "/api/robots/{id}", tag = "robots", params(("id" = String, Path, description = "Robot id")),
    responses((status = 200, body = RobotState), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn one_robot(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    let id = robot_id(id)?;
    match s.robots().await?.into_iter().find(|r| r.robot == id) {
        Some(robot) => json(robot),
        None => Err(ApiError::not_found(format!("no robot {id}"))),
    }
}

#[derive(Serialize, ToSchema)]
struct PausedBody {
    paused: bool,
}

/// Finish the current item, then take no new work.
#[utoipa::path(post, path = "/api/robots/{id}/pause", tag = "robots", params(("id" = String, Path, description = "Robot id")),
    responses((status = 200, body = PausedBody), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn pause_robot(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    s.call(Request::PauseRobot(robot_id(id)?)).await?;
    json(PausedBody { paused: true })
}

/// Take work again.
#[utoipa::path(post, path = "/api/robots/{id}/resume", tag = "robots", params(("id" = String, Path, description = "Robot id")),
    responses((status = 200, body = PausedBody), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn resume_robot(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    s.call(Request::ResumeRobot(robot_id(id)?)).await?;
    json(PausedBody { paused: false })
}

// ------------------------------------------------------------------ jobs

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct JobFilter {
    /// queued, assigned, running, completed, failed or cancelled.
    state: Option<String>,
    store: Option<String>,
    /// Jobs restocking this shelf location (with `store`, `bay`, `board`).
    aisle: Option<u16>,
    bay: Option<u16>,
    board: Option<u8>,
    #[serde(default)]
    offset: usize,
    /// 1 to 500, default 100.
    limit: Option<usize>,
}

const JOB_STATES: [&str; 6] = ["queued", "assigned", "running", "completed", "failed", "cancelled"];

#[derive(Serialize, ToSchema)]
struct JobPage {
    /// Jobs matching the filter.
    total: usize,
    offset: usize,
    jobs: Vec<JobRecord>,
}

/// Jobs, newest first, filtered and paged.
#[utoipa::path(get, path = "/api/jobs", tag = "jobs", params(JobFilter), responses((status = 200, body = JobPage), (status = 400, body = ErrorBody)))]
async fn list_jobs(State(s): State<AppState>, filter: Result<Query<JobFilter>, QueryRejection>) -> ApiResult {
    let Query(filter) = filter?;
    let limit = filter.limit.unwrap_or(100);
    if limit == 0 || limit > 500 {
        return Err(ApiError::bad_request("limit must be between 1 and 500"));
    }
    if let Some(state) = filter.state.as_deref().filter(|st| !JOB_STATES.contains(st)) {
        return Err(ApiError::bad_request(format!("unknown state {state:?}; one of {}", JOB_STATES.join(", "))));
    }
    let mut all = Vec::new();
    loop {
        match s.call(Request::ListJobs { offset: all.len() as u32, limit: 500 }).await? {
            Reply::Jobs { total, jobs } => {
                let done = jobs.is_empty() || all.len() + jobs.len() >= total as usize;
                all.extend(jobs);
                if done {
                    break;
                }
            }
            other => return Err(unexpected(other)),
        }
    }
    let matching: Vec<_> = all
        .into_iter()
        .filter(|r| filter.state.as_deref().is_none_or(|x| r.state.name() == x))
        .filter(|r| filter.store.as_deref().is_none_or(|x| r.job.store.as_str() == x))
        .filter(|r| filter.aisle.is_none_or(|a| r.job.shelf.aisle == a))
        .filter(|r| filter.bay.is_none_or(|b| r.job.shelf.bay == b))
        .filter(|r| filter.board.is_none_or(|b| r.job.shelf.board == b))
        .collect();
    let total = matching.len();
    let jobs: Vec<_> = matching.into_iter().skip(filter.offset).take(limit).collect();
    json(JobPage { total, offset: filter.offset, jobs })
}

#[derive(Serialize, ToSchema)]
struct JobAccepted {
    job: JobId,
}

/// Queue a restocking job.
#[utoipa::path(post, path = "/api/jobs", tag = "jobs", request_body = protocol::JobSpec,
    responses((status = 201, body = JobAccepted), (status = 400, body = ErrorBody), (status = 404, description = "No such program", body = ErrorBody)))]
async fn submit_job(State(s): State<AppState>, body: Result<Json<protocol::JobSpec>, JsonRejection>) -> ApiResult {
    let Json(spec) = body?;
    spec.validate().map_err(|e| ApiError::bad_request(e.to_string()))?;
    match s.call(Request::SubmitJob(spec)).await? {
        Reply::JobAccepted(job) => Ok((StatusCode::CREATED, Json(JobAccepted { job })).into_response()),
        other => Err(unexpected(other)),
    }
}

/// One job with its state history.
#[utoipa::path(get, path = "/api/jobs/{id}", tag = "jobs", params(("id" = String, Path, description = "Job id")),
    responses((status = 200, body = JobRecord), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn one_job(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    match s.call(Request::GetJob(job_id(id)?)).await? {
        Reply::Job(record) => json(record),
        other => Err(unexpected(other)),
    }
}

#[derive(Serialize, ToSchema)]
struct CancelledBody {
    cancelled: bool,
}

/// Cancel a job; a running one stops after its current item.
#[utoipa::path(post, path = "/api/jobs/{id}/cancel", tag = "jobs", params(("id" = String, Path, description = "Job id")),
    responses((status = 200, body = CancelledBody), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody), (status = 409, description = "Already ended", body = ErrorBody)))]
async fn cancel_job(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    s.call(Request::CancelJob(job_id(id)?)).await?;
    json(CancelledBody { cancelled: true })
}

// -------------------------------------------------------------- programs

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct ProgramFilter {
    /// Substring of the product name, any case.
    product: Option<String>,
    store: Option<String>,
    aisle: Option<u16>,
    bay: Option<u16>,
    board: Option<u8>,
}

/// All programs, or those for a product (substring) or of one shelf
/// location (`store`, `aisle`, `bay`, `board` together).
#[utoipa::path(get, path = "/api/programs", tag = "programs", params(ProgramFilter), responses((status = 200, body = Vec<ProgramSummary>), (status = 400, body = ErrorBody)))]
async fn list_programs(State(s): State<AppState>, filter: Result<Query<ProgramFilter>, QueryRejection>) -> ApiResult {
    let Query(f) = filter?;
    let request = match (f.store, f.aisle, f.bay, f.board) {
        (None, None, None, None) => Request::ListPrograms,
        (Some(store), Some(aisle), Some(bay), Some(board)) => {
            Request::ProgramsAtShelf { store: StoreId::new(store).map_err(|e| ApiError::bad_request(e.to_string()))?, aisle, bay, board }
        }
        _ => return Err(ApiError::bad_request("a shelf is store, aisle, bay and board together")),
    };
    let wanted = f.product.map(|p| p.to_lowercase());
    match s.call(request).await? {
        Reply::Programs(list) => json(list.into_iter().filter(|p| wanted.as_ref().is_none_or(|w| p.product.to_lowercase().contains(w))).collect::<Vec<_>>()),
        other => Err(unexpected(other)),
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct VersionQuery {
    /// A version number; the newest without it.
    version: Option<u32>,
}

/// One program version (the newest by default).
#[utoipa::path(get, path = "/api/programs/{id}", tag = "programs", params(("id" = String, Path, description = "Program id"), VersionQuery),
    responses((status = 200, body = ShelfProgram), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn one_program(State(s): State<AppState>, Path(id): Path<String>, q: Result<Query<VersionQuery>, QueryRejection>) -> ApiResult {
    let Query(q) = q?;
    let request = Request::GetProgram { id: program_id(id)?, version: q.version };
    request.validate().map_err(|e| ApiError::bad_request(e.to_string()))?;
    match s.call(request).await? {
        Reply::Program(p) => json(p),
        other => Err(unexpected(other)),
    }
}

/// Every version of one program, oldest first.
#[utoipa::path(get, path = "/api/programs/{id}/versions", tag = "programs", params(("id" = String, Path, description = "Program id")),
    responses((status = 200, body = Vec<ShelfProgram>), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn program_versions(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    match s.call(Request::ListProgramVersions(program_id(id)?)).await? {
        Reply::ProgramVersions(list) => json(list),
        other => Err(unexpected(other)),
    }
}

/// Every version of every program, as a bundle file (`shelf-fleet-bundle/1`).
#[utoipa::path(get, path = "/api/programs/export", tag = "programs", responses((status = 200, description = "A program bundle", content_type = "application/json")))]
async fn export_programs(State(s): State<AppState>) -> ApiResult {
    let ids = match s.call(Request::ListPrograms).await? {
        Reply::Programs(list) => list.into_iter().map(|p| p.id).collect::<Vec<_>>(),
        other => return Err(unexpected(other)),
    };
    let mut programs = Vec::new();
    for id in ids {
        match s.call(Request::ListProgramVersions(id)).await? {
            Reply::ProgramVersions(list) => programs.extend(list),
            other => return Err(unexpected(other)),
        }
    }
    let body = ProgramBundle::new(programs).to_json();
    Ok(([(header::CONTENT_TYPE, "application/json"), (header::CONTENT_DISPOSITION, "attachment; filename=\"shelf-programs.json\"")], body).into_response())
}

#[derive(Serialize, ToSchema)]
struct Imported {
    stored: u32,
    unchanged: u32,
}

/// Store a bundle exported elsewhere: all or nothing.
#[utoipa::path(post, path = "/api/programs/import", tag = "programs", request_body(content = String, description = "A program bundle", content_type = "application/json"),
    responses((status = 200, body = Imported), (status = 400, body = ErrorBody), (status = 409, body = ErrorBody)))]
async fn import_programs(State(s): State<AppState>, body: String) -> ApiResult {
    let bundle = ProgramBundle::from_json(&body).map_err(|e| ApiError::bad_request(e.to_string()))?;
    match s.call(Request::ImportPrograms(bundle.programs)).await? {
        Reply::Imported { stored, unchanged } => json(Imported { stored, unchanged }),
        other => Err(unexpected(other)),
    }
}

// ----------------------------------------------------------------- fleet

/// The fleet's prior over arrangements, learned from confirmed programs.
#[utoipa::path(get, path = "/api/priors", tag = "fleet", responses((status = 200, body = FleetPrior)))]
async fn priors(State(s): State<AppState>) -> ApiResult {
    match s.call(Request::GetPrior).await? {
        Reply::Prior(p) => json(p),
        other => Err(unexpected(other)),
    }
}

/// Products to teach: the Table II catalogue and every product of a program.
#[utoipa::path(get, path = "/api/products", tag = "fleet", responses((status = 200, body = Vec<Product>)))]
async fn products(State(s): State<AppState>) -> ApiResult {
    let mut by_name: BTreeMap<String, Product> = protocol::product::table_ii_products().into_iter().map(|p| (p.name.clone(), p)).collect();
    let ids = match s.call(Request::ListPrograms).await? {
        Reply::Programs(list) => list.into_iter().map(|p| p.id).collect::<Vec<_>>(),
        other => return Err(unexpected(other)),
    };
    for id in ids {
        if let Reply::Program(p) = s.call(Request::GetProgram { id, version: None }).await? {
            by_name.insert(p.product.name.clone(), p.product);
        }
    }
    json(by_name.into_values().collect::<Vec<_>>())
}

#[derive(Debug, Deserialize, ToSchema)]
struct LayoutRequest {
    goal: Arrangement,
    product: Product,
    shelf: ShelfGeometry,
}

/// An arrangement laid out on a shelf, for pictures.
#[derive(Debug, Serialize, ToSchema)]
struct Picture {
    arrangement: Arrangement,
    /// The arrangement in words.
    label: String,
    /// Goal slots, back row first, bottom stack first (the filling order).
    slots: Vec<Slot>,
    /// Why the arrangement does not fit the shelf, if it does not.
    error: Option<String>,
}

fn picture(goal: Arrangement, product: &Product, shelf: &ShelfGeometry) -> Picture {
    let (slots, error) = match goal.slots(product, shelf) {
        Ok(slots) => (slots, None),
        Err(e) => (Vec::new(), Some(e.to_string())),
    };
    Picture { arrangement: goal, label: goal.to_string(), slots, error }
}

/// The goal slots of an arrangement of a product on a shelf.
#[utoipa::path(post, path = "/api/layout", tag = "fleet", request_body = LayoutRequest, responses((status = 200, body = Picture), (status = 400, body = ErrorBody)))]
async fn layout(body: Result<Json<LayoutRequest>, JsonRejection>) -> ApiResult {
    let Json(r) = body?;
    r.goal.validate().and_then(|_| r.product.validate()).and_then(|_| r.shelf.validate()).map_err(|e| ApiError::bad_request(e.to_string()))?;
    json(picture(r.goal, &r.product, &r.shelf))
}

/// One flush of the event stream: what changed since the last one.
#[derive(Debug, Default, Serialize, ToSchema)]
struct FleetUpdate {
    robots: Vec<RobotState>,
    jobs: Vec<JobRecord>,
    /// The program library (and so the prior) changed.
    programs: bool,
    /// Changes were dropped (a slow client): reload everything.
    resync: bool,
}

/// Server-sent events: one `fleet` event (a [`FleetUpdate`]) at most every
/// 250 ms while anything changes, each robot and job at its newest state.
#[utoipa::path(get, path = "/api/events", tag = "fleet", responses((status = 200, description = "text/event-stream of `fleet` events", body = FleetUpdate, content_type = "text/event-stream")))]
async fn events(State(s): State<AppState>) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let rx = s.changes.subscribe();
    let mut tick = tokio::time::interval(EVENT_FLUSH);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let stream = futures::stream::unfold((rx, s.stopping.clone(), tick), |(mut rx, mut stopping, mut tick)| async move {
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                _ = stopping.wait_for(|s| *s) => return None,
            }
            let mut robots = BTreeMap::new();
            let mut jobs = BTreeMap::new();
            let mut update = FleetUpdate::default();
            loop {
                match rx.try_recv() {
                    Ok(changes) => {
                        robots.extend(changes.robots.iter().map(|r| (r.robot.clone(), r.clone())));
                        jobs.extend(changes.jobs.iter().map(|j| (j.job.id.clone(), j.clone())));
                        update.programs |= changes.programs;
                    }
                    Err(broadcast::error::TryRecvError::Empty) => break,
                    Err(broadcast::error::TryRecvError::Lagged(_)) => update.resync = true,
                    Err(broadcast::error::TryRecvError::Closed) => return None,
                }
            }
            update.robots = robots.into_values().collect();
            update.jobs = jobs.into_values().collect();
            if update.robots.is_empty() && update.jobs.is_empty() && !update.programs && !update.resync {
                continue;
            }
            let event = Event::default().event("fleet").json_data(&update).unwrap_or_else(|_| Event::default().event("resync"));
            return Some((Ok(event), (rx, stopping, tick)));
        }
    });
    Sse::new(stream).keep_alive(KeepAlive::default())
}

// ---------------------------------------------------------------- teach

#[derive(Debug, Deserialize, ToSchema)]
struct StartTeaching {
    /// The robot that hosts the session (it must be online).
    robot: RobotId,
    product: Product,
    /// The shelf's free space; a standard board section without it.
    shelf: Option<ShelfGeometry>,
}

/// A teaching session after a step.
#[derive(Debug, Serialize, ToSchema)]
struct TeachAnswer {
    session: u64,
    robot: RobotId,
    store: StoreId,
    product: Product,
    shelf: ShelfGeometry,
    view: TeachView,
    /// The four suggestions laid out on the shelf, best first.
    pictures: Vec<Picture>,
    /// The program version stored on confirmation.
    program: Option<ProgramRef>,
}

fn answer(session: u64, meta: &TeachMeta, view: TeachView, program: Option<ProgramRef>) -> TeachAnswer {
    let pictures = view.suggestions.iter().map(|s| picture(s.arrangement, &meta.product, &meta.shelf)).collect();
    TeachAnswer { session, robot: meta.robot.clone(), store: meta.store.clone(), product: meta.product.clone(), shelf: meta.shelf, view, pictures, program }
}

fn teach_error(kind: TeachErrorKind, message: String) -> ApiError {
    match kind {
        TeachErrorKind::Refused => ApiError::bad_request(message),
        TeachErrorKind::NoSession => ApiError::not_found(message),
        TeachErrorKind::Busy => ApiError::conflict(message),
    }
}

/// Sends one request for `session` to its robot and returns the new view.
async fn teach_call(s: &AppState, session: u64, request: TeachRequest) -> Result<(TeachMeta, TeachView), ApiError> {
    let meta = s.teaching.get(session).ok_or_else(|| ApiError::not_found(format!("no teaching session {session}")))?;
    match s.teaching.send(&meta, &request).await? {
        TeachReply::View(view) => Ok((meta, view)),
        TeachReply::Error { kind: TeachErrorKind::NoSession, message } => {
            s.teaching.forget(session);
            Err(ApiError::not_found(message))
        }
        TeachReply::Error { kind, message } => Err(teach_error(kind, message)),
        TeachReply::Closed => Err(ApiError::not_found(format!("teaching session {session} is closed"))),
    }
}

async fn teach_step(s: &AppState, session: u64, step: TeachStep) -> ApiResult {
    step.validate().map_err(|e| ApiError::bad_request(e.to_string()))?;
    let (meta, view) = teach_call(s, session, TeachRequest::Step { session, step }).await?;
    json(answer(session, &meta, view, None))
}

/// Open a teaching session on a robot.
#[utoipa::path(post, path = "/api/teach", tag = "teach", request_body = StartTeaching,
    responses((status = 201, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, description = "No such robot", body = ErrorBody),
        (status = 409, description = "Robot offline or busy", body = ErrorBody), (status = 503, description = "Robot unreachable", body = ErrorBody)))]
async fn start_teaching(State(s): State<AppState>, body: Result<Json<StartTeaching>, JsonRejection>) -> ApiResult {
    let Json(start) = body?;
    let shelf = start.shelf.unwrap_or_default();
    start.robot.validate().and_then(|_| start.product.validate()).and_then(|_| shelf.validate()).map_err(|e| ApiError::bad_request(e.to_string()))?;
    let robot = s.robots().await?.into_iter().find(|r| r.robot == start.robot).ok_or_else(|| ApiError::not_found(format!("no robot {}", start.robot)))?;
    if robot.status == RobotStatus::Offline {
        return Err(ApiError::conflict(format!("robot {} is offline", robot.robot)));
    }
    let meta = TeachMeta { robot: robot.robot, store: robot.store, product: start.product.clone(), shelf, started_ms: now_ms() };
    let session = s.teaching.open(meta.clone());
    let reply = s.teaching.send(&meta, &TeachRequest::Start { session, product: start.product, shelf }).await;
    match reply {
        Ok(TeachReply::View(view)) => Ok((StatusCode::CREATED, Json(answer(session, &meta, view, None))).into_response()),
        Ok(TeachReply::Error { kind, message }) => {
            s.teaching.forget(session);
            Err(teach_error(kind, message))
        }
        Ok(TeachReply::Closed) => {
            s.teaching.forget(session);
            Err(unexpected(Reply::Done))
        }
        Err(e) => {
            s.teaching.forget(session);
            Err(e.into())
        }
    }
}

/// The session as it stands.
#[utoipa::path(get, path = "/api/teach/{session}", tag = "teach", params(("session" = u64, Path, description = "Session id")),
    responses((status = 200, body = TeachAnswer), (status = 404, body = ErrorBody), (status = 503, body = ErrorBody)))]
async fn teaching_view(State(s): State<AppState>, Path(session): Path<u64>) -> ApiResult {
    let (meta, view) = teach_call(&s, session, TeachRequest::View { session }).await?;
    json(answer(session, &meta, view, None))
}

/// Close a session without confirming.
#[utoipa::path(delete, path = "/api/teach/{session}", tag = "teach", params(("session" = u64, Path, description = "Session id")),
    responses((status = 204), (status = 404, body = ErrorBody)))]
async fn close_teaching(State(s): State<AppState>, Path(session): Path<u64>) -> ApiResult {
    let meta = s.teaching.get(session).ok_or_else(|| ApiError::not_found(format!("no teaching session {session}")))?;
    s.teaching.forget(session);
    // The robot forgets idle sessions anyway; an unreachable one is fine.
    if let Err(e) = s.teaching.send(&meta, &TeachRequest::Close { session }).await {
        tracing::info!(session, error = %e, "teaching session closed here only");
    }
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// Place one object (a demonstration), in the shelf frame.
#[utoipa::path(post, path = "/api/teach/{session}/demonstrate", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Placement,
    responses((status = 200, body = TeachAnswer), (status = 400, description = "Invalid or contradicting placement", body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn demonstrate(State(s): State<AppState>, Path(session): Path<u64>, body: Result<Json<Placement>, JsonRejection>) -> ApiResult {
    let Json(placement) = body?;
    teach_step(&s, session, TeachStep::Demonstrate(placement)).await
}

/// Take back the last demonstration.
#[utoipa::path(post, path = "/api/teach/{session}/undo", tag = "teach", params(("session" = u64, Path, description = "Session id")),
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn undo(State(s): State<AppState>, Path(session): Path<u64>) -> ApiResult {
    teach_step(&s, session, TeachStep::Undo).await
}

#[derive(Debug, Deserialize, ToSchema)]
struct Specification {
    parameter: Parameter,
    value: Value,
}

/// Specify a parameter directly (a hard constraint).
#[utoipa::path(post, path = "/api/teach/{session}/specify", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Specification,
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn specify(State(s): State<AppState>, Path(session): Path<u64>, body: Result<Json<Specification>, JsonRejection>) -> ApiResult {
    let Json(spec) = body?;
    teach_step(&s, session, TeachStep::Specify { parameter: spec.parameter, value: spec.value }).await
}

#[derive(Debug, Deserialize, ToSchema)]
struct Unspecification {
    parameter: Parameter,
}

/// Clear a specified parameter.
#[utoipa::path(post, path = "/api/teach/{session}/unspecify", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Unspecification,
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn unspecify(State(s): State<AppState>, Path(session): Path<u64>, body: Result<Json<Unspecification>, JsonRejection>) -> ApiResult {
    let Json(u) = body?;
    teach_step(&s, session, TeachStep::Unspecify(u.parameter)).await
}

#[derive(Debug, Deserialize, ToSchema)]
struct Selection {
    /// 0-based index into the current four suggestions.
    index: u8,
}

/// Select one of the four suggestions.
#[utoipa::path(post, path = "/api/teach/{session}/select", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Selection,
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn select(State(s): State<AppState>, Path(session): Path<u64>, body: Result<Json<Selection>, JsonRejection>) -> ApiResult {
    let Json(sel) = body?;
    teach_step(&s, session, TeachStep::Select(sel.index)).await
}

#[derive(Debug, Deserialize, ToSchema)]
struct Confirmation {
    /// The program the goal is stored under: a new program, or the next
    /// version of an existing one for the same product.
    program: ProgramId,
}

/// Confirm the most likely arrangement: it becomes a program version in the
/// library, shared with the fleet.
#[utoipa::path(post, path = "/api/teach/{session}/confirm", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Confirmation,
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody), (status = 409, description = "The program is for another product", body = ErrorBody)))]
async fn confirm(State(s): State<AppState>, Path(session): Path<u64>, body: Result<Json<Confirmation>, JsonRejection>) -> ApiResult {
    let Json(c) = body?;
    c.program.validate().map_err(|e| ApiError::bad_request(e.to_string()))?;
    let meta = s.teaching.get(session).ok_or_else(|| ApiError::not_found(format!("no teaching session {session}")))?;
    // Check the program before the robot's session is spent on it.
    let previous = match s.call(Request::GetProgram { id: c.program.clone(), version: None }).await {
        Ok(Reply::Program(p)) => Some(p),
        Ok(other) => return Err(unexpected(other)),
        Err(e) if e.status == StatusCode::NOT_FOUND => None,
        Err(e) => return Err(e),
    };
    if let Some(p) = previous.as_ref().filter(|p| p.product != meta.product) {
        return Err(ApiError::conflict(format!("program {} is for {}, this session teaches {}", p.id, p.product.name, meta.product.name)));
    }
    let (meta, view) = teach_call(&s, session, TeachRequest::Step { session, step: TeachStep::Confirm }).await?;
    let goal = view.confirmed.ok_or_else(|| unexpected(Reply::Done))?;
    let program = ShelfProgram {
        id: c.program,
        version: previous.as_ref().map_or(1, |p| p.version + 1),
        product: meta.product.clone(),
        goal,
        actions: previous.as_ref().map_or_else(|| crate::teach::standard_actions(&meta.product, &goal), |p| p.actions.clone()),
        provenance: Provenance { robot: meta.robot.clone(), store: meta.store.clone(), taught_at_ms: now_ms(), parent_version: previous.as_ref().map(|p| p.version) },
    };
    let stored = match s.call(Request::UploadProgram(program)).await? {
        Reply::ProgramStored(r) => r,
        other => return Err(unexpected(other)),
    };
    tracing::info!(session, program = %stored, robot = %meta.robot, "program taught from the dashboard");
    s.teaching.forget(session);
    let _ = s.teaching.send(&meta, &TeachRequest::Close { session }).await;
    json(answer(session, &meta, view, Some(stored)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::body::Body;
    use tower::ServiceExt;

    /// Every operation of the OpenAPI document is served (none falls to the
    /// "no such route" fallback or a wrong method), so the document cannot
    /// promise what the router does not do.
    #[tokio::test]
    async fn every_documented_operation_is_routed() {
        let (calls, _) = mpsc::channel(1);
        let app = app(AppState::new(calls));
        let doc = serde_json::to_value(openapi()).unwrap();
        let mut operations = 0;
        for (path, item) in doc["paths"].as_object().unwrap() {
            let uri = path.replace("{id}", "x").replace("{session}", "1");
            for method in item.as_object().unwrap().keys().filter(|m| ["get", "post", "delete"].contains(&m.as_str())) {
                let request = axum::http::Request::builder().method(method.to_uppercase().as_str()).uri(&uri).body(Body::empty()).unwrap();
                let response = app.clone().oneshot(request).await.unwrap();
                let status = response.status();
                let body = axum::body::to_bytes(response.into_body(), 1 << 20).await.unwrap();
                let text = String::from_utf8_lossy(&body);
                assert!(!text.contains("no such route") && status != StatusCode::METHOD_NOT_ALLOWED, "{method} {path}: {status} {text}");
                operations += 1;
            }
        }
        assert_eq!(operations, 26);
    }
}
