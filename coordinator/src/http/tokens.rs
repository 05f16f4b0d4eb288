//! `/api/tokens` (admins): issue, list and revoke the dashboard's and the
//! API's bearer tokens, as `coordinator token …` does over the fleet link.

use axum::extract::rejection::JsonRejection;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::Json;
use protocol::messages::client_to_coordinator::Request;
use protocol::{AccessName, IssuedToken, Role, TokenInfo};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::extract::Id;
use super::AppState;

#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct IssueBody {
    /// The token's name (who holds it), e.g. "night-shift".
    name: String,
    /// viewer, operator or admin.
    role: String,
}

#[derive(Serialize, ToSchema)]
pub(super) struct RevokedBody {
    revoked: String,
}

/// Every token: its name, role and when it was issued (never the secret).
#[utoipa::path(get, path = "/api/tokens", tag = "fleet", responses((status = 200, body = Vec<TokenInfo>), (status = 403, body = ErrorBody)))]
pub(super) async fn list_tokens(State(s): State<AppState>) -> ApiResult {
    json(s.call::<Vec<TokenInfo>>(Request::ListTokens).await?)
}

/// Issue a token; the answer holds its secret, shown this once.
#[utoipa::path(post, path = "/api/tokens", tag = "fleet", request_body = IssueBody,
    responses((status = 201, body = IssuedToken), (status = 400, body = ErrorBody), (status = 403, body = ErrorBody)))]
pub(super) async fn issue_token(State(s): State<AppState>, body: Result<Json<IssueBody>, JsonRejection>) -> ApiResult {
    let Json(b) = body?;
    let name = AccessName::new(b.name).map_err(|e| ApiError::bad_request(e.to_string()))?;
    let role = Role::parse(&b.role).map_err(ApiError::bad_request)?;
    let issued = s.call::<IssuedToken>(Request::IssueToken { name, role }).await?;
    Ok((StatusCode::CREATED, Json(issued)).into_response())
}

/// Revoke a token: requests with it are refused from now on.
#[utoipa::path(delete, path = "/api/tokens/{name}", tag = "fleet", params(("name" = String, Path, description = "Token name")),
    responses((status = 200, body = RevokedBody), (status = 400, body = ErrorBody), (status = 403, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn revoke_token(State(s): State<AppState>, Id(name): Id<AccessName>) -> ApiResult {
    s.call::<()>(Request::RevokeToken(name.clone())).await?;
    json(RevokedBody { revoked: name.to_string() })
}
