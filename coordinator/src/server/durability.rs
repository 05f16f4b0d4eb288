//! Group commit: the loop's writes are applied at once and acknowledged
//! once they are on disk, without the loop waiting for the disk.
//!
//! The fleet writes through a group-commit handle on the store (its writes
//! return once applied). Whatever acknowledges a write (a reply, a report's
//! acknowledgement, a robot's confirmation of its attempt) is held with the
//! store's generation after the event, and released once the writer
//! thread's flush has made that generation durable. One flush covers every
//! write applied before it began, so at ten thousand robots the loop pays
//! for no fsync and the disk for one per batch. Nothing acknowledged is
//! lost: what a crash can take was never acknowledged.

use std::collections::VecDeque;
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use protocol::messages::coordinator_to_client::Reply;
use skill_store::Storage;
use tokio::sync::{oneshot, watch};
use zenoh::query::Query;

use crate::fleet::Metrics;

/// How long the writer waits before it tries a failed flush again.
const RETRY_AFTER: Duration = Duration::from_millis(100);

/// The writer thread: flushes when asked, publishes the durable generation.
pub(super) struct StoreWriter {
    wake: SyncSender<()>,
    /// The durable generation, as the writer last made it.
    pub durable: watch::Receiver<u64>,
    storage: Arc<dyn Storage>,
}

impl StoreWriter {
    /// Starts the writer thread on `storage` (any handle on the store).
    pub fn start(storage: Arc<dyn Storage>, metrics: Arc<Metrics>) -> Self {
        // One pending wake at most: wakes during a flush become one more
        // flush, which carries every write applied meanwhile.
        let (wake, woken) = sync_channel::<()>(1);
        let (durable_tx, durable) = watch::channel(storage.durable_generation());
        let store = storage.clone();
        std::thread::Builder::new()
            .name("store-writer".into())
            .spawn(move || {
                while woken.recv().is_ok() {
                    loop {
                        let started = Instant::now();
                        match store.sync() {
                            Ok(generation) => {
                                metrics.store_flush_seconds.observe(started.elapsed().as_secs_f64());
                                durable_tx.send_replace(generation);
                                break;
                            }
                            Err(e) => {
                                // Held acknowledgements wait; nothing is
                                // promised that is not on disk.
                                Metrics::bump(&metrics.store_flush_failures);
                                tracing::error!(error = %e, "store flush failed; trying again");
                                std::thread::sleep(RETRY_AFTER);
                            }
                        }
                    }
                }
            })
            .expect("the store writer thread starts");
        StoreWriter { wake, durable, storage }
    }

    /// The generation of every write applied so far.
    pub fn applied(&self) -> u64 {
        self.storage.generation()
    }

    /// Asks for a flush of everything applied so far.
    pub fn request_flush(&self) {
        match self.wake.try_send(()) {
            Ok(()) | Err(TrySendError::Full(())) => {}
            Err(TrySendError::Disconnected(())) => tracing::error!("the store writer thread has stopped"),
        }
    }

    /// Flushes now, on the caller's thread (at shutdown).
    pub fn flush_now(&self) -> u64 {
        match self.storage.sync() {
            Ok(generation) => generation,
            Err(e) => {
                tracing::error!(error = %e, "final flush failed");
                self.storage.durable_generation()
            }
        }
    }
}

/// What acknowledges a write, held until the write is on disk.
pub(super) enum Held {
    /// An HTTP call's reply.
    Reply(oneshot::Sender<Reply>, Reply),
    /// A Zenoh query's answer; `report` when it acknowledges a robot's
    /// report (since when, for the report latency metric).
    Answer { query: Query, reply: Reply, report: Option<Instant> },
}

/// Acknowledgements in generation order (each event's generation is at
/// least its predecessor's).
#[derive(Default)]
pub(super) struct HeldAcks {
    queue: VecDeque<(u64, Held)>,
}

impl HeldAcks {
    pub fn hold(&mut self, generation: u64, held: Held) {
        self.queue.push_back((generation, held));
    }

    pub fn is_empty(&self) -> bool {
        self.queue.is_empty()
    }

    /// Those whose writes are all durable at `durable`, oldest first.
    pub fn release(&mut self, durable: u64) -> impl Iterator<Item = Held> + '_ {
        let ready = self.queue.iter().take_while(|(g, _)| *g <= durable).count();
        self.queue.drain(..ready).map(|(_, held)| held)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn acknowledgements_leave_in_order_once_their_generation_is_durable() {
        let mut held = HeldAcks::default();
        for generation in [3, 3, 5, 9] {
            held.hold(generation, Held::Reply(oneshot::channel().0, Reply::Done));
        }
        assert_eq!(held.release(2).count(), 0);
        assert_eq!(held.release(4).count(), 2);
        assert_eq!(held.release(8).count(), 1);
        assert!(!held.is_empty());
        assert_eq!(held.release(9).count(), 1);
        assert!(held.is_empty());
    }

    #[test]
    fn the_writer_flushes_what_the_group_commit_handle_applied() {
        let dir = tempfile::tempdir().unwrap();
        let store = skill_store::SledStorage::open(dir.path()).unwrap();
        let deferred = store.group_commit();
        let metrics = Arc::new(Metrics::default());
        let mut writer = StoreWriter::start(Arc::new(store), metrics.clone());
        let layout = protocol::StoreLayout::uniform(protocol::StoreId::new("store-a").unwrap(), 1, 1, 1, protocol::ShelfGeometry::default());
        deferred.put_layout(&layout).unwrap();
        let applied = writer.applied();
        assert!(*writer.durable.borrow() < applied);
        writer.request_flush();
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
        rt.block_on(async {
            tokio::time::timeout(Duration::from_secs(10), writer.durable.wait_for(|d| *d >= applied)).await.expect("flushed").unwrap();
        });
        assert_eq!(deferred.durable_generation(), applied);
    }
}
