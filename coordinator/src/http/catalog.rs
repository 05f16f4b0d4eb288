//! The fleet's catalogue: the learned prior, the products to teach, and
//! arrangements laid out on a shelf for pictures.

use std::collections::BTreeMap;

use axum::extract::rejection::JsonRejection;
use axum::extract::State;
use axum::Json;
use protocol::messages::client_to_coordinator::Request;
use protocol::messages::coordinator_to_client::{FleetPrior, ProgramSummary};
use protocol::{Arrangement, Product, ShelfGeometry, ShelfProgram, Slot, Validate};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::error::{json, ApiError, ApiResult, ErrorBody};
use super::AppState;

/// The fleet's prior over arrangements, learned from confirmed programs.
#[utoipa::path(get, path = "/api/priors", tag = "fleet", responses((status = 200, body = FleetPrior)))]
pub(super) async fn priors(State(s): State<AppState>) -> ApiResult {
    json(s.call::<FleetPrior>(Request::GetPrior).await?)
}

/// Products to teach: the Table II catalogue and every product of a program.
#[utoipa::path(get, path = "/api/products", tag = "fleet", responses((status = 200, body = Vec<Product>)))]
pub(super) async fn products(State(s): State<AppState>) -> ApiResult {
    let mut by_name: BTreeMap<String, Product> = protocol::product::table_ii_products().into_iter().map(|p| (p.name.clone(), p)).collect();
    for summary in s.call::<Vec<ProgramSummary>>(Request::ListPrograms).await? {
        let p = s.call::<ShelfProgram>(Request::GetProgram { id: summary.id, version: None }).await?;
        by_name.insert(p.product.name.clone(), p.product);
    }
    json(by_name.into_values().collect::<Vec<_>>())
}

#[derive(Debug, Deserialize, ToSchema)]
pub(super) struct LayoutRequest {
    goal: Arrangement,
    product: Product,
    shelf: ShelfGeometry,
}

/// An arrangement laid out on a shelf, for pictures.
#[derive(Debug, Serialize, ToSchema)]
pub(super) struct Picture {
    arrangement: Arrangement,
    /// The arrangement in words.
    label: String,
    /// Goal slots, back row first, bottom stack first (the filling order).
    slots: Vec<Slot>,
    /// Why the arrangement does not fit the shelf, if it does not.
    error: Option<String>,
}

pub(super) fn picture(goal: Arrangement, product: &Product, shelf: &ShelfGeometry) -> Picture {
    let (slots, error) = match goal.slots(product, shelf) {
        Ok(slots) => (slots, None),
        Err(e) => (Vec::new(), Some(e.to_string())),
    };
    Picture { arrangement: goal, label: goal.to_string(), slots, error }
}

/// The goal slots of an arrangement of a product on a shelf.
#[utoipa::path(post, path = "/api/layout", tag = "fleet", request_body = LayoutRequest, responses((status = 200, body = Picture), (status = 400, body = ErrorBody)))]
pub(super) async fn layout(body: Result<Json<LayoutRequest>, JsonRejection>) -> ApiResult {
    let Json(r) = body?;
    r.goal.validate().and_then(|_| r.product.validate()).and_then(|_| r.shelf.validate()).map_err(|e| ApiError::bad_request(e.to_string()))?;
    json(picture(r.goal, &r.product, &r.shelf))
}
