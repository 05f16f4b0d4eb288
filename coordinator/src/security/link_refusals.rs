//! What Zenoh refuses on the link before a message reaches the fleet loop,
//! counted for `/metrics`:
//! - TLS handshakes the router's listener refused (a revoked certificate,
//!   one of another CA, a half-open probe timing out): the patched TLS link
//!   counts them (`vendor/zenoh-link-tls`, PATCHED.md);
//! - messages and declarations Zenoh's access control denied. Zenoh reports
//!   those only as trace lines of its access-control interceptor, so
//!   [`AccessControlDenials`] is a tracing layer that listens to that one
//!   target and counts the denials, whatever the log's own filter is; it
//!   writes nothing, and the log stays within its budget. It leaves out
//!   the evaluations Zenoh makes to cache a new key's permissions (every
//!   kind of action, most of them denied for any member), which are not
//!   messages.

use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};

use tracing::field::{Field, Visit};
use tracing::{Event, Subscriber};
use tracing_subscriber::filter::{LevelFilter, Targets};
use tracing_subscriber::layer::{Context, Layer};

/// Where Zenoh's access control logs its decisions.
pub const ACCESS_CONTROL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";

/// The words Zenoh's denial lines carry ("… is unauthorized to put on …").
const DENIAL: &str = "is unauthorized to";

static DENIALS: AtomicU64 = AtomicU64::new(0);

/// TLS handshakes this process's listeners refused since it started.
pub fn refused_tls_handshakes() -> u64 {
    zenoh_link_tls::refused_handshakes()
}

/// Messages and declarations Zenoh's access control denied since the
/// process started (0 unless [`AccessControlDenials`] is installed).
pub fn access_control_denials() -> u64 {
    DENIALS.load(Ordering::Relaxed)
}

/// The counting layer; install it with its [`AccessControlDenials::filter`].
#[derive(Debug, Default)]
pub struct AccessControlDenials;

impl AccessControlDenials {
    /// The layer with its own filter: the access-control target at trace
    /// level, nothing else.
    pub fn layer<S: Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>>() -> impl Layer<S> {
        AccessControlDenials.with_filter(Self::filter())
    }

    /// Installs the process's log (stderr, filtered by `RUST_LOG` or by
    /// `default_filter`) with this counting layer beside it, so that the
    /// denials are counted whatever the log shows.
    pub fn install_with_log(default_filter: &str) {
        use tracing_subscriber::layer::SubscriberExt;
        use tracing_subscriber::util::SubscriberInitExt;
        let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| default_filter.into());
        tracing_subscriber::registry().with(tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_filter(filter)).with(Self::layer()).init();
    }

    fn filter() -> Targets {
        Targets::new().with_target(ACCESS_CONTROL_TARGET, LevelFilter::TRACE)
    }
}

/// Finds the denial words in an event's message without keeping it.
#[derive(Default)]
struct DenialFinder {
    message: String,
}

impl Visit for DenialFinder {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.message, "{value:?}");
        }
    }
}

/// The line Zenoh writes before it evaluates every kind of action on a
/// key it has not seen, to cache the answers: those evaluations are not
/// messages, and a healthy robot's key gets several "unauthorized" among
/// them (a robot may declare a liveliness token on its `alive` key, but
/// not put there).
const CACHING: &str = "caching permissions for";

/// The evaluations that follow a [`CACHING`] line, one per kind of action
/// (zenoh 1.10: query, reply, put, delete, subscriber, queryable,
/// liveliness token, liveliness query, liveliness subscriber).
const ACTIONS_CACHED: u8 = 9;

thread_local! {
    /// Evaluations of the current cache computation still to skip; the
    /// computation runs on one thread, line after line.
    static SKIP: std::cell::Cell<u8> = const { std::cell::Cell::new(0) };
}

impl<S: Subscriber> Layer<S> for AccessControlDenials {
    fn on_event(&self, event: &Event<'_>, _: Context<'_, S>) {
        let mut finder = DenialFinder { message: String::with_capacity(160) };
        event.record(&mut finder);
        let message = &finder.message;
        if message.contains(CACHING) {
            SKIP.with(|skip| skip.set(ACTIONS_CACHED));
            return;
        }
        let evaluating = SKIP.with(|skip| {
            let left = skip.get();
            // A decision on a message is "Using cached result: …"; anything
            // else right after a caching line is one of its evaluations.
            if left > 0 && !message.starts_with("Using cached result") && (message.contains(DENIAL) || message.contains("is authorized to")) {
                skip.set(left - 1);
                true
            } else {
                false
            }
        });
        if !evaluating && message.contains(DENIAL) {
            DENIALS.fetch_add(1, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    #[test]
    fn denials_of_the_access_control_are_counted_and_nothing_else() {
        let subscriber = tracing_subscriber::registry().with(AccessControlDenials::layer());
        let before = access_control_denials();
        tracing::subscriber::with_default(subscriber, || {
            // Zenoh caching a key's permissions: nine evaluations, no message.
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "ACL (ingress): caching permissions for `{}` ...", "shelf/store-a/robot/fetch-1/alive");
            for i in 0..ACTIONS_CACHED {
                let verdict = if i == 6 { "is authorized to" } else { "is unauthorized to" };
                tracing::trace!(target: ACCESS_CONTROL_TARGET, "{} on {} {verdict} {} on {}", "zid", "tls", "action", "k");
            }
            // Decisions on messages: two denied, one allowed.
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "{} on {} is unauthorized to {} on {}", "zid", "tls", "put", "shelf/store-a/robot/fetch-2/state");
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "Using cached result: {} is unauthorized to {} on {}", "zid", "put", "k");
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "Using cached result: {} is authorized to {} on {}", "zid", "put", "k");
            tracing::trace!(target: "zenoh::other", "x is unauthorized to y");
        });
        assert_eq!(access_control_denials() - before, 2);
    }
}
