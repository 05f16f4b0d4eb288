//! `/api/chain`: what this site knows of its chain: the library's size and
//! fingerprint, the conflicts an admin has to settle (one program version
//! made at two sites while they were cut off), and every other site heard
//! from, with the stores it serves.

use axum::extract::State;
use protocol::messages::client_to_coordinator::Request;
use protocol::ChainStatus;

use super::error::{json, ApiResult};
use super::AppState;

/// This site's view of the chain.
#[utoipa::path(get, path = "/api/chain", tag = "fleet", responses((status = 200, body = ChainStatus)))]
pub(super) async fn chain_status(State(s): State<AppState>) -> ApiResult {
    json(s.call::<ChainStatus>(Request::GetChain).await?)
}
