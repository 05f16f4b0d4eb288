//! Error responses: JSON `{"error": "..."}` with 400 (bad input), 401 (no
//! or an unknown token), 403 (a role too weak), 404 (unknown id), 409
//! (conflict), 413 (a body too large), 429 (too many changes or streams),
//! 422 (a taught goal the robot cannot reach), 502 (a robot's malformed
//! answer), 503 (robot unreachable, or shutting down), 504 (a robot too
//! slow to answer) or 500.

use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use fleet_link::LinkError;
use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The body of every error response.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct ErrorBody {
    pub error: String,
}

/// A JSON error with its status.
#[derive(Debug)]
pub struct ApiError {
    pub(super) status: StatusCode,
    message: String,
}

impl ApiError {
    pub(super) fn with_status(status: StatusCode, message: impl Into<String>) -> Self {
        ApiError { status, message: message.into() }
    }

    pub(super) fn bad_request(message: impl Into<String>) -> Self {
        ApiError { status: StatusCode::BAD_REQUEST, message: message.into() }
    }

    pub(super) fn not_found(message: impl Into<String>) -> Self {
        ApiError { status: StatusCode::NOT_FOUND, message: message.into() }
    }

    pub(super) fn conflict(message: impl Into<String>) -> Self {
        ApiError { status: StatusCode::CONFLICT, message: message.into() }
    }

    pub(super) fn unavailable(message: impl Into<String>) -> Self {
        ApiError { status: StatusCode::SERVICE_UNAVAILABLE, message: message.into() }
    }

    /// A reply of another shape than the request calls for: a bug.
    pub(super) fn unexpected(reply: Reply) -> Self {
        ApiError { status: StatusCode::INTERNAL_SERVER_ERROR, message: format!("unexpected reply {reply:?}") }
    }

    pub(super) fn from_kind(kind: ErrorKind, message: String) -> Self {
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
        let mut response = (self.status, Json(ErrorBody { error: self.message })).into_response();
        if self.status == StatusCode::SERVICE_UNAVAILABLE {
            // Busy, shutting down or a robot away: all worth a retry.
            response.headers_mut().insert(axum::http::header::RETRY_AFTER, axum::http::HeaderValue::from_static("1"));
        }
        response
    }
}

impl From<JsonRejection> for ApiError {
    fn from(rejection: JsonRejection) -> Self {
        // A body over the route's limit is 413, not a malformed one.
        if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
            return ApiError::with_status(StatusCode::PAYLOAD_TOO_LARGE, format!("body too large: {}", rejection.body_text()));
        }
        ApiError::bad_request(format!("invalid JSON body: {}", rejection.body_text()))
    }
}

impl From<QueryRejection> for ApiError {
    fn from(rejection: QueryRejection) -> Self {
        ApiError::bad_request(rejection.body_text())
    }
}

/// A robot that cannot be reached is 503, one too slow to answer 504, one
/// that answers nonsense 502.
impl From<LinkError> for ApiError {
    fn from(e: LinkError) -> Self {
        match e {
            LinkError::BadReply(_) | LinkError::Unexpected(_) | LinkError::ErrorReply(_) => {
                ApiError { status: StatusCode::BAD_GATEWAY, message: format!("the robot's answer was malformed: {e}") }
            }
            LinkError::NoReply(after) => {
                ApiError::with_status(StatusCode::GATEWAY_TIMEOUT, format!("the robot did not answer within {} s", after.as_secs_f64()))
            }
            _ => ApiError::unavailable(format!("the robot did not answer: {e}")),
        }
    }
}

pub(super) type ApiResult = Result<Response, ApiError>;

pub(super) fn json<T: Serialize>(value: T) -> ApiResult {
    Ok(Json(value).into_response())
}
