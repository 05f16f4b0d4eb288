//! Acknowledged writes: each is one sled transaction that bumps the
//! generation; a plain handle then flushes and writes the witnesses before
//! it returns, a group-commit handle leaves that to `Storage::sync`, which
//! makes every write applied before it durable with one flush.

use std::sync::atomic::Ordering;

use sled::transaction::{ConflictableTransactionResult, TransactionError};
use sled::Transactional;

use super::{Change, SledStorage, GENERATION_KEY};
use crate::{Result, StorageError};

impl SledStorage {
    /// Applies `changes` to `tree` and bumps the generation in one sled
    /// transaction; then, unless this handle defers (see
    /// [`SledStorage::group_commit`]), makes it durable: when this returns
    /// the write is acknowledged.
    pub(crate) fn commit(&self, tree: &sled::Tree, changes: &[Change]) -> Result<()> {
        let next = {
            let mut generation = self.shared.commit.lock().unwrap_or_else(|p| p.into_inner());
            let next = *generation + 1;
            (tree, &self.meta)
                .transaction(|(t, m)| -> ConflictableTransactionResult<(), ()> {
                    for (key, value) in changes {
                        match value {
                            Some(v) => t.insert(key.as_slice(), v.as_slice())?,
                            None => t.remove(key.as_slice())?,
                        };
                    }
                    m.insert(GENERATION_KEY, &next.to_be_bytes())?;
                    Ok(())
                })
                .map_err(|e| match e {
                    TransactionError::Storage(e) => StorageError::from(e),
                    TransactionError::Abort(()) => StorageError::Io("transaction aborted".into()),
                })?;
            *generation = next;
            self.shared.generation.store(next, Ordering::Release);
            next
        };
        if self.deferred {
            return Ok(());
        }
        self.sync_through(next).map(|_| ())
    }

    /// Makes every write up to `generation` durable, flushing (with every
    /// write applied since) unless a flush already covered it, and
    /// returns the durable generation.
    pub(super) fn sync_through(&self, generation: u64) -> Result<u64> {
        let mut w = self.shared.witnesses.lock().unwrap_or_else(|p| p.into_inner());
        if w.durable >= generation {
            return Ok(w.durable);
        }
        // Every write up to `target` completed before the flush starts.
        let target = self.shared.generation.load(Ordering::Acquire);
        self.db.flush()?;
        w.first.write(target).map_err(|e| StorageError::Io(format!("generation witness: {e}")))?;
        if let Some(second) = w.second.as_mut() {
            second.write(target).map_err(|e| StorageError::Io(format!("second generation witness: {e}")))?;
        }
        w.durable = target;
        self.shared.durable.store(target, Ordering::Release);
        Ok(target)
    }

    /// Runs `f` while no acknowledged write can happen (a consistent view).
    pub(crate) fn quiesced<T>(&self, f: impl FnOnce(u64) -> T) -> T {
        let generation = self.shared.commit.lock().unwrap_or_else(|p| p.into_inner());
        f(*generation)
    }
}
