//! Shelf locations as the coordinator knows them: the program stocked there,
//! its goal slots, what was last seen filled, and by whom.
//!
//! A shelf record is kept per location (store, aisle, bay, board) and
//! updated from what robots report: the slots a restocking job placed, and
//! "every slot" when a fill job completes. Listing is paged and filtered
//! like jobs, so the dashboard never rebuilds shelves from job history.

use serde::{Deserialize, Serialize};

use crate::arrangement::ShelfGeometry;
use crate::ids::{JobId, RobotId, StoreId};
use crate::messages::robot_to_coordinator::SlotIndex;
use crate::program::ProgramRef;
use crate::validate::{bounded_len, in_range, text, Validate, ValidationError};
use crate::TimestampMs;

/// Most shelves one listing page returns.
pub const MAX_SHELF_PAGE: u32 = 500;
/// Most goal slots a shelf has (a job's largest quantity).
pub const MAX_SHELF_SLOTS: usize = crate::job::MAX_QUANTITY as usize;

/// Where a shelf is: one board of one bay of one aisle of a store.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfId {
    pub store: StoreId,
    pub aisle: u16,
    pub bay: u16,
    pub board: u8,
}

impl std::fmt::Display for ShelfId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}/{}/{}", self.store, self.aisle, self.bay, self.board)
    }
}

impl ShelfId {
    /// The storage key: sorts by store, then aisle, bay and board.
    pub fn key(&self) -> Vec<u8> {
        let mut key = self.store.as_str().as_bytes().to_vec();
        key.push(0);
        key.extend_from_slice(&self.aisle.to_be_bytes());
        key.extend_from_slice(&self.bay.to_be_bytes());
        key.push(self.board);
        key
    }
}

/// What last told the coordinator about a shelf's contents.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub enum SeenBy {
    /// A restocking job's reports.
    Job { job: JobId, robot: RobotId },
    /// An audit: the robot perceived the board.
    Audit { job: JobId, robot: RobotId },
}

/// One shelf location and what is known to stand on it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfRecord {
    pub id: ShelfId,
    pub geometry: ShelfGeometry,
    /// The program stocked here (the newest job's).
    pub program: ProgramRef,
    /// Its product's name, for listings.
    pub product: String,
    /// Goal slots of the program's arrangement on this shelf.
    pub slots: u16,
    /// Slots known to be filled, sorted.
    pub filled: Vec<SlotIndex>,
    /// `filled` / `slots` (0 for a shelf without slots).
    pub fill_ratio: f32,
    /// When the contents were last learned, and from what.
    pub seen_ms: TimestampMs,
    pub seen_by: Option<SeenBy>,
    /// The job restocking the shelf now, if any.
    pub active_job: Option<JobId>,
    /// From the last audit: goal slots out of the camera's view, items
    /// standing off their slot, and objects that are not the product.
    #[serde(default)]
    pub hidden: Vec<SlotIndex>,
    #[serde(default)]
    pub off_slot: Vec<SlotIndex>,
    #[serde(default)]
    pub foreign: u16,
    /// From the last audit: goal slots whose item stands with its label
    /// turned away.
    #[serde(default)]
    pub label_turned: Vec<SlotIndex>,
}

impl ShelfRecord {
    /// Records `slot` as filled; `false` if it already was.
    pub fn fill(&mut self, slot: SlotIndex) -> bool {
        match self.filled.binary_search_by_key(&(slot.row, slot.column, slot.stack), |s| (s.row, s.column, s.stack)) {
            Ok(_) => false,
            Err(at) if self.filled.len() < MAX_SHELF_SLOTS => {
                self.filled.insert(at, slot);
                self.update_ratio();
                true
            }
            Err(_) => false,
        }
    }

    /// Replaces the known contents.
    pub fn set_filled(&mut self, mut filled: Vec<SlotIndex>) {
        filled.sort_by_key(|s| (s.row, s.column, s.stack));
        filled.dedup();
        filled.truncate(MAX_SHELF_SLOTS);
        self.filled = filled;
        self.update_ratio();
    }

    fn update_ratio(&mut self) {
        self.fill_ratio = if self.slots == 0 { 0.0 } else { (self.filled.len() as f32 / f32::from(self.slots)).min(1.0) };
    }
}

impl Validate for ShelfRecord {
    fn validate(&self) -> Result<(), ValidationError> {
        self.id.store.validate()?;
        self.geometry.validate()?;
        text("product", &self.product, 200)?;
        in_range("slots", self.slots.into(), 0.0, MAX_SHELF_SLOTS as f64)?;
        bounded_len("filled", self.filled.len(), MAX_SHELF_SLOTS)?;
        bounded_len("hidden", self.hidden.len(), MAX_SHELF_SLOTS)?;
        bounded_len("off_slot", self.off_slot.len(), MAX_SHELF_SLOTS)?;
        bounded_len("label_turned", self.label_turned.len(), MAX_SHELF_SLOTS)?;
        in_range("fill_ratio", self.fill_ratio.into(), 0.0, 1.0)
    }
}

/// Which shelves a listing returns: filters, then one page.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfQuery {
    pub store: Option<StoreId>,
    pub aisle: Option<u16>,
    pub bay: Option<u16>,
    pub board: Option<u8>,
    /// Only shelves filled below this ratio (0 to 1).
    pub below: Option<f32>,
    pub offset: u32,
    /// 1 to [`MAX_SHELF_PAGE`].
    pub limit: u32,
    #[serde(default)]
    pub order: ShelfOrder,
}

