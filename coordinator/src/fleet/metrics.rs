//! Counters an operator (and the tests) can read, and the refusal log:
//! every refusal is counted; it is logged at most once per peer and reason
//! every [`REFUSAL_LOG_PERIOD`], with how many there were since, so a flood
//! of bad messages cannot flood the log.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// When each (peer, reason) was last logged, and how many refusals since.
type RefusalLog = HashMap<(String, &'static str), (Instant, u64)>;

/// How often one peer's refusals of one reason are logged at most.
pub const REFUSAL_LOG_PERIOD: Duration = Duration::from_secs(10);
/// Peers and reasons remembered by the refusal log.
const REFUSAL_LOG_KEYS: usize = 4096;

/// Counters an operator (and the tests) can read.
#[derive(Debug, Default)]
pub struct Metrics {
    /// Messages on robot keys that failed to decode or validate, or whose
    /// payload disagreed with the key they came on.
    pub rejected_messages: AtomicU64,
    /// Requests to the API that were malformed or not the caller's to make.
    pub rejected_requests: AtomicU64,
    /// Reports from an old attempt, a finished job, an unknown job or
    /// another robot's job.
    pub stale_reports: AtomicU64,
    pub jobs_assigned: AtomicU64,
    pub jobs_requeued: AtomicU64,
    pub state_messages: AtomicU64,
    refusals: Mutex<RefusalLog>,
    /// Refusal log lines written.
    pub refusal_log_lines: AtomicU64,
}

impl Metrics {
    pub fn get(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }

    pub fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts a refusal in `counter` and logs it, rate-limited per `peer`
    /// and `reason`.
    pub fn refuse(&self, counter: &AtomicU64, peer: &str, reason: &'static str, detail: &dyn std::fmt::Display) {
        Self::bump(counter);
        let now = Instant::now();
        let mut log = self.refusals.lock().unwrap_or_else(|p| p.into_inner());
        if log.len() >= REFUSAL_LOG_KEYS {
            log.retain(|_, (at, _)| now.duration_since(*at) < REFUSAL_LOG_PERIOD);
        }
        let key = (if log.len() >= REFUSAL_LOG_KEYS { "(many peers)".to_string() } else { peer.to_string() }, reason);
        let entry = log.entry(key).or_insert((now - REFUSAL_LOG_PERIOD, 0));
        entry.1 += 1;
        if now.duration_since(entry.0) >= REFUSAL_LOG_PERIOD {
            let count = std::mem::take(&mut entry.1);
            entry.0 = now;
            drop(log);
            Self::bump(&self.refusal_log_lines);
            tracing::warn!(peer, reason, count, %detail, "refused (logged once per peer and reason every 10 s)");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_of_refusals_is_counted_whole_and_logged_once_per_peer() {
        let metrics = Metrics::default();
        for i in 0..10_000 {
            metrics.refuse(&metrics.rejected_messages, if i % 2 == 0 { "shelf/a/robot/x/state" } else { "shelf/a/robot/y/state" }, "malformed", &"bad bytes");
        }
        assert_eq!(Metrics::get(&metrics.rejected_messages), 10_000);
        assert_eq!(Metrics::get(&metrics.refusal_log_lines), 2, "one line per peer in the period");
    }
}
