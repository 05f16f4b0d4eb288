//! `/api/jobs`: the queue, filtered and paged by the fleet, submission and
//! cancellation.

use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::Json;
use protocol::messages::client_to_coordinator::Request;
use protocol::{JobId, JobPage, JobQuery, JobRecord, JobStateKind, StoreId, MAX_JOB_PAGE};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::extract::Id;
use super::AppState;

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct JobFilter {
    /// queued, assigned, running, completed, failed or cancelled.
    state: Option<String>,
    store: Option<String>,
    /// Jobs restocking this shelf location (with `store`, `bay`, `board`).
    aisle: Option<u16>,
    bay: Option<u16>,
    board: Option<u8>,
    #[serde(default)]
    offset: u32,
    /// 1 to 500, default 100.
    limit: Option<u32>,
}

impl JobFilter {
    fn into_query(self) -> Result<JobQuery, ApiError> {
        let state = self.state.as_deref().map(JobStateKind::parse).transpose().map_err(ApiError::bad_request)?;
        let store = self.store.map(StoreId::new).transpose().map_err(|e| ApiError::bad_request(e.to_string()))?;
        let limit = self.limit.unwrap_or(100);
        if limit == 0 || limit > MAX_JOB_PAGE {
            return Err(ApiError::bad_request(format!("limit must be between 1 and {MAX_JOB_PAGE}")));
        }
        Ok(JobQuery { state, store, aisle: self.aisle, bay: self.bay, board: self.board, offset: self.offset, limit })
    }
}

/// Jobs newest first, filtered and paged by the fleet.
#[utoipa::path(get, path = "/api/jobs", tag = "jobs", params(JobFilter), responses((status = 200, body = JobPage), (status = 400, body = ErrorBody)))]
pub(super) async fn list_jobs(State(s): State<AppState>, filter: Result<Query<JobFilter>, QueryRejection>) -> ApiResult {
    let Query(filter) = filter?;
    json(s.call::<JobPage>(Request::ListJobs(filter.into_query()?)).await?)
}

#[derive(Serialize, ToSchema)]
pub(super) struct JobAccepted {
    job: JobId,
}

/// Queue a restocking job.
#[utoipa::path(post, path = "/api/jobs", tag = "jobs", request_body = protocol::JobSpec,
    responses((status = 201, body = JobAccepted), (status = 400, body = ErrorBody), (status = 404, description = "No such program", body = ErrorBody)))]
pub(super) async fn submit_job(State(s): State<AppState>, body: Result<Json<protocol::JobSpec>, JsonRejection>) -> ApiResult {
    let Json(spec) = body?;
    // Validated once, by the event loop, like a request over Zenoh.
    let job = s.call::<JobId>(Request::SubmitJob(spec)).await?;
    Ok((StatusCode::CREATED, Json(JobAccepted { job })).into_response())
}

/// One job with its state history.
#[utoipa::path(get, path = "/api/jobs/{id}", tag = "jobs", params(("id" = String, Path, description = "Job id")),
    responses((status = 200, body = JobRecord), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn one_job(State(s): State<AppState>, Id(id): Id<JobId>) -> ApiResult {
    json(s.call::<JobRecord>(Request::GetJob(id)).await?)
}

#[derive(Serialize, ToSchema)]
pub(super) struct CancelledBody {
    cancelled: bool,
}

/// Run a failed or cancelled job again: a new job with the same spec and
/// program version, queued now.
#[utoipa::path(post, path = "/api/jobs/{id}/retry", tag = "jobs", params(("id" = String, Path, description = "Job id")),
    responses((status = 201, body = JobAccepted), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody), (status = 409, description = "Not failed or cancelled", body = ErrorBody)))]
pub(super) async fn retry_job(State(s): State<AppState>, Id(id): Id<JobId>) -> ApiResult {
    let job = s.call::<JobId>(Request::RetryJob(id)).await?;
    Ok((StatusCode::CREATED, Json(JobAccepted { job })).into_response())
}

/// Cancel a job; a running one stops after its current item.
#[utoipa::path(post, path = "/api/jobs/{id}/cancel", tag = "jobs", params(("id" = String, Path, description = "Job id")),
    responses((status = 200, body = CancelledBody), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody), (status = 409, description = "Already ended", body = ErrorBody)))]
pub(super) async fn cancel_job(State(s): State<AppState>, Id(id): Id<JobId>) -> ApiResult {
    s.call::<()>(Request::CancelJob(id)).await?;
    json(CancelledBody { cancelled: true })
}
