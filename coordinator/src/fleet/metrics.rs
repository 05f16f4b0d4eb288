//! Counters an operator (and the tests) can read, scraped at `/metrics`
//! (see `http::prometheus`), and the refusal log: every refusal is counted
//! by reason; it is logged at most once per peer and reason every
//! [`REFUSAL_LOG_PERIOD`], with how many there were since, and at most
//! [`REFUSAL_LINES_PER_SECOND`] lines a second overall, so a flood of bad
//! messages cannot flood the log.

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};

/// When each (peer, reason) was last logged, and how many refusals since.
type RefusalLog = HashMap<(String, &'static str), (Instant, u64)>;

/// How often one peer's refusals of one reason are logged at most.
pub const REFUSAL_LOG_PERIOD: Duration = Duration::from_secs(10);
/// Peers and reasons remembered by the refusal log.
const REFUSAL_LOG_KEYS: usize = 4096;
/// Refusal lines written per second at most, whatever the number of peers
/// (a flood from many made-up peers stays a few lines a second).
pub const REFUSAL_LINES_PER_SECOND: u32 = 5;

/// The refusal log's overall budget: lines in the current second, and
/// lines withheld since the last one written.
#[derive(Debug)]
struct LineBudget {
    second: Instant,
    lines: u32,
    withheld: u64,
}

/// Latency buckets in seconds: 50 µs to about 1.6 s, doubling.
fn latency_histogram() -> Histogram {
    Histogram::new(exponential_buckets(0.000_05, 2.0, 16))
}

/// The fleet's sizes, taken by the loop once a second for the scrape.
#[derive(Debug, Clone, Default)]
pub struct FleetGauges {
    pub jobs_by_state: Vec<(&'static str, u64)>,
    pub robots_by_status: Vec<(&'static str, u64)>,
    /// Jobs waiting for a robot.
    pub queue_depth: u64,
    /// Per store with a layout: shelves below the store's `restock_below`
    /// with no job open (0 too, so an alert on it clears).
    pub shelves_to_restock: Vec<(String, u64)>,
}

/// The loop's events, by kind, as histogram labels.
pub type LoopLabels = [(&'static str, &'static str); 1];
/// An HTTP request's route, method and status.
pub type HttpLabels = [(&'static str, String); 3];

/// Counters an operator (and the tests) can read.
#[derive(Debug)]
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
    /// Audits reported (shelves perceived without arm motion).
    pub audits: AtomicU64,
    /// Restocking jobs queued because an audit found a shelf low.
    pub jobs_from_audits: AtomicU64,
    pub state_messages: AtomicU64,
    refusals: Mutex<RefusalLog>,
    budget: Mutex<Option<LineBudget>>,
    /// Refusals by reason (reasons are a fixed set of texts).
    reasons: Mutex<BTreeMap<&'static str, u64>>,
    /// HTTP requests refused because the fleet loop's queue was full.
    pub shed_requests: AtomicU64,
    /// Commands dropped because their robot's queue was full (its link
    /// stalled); the fleet repeats them.
    pub commands_dropped: AtomicU64,
    /// Flushes of the fleet's group-committed writes that failed (retried).
    pub store_flush_failures: AtomicU64,
    /// One flush of the fleet's writes (every write since the last).
    pub store_flush_seconds: Histogram,
    /// Program versions taken from other sites of the chain.
    pub chain_adopted: AtomicU64,
    /// Versions another site made with other content under a version held.
    pub chain_siblings: AtomicU64,
    /// Chain messages refused: malformed, invalid, in another site's name
    /// or past the library's bounds.
    pub chain_rejected: AtomicU64,
    /// HTTP connections closed at once: past the total or per-client cap.
    pub http_connections_refused: AtomicU64,
    /// Requests with a missing, unknown or revoked token.
    pub failed_sign_ins: AtomicU64,
    /// Of those, the ones answered 429: their address failed too often.
    pub throttled_sign_ins: AtomicU64,
    /// From an event reaching the loop to the commands it caused being
    /// queued for their robots.
    pub dispatch_seconds: Histogram,
    /// From a robot's report reaching the loop to its acknowledgement.
    pub report_seconds: Histogram,
    /// One loop iteration, by event kind.
    pub loop_seconds: Family<LoopLabels, Histogram>,
    pub http_requests: Family<HttpLabels, Counter>,
    gauges: Mutex<FleetGauges>,
    /// Refusal log lines written.
    pub refusal_log_lines: AtomicU64,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics {
            rejected_messages: AtomicU64::new(0),
            rejected_requests: AtomicU64::new(0),
            stale_reports: AtomicU64::new(0),
            jobs_assigned: AtomicU64::new(0),
            jobs_requeued: AtomicU64::new(0),
            audits: AtomicU64::new(0),
            jobs_from_audits: AtomicU64::new(0),
            state_messages: AtomicU64::new(0),
            refusals: Mutex::default(),
            refusal_log_lines: AtomicU64::new(0),
            budget: Mutex::default(),
            reasons: Mutex::default(),
            shed_requests: AtomicU64::new(0),
            commands_dropped: AtomicU64::new(0),
            store_flush_failures: AtomicU64::new(0),
            store_flush_seconds: latency_histogram(),
            chain_adopted: AtomicU64::new(0),
            chain_siblings: AtomicU64::new(0),
            chain_rejected: AtomicU64::new(0),
            http_connections_refused: AtomicU64::new(0),
            failed_sign_ins: AtomicU64::new(0),
            throttled_sign_ins: AtomicU64::new(0),
            dispatch_seconds: latency_histogram(),
            report_seconds: latency_histogram(),
            loop_seconds: Family::new_with_constructor(latency_histogram),
            http_requests: Family::default(),
            gauges: Mutex::default(),
        }
    }
}

impl Metrics {
    /// Refusals so far, by reason.
    pub fn refusals_by_reason(&self) -> Vec<(&'static str, u64)> {
        self.reasons.lock().unwrap_or_else(|p| p.into_inner()).iter().map(|(r, n)| (*r, *n)).collect()
    }

    pub fn gauges(&self) -> FleetGauges {
        self.gauges.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    pub fn set_gauges(&self, gauges: FleetGauges) {
        *self.gauges.lock().unwrap_or_else(|p| p.into_inner()) = gauges;
    }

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
        *self.reasons.lock().unwrap_or_else(|p| p.into_inner()).entry(reason).or_insert(0) += 1;
        let now = Instant::now();
        let mut log = self.refusals.lock().unwrap_or_else(|p| p.into_inner());
        if log.len() >= REFUSAL_LOG_KEYS {
            log.retain(|_, (at, _)| now.duration_since(*at) < REFUSAL_LOG_PERIOD);
        }
        let key = (if log.len() >= REFUSAL_LOG_KEYS { "(many peers)".to_string() } else { peer.to_string() }, reason);
        let entry = log.entry(key).or_insert((now - REFUSAL_LOG_PERIOD, 0));
        entry.1 += 1;
        if now.duration_since(entry.0) >= REFUSAL_LOG_PERIOD {
            let Some(withheld) = self.take_line(now) else { return };
            let count = std::mem::take(&mut entry.1);
            entry.0 = now;
            drop(log);
            Self::bump(&self.refusal_log_lines);
            tracing::warn!(peer, reason, count, withheld, %detail, "refused (logged once per peer and reason every 10 s; withheld: lines over the log's budget)");
        }
    }

    /// A line from the overall budget, with how many were withheld before
    /// it; `None` when this second's lines are spent.
    fn take_line(&self, now: Instant) -> Option<u64> {
        let mut budget = self.budget.lock().unwrap_or_else(|p| p.into_inner());
        let b = budget.get_or_insert(LineBudget { second: now, lines: 0, withheld: 0 });
        if now.duration_since(b.second) >= Duration::from_secs(1) {
            b.second = now;
            b.lines = 0;
        }
        if b.lines >= REFUSAL_LINES_PER_SECOND {
            b.withheld += 1;
            return None;
        }
        b.lines += 1;
        Some(std::mem::take(&mut b.withheld))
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

    #[test]
    fn many_made_up_peers_stay_within_the_line_budget() {
        let metrics = Metrics::default();
        for i in 0..20_000 {
            metrics.refuse(&metrics.rejected_messages, &format!("shelf/a/robot/made-up-{i}/state"), "malformed", &"bad bytes");
        }
        assert_eq!(Metrics::get(&metrics.rejected_messages), 20_000);
        assert!(Metrics::get(&metrics.refusal_log_lines) <= u64::from(REFUSAL_LINES_PER_SECOND) * 2, "{}", Metrics::get(&metrics.refusal_log_lines));
    }
}