/// How a shelf listing is ordered.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum ShelfOrder {
    /// Store, aisle, bay, board.
    #[default]
    Location,
    /// What needs someone first ([`Urgency`]), then the emptiest.
    Urgency,
}

impl ShelfOrder {
    pub fn parse(text: &str) -> Result<Self, String> {
        match text {
            "location" => Ok(ShelfOrder::Location),
            "urgency" => Ok(ShelfOrder::Urgency),
            other => Err(format!("order {other:?}: location or urgency")),
        }
    }
}

/// How much a shelf needs someone, most first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Urgency {
    /// Below its store's `restock_below`, and no job is open for it.
    Restock,
    /// Below the threshold; a job is restocking it.
    Restocking,
    /// Filled enough, but the last audit found items off their slots or
    /// objects that are not the product.
    Check,
    Ok,
}

impl Urgency {
    pub fn name(self) -> &'static str {
        match self {
            Urgency::Restock => "restock",
            Urgency::Restocking => "restocking",
            Urgency::Check => "check",
            Urgency::Ok => "ok",
        }
    }
}

/// A shelf's urgency with the words for it ("38 % full, below the
/// store's 70 %, and no job is open").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfAttention {
    pub urgency: Urgency,
    pub reason: String,
}

impl ShelfQuery {
    pub fn matches(&self, shelf: &ShelfRecord) -> bool {
        let id = &shelf.id;
        self.store.as_ref().is_none_or(|s| &id.store == s)
            && self.aisle.is_none_or(|a| id.aisle == a)
            && self.bay.is_none_or(|b| id.bay == b)
            && self.board.is_none_or(|b| id.board == b)
            && self.below.is_none_or(|r| shelf.fill_ratio < r)
    }
}

impl Validate for ShelfQuery {
    fn validate(&self) -> Result<(), ValidationError> {
        if let Some(store) = &self.store {
            store.validate()?;
        }
        if let Some(below) = self.below {
            in_range("below", below.into(), 0.0, 1.0)?;
        }
        in_range("limit", self.limit.into(), 1.0, MAX_SHELF_PAGE.into())
    }
}

/// One page of a shelf listing, in location order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfPage {
    /// Shelves matching the query's filters.
    pub total: u32,
    pub offset: u32,
    pub shelves: Vec<ShelfRecord>,
    /// Each shelf's urgency, in the order of `shelves`.
    #[serde(default)]
    pub attention: Vec<ShelfAttention>,
}

impl Validate for ShelfPage {
    fn validate(&self) -> Result<(), ValidationError> {
        bounded_len("shelves", self.shelves.len(), MAX_SHELF_PAGE as usize)?;
        bounded_len("attention", self.attention.len(), MAX_SHELF_PAGE as usize)?;
        self.attention.iter().try_for_each(|a| text("attention.reason", &a.reason, 500))?;
        self.shelves.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::ProgramId;

    fn record() -> ShelfRecord {
        ShelfRecord {
            id: ShelfId { store: StoreId::new("store-a").unwrap(), aisle: 3, bay: 2, board: 1 },
            geometry: ShelfGeometry::default(),
            program: ProgramRef { id: ProgramId::new("cans").unwrap(), version: 1 },
            product: "tin can".into(),
            slots: 4,
            filled: Vec::new(),
            fill_ratio: 0.0,
            seen_ms: 0,
            seen_by: None,
            active_job: None,
            hidden: Vec::new(),
            off_slot: Vec::new(),
            foreign: 0,
            label_turned: Vec::new(),
        }
    }

    #[test]
    fn filling_counts_each_slot_once_and_keeps_the_ratio() {
        let mut shelf = record();
        let slot = |column| SlotIndex { row: 0, column, stack: 0 };
        assert!(shelf.fill(slot(2)));
        assert!(shelf.fill(slot(0)));
        assert!(!shelf.fill(slot(2)));
        assert_eq!(shelf.filled, [slot(0), slot(2)]);
        assert_eq!(shelf.fill_ratio, 0.5);
        shelf.set_filled(vec![slot(3), slot(1), slot(3)]);
        assert_eq!(shelf.filled, [slot(1), slot(3)]);
        assert!(shelf.validate().is_ok());
    }

    #[test]
    fn keys_sort_by_location() {
        let id = |aisle, bay, board| ShelfId { store: StoreId::new("store-a").unwrap(), aisle, bay, board };
        let mut ids = vec![id(10, 1, 1), id(2, 5, 1), id(2, 1, 3), id(2, 1, 1)];
        ids.sort_by_key(ShelfId::key);
        assert_eq!(ids, [id(2, 1, 1), id(2, 1, 3), id(2, 5, 1), id(10, 1, 1)]);
    }

    #[test]
    fn a_query_filters_and_bounds_its_page() {
        let shelf = ShelfRecord { fill_ratio: 0.5, ..record() };
        assert!(ShelfQuery { below: Some(0.7), limit: 10, ..Default::default() }.matches(&shelf));
        assert!(!ShelfQuery { below: Some(0.5), limit: 10, ..Default::default() }.matches(&shelf));
        assert!(!ShelfQuery { aisle: Some(4), limit: 10, ..Default::default() }.matches(&shelf));
        assert!(ShelfQuery { limit: 0, ..Default::default() }.validate().is_err());
        assert!(ShelfQuery { below: Some(1.5), limit: 10, ..Default::default() }.validate().is_err());
    }
}
