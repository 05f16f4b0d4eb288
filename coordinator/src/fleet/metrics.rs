//! Counters an operator (and the tests) can read.

use std::sync::atomic::{AtomicU64, Ordering};

/// Counters an operator (and the tests) can read.
#[derive(Debug, Default)]
pub struct Metrics {
    /// Messages on robot keys that failed to decode or validate, or whose
    /// payload disagreed with the key they came on.
    pub rejected_messages: AtomicU64,
    /// Requests to the API that were malformed.
    pub rejected_requests: AtomicU64,
    /// Reports from an old attempt, a finished job or an unknown job.
    pub stale_reports: AtomicU64,
    pub jobs_assigned: AtomicU64,
    pub jobs_requeued: AtomicU64,
    pub state_messages: AtomicU64,
}
impl Metrics {
    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
    pub fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }
}
