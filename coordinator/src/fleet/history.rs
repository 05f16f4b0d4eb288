//! What the dashboard charts: each shelf's fill as it was learned (kept
//! in the store with the shelf, [`Fleet::record_fill`]) and, sampled every
//! `history_interval_ms`, each store's mean fill, items placed and shelves
//! to restock, and each robot's charge ([`Charts`], in memory, the newest
//! `history_samples`).
//!
//! Every series of [`Charts`] has one value per sample, so they share one
//! clock and a series that starts late is padded at the front.

use std::collections::{BTreeMap, VecDeque};

use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::{FillPoint, FleetHistory, RobotId, RobotSeries, ShelfHistory, ShelfId, ShelfRecord, StoreId, StoreSeries, TimestampMs, Urgency};

use super::{error, store_error, Fleet};

/// The sampled series, bounded to `capacity` samples each.
#[derive(Debug, Default)]
pub(super) struct Charts {
    capacity: usize,
    /// When each kept sample was taken, oldest first.
    taken: VecDeque<TimestampMs>,
    samples: usize,
    stores: BTreeMap<StoreId, StoreRing>,
    robots: BTreeMap<RobotId, RobotRing>,
    /// Items placed since the last sample, per store.
    placed_since: BTreeMap<StoreId, u32>,
}

#[derive(Debug, Default)]
struct StoreRing {
    fill_pct: VecDeque<Option<f32>>,
    placed: VecDeque<u32>,
    to_restock: VecDeque<u32>,
}

#[derive(Debug, Default)]
struct RobotRing {
    store: Option<StoreId>,
    battery_pct: VecDeque<Option<u8>>,
}

/// One store's values at a sample.
pub(super) struct StoreNow {
    pub fill_pct: Option<f32>,
    pub to_restock: u32,
}

impl Charts {
    pub fn new(capacity: usize) -> Self {
        Charts { capacity: capacity.max(1), ..Charts::default() }
    }

    /// A robot placed an item in `store`.
    pub fn placed(&mut self, store: &StoreId) {
        *self.placed_since.entry(store.clone()).or_insert(0) += 1;
    }

    /// Whether a sample is due at `now`.
    pub fn due(&self, now: TimestampMs, interval_ms: u64) -> bool {
        self.taken.back().is_none_or(|last| now.saturating_sub(*last) >= interval_ms)
    }

    /// Takes one sample: every store's and robot's value now.
    pub fn sample(&mut self, now: TimestampMs, stores: BTreeMap<StoreId, StoreNow>, robots: Vec<(RobotId, StoreId, Option<u8>)>) {
        let padded = self.samples;
        for (store, value) in stores {
            let ring = self.stores.entry(store.clone()).or_insert_with(|| StoreRing {
                fill_pct: std::iter::repeat_n(None, padded).collect(),
                placed: std::iter::repeat_n(0, padded).collect(),
                to_restock: std::iter::repeat_n(0, padded).collect(),
            });
            ring.fill_pct.push_back(value.fill_pct);
            ring.placed.push_back(self.placed_since.remove(&store).unwrap_or(0));
            ring.to_restock.push_back(value.to_restock);
        }
        // A store that is gone (its layout removed) still gets its column.
        for ring in self.stores.values_mut().filter(|r| r.fill_pct.len() == padded) {
            ring.fill_pct.push_back(None);
            ring.placed.push_back(0);
            ring.to_restock.push_back(0);
        }
        self.placed_since.clear();
        for (robot, store, battery) in robots {
            let ring = self.robots.entry(robot).or_insert_with(|| RobotRing { store: None, battery_pct: std::iter::repeat_n(None, padded).collect() });
            ring.store = Some(store);
            ring.battery_pct.push_back(battery);
        }
        for ring in self.robots.values_mut().filter(|r| r.battery_pct.len() == padded) {
            ring.battery_pct.push_back(None);
        }
        self.samples += 1;
        self.taken.push_back(now);
        if self.samples > self.capacity {
            self.samples -= 1;
            self.taken.pop_front();
            for ring in self.stores.values_mut() {
                ring.fill_pct.pop_front();
                ring.placed.pop_front();
                ring.to_restock.pop_front();
            }
            for ring in self.robots.values_mut() {
                ring.battery_pct.pop_front();
            }
        }
        // A robot unseen for the whole window is dropped: the series stay
        // bounded by the robots that were there.
        self.robots.retain(|_, r| r.battery_pct.iter().any(Option::is_some));
    }

