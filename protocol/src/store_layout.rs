//! A store's layout: its aisles, their bays and each bay's boards, with
//! every board's free space. The coordinator checks jobs against it (a
//! job names a board the store has, and no more items than fit there),
//! keeps shelf records only for its boards, and audits only them.
//!
//! As a file (`coordinator layout import FILE`, `PUT /api/stores/{store}/layout`):
//!
//! ```json
//! { "store": "store-1",
//!   "aisles": [ { "aisle": 1, "bays": [ { "bay": 1, "boards": [
//!       { "board": 1, "geometry": { "width_m": 1.0, "depth_m": 0.4, "clearance_m": 0.35 } } ] } ] } ] }
//! ```

use serde::{Deserialize, Serialize};

use crate::arrangement::ShelfGeometry;
use crate::ids::StoreId;
use crate::validate::{bounded_len, Validate, ValidationError};

/// Most aisles a store's layout has.
pub const MAX_AISLES: usize = 500;
/// Most bays one aisle has.
pub const MAX_BAYS: usize = 200;
/// Most boards one bay has.
pub const MAX_BOARDS: usize = 16;
/// Most boards a whole store has (a large supermarket has a few thousand).
pub const MAX_STORE_BOARDS: usize = 20_000;

/// One board of a bay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct BoardLayout {
    pub board: u8,
    pub geometry: ShelfGeometry,
}

/// One bay of an aisle: its boards, bottom to top.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct BayLayout {
    pub bay: u16,
    pub boards: Vec<BoardLayout>,
}

/// One aisle: its bays, from the aisle's start.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct AisleLayout {
    pub aisle: u16,
    pub bays: Vec<BayLayout>,
}

/// A store and every board in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct StoreLayout {
    pub store: StoreId,
    pub aisles: Vec<AisleLayout>,
}

/// Why a location is not in a store's layout, worded for the person who
/// named it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NotInLayout {
    #[error("store {store} has no aisle {aisle} (its aisles: {known})")]
    Aisle { store: StoreId, aisle: u16, known: String },
    #[error("aisle {aisle} of store {store} has no bay {bay} (its bays: {known})")]
    Bay { store: StoreId, aisle: u16, bay: u16, known: String },
    #[error("bay {bay} of aisle {aisle} in store {store} has no board {board} (its boards: {known})")]
    Board { store: StoreId, aisle: u16, bay: u16, board: u8, known: String },
}

/// "1–12" for a run of numbers, "1, 3, 7" otherwise (at most a few shown).
fn numbers(values: impl Iterator<Item = u32>) -> String {
    let mut all: Vec<u32> = values.collect();
    all.sort_unstable();
    match (all.first(), all.last()) {
        (None, _) | (_, None) => "none".into(),
        (Some(a), Some(b)) if (b - a) as usize + 1 == all.len() && all.len() > 2 => format!("{a}–{b}"),
        _ if all.len() > 8 => format!("{} and {} more", all[..6].iter().map(u32::to_string).collect::<Vec<_>>().join(", "), all.len() - 6),
        _ => all.iter().map(u32::to_string).collect::<Vec<_>>().join(", "),
    }
}

impl StoreLayout {
    /// A store of `aisles` × `bays` × `boards` identical boards, numbered
    /// from 1 (the demo's stores, and tests).
    pub fn uniform(store: StoreId, aisles: u16, bays: u16, boards: u8, geometry: ShelfGeometry) -> Self {
        let bay = |bay| BayLayout { bay, boards: (1..=boards).map(|board| BoardLayout { board, geometry }).collect() };
        StoreLayout { store, aisles: (1..=aisles).map(|aisle| AisleLayout { aisle, bays: (1..=bays).map(bay).collect() }).collect() }
    }

    /// The geometry of board `board` of bay `bay` in aisle `aisle`, or
    /// which part of that location the store lacks.
    pub fn board(&self, aisle: u16, bay: u16, board: u8) -> Result<&ShelfGeometry, NotInLayout> {
        let store = self.store.clone();
        let a = self.aisles.iter().find(|a| a.aisle == aisle).ok_or_else(|| NotInLayout::Aisle {
            store: store.clone(),
            aisle,
            known: numbers(self.aisles.iter().map(|a| u32::from(a.aisle))),
        })?;
        let b = a.bays.iter().find(|b| b.bay == bay).ok_or_else(|| NotInLayout::Bay {
            store: store.clone(),
            aisle,
            bay,
            known: numbers(a.bays.iter().map(|b| u32::from(b.bay))),
        })?;
        b.boards.iter().find(|s| s.board == board).map(|s| &s.geometry).ok_or_else(|| NotInLayout::Board {
            store,
            aisle,
            bay,
            board,
            known: numbers(b.boards.iter().map(|s| u32::from(s.board))),
        })
    }

