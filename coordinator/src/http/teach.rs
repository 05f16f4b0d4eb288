//! `/api/teach`: teaching sessions hosted by robots, step by step, and the
//! confirmation that stores the goal as a program version.

use axum::extract::rejection::JsonRejection;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::Json;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::Reply;
use protocol::messages::coordinator_to_robot::TeachRequest;
use protocol::messages::robot_to_coordinator::{TeachErrorKind, TeachReply};
use protocol::teach::{Parameter, Placement, TeachStep, TeachView, Value};
use protocol::{
    now_ms, LibraryAction, Product, ProgramId, ProgramRef, ReachReport, RobotId, RobotStatus, ShelfGeometry, ShelfProgram, StoreId, TaughtGoal, Validate,
};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::catalog::{picture, Picture};
use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::extract::Id;
use super::AppState;
use crate::teach::TeachMeta;

/// How long a confirmation waits for the robot: it plans every slot of
/// the goal with its kinematics first.
const CONFIRM_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(60);

#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct StartTeaching {
    /// The robot that hosts the session (it must be online).
    robot: RobotId,
    product: Product,
    /// The shelf's free space; a standard board section without it.
    shelf: Option<ShelfGeometry>,
}

/// A teaching session after a step.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct TeachAnswer {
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
    /// The robot's check of the goal's slots at confirmation: on a refusal
    /// (422), the slots no action reaches.
    reach: Option<ReachReport>,
    /// Why the confirmation was refused (with `reach`).
    refused: Option<String>,
}

fn answer(session: u64, meta: &TeachMeta, view: TeachView, program: Option<ProgramRef>) -> TeachAnswer {
    let pictures = view.suggestions.iter().map(|s| picture(s.arrangement, &meta.product, &meta.shelf)).collect();
    TeachAnswer {
        session,
        robot: meta.robot.clone(),
        store: meta.store.clone(),
        product: meta.product.clone(),
        shelf: meta.shelf,
        view,
        pictures,
        program,
        reach: None,
        refused: None,
    }
}

/// What a refused confirmation tells the teacher.
fn unreachable_message(reach: &ReachReport) -> String {
    let first = reach.unreached.iter().take(3).map(|u| format!("row {}, column {}, stack {}", u.row, u.column, u.stack)).collect::<Vec<_>>().join("; ");
    let more = reach.unreached.len().saturating_sub(3);
    let more = if more > 0 { format!(" and {more} more") } else { String::new() };
    format!(
        "the robot cannot reach {} of the {} slots ({first}{more}) with this program's actions: add an action, change the arrangement, or save it as partial",
        reach.unreached.len(),
        reach.slots
    )
}

fn teach_error(kind: TeachErrorKind, message: String) -> ApiError {
    match kind {
        TeachErrorKind::Refused => ApiError::bad_request(message),
        TeachErrorKind::NoSession => ApiError::not_found(message),
        TeachErrorKind::Busy => ApiError::conflict(message),
    }
}

/// Sends one request for `session` to its robot and returns the new view.
pub(super) async fn teach_call(s: &AppState, session: u64, request: TeachRequest) -> Result<(TeachMeta, TeachView), ApiError> {
    let meta = s.teaching.get(session).ok_or_else(|| ApiError::not_found(format!("no teaching session {session}")))?;
    match s.teaching.send(&meta, &request).await? {
        TeachReply::View(view) => Ok((meta, view)),
        TeachReply::Confirmed { view, .. } | TeachReply::Unreachable { view, .. } => Ok((meta, view)),
        TeachReply::Error { kind: TeachErrorKind::NoSession, message } => {
            s.teaching.forget(session);
            Err(ApiError::not_found(message))
        }
        TeachReply::Error { kind, message } => Err(teach_error(kind, message)),
        TeachReply::Closed => Err(ApiError::not_found(format!("teaching session {session} is closed"))),
    }
}

pub(super) async fn teach_step(s: &AppState, session: u64, step: TeachStep) -> ApiResult {
    step.validate().map_err(|e| ApiError::bad_request(e.to_string()))?;
    let (meta, view) = teach_call(s, session, TeachRequest::Step { session, step }).await?;
    json(answer(session, &meta, view, None))
}

/// Open a teaching session on a robot.
#[utoipa::path(post, path = "/api/teach", tag = "teach", request_body = StartTeaching,
    responses((status = 201, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, description = "No such robot", body = ErrorBody),
        (status = 409, description = "Robot offline or busy", body = ErrorBody), (status = 503, description = "Robot unreachable", body = ErrorBody)))]
