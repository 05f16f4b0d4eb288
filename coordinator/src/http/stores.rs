//! `/api/stores`: the stores the coordinator knows, by their layouts (the
//! aisles, bays and boards jobs are checked against).

use axum::extract::rejection::JsonRejection;
use axum::extract::State;
use axum::Json;
use protocol::messages::client_to_coordinator::Request;
use protocol::{LayoutSummary, StoreId, StoreLayout};

use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::extract::Id;
use super::AppState;

/// Every store with a layout: its aisles and boards.
#[utoipa::path(get, path = "/api/stores", tag = "fleet", responses((status = 200, body = Vec<LayoutSummary>)))]
pub(super) async fn list_stores(State(s): State<AppState>) -> ApiResult {
    json(s.call::<Vec<LayoutSummary>>(Request::ListLayouts).await?)
}

/// One store's layout.
#[utoipa::path(get, path = "/api/stores/{store}/layout", tag = "fleet", params(("store" = String, Path, description = "Store id")),
    responses((status = 200, body = StoreLayout), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn store_layout(State(s): State<AppState>, Id(store): Id<StoreId>) -> ApiResult {
    json(s.call::<StoreLayout>(Request::GetLayout(store)).await?)
}

/// Set a store's layout, replacing the one it had (admin). The body's
/// store must be the path's.
#[utoipa::path(put, path = "/api/stores/{store}/layout", tag = "fleet", params(("store" = String, Path, description = "Store id")), request_body = StoreLayout,
    responses((status = 200, body = LayoutSummary), (status = 400, body = ErrorBody)))]
pub(super) async fn put_store_layout(State(s): State<AppState>, Id(store): Id<StoreId>, body: Result<Json<StoreLayout>, JsonRejection>) -> ApiResult {
    let Json(layout) = body?;
    if layout.store != store {
        return Err(ApiError::bad_request(format!("the layout is store {}'s, not {store}'s", layout.store)));
    }
    json(s.call::<LayoutSummary>(Request::PutLayout(layout)).await?)
}
