//! `/api/shelves`: shelf locations with their program, goal slots and what
//! was last seen on them, filtered and paged by the fleet.

use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::IntoResponse;
use axum::Json;
use protocol::messages::client_to_coordinator::Request;
use protocol::{JobId, ShelfHistory, ShelfId, ShelfPage, ShelfQuery, ShelfRecord, StoreId, MAX_SHELF_PAGE};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::AppState;

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct ShelfFilter {
    store: Option<String>,
    aisle: Option<u16>,
    bay: Option<u16>,
    board: Option<u8>,
    /// Only shelves filled below this ratio (0 to 1), e.g. 0.7.
    below: Option<f32>,
    /// location (default: store, aisle, bay, board) or urgency (what
    /// needs someone first, then the emptiest).
    order: Option<String>,
    #[serde(default)]
    offset: u32,
    /// 1 to 500, default 100.
    limit: Option<u32>,
}

impl ShelfFilter {
    fn into_query(self) -> Result<ShelfQuery, ApiError> {
        let store = self.store.map(StoreId::new).transpose().map_err(|e| ApiError::bad_request(e.to_string()))?;
        let limit = self.limit.unwrap_or(100);
        if limit == 0 || limit > MAX_SHELF_PAGE {
            return Err(ApiError::bad_request(format!("limit must be between 1 and {MAX_SHELF_PAGE}")));
        }
        if self.below.is_some_and(|b| !(0.0..=1.0).contains(&b)) {
            return Err(ApiError::bad_request("below must be a fill ratio between 0 and 1"));
        }
        let order = self.order.as_deref().map(protocol::ShelfOrder::parse).transpose().map_err(ApiError::bad_request)?.unwrap_or_default();
        Ok(ShelfQuery { store, aisle: self.aisle, bay: self.bay, board: self.board, below: self.below, offset: self.offset, limit, order })
    }
}

/// Shelf locations in location order (store, aisle, bay, board), or by
/// urgency (`order=urgency`), each with its urgency in `attention`.
#[utoipa::path(get, path = "/api/shelves", tag = "shelves", params(ShelfFilter), responses((status = 200, body = ShelfPage), (status = 400, body = ErrorBody)))]
pub(super) async fn list_shelves(State(s): State<AppState>, filter: Result<Query<ShelfFilter>, QueryRejection>) -> ApiResult {
    let Query(filter) = filter?;
    json(s.call::<ShelfPage>(Request::ListShelves(filter.into_query()?)).await?)
}

/// One shelf location.
#[utoipa::path(get, path = "/api/shelves/{store}/{aisle}/{bay}/{board}", tag = "shelves",
    params(("store" = String, Path), ("aisle" = u16, Path), ("bay" = u16, Path), ("board" = u8, Path)),
    responses((status = 200, body = ShelfRecord), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn one_shelf(State(s): State<AppState>, path: Result<Path<(String, u16, u16, u8)>, PathRejection>) -> ApiResult {
    let Path((store, aisle, bay, board)) = path.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let store = StoreId::new(store).map_err(|e| ApiError::bad_request(e.to_string()))?;
    json(s.call::<ShelfRecord>(Request::GetShelf(ShelfId { store, aisle, bay, board })).await?)
}

/// A shelf's fill over time: each time its contents were learned (a
/// placement, a job's end, an audit), oldest first, the newest 120.
#[utoipa::path(get, path = "/api/shelves/{store}/{aisle}/{bay}/{board}/history", tag = "shelves",
    params(("store" = String, Path), ("aisle" = u16, Path), ("bay" = u16, Path), ("board" = u8, Path)),
    responses((status = 200, body = ShelfHistory), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn shelf_history(State(s): State<AppState>, path: Result<Path<(String, u16, u16, u8)>, PathRejection>) -> ApiResult {
    let Path((store, aisle, bay, board)) = path.map_err(|e| ApiError::bad_request(e.body_text()))?;
    let store = StoreId::new(store).map_err(|e| ApiError::bad_request(e.to_string()))?;
    json(s.call::<ShelfHistory>(Request::GetShelfHistory(ShelfId { store, aisle, bay, board })).await?)
}

/// Which known shelves to audit.
#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct ScanBody {
    store: String,
    aisle: Option<u16>,
    bay: Option<u16>,
    board: Option<u8>,
}

#[derive(Serialize, ToSchema)]
pub(super) struct ScanQueued {
    /// One audit job per shelf (at most 500 a request).
    jobs: Vec<JobId>,
}

/// Audit the known shelves of a store (or of one aisle, bay or board): a
/// robot perceives each, without arm motion, and a shelf found below the
/// store's `restock_below` gets a fill job.
#[utoipa::path(post, path = "/api/scans", tag = "shelves", request_body = ScanBody,
    responses((status = 201, body = ScanQueued), (status = 400, body = ErrorBody), (status = 404, description = "No known shelf matches", body = ErrorBody)))]
pub(super) async fn scan(State(s): State<AppState>, body: Result<Json<ScanBody>, JsonRejection>) -> ApiResult {
    let Json(b) = body?;
    let store = StoreId::new(b.store).map_err(|e| ApiError::bad_request(e.to_string()))?;
    let query = ShelfQuery {
        store: Some(store),
        aisle: b.aisle,
        bay: b.bay,
        board: b.board,
        below: None,
        offset: 0,
        limit: MAX_SHELF_PAGE,
        order: protocol::ShelfOrder::Location,
    };
    let jobs = s.call::<Vec<JobId>>(Request::Scan(query)).await?;
    Ok((StatusCode::CREATED, Json(ScanQueued { jobs })).into_response())
}