pub(super) async fn start_teaching(State(s): State<AppState>, body: Result<Json<StartTeaching>, JsonRejection>) -> ApiResult {
    let Json(start) = body?;
    let shelf = start.shelf.unwrap_or_default();
    start.robot.validate().and_then(|_| start.product.validate()).and_then(|_| shelf.validate()).map_err(|e| ApiError::bad_request(e.to_string()))?;
    let robot = s.robot(&start.robot).await?.ok_or_else(|| ApiError::not_found(format!("no robot {}", start.robot)))?;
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
        Ok(TeachReply::Closed | TeachReply::Confirmed { .. } | TeachReply::Unreachable { .. }) => {
            s.teaching.forget(session);
            Err(ApiError::unexpected(Reply::Done))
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
pub(super) async fn teaching_view(State(s): State<AppState>, Id(session): Id<u64>) -> ApiResult {
    let (meta, view) = teach_call(&s, session, TeachRequest::View { session }).await?;
    json(answer(session, &meta, view, None))
}

/// Close a session without confirming.
#[utoipa::path(delete, path = "/api/teach/{session}", tag = "teach", params(("session" = u64, Path, description = "Session id")),
    responses((status = 204), (status = 404, body = ErrorBody)))]
pub(super) async fn close_teaching(State(s): State<AppState>, Id(session): Id<u64>) -> ApiResult {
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
pub(super) async fn demonstrate(State(s): State<AppState>, Id(session): Id<u64>, body: Result<Json<Placement>, JsonRejection>) -> ApiResult {
    let Json(placement) = body?;
    teach_step(&s, session, TeachStep::Demonstrate(placement)).await
}

/// How much of its arrangement the perceived shelf holds.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub(super) struct PerceiveBody {
    /// `full`: the counts seen are the arrangement's (they become
    /// specifications); `partial` (the default): only demonstrations.
    #[serde(default)]
    stocking: protocol::teach::Stocking,
}

/// The robot perceives the shelf in front of it; every product it sees
/// becomes a demonstration (paper Sec. III-F, reuse), as if placed by drag
/// and drop, and a shelf said full gives its counts as specifications. A
/// contradicting one is skipped. The body may be left out (partial).
#[utoipa::path(post, path = "/api/teach/{session}/perceive", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body(content = Option<PerceiveBody>),
    responses((status = 200, body = TeachAnswer), (status = 400, description = "Nothing of the product in view, or no camera", body = ErrorBody), (status = 404, body = ErrorBody),
        (status = 409, description = "The robot is working on a job", body = ErrorBody), (status = 503, description = "Robot unreachable", body = ErrorBody)))]
pub(super) async fn perceive(State(s): State<AppState>, Id(session): Id<u64>, body: axum::body::Bytes) -> ApiResult {
    let body: PerceiveBody = if body.iter().all(u8::is_ascii_whitespace) {
        PerceiveBody::default()
    } else {
        serde_json::from_slice(&body).map_err(|e| ApiError::bad_request(format!("invalid JSON body: {e}")))?
    };
    let (meta, view) = teach_call(&s, session, TeachRequest::Perceive { session, stocking: body.stocking }).await?;
    json(answer(session, &meta, view, None))
}

/// Take back the last demonstration.
#[utoipa::path(post, path = "/api/teach/{session}/undo", tag = "teach", params(("session" = u64, Path, description = "Session id")),
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn undo(State(s): State<AppState>, Id(session): Id<u64>) -> ApiResult {
    teach_step(&s, session, TeachStep::Undo).await
}

#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct Specification {
    parameter: Parameter,
    value: Value,
}

/// Specify a parameter directly (a hard constraint).
#[utoipa::path(post, path = "/api/teach/{session}/specify", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Specification,
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn specify(State(s): State<AppState>, Id(session): Id<u64>, body: Result<Json<Specification>, JsonRejection>) -> ApiResult {
    let Json(spec) = body?;
    teach_step(&s, session, TeachStep::Specify { parameter: spec.parameter, value: spec.value }).await
}

#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct Unspecification {
    parameter: Parameter,
}

/// Clear a specified parameter.
#[utoipa::path(post, path = "/api/teach/{session}/unspecify", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Unspecification,
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn unspecify(State(s): State<AppState>, Id(session): Id<u64>, body: Result<Json<Unspecification>, JsonRejection>) -> ApiResult {
    let Json(u) = body?;
    teach_step(&s, session, TeachStep::Unspecify(u.parameter)).await
}

