//! `/api/whoami` (the caller's token name and role, so the dashboard shows
//! only what the role may do) and `/api/audit` (admins: every change, newest
//! first).

use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use axum::Extension;
use protocol::{AuditPage, TokenInfo, MAX_AUDIT_PAGE};
use serde::Deserialize;
use utoipa::IntoParams;

use super::auth::Caller;
use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::AppState;

/// The caller's token: its name and role.
#[utoipa::path(get, path = "/api/whoami", tag = "fleet", responses((status = 200, body = TokenInfo), (status = 401, body = ErrorBody)))]
pub(super) async fn whoami(Extension(Caller(caller)): Extension<Caller>) -> ApiResult {
    json(caller)
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct AuditQuery {
    #[serde(default)]
    offset: u64,
    /// 1 to 500, default 100.
    limit: Option<u32>,
}

/// The audit log, newest first: who changed what, when, and the outcome.
#[utoipa::path(get, path = "/api/audit", tag = "fleet", params(AuditQuery),
    responses((status = 200, body = AuditPage), (status = 400, body = ErrorBody), (status = 401, body = ErrorBody), (status = 403, body = ErrorBody)))]
pub(super) async fn audit_log(State(s): State<AppState>, q: Result<Query<AuditQuery>, QueryRejection>) -> ApiResult {
    let Query(q) = q?;
    let limit = q.limit.unwrap_or(100);
    if limit == 0 || limit > MAX_AUDIT_PAGE {
        return Err(ApiError::bad_request(format!("limit must be between 1 and {MAX_AUDIT_PAGE}")));
    }
    let page = s.storage.audit(q.offset, limit).map_err(|e| ApiError::with_status(axum::http::StatusCode::INTERNAL_SERVER_ERROR, e.to_string()))?;
    json(page)
}
