//! The physical shelves of the simulated stores, shared by the robots of a
//! process: a robot taking over a job sees what is already on the shelf,
//! as real robots in one store would.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

use protocol::{RestockJob, Slot, StoreId};

use super::scene::{execution_scene, Scene};
use robot_agent::devices::Site;

/// A shelf location: store, aisle, bay, board.
pub type ShelfKey = (StoreId, u16, u16, u8);
/// Items the shortcut robot put on one shelf location, by grid index.
pub(super) type ShelfContents = HashMap<(u8, u8, u8), Slot>;

pub fn key_of(site: &Site) -> ShelfKey {
    (site.store.clone(), site.shelf.aisle, site.shelf.bay, site.shelf.board)
}

fn job_key(job: &RestockJob) -> ShelfKey {
    (job.store.clone(), job.shelf.aisle, job.shelf.bay, job.shelf.board)
}

#[derive(Clone, Default)]
pub struct SimWorld {
    /// What the shortcut robots placed (no scene, no arm).
    shelves: Arc<Mutex<HashMap<ShelfKey, ShelfContents>>>,
    /// The physical scenes of the shelves that robots with arms work on.
    pub(super) scenes: Arc<Mutex<HashMap<ShelfKey, Arc<Mutex<Scene>>>>>,
    /// What shoppers took and what audits saw, against the truth.
    pub(super) tally: Arc<Mutex<super::shoppers::StoreTally>>,
}

pub(super) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl SimWorld {
    pub fn new() -> Self {
        Self::default()
    }

    pub(super) fn shelves(&self) -> MutexGuard<'_, HashMap<ShelfKey, ShelfContents>> {
        lock(&self.shelves)
    }

    /// The scene at `site`, created as an empty gondola of its size the
    /// first time a robot comes.
    pub fn scene_at(&self, site: &Site) -> Arc<Mutex<Scene>> {
        lock(&self.scenes).entry(key_of(site)).or_insert_with(|| Arc::new(Mutex::new(execution_scene(&site.shelf.geometry)))).clone()
    }

    /// Puts `scene` at `site` (replacing what was there).
    pub fn insert_scene(&self, site: &Site, scene: Scene) -> Arc<Mutex<Scene>> {
        let shared = Arc::new(Mutex::new(scene));
        lock(&self.scenes).insert(key_of(site), shared.clone());
        shared
    }

    /// A shopper takes the item in grid slot `slot` of the shortcut robots'
    /// shelf `key` (and what stood on it falls into their basket too);
    /// returns how many items left the shelf.
    pub fn take(&self, key: &ShelfKey, slot: (u8, u8, u8)) -> usize {
        let mut shelves = self.shelves();
        let Some(contents) = shelves.get_mut(key) else { return 0 };
        let (row, column, stack) = slot;
        let before = contents.len();
        contents.retain(|&(r, c, s), _| !(r == row && c == column && s >= stack));
        before - contents.len()
    }

    /// Someone outside the fleet (a clerk) puts an item at `slot` of the
    /// shortcut robots' shelf `key`.
    pub fn put(&self, key: &ShelfKey, slot: Slot) {
        self.shelves().entry(key.clone()).or_default().insert((slot.row, slot.column, slot.stack), slot);
    }

    /// Items on the job's shelf location: those the shortcut robots put
    /// there and the objects standing on its board.
    pub fn placed(&self, job: &RestockJob) -> usize {
        let key = job_key(job);
        let shortcut = self.shelves().get(&key).map_or(0, HashMap::len);
        let scene = lock(&self.scenes).get(&key).cloned();
        shortcut + scene.map_or(0, |s| lock(&s).objects.iter().filter(|o| o.board == 0).count())
    }
}