#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct Selection {
    /// 0-based index into the current four suggestions.
    index: u8,
}

/// Select one of the four suggestions.
#[utoipa::path(post, path = "/api/teach/{session}/select", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Selection,
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn select(State(s): State<AppState>, Id(session): Id<u64>, body: Result<Json<Selection>, JsonRejection>) -> ApiResult {
    let Json(sel) = body?;
    teach_step(&s, session, TeachStep::Select(sel.index)).await
}

#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct Confirmation {
    /// The program the goal is stored under: a new program, or the next
    /// version of an existing one for the same product.
    program: ProgramId,
    /// Store the program even though some slots are out of the robot's
    /// reach (jobs skip them); refused with 422 otherwise.
    #[serde(default)]
    accept_partial: bool,
}

#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct ActionChoice {
    action: LibraryAction,
}

/// Add one of the shape library's actions to the program this session
/// will confirm (e.g. a place from the top for back rows a place from the
/// front does not reach).
#[utoipa::path(post, path = "/api/teach/{session}/action", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = ActionChoice,
    responses((status = 200, body = TeachAnswer), (status = 400, description = "The product has no such action", body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn add_action(State(s): State<AppState>, Id(session): Id<u64>, body: Result<Json<ActionChoice>, JsonRejection>) -> ApiResult {
    let Json(choice) = body?;
    let (meta, view) = teach_call(&s, session, TeachRequest::AddAction { session, action: choice.action }).await?;
    json(answer(session, &meta, view, None))
}

/// Confirm the most likely arrangement: it becomes a program version in the
/// library, shared with the fleet.
#[utoipa::path(post, path = "/api/teach/{session}/confirm", tag = "teach", params(("session" = u64, Path, description = "Session id")), request_body = Confirmation,
    responses((status = 200, body = TeachAnswer), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody), (status = 409, description = "The program is for another product", body = ErrorBody),
        (status = 422, description = "Slots out of the robot's reach: the answer names them (reach.unreached)", body = TeachAnswer)))]
pub(super) async fn confirm(State(s): State<AppState>, Id(session): Id<u64>, body: Result<Json<Confirmation>, JsonRejection>) -> ApiResult {
    let Json(c) = body?;
    // The program id is validated by the event loop with the requests below.
    let meta = s.teaching.get(session).ok_or_else(|| ApiError::not_found(format!("no teaching session {session}")))?;
    // The fleet's rule, checked before the robot's session is spent on it.
    match s.call::<ShelfProgram>(Request::GetProgram { id: c.program.clone(), version: None }).await {
        Ok(previous) => {
            if let Some(why) = previous.refuses_revision_for(&meta.product) {
                return Err(ApiError::conflict(why));
            }
        }
        Err(e) if e.status == StatusCode::NOT_FOUND => {}
        Err(e) => return Err(e),
    }
    let request = TeachRequest::Confirm { session, accept_partial: c.accept_partial };
    let (view, actions, reach) = match s.teaching.send_with_timeout(&meta, &request, CONFIRM_TIMEOUT).await? {
        TeachReply::Confirmed { view, actions, reach } => (view, actions, reach),
        TeachReply::Unreachable { view, reach } => {
            let mut refused = answer(session, &meta, view, None);
            refused.refused = Some(unreachable_message(&reach));
            refused.reach = Some(reach);
            return Ok((StatusCode::UNPROCESSABLE_ENTITY, Json(refused)).into_response());
        }
        TeachReply::Error { kind, message } => return Err(teach_error(kind, message)),
        TeachReply::View(_) | TeachReply::Closed => return Err(ApiError::bad_request("the robot did not confirm the goal")),
    };
    let goal = view.confirmed.ok_or_else(|| ApiError::unexpected(Reply::Done))?;
    let taught = TaughtGoal {
        program: c.program,
        product: meta.product.clone(),
        goal,
        actions,
        robot: meta.robot.clone(),
        store: meta.store.clone(),
        reach: reach.clone(),
    };
    let stored = s.call::<ProgramRef>(Request::StoreTaught(taught)).await?;
    tracing::info!(session, program = %stored, robot = %meta.robot, reach = %reach.summary(), "program taught from the dashboard");
    s.teaching.forget(session);
    let _ = s.teaching.send(&meta, &TeachRequest::Close { session }).await;
    let mut stored_answer = answer(session, &meta, view, Some(stored));
    stored_answer.reach = Some(reach);
    json(stored_answer)
}
