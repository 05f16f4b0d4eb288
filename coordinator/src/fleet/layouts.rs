//! The stores' layouts: which aisles, bays and boards each store has, and
//! each board's free space. A job is checked against its store's layout
//! when it is submitted (a board the store has, no more items than the
//! program's goal has slots there), and takes the board's geometry from
//! it; shelf records and audits cover the layout's boards only.

use protocol::messages::coordinator_to_client::{ErrorKind, Reply};
use protocol::{JobSpec, LayoutSummary, Quantity, ShelfId, ShelfProgram, StoreId, StoreLayout};

use super::{error, store_error, Fleet};

fn summary(layout: &StoreLayout) -> LayoutSummary {
    LayoutSummary { store: layout.store.clone(), aisles: layout.aisles.len() as u16, boards: layout.board_count() as u32, shelves: Default::default() }
}

impl Fleet {
    pub(super) fn load_layouts(&mut self) -> Result<(), skill_store::StorageError> {
        self.layouts = self.storage.layouts()?.into_iter().map(|l| (l.store.clone(), l)).collect();
        Ok(())
    }

    /// Sets a store's layout. Shelf records of boards the new layout no
    /// longer has are kept (their history stays readable) but no longer
    /// audited.
    pub(super) fn put_layout(&mut self, layout: StoreLayout) -> Reply {
        if let Err(e) = self.storage.put_layout(&layout) {
            return store_error(e);
        }
        let outside = self.shelves.keys().filter(|id| id.store == layout.store && layout.board(id.aisle, id.bay, id.board).is_err()).count();
        tracing::info!(store = %layout.store, boards = layout.board_count(), shelves_outside = outside, "store layout set");
        let reply = Reply::LayoutStored(summary(&layout));
        self.layouts.insert(layout.store.clone(), layout);
        reply
    }

    /// [`Self::put_layout`] for the coordinator's start.
    pub fn set_layout(&mut self, layout: StoreLayout) -> Result<(), String> {
        match self.put_layout(layout) {
            Reply::LayoutStored(_) => Ok(()),
            Reply::Error { message, .. } => Err(message),
            other => Err(format!("unexpected {other:?}")),
        }
    }

    pub(super) fn get_layout(&self, store: &StoreId) -> Reply {
        match self.layouts.get(store) {
            Some(layout) => Reply::Layout(layout.clone()),
            None => error(ErrorKind::NotFound, no_store(store)),
        }
    }

    /// Every store with a layout, with its shelves by urgency (the
    /// shelves page's summary per store).
    pub(super) fn list_layouts(&self) -> Reply {
        let mut list: Vec<LayoutSummary> = self.layouts.values().map(summary).collect();
        for shelf in self.shelves.values() {
            if let Some(entry) = list.iter_mut().find(|l| l.store == shelf.id.store) {
                entry.shelves.add(self.attention(shelf).urgency);
            }
        }
        Reply::Layouts(list)
    }

    /// Whether `id` is a board of its store's layout.
    pub(super) fn in_layout(&self, id: &ShelfId) -> bool {
        self.layouts.get(&id.store).is_some_and(|l| l.board(id.aisle, id.bay, id.board).is_ok())
    }

    /// Checks `spec` against its store's layout and `program`: the board
    /// exists, and the quantity fits the goal's slots there. Returns the
    /// spec with the board's geometry from the layout, or why not (a bad
    /// request).
    pub(super) fn check_against_layout(&self, mut spec: JobSpec, program: &ShelfProgram) -> Result<JobSpec, String> {
        let Some(layout) = self.layouts.get(&spec.store) else {
            return Err(no_store(&spec.store));
        };
        let geometry = layout.board(spec.shelf.aisle, spec.shelf.bay, spec.shelf.board).map_err(|e| e.to_string())?;
        if spec.shelf.geometry != *geometry {
            tracing::debug!(store = %spec.store, shelf = %spec.shelf, "the job's shelf size is the layout's");
            spec.shelf.geometry = *geometry;
        }
        let slots = program
            .goal
            .slots(&program.product, geometry)
            .map_err(|e| format!("program {} does not fit {} of store {}: {e}", program.reference(), spec.shelf, spec.store))?;
        if let Quantity::Items(n) = spec.quantity {
            if usize::from(n) > slots.len() {
                return Err(format!(
                    "{n} items do not fit: program {} has {} slots on {} of store {} (ask for at most {}, or a fill)",
                    program.reference(),
                    slots.len(),
                    spec.shelf,
                    spec.store,
                    slots.len()
                ));
            }
        }
        Ok(spec)
    }
}

fn no_store(store: &StoreId) -> String {
    format!("no store {store}: the coordinator knows a store by its layout (coordinator layout import FILE, or PUT /api/stores/{store}/layout)")
}
