//! The live feed's diff: ids of what changed, turned into the records as
//! they are now when the event stream asks.

use std::collections::BTreeSet;

use protocol::{JobId, JobRecord, RobotId, RobotState, ShelfId, ShelfRecord};

use super::Fleet;

/// Ids of what changed, for the live event stream.
#[derive(Default)]
pub(super) struct Changes {
    pub(super) jobs: BTreeSet<JobId>,
    pub(super) robots: BTreeSet<RobotId>,
    pub(super) shelves: BTreeSet<ShelfId>,
    pub(super) programs: bool,
}
/// What changed since the last call of [`Fleet::take_changes`].
#[derive(Debug, Default)]
pub struct FleetChanges {
    pub jobs: Vec<JobRecord>,
    pub robots: Vec<RobotState>,
    pub shelves: Vec<ShelfRecord>,
    /// Shelf records forgotten (a cancelled job's, on a shelf nothing saw).
    pub shelves_removed: Vec<ShelfId>,
    /// A program version was stored (the library and prior changed).
    pub programs: bool,
}
impl FleetChanges {
    pub fn is_empty(&self) -> bool {
        self.jobs.is_empty() && self.robots.is_empty() && self.shelves.is_empty() && self.shelves_removed.is_empty() && !self.programs
    }
}
impl Fleet {
    /// The jobs and robots changed since the last call, as they are now.
    pub fn take_changes(&mut self) -> FleetChanges {
        let changes = std::mem::take(&mut self.changes);
        FleetChanges {
            jobs: changes.jobs.iter().filter_map(|id| self.jobs.get(id).cloned()).collect(),
            robots: changes.robots.iter().filter_map(|id| self.robots.get(id).map(|e| e.state.clone())).collect(),
            shelves: changes.shelves.iter().filter_map(|id| self.shelves.get(id).cloned()).collect(),
            shelves_removed: changes.shelves.iter().filter(|id| !self.shelves.contains_key(id)).cloned().collect(),
            programs: changes.programs,
        }
    }
}
