//! What the coordinator remembers over time, for the dashboard's charts:
//! each shelf's fill as it was learned ([`ShelfHistory`]), and per store
//! and per robot a bounded series sampled at a fixed interval
//! ([`FleetHistory`]).
//!
//! The series share one clock: sample `i` of every series was taken at
//! `first_ms + i * interval_ms`, so a chart needs no timestamps per point,
//! and a store or robot that was not there yet has `null` (or 0 placed).

use serde::{Deserialize, Serialize};

use crate::shelf::{SeenBy, ShelfId, MAX_SHELF_SLOTS};
use crate::validate::{bounded_len, Validate, ValidationError};
use crate::{RobotId, StoreId, TimestampMs};

/// Most points a shelf's history keeps: the newest.
pub const MAX_SHELF_HISTORY: usize = 120;

/// One moment a shelf's contents were learned.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FillPoint {
    pub at_ms: TimestampMs,
    /// Goal slots known filled, of `slots`.
    pub filled: u16,
    pub slots: u16,
    /// The job or audit that told (none for a shelf's first record).
    pub seen_by: Option<SeenBy>,
}

/// A shelf's fill over time, oldest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct ShelfHistory {
    pub shelf: ShelfId,
    pub points: Vec<FillPoint>,
}

impl ShelfHistory {
    /// Appends `point` unless it tells nothing new (the same fill from the
    /// same source as the last point), dropping the oldest past
    /// [`MAX_SHELF_HISTORY`]. Returns whether the history changed.
    pub fn record(&mut self, point: FillPoint) -> bool {
        if let Some(last) = self.points.last() {
            let same_fill = last.filled == point.filled && last.slots == point.slots;
            // An audit that confirms the fill is still worth a point: it
            // says when the shelf was last looked at.
            let audit = matches!(point.seen_by, Some(SeenBy::Audit { .. })) && last.seen_by != point.seen_by;
            if same_fill && !audit {
                return false;
            }
        }
        self.points.push(point);
        if self.points.len() > MAX_SHELF_HISTORY {
            let excess = self.points.len() - MAX_SHELF_HISTORY;
            self.points.drain(..excess);
        }
        true
    }
}

impl Validate for ShelfHistory {
    fn validate(&self) -> Result<(), ValidationError> {
        self.shelf.store.validate()?;
        bounded_len("points", self.points.len(), MAX_SHELF_HISTORY)?;
        for point in &self.points {
            if usize::from(point.slots) > MAX_SHELF_SLOTS || point.filled > point.slots {
                return Err(ValidationError::Invalid { field: "points", reason: format!("{} of {} slots filled", point.filled, point.slots) });
            }
        }
        Ok(())
    }
}

/// A store's series.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct StoreSeries {
    pub store: StoreId,
    /// Mean fill of the store's known shelves, in percent (`null`: no
    /// shelf known yet).
    pub fill_pct: Vec<Option<f32>>,
    /// Items placed in the interval that ends at each sample.
    pub placed: Vec<u32>,
    /// Shelves below the store's restocking threshold with no job open.
    pub to_restock: Vec<u32>,
}

/// A robot's series.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct RobotSeries {
    pub robot: RobotId,
    pub store: StoreId,
    /// Charge in percent (`null`: offline or not known then).
    pub battery_pct: Vec<Option<u8>>,
}

/// The fleet's charts: every series has `samples` values, sample `i` taken
/// at `first_ms + i * interval_ms`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
pub struct FleetHistory {
    pub interval_ms: u64,
    pub first_ms: TimestampMs,
    pub samples: u32,
    pub stores: Vec<StoreSeries>,
    pub robots: Vec<RobotSeries>,
}

/// Most samples a series keeps (a week at one a minute).
pub const MAX_HISTORY_SAMPLES: usize = 10_080;

/// Most robot series one answer carries.
pub const MAX_ROBOT_SERIES: usize = 20_000;

impl Validate for FleetHistory {
    fn validate(&self) -> Result<(), ValidationError> {
        let samples = self.samples as usize;
        bounded_len("samples", samples, MAX_HISTORY_SAMPLES)?;
        bounded_len("stores", self.stores.len(), crate::messages::coordinator_to_client::MAX_LAYOUTS)?;
        bounded_len("robots", self.robots.len(), MAX_ROBOT_SERIES)?;
        let uneven = |field: &'static str, len: usize| {
            if len == samples {
                Ok(())
            } else {
                Err(ValidationError::Invalid { field, reason: format!("{len} values for {samples} samples") })
            }
        };
        for series in &self.stores {
            series.store.validate()?;
            uneven("fill_pct", series.fill_pct.len())?;
            uneven("placed", series.placed.len())?;
            uneven("to_restock", series.to_restock.len())?;
        }
        for series in &self.robots {
            series.robot.validate()?;
            series.store.validate()?;
            uneven("battery_pct", series.battery_pct.len())?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shelf() -> ShelfId {
        ShelfId { store: StoreId::new("store-a").unwrap(), aisle: 1, bay: 1, board: 1 }
    }

    fn audit(n: u64) -> Option<SeenBy> {
        Some(SeenBy::Audit { job: crate::JobId::new(format!("job-{n}")).unwrap(), robot: RobotId::new("fetch-1").unwrap() })
    }

    #[test]
    fn a_shelf_history_keeps_changes_and_audits_and_only_the_newest() {
        let mut history = ShelfHistory { shelf: shelf(), points: Vec::new() };
        assert!(history.record(FillPoint { at_ms: 1, filled: 0, slots: 12, seen_by: None }));
        assert!(!history.record(FillPoint { at_ms: 2, filled: 0, slots: 12, seen_by: None }), "nothing new");
        assert!(history.record(FillPoint { at_ms: 3, filled: 0, slots: 12, seen_by: audit(1) }), "an audit that confirms still counts");
        assert!(!history.record(FillPoint { at_ms: 4, filled: 0, slots: 12, seen_by: audit(1) }), "the same audit twice");
        for i in 0..(MAX_SHELF_HISTORY as u64 + 10) {
            history.record(FillPoint { at_ms: 10 + i, filled: (i % 12) as u16 + 1, slots: 12, seen_by: None });
        }
        assert_eq!(history.points.len(), MAX_SHELF_HISTORY);
        assert_eq!(history.points.last().unwrap().at_ms, 10 + MAX_SHELF_HISTORY as u64 + 9, "the newest kept");
    }
}
