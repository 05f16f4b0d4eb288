//! `/api/stores`: the stores the coordinator knows, by their layouts (the
//! aisles, bays and boards jobs are checked against); `/api/history`:
//! their charts.

use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{Query, State};
use axum::Json;
use protocol::messages::client_to_coordinator::Request;
use protocol::{FleetHistory, LayoutSummary, SiteSummary, StoreId, StoreLayout, MAX_HISTORY_SAMPLES};
use serde::Deserialize;
use utoipa::IntoParams;

use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::extract::Id;
use super::AppState;

/// Every store with a layout: its aisles and boards.
#[utoipa::path(get, path = "/api/stores", tag = "fleet", responses((status = 200, body = Vec<LayoutSummary>)))]
pub(super) async fn list_stores(State(s): State<AppState>) -> ApiResult {
    json(s.call::<Vec<LayoutSummary>>(Request::ListLayouts).await?)
}

/// Each store this coordinator serves, at a glance: robots (online),
/// open jobs, shelves below their restock threshold with no job, and
/// when a robot was last heard from.
#[utoipa::path(get, path = "/api/sites", tag = "fleet", responses((status = 200, body = Vec<SiteSummary>)))]
pub(super) async fn list_sites(State(s): State<AppState>) -> ApiResult {
    json(s.call::<Vec<SiteSummary>>(Request::ListSites).await?)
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

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct HistoryFilter {
    /// One store's series (and its robots'); every store's without it.
    store: Option<String>,
    /// Only the newest this many samples.
    last: Option<u32>,
}

/// The charts: per store its mean shelf fill, items placed per interval
/// and shelves to restock, per robot its charge, sampled every
/// `history_interval_ms` since the coordinator started (the newest
/// `history_samples`). Sample `i` was taken at `first_ms + i * interval_ms`
/// (about); `null` where a store had no shelf or a robot was offline.
#[utoipa::path(get, path = "/api/history", tag = "fleet", params(HistoryFilter),
    responses((status = 200, body = FleetHistory), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody)))]
pub(super) async fn fleet_history(State(s): State<AppState>, filter: Result<Query<HistoryFilter>, QueryRejection>) -> ApiResult {
    let Query(filter) = filter?;
    let store = filter.store.map(StoreId::new).transpose().map_err(|e| ApiError::bad_request(e.to_string()))?;
    if filter.last.is_some_and(|n| n == 0 || n as usize > MAX_HISTORY_SAMPLES) {
        return Err(ApiError::bad_request(format!("last must be between 1 and {MAX_HISTORY_SAMPLES}")));
    }
    json(s.call::<FleetHistory>(Request::GetFleetHistory { store, last: filter.last }).await?)
}