    /// Every board: (aisle, bay, board, geometry), in location order.
    pub fn boards(&self) -> impl Iterator<Item = (u16, u16, u8, &ShelfGeometry)> {
        self.aisles.iter().flat_map(|a| a.bays.iter().flat_map(move |b| b.boards.iter().map(move |s| (a.aisle, b.bay, s.board, &s.geometry))))
    }

    pub fn board_count(&self) -> usize {
        self.aisles.iter().map(|a| a.bays.iter().map(|b| b.boards.len()).sum::<usize>()).sum()
    }
}

fn unique<T: PartialEq>(field: &'static str, values: &[T], what: impl Fn(&T) -> String) -> Result<(), ValidationError> {
    for (i, v) in values.iter().enumerate() {
        if values[..i].contains(v) {
            return Err(ValidationError::Invalid { field, reason: format!("{} is listed twice", what(v)) });
        }
    }
    Ok(())
}

impl Validate for StoreLayout {
    fn validate(&self) -> Result<(), ValidationError> {
        self.store.validate()?;
        bounded_len("aisles", self.aisles.len(), MAX_AISLES)?;
        unique("aisles", &self.aisles.iter().map(|a| a.aisle).collect::<Vec<_>>(), |a| format!("aisle {a}"))?;
        for aisle in &self.aisles {
            bounded_len("bays", aisle.bays.len(), MAX_BAYS)?;
            unique("bays", &aisle.bays.iter().map(|b| b.bay).collect::<Vec<_>>(), |b| format!("bay {b} of aisle {}", aisle.aisle))?;
            for bay in &aisle.bays {
                bounded_len("boards", bay.boards.len(), MAX_BOARDS)?;
                unique("boards", &bay.boards.iter().map(|s| s.board).collect::<Vec<_>>(), |s| format!("board {s} of aisle {} bay {}", aisle.aisle, bay.bay))?;
                for board in &bay.boards {
                    board.geometry.validate()?;
                }
            }
        }
        bounded_len("boards in the store", self.board_count(), MAX_STORE_BOARDS)?;
        if self.board_count() == 0 {
            return Err(ValidationError::Empty { field: "boards" });
        }
        Ok(())
    }
}

/// One store's layout in a listing, with its shelves by urgency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct LayoutSummary {
    pub store: StoreId,
    pub aisles: u16,
    pub boards: u32,
    #[serde(default)]
    pub shelves: UrgencyCounts,
}

/// How many of a store's shelves are at each urgency
/// ([`crate::shelf::Urgency`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct UrgencyCounts {
    pub restock: u32,
    pub restocking: u32,
    pub check: u32,
    pub ok: u32,
}

impl UrgencyCounts {
    pub fn add(&mut self, urgency: crate::shelf::Urgency) {
        use crate::shelf::Urgency::*;
        match urgency {
            Restock => self.restock += 1,
            Restocking => self.restocking += 1,
            Check => self.check += 1,
            Ok => self.ok += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> StoreLayout {
        StoreLayout::uniform(StoreId::new("store-1").unwrap(), 3, 4, 2, ShelfGeometry::default())
    }

    #[test]
    fn a_location_outside_the_layout_names_what_is_missing() {
        let layout = store();
        assert!(layout.board(2, 4, 1).is_ok());
        assert_eq!(layout.board(4000, 1, 1).unwrap_err().to_string(), "store store-1 has no aisle 4000 (its aisles: 1–3)");
        assert_eq!(layout.board(1, 9, 1).unwrap_err().to_string(), "aisle 1 of store store-1 has no bay 9 (its bays: 1–4)");
        assert_eq!(layout.board(1, 1, 3).unwrap_err().to_string(), "bay 1 of aisle 1 in store store-1 has no board 3 (its boards: 1, 2)");
        assert_eq!(layout.board_count(), 24);
        assert_eq!(layout.boards().count(), 24);
    }

    #[test]
    fn a_layout_listing_a_board_twice_or_none_is_invalid() {
        let mut layout = store();
        assert!(layout.validate().is_ok());
        let first = layout.aisles[0].bays[0].boards[0].clone();
        layout.aisles[0].bays[0].boards.push(first);
        assert!(layout.validate().unwrap_err().to_string().contains("listed twice"));
        let empty = StoreLayout { store: StoreId::new("s").unwrap(), aisles: Vec::new() };
        assert!(empty.validate().is_err());
    }

    #[test]
    fn the_documented_file_parses() {
        let text = r#"{ "store": "store-1",
          "aisles": [ { "aisle": 1, "bays": [ { "bay": 1, "boards": [
              { "board": 1, "geometry": { "width_m": 1.0, "depth_m": 0.4, "clearance_m": 0.35 } } ] } ] } ] }"#;
        let layout: StoreLayout = serde_json::from_str(text).unwrap();
        layout.validate().unwrap();
        assert_eq!(layout.board(1, 1, 1).unwrap().depth_m, 0.4);
    }
}
