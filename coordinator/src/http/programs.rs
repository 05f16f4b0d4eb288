//! `/api/programs`: the library by product or shelf location, versions,
//! and bundles (export, import all or nothing).

use axum::extract::rejection::QueryRejection;
use axum::extract::{Query, State};
use axum::http::header;
use axum::response::IntoResponse;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{ImportCounts, ProgramSummary};
use protocol::{ProgramId, ProgramRef, ReachReport, ShelfProgram, StoreId};
use serde::Deserialize;
use utoipa::IntoParams;

use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::extract::Id;
use super::AppState;
use crate::bundle::ProgramBundle;

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct ProgramFilter {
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
pub(super) async fn list_programs(State(s): State<AppState>, filter: Result<Query<ProgramFilter>, QueryRejection>) -> ApiResult {
    let Query(f) = filter?;
    let request = match (f.store, f.aisle, f.bay, f.board) {
        (None, None, None, None) => Request::ListPrograms,
        (Some(store), Some(aisle), Some(bay), Some(board)) => {
            Request::ProgramsAtShelf { store: StoreId::new(store).map_err(|e| ApiError::bad_request(e.to_string()))?, aisle, bay, board }
        }
        _ => return Err(ApiError::bad_request("a shelf is store, aisle, bay and board together")),
    };
    let wanted = f.product.map(|p| p.to_lowercase());
    let list = s.call::<Vec<ProgramSummary>>(request).await?;
    json(list.into_iter().filter(|p| wanted.as_ref().is_none_or(|w| p.product.to_lowercase().contains(w))).collect::<Vec<_>>())
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct VersionQuery {
    /// A version number; the newest without it.
    version: Option<u32>,
}

/// One program version (the newest by default).
#[utoipa::path(get, path = "/api/programs/{id}", tag = "programs", params(("id" = String, Path, description = "Program id"), VersionQuery),
    responses((status = 200, body = ShelfProgram), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn one_program(State(s): State<AppState>, Id(id): Id<ProgramId>, q: Result<Query<VersionQuery>, QueryRejection>) -> ApiResult {
    let Query(q) = q?;
    json(s.call::<ShelfProgram>(Request::GetProgram { id, version: q.version }).await?)
}

/// The robot's check of a program version's slots when it was taught: the
/// slots no action reaches and where each action comes from.
#[utoipa::path(get, path = "/api/programs/{id}/reach", tag = "programs", params(("id" = String, Path, description = "Program id"), VersionQuery),
    responses((status = 200, body = ReachReport), (status = 400, body = ErrorBody), (status = 404, description = "No such program, or not taught on a robot", body = ErrorBody)))]
pub(super) async fn program_reach(State(s): State<AppState>, Id(id): Id<ProgramId>, q: Result<Query<VersionQuery>, QueryRejection>) -> ApiResult {
    let Query(q) = q?;
    let version = match q.version {
        Some(v) => v,
        None => s.call::<ShelfProgram>(Request::GetProgram { id: id.clone(), version: None }).await?.version,
    };
    json(s.call::<ReachReport>(Request::GetReach(ProgramRef { id, version })).await?)
}

/// Every version of one program, oldest first.
#[utoipa::path(get, path = "/api/programs/{id}/versions", tag = "programs", params(("id" = String, Path, description = "Program id")),
    responses((status = 200, body = Vec<ShelfProgram>), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn program_versions(State(s): State<AppState>, Id(id): Id<ProgramId>) -> ApiResult {
    json(s.call::<Vec<ShelfProgram>>(Request::ListProgramVersions(id)).await?)
}

/// Every version of every program, as a bundle file (`shelf-fleet-bundle/1`).
#[utoipa::path(get, path = "/api/programs/export", tag = "programs", responses((status = 200, description = "A program bundle", content_type = "application/json")))]
pub(super) async fn export_programs(State(s): State<AppState>) -> ApiResult {
    let mut programs = Vec::new();
    for summary in s.call::<Vec<ProgramSummary>>(Request::ListPrograms).await? {
        programs.extend(s.call::<Vec<ShelfProgram>>(Request::ListProgramVersions(summary.id)).await?);
    }
    let body = ProgramBundle::new(programs).to_json();
    Ok(([(header::CONTENT_TYPE, "application/json"), (header::CONTENT_DISPOSITION, "attachment; filename=\"shelf-programs.json\"")], body).into_response())
}

/// Store a bundle exported elsewhere: all or nothing.
#[utoipa::path(post, path = "/api/programs/import", tag = "programs", request_body(content = String, description = "A program bundle", content_type = "application/json"),
    responses((status = 200, body = ImportCounts), (status = 400, body = ErrorBody), (status = 409, body = ErrorBody)))]
pub(super) async fn import_programs(State(s): State<AppState>, body: String) -> ApiResult {
    let bundle = ProgramBundle::from_json(&body).map_err(|e| ApiError::bad_request(e.to_string()))?;
    json(s.call::<ImportCounts>(Request::ImportPrograms(bundle.programs)).await?)
}
