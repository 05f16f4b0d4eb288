//! The HTTP API and the fleet page, served by the coordinator itself.
//!
//! [`app`] builds the router from an [`AppState`], so the API is tested
//! without a socket. Every handler turns the HTTP request into the same
//! [`Request`] the Zenoh API takes and sends it to the coordinator's event
//! loop, so both APIs share one code path (validation, store writes,
//! dispatch). Errors are JSON `{"error": "..."}` with 400 (bad input),
//! 404 (unknown id), 409 (conflict) or 500.

use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::{JobId, JobSpec, ProgramId, RobotId, Validate};
use serde::Deserialize;
use tokio::sync::{mpsc, oneshot};

use crate::bundle::ProgramBundle;

/// A request for the event loop and where to send its reply.
pub type ApiCall = (Request, oneshot::Sender<Reply>);

/// What the handlers share: the channel into the coordinator's loop.
#[derive(Clone)]
pub struct AppState {
    calls: mpsc::Sender<ApiCall>,
}

impl AppState {
    pub fn new(calls: mpsc::Sender<ApiCall>) -> Self {
        AppState { calls }
    }

    async fn call(&self, request: Request) -> Result<Reply, ApiError> {
        let (tx, rx) = oneshot::channel();
        self.calls.send((request, tx)).await.map_err(|_| ApiError::unavailable())?;
        match rx.await.map_err(|_| ApiError::unavailable())? {
            Reply::Error { kind, message } => Err(ApiError::from_kind(kind, message)),
            reply => Ok(reply),
        }
    }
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

    fn unavailable() -> Self {
        ApiError { status: StatusCode::SERVICE_UNAVAILABLE, message: "the coordinator is shutting down".into() }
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
        (self.status, Json(serde_json::json!({ "error": self.message }))).into_response()
    }
}

impl From<JsonRejection> for ApiError {
    fn from(rejection: JsonRejection) -> Self {
        ApiError::bad_request(format!("invalid JSON body: {}", rejection.body_text()))
    }
}

type ApiResult = Result<Response, ApiError>;

