//! `/api/robots`: robot states, pause and resume.

use axum::extract::State;
use protocol::messages::client_to_coordinator::Request;
use protocol::{RobotId, RobotState};
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::extract::Id;
use super::AppState;

/// Every robot the coordinator knows, online or not.
#[utoipa::path(get, path = "/api/robots", tag = "robots", responses((status = 200, body = Vec<RobotState>)))]
pub(super) async fn list_robots(State(s): State<AppState>) -> ApiResult {
    json(s.call::<Vec<RobotState>>(Request::ListRobots).await?)
}

/// One robot.
#[utoipa::path(get, path = "/api/robots/{id}", tag = "robots", params(("id" = String, Path, description = "Robot id")),
    responses((status = 200, body = RobotState), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn one_robot(State(s): State<AppState>, Id(id): Id<RobotId>) -> ApiResult {
    match s.robot(&id).await? {
        Some(robot) => json(robot),
        None => Err(ApiError::not_found(format!("no robot {id}"))),
    }
}

#[derive(Serialize, ToSchema)]
pub(super) struct PausedBody {
    paused: bool,
}

/// Finish the current item, then take no new work.
#[utoipa::path(post, path = "/api/robots/{id}/pause", tag = "robots", params(("id" = String, Path, description = "Robot id")),
    responses((status = 200, body = PausedBody), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn pause_robot(State(s): State<AppState>, Id(id): Id<RobotId>) -> ApiResult {
    s.call::<()>(Request::PauseRobot(id)).await?;
    json(PausedBody { paused: true })
}

/// Take work again.
#[utoipa::path(post, path = "/api/robots/{id}/resume", tag = "robots", params(("id" = String, Path, description = "Robot id")),
    responses((status = 200, body = PausedBody), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn resume_robot(State(s): State<AppState>, Id(id): Id<RobotId>) -> ApiResult {
    s.call::<()>(Request::ResumeRobot(id)).await?;
    json(PausedBody { paused: false })
}

impl AppState {
    /// One robot's state, if the fleet knows it.
    pub(super) async fn robot(&self, id: &RobotId) -> Result<Option<RobotState>, ApiError> {
        Ok(self.call::<Vec<RobotState>>(Request::ListRobots).await?.into_iter().find(|r| &r.robot == id))
    }
}
