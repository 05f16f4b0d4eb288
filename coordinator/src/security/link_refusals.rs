//! What Zenoh refuses on the link before a message reaches the fleet loop,
//! counted for `/metrics`:
//! - TLS handshakes the router's listener refused (a revoked certificate,
//!   one of another CA, a half-open probe timing out): the patched TLS link
//!   counts them (`vendor/zenoh-link-tls`, PATCHED.md);
//! - messages and declarations Zenoh's access control denied. Zenoh reports
//!   those only as trace lines of its access-control interceptor, so
//!   [`AccessControlDenials`] is a tracing layer that listens to that one
//!   target and counts the denials, whatever the log's own filter is; it
//!   writes nothing, and the log stays within its budget.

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

impl<S: Subscriber> Layer<S> for AccessControlDenials {
    fn on_event(&self, event: &Event<'_>, _: Context<'_, S>) {
        let mut finder = DenialFinder { message: String::with_capacity(160) };
        event.record(&mut finder);
        if finder.message.contains(DENIAL) {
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
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "{} on {} is unauthorized to {} on {}", "zid", "tls", "put", "fleet/store-a/robot/fetch-2/state");
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "Using cached result: {} is unauthorized to {} on {}", "zid", "put", "k");
            tracing::trace!(target: ACCESS_CONTROL_TARGET, "{} on {} is authorized to {} on {}", "zid", "tls", "put", "k");
            tracing::trace!(target: "zenoh::other", "x is unauthorized to y");
        });
        assert_eq!(access_control_denials() - before, 2);
    }
}