    /// The newest `last` samples of `store`'s series (every store's
    /// without one), `interval_ms` apart.
    pub fn view(&self, store: Option<&StoreId>, last: Option<u32>, interval_ms: u64) -> FleetHistory {
        let take = last.map_or(self.samples, |n| (n as usize).min(self.samples));
        let skip = self.samples - take;
        fn tail<T: Clone>(values: &VecDeque<T>, skip: usize) -> Vec<T> {
            values.iter().skip(skip).cloned().collect()
        }
        let wanted = |s: &StoreId| store.is_none_or(|w| w == s);
        FleetHistory {
            interval_ms,
            first_ms: self.taken.get(skip).copied().unwrap_or(0),
            samples: take as u32,
            stores: self
                .stores
                .iter()
                .filter(|(s, _)| wanted(s))
                .map(|(s, r)| StoreSeries {
                    store: s.clone(),
                    fill_pct: tail(&r.fill_pct, skip),
                    placed: tail(&r.placed, skip),
                    to_restock: tail(&r.to_restock, skip),
                })
                .collect(),
            robots: self
                .robots
                .iter()
                .filter_map(|(robot, r)| Some((robot, r.store.clone()?, r)))
                .filter(|(_, s, _)| wanted(s))
                .map(|(robot, store, r)| RobotSeries { robot: robot.clone(), store, battery_pct: tail(&r.battery_pct, skip) })
                .collect(),
        }
    }
}

impl Fleet {
    /// Samples the charts when their period has passed.
    pub(super) fn sample_charts(&mut self, now: TimestampMs) {
        if !self.charts.due(now, self.rules.history_interval_ms) {
            return;
        }
        let mut stores: BTreeMap<StoreId, (f32, u32, u32)> = self.layouts.keys().map(|s| (s.clone(), (0.0, 0, 0))).collect();
        for shelf in self.shelves.values() {
            let entry = stores.entry(shelf.id.store.clone()).or_insert((0.0, 0, 0));
            entry.0 += shelf.fill_ratio;
            entry.1 += 1;
            if self.attention(shelf).urgency == Urgency::Restock {
                entry.2 += 1;
            }
        }
        let stores = stores
            .into_iter()
            .map(|(store, (sum, shelves, to_restock))| {
                let fill_pct = (shelves > 0).then(|| (sum / shelves as f32 * 1000.0).round() / 10.0);
                (store, StoreNow { fill_pct, to_restock })
            })
            .collect();
        let robots = self
            .robots
            .values()
            .map(|e| {
                let battery = e.online.then(|| (e.state.battery * 100.0).round().clamp(0.0, 100.0) as u8);
                (e.state.robot.clone(), e.state.store.clone(), battery)
            })
            .collect();
        self.charts.sample(now, stores, robots);
    }

    pub(super) fn fleet_history(&self, store: Option<&StoreId>, last: Option<u32>) -> Reply {
        if let Some(store) = store.filter(|s| !self.layouts.contains_key(*s) && !self.shelves.keys().any(|id| &id.store == *s)) {
            return error(ErrorKind::NotFound, format!("no store {store}: it has no layout and no shelf"));
        }
        Reply::FleetHistory(self.charts.view(store, last, self.rules.history_interval_ms))
    }

    pub(super) fn shelf_history(&self, id: &ShelfId) -> Reply {
        match self.storage.shelf_history(id) {
            Ok(Some(history)) => Reply::ShelfHistory(history),
            Ok(None) if self.shelves.contains_key(id) => Reply::ShelfHistory(ShelfHistory { shelf: id.clone(), points: Vec::new() }),
            Ok(None) => error(ErrorKind::NotFound, format!("no shelf {id}: no job has restocked it")),
            Err(e) => store_error(e),
        }
    }

    /// Adds the shelf's current fill to its history when it tells
    /// something new. A damaged history starts again (the damage is
    /// counted by the store).
    pub(super) fn record_fill(&self, shelf: &ShelfRecord) {
        let mut history = match self.storage.shelf_history(&shelf.id) {
            Ok(Some(history)) => history,
            Ok(None) => ShelfHistory { shelf: shelf.id.clone(), points: Vec::new() },
            Err(e) => {
                tracing::warn!(shelf = %shelf.id, error = %e, "a shelf's history is unreadable; it starts again");
                ShelfHistory { shelf: shelf.id.clone(), points: Vec::new() }
            }
        };
        let point = FillPoint { at_ms: shelf.seen_ms, filled: shelf.filled.len() as u16, slots: shelf.slots, seen_by: shelf.seen_by.clone() };
        if history.record(point) {
            if let Err(e) = self.storage.put_shelf_history(&history) {
                tracing::error!(shelf = %shelf.id, error = %e, "cannot persist a shelf's history");
            }
        }
    }
}