fn json<T: serde::Serialize>(value: T) -> ApiResult {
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

/// The router: JSON API under `/api`, the fleet page at `/`.
pub fn app(state: AppState) -> Router {
    Router::new()
        .route("/", get(fleet_page))
        .route("/api/robots", get(list_robots))
        .route("/api/robots/{id}", get(one_robot))
        .route("/api/robots/{id}/pause", post(pause_robot))
        .route("/api/robots/{id}/resume", post(resume_robot))
        .route("/api/jobs", get(list_jobs).post(submit_job))
        .route("/api/jobs/{id}", get(one_job))
        .route("/api/jobs/{id}/cancel", post(cancel_job))
        .route("/api/programs", get(list_programs))
        .route("/api/programs/export", get(export_programs))
        .route("/api/programs/import", post(import_programs))
        .route("/api/programs/{id}", get(one_program))
        .route("/api/programs/{id}/versions", get(program_versions))
        .route("/api/priors", get(priors))
        .fallback(|| async { ApiError { status: StatusCode::NOT_FOUND, message: "no such route".into() } })
        .with_state(state)
}

async fn list_robots(State(s): State<AppState>) -> ApiResult {
    match s.call(Request::ListRobots).await? {
        Reply::Robots(robots) => json(robots),
        other => Err(unexpected(other)),
    }
}

async fn one_robot(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    let id = robot_id(id)?;
    match s.call(Request::ListRobots).await? {
        Reply::Robots(robots) => match robots.into_iter().find(|r| r.robot == id) {
            Some(robot) => json(robot),
            None => Err(ApiError::from_kind(ErrorKind::NotFound, format!("no robot {id}"))),
        },
        other => Err(unexpected(other)),
    }
}

async fn pause_robot(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    s.call(Request::PauseRobot(robot_id(id)?)).await?;
    json(serde_json::json!({ "paused": true }))
}

async fn resume_robot(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    s.call(Request::ResumeRobot(robot_id(id)?)).await?;
    json(serde_json::json!({ "paused": false }))
}

#[derive(Debug, Deserialize)]
struct JobFilter {
    state: Option<String>,
    store: Option<String>,
    #[serde(default)]
    offset: usize,
    limit: Option<usize>,
}

async fn list_jobs(State(s): State<AppState>, filter: Result<Query<JobFilter>, axum::extract::rejection::QueryRejection>) -> ApiResult {
    let Query(filter) = filter.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let limit = filter.limit.unwrap_or(100);
    if limit == 0 || limit > 500 {
        return Err(ApiError::bad_request("limit must be between 1 and 500"));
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
        .collect();
    let total = matching.len();
    let page: Vec<_> = matching.into_iter().skip(filter.offset).take(limit).collect();
    json(serde_json::json!({ "total": total, "offset": filter.offset, "jobs": page }))
}

async fn submit_job(State(s): State<AppState>, body: Result<Json<JobSpec>, JsonRejection>) -> ApiResult {
    let Json(spec) = body?;
    spec.validate().map_err(|e| ApiError::bad_request(e.to_string()))?;
    match s.call(Request::SubmitJob(spec)).await? {
        Reply::JobAccepted(id) => Ok((StatusCode::CREATED, Json(serde_json::json!({ "job": id }))).into_response()),
        other => Err(unexpected(other)),
    }
}

async fn one_job(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    match s.call(Request::GetJob(job_id(id)?)).await? {
        Reply::Job(record) => json(record),
        other => Err(unexpected(other)),
    }
}

async fn cancel_job(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    s.call(Request::CancelJob(job_id(id)?)).await?;
    json(serde_json::json!({ "cancelled": true }))
}

#[derive(Debug, Deserialize)]
struct ProgramFilter {
    product: Option<String>,
    store: Option<String>,
    aisle: Option<u16>,
    bay: Option<u16>,
    board: Option<u8>,
}

/// All programs, or those for a product (substring) or of one shelf
/// location (`store`, `aisle`, `bay`, `board` together).
async fn list_programs(State(s): State<AppState>, filter: Result<Query<ProgramFilter>, axum::extract::rejection::QueryRejection>) -> ApiResult {
    let Query(f) = filter.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let request = match (f.store, f.aisle, f.bay, f.board) {
        (None, None, None, None) => Request::ListPrograms,
        (Some(store), Some(aisle), Some(bay), Some(board)) => {
            Request::ProgramsAtShelf { store: protocol::StoreId::new(store).map_err(|e| ApiError::bad_request(e.to_string()))?, aisle, bay, board }
        }
        _ => return Err(ApiError::bad_request("a shelf is store, aisle, bay and board together")),
    };
    let wanted = f.product.map(|p| p.to_lowercase());
    match s.call(request).await? {
        Reply::Programs(list) => json(list.into_iter().filter(|p| wanted.as_ref().is_none_or(|w| p.product.to_lowercase().contains(w))).collect::<Vec<_>>()),
        other => Err(unexpected(other)),
    }
}

#[derive(Debug, Deserialize)]
struct VersionQuery {
    version: Option<u32>,
}

async fn one_program(State(s): State<AppState>, Path(id): Path<String>, q: Result<Query<VersionQuery>, axum::extract::rejection::QueryRejection>) -> ApiResult {
    let Query(q) = q.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let request = Request::GetProgram { id: program_id(id)?, version: q.version };
    request.validate().map_err(|e| ApiError::bad_request(e.to_string()))?;
    match s.call(request).await? {
        Reply::Program(p) => json(p),
        other => Err(unexpected(other)),
    }
}

async fn program_versions(State(s): State<AppState>, Path(id): Path<String>) -> ApiResult {
    match s.call(Request::ListProgramVersions(program_id(id)?)).await? {
        Reply::ProgramVersions(list) => json(list),
        other => Err(unexpected(other)),
    }
}

/// Every version of every program, as a bundle file.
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

async fn import_programs(State(s): State<AppState>, body: String) -> ApiResult {
    let bundle = ProgramBundle::from_json(&body).map_err(|e| ApiError::bad_request(e.to_string()))?;
    match s.call(Request::ImportPrograms(bundle.programs)).await? {
        Reply::Imported { stored, unchanged } => json(serde_json::json!({ "stored": stored, "unchanged": unchanged })),
        other => Err(unexpected(other)),
    }
}

async fn priors(State(s): State<AppState>) -> ApiResult {
    match s.call(Request::GetPrior).await? {
        Reply::Prior(p) => json(p),
        other => Err(unexpected(other)),
    }
}

async fn fleet_page() -> Html<&'static str> {
    Html(include_str!("../web/fleet.html"))
}
