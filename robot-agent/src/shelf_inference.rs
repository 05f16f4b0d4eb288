//! Programs from a stocked shelf (paper Sec. III-F, reuse): the user sets
//! up a full or partial arrangement, the robot perceives it, and every
//! product it sees becomes a demonstration. Goal inference then ranks the
//! arrangements exactly as after drag-and-drop demonstrations; the user
//! selects or specifies and confirms as usual.
//!
//! The user says whether the shelf is fully or partly stocked. A full shelf
//! is the whole arrangement, so its counts are specifications too (one row
//! on a board deep enough for more is "one row", not the start of "fill the
//! depth"); a partial one only demonstrates, and the suggestions complete
//! it.

use std::sync::Arc;

use goal_inference::{HypothesisSpace, Prior, TeachingSession};
use protocol::teach::{Parameter, Placement, RowClass, TeachStep, TeachView, Value};
use protocol::{Product, ShelfGeometry};
use serde::Serialize;
use thiserror::Error;

use crate::perception::{ObjectKind, Perception};

/// Why a perceived shelf could not be taught from.
#[derive(Debug, Error)]
pub enum InferShelfError {
    #[error("no {product} on any surface in view ({unknown} unknown objects)")]
    NoProducts { product: String, unknown: usize },
    #[error("the teaching session refused the shelf: {0}")]
    Session(String),
}

pub use protocol::teach::Stocking;

/// What the perceived shelf teaches.
#[derive(Debug, Clone, Serialize)]
pub struct ShelfInference {
    /// The surface taught from (the one holding the most products).
    pub surface: usize,
    /// The shelf as seen: the surface's extent in view.
    pub shelf: ShelfGeometry,
    pub stocking: Stocking,
    /// Every product on it, as a demonstration (shelf frame).
    pub demonstrations: Vec<Placement>,
    /// Products that could not be demonstrated (off the board in view),
    /// with the reason.
    pub skipped: Vec<String>,
    /// Unknown objects on that surface (not taught from).
    pub unknown_objects: usize,
    /// τ_M and the four most likely arrangements, as after the same
    /// demonstrations by hand.
    pub view: TeachView,
    /// The suggestions' indices in the hypothesis space, best first.
    pub ranked: Vec<usize>,
}

/// A teaching session seeded from `perception` of `product`, and what it
/// shows. `clearance_m`: the height above the board (the perceived frame
/// cannot tell where the next board is when it is out of view).
pub fn infer_shelf(
    perception: &Perception,
    product: &Product,
    space: Arc<HypothesisSpace>,
    prior: Arc<Prior>,
    clearance_m: f64,
    stocking: Stocking,
) -> Result<(TeachingSession, ShelfInference), InferShelfError> {
    let products_on = |s: usize| perception.objects.iter().filter(|o| o.surface == s && o.kind == ObjectKind::Product).count();
    let surface = (0..perception.surfaces.len()).max_by_key(|&s| (products_on(s), std::cmp::Reverse(s))).filter(|&s| products_on(s) > 0).ok_or_else(|| {
        InferShelfError::NoProducts { product: product.name.clone(), unknown: perception.objects.iter().filter(|o| o.kind == ObjectKind::Unknown).count() }
    })?;
    let board = &perception.surfaces[surface];
    let on_board: Vec<Placement> = perception
        .objects
        .iter()
        .filter(|o| o.surface == surface && o.kind == ObjectKind::Product)
        .map(|o| Placement { x: o.x, y: o.y, theta: o.theta, stack: o.stack })
        .collect();
    // The board in view, at least as deep and wide as what stands on it.
    let deepest = on_board.iter().map(|p| p.y + product.depth_m / 2.0).fold(board.depth_m, f64::max);
    let widest = on_board.iter().map(|p| p.x + product.width_m / 2.0).fold(board.width_m, f64::max);
    let shelf = ShelfGeometry { width_m: widest, depth_m: deepest, clearance_m };
    let mut session = TeachingSession::new(space.clone(), prior, product.clone(), shelf).map_err(|e| InferShelfError::Session(e.to_string()))?;
    let mut demonstrations = Vec::new();
    let mut skipped = Vec::new();
    for placement in on_board {
        match session.demonstrate(placement) {
            Ok(_) => demonstrations.push(placement),
            Err(e) => skipped.push(format!("({:.3}, {:.3}, stack {}): {e}", placement.x, placement.y, placement.stack)),
        }
    }
    if stocking == Stocking::Full && !demonstrations.is_empty() {
        specify_counts(&mut session, product, &shelf)?;
    }
    let ranked = session.ranking().top(&space, protocol::teach::SUGGESTIONS).into_iter().map(|s| s.index).collect();
    let unknown_objects = perception.objects.iter().filter(|o| o.surface == surface && o.kind == ObjectKind::Unknown).count();
    let view = session.view();
    Ok((session, ShelfInference { surface, shelf, stocking, demonstrations, skipped, unknown_objects, view, ranked }))
}

/// A full shelf's counts as specifications: its columns and stacks, and
/// "one row" when a single row stands on a board with room for another.
pub(crate) fn specify_counts(session: &mut TeachingSession, product: &Product, shelf: &ShelfGeometry) -> Result<(), InferShelfError> {
    let seen = session.view().observation;
    let room_for_another_row = shelf.depth_m >= 2.0 * product.depth_m;
    let rows = if seen.rows == 1 && room_for_another_row { RowClass::One } else { RowClass::Fill };
    let steps =
        [(Parameter::Rows, Value::Rows(rows)), (Parameter::Columns, Value::Count(seen.columns.max(1))), (Parameter::Stacks, Value::Count(seen.stacks.max(1)))];
    for (parameter, value) in steps {
        session
            .step(TeachStep::Specify { parameter, value })
            .map_err(|e| InferShelfError::Session(format!("the full shelf's {parameter:?} {value:?}: {e}")))?;
    }
    Ok(())
}
