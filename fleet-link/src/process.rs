//! The shared `main` of the shelf-fleet binaries.

use std::fmt::Display;
use std::future::Future;
use std::process::ExitCode;

/// The variable Zenoh reads its own thread pools from.
pub const ZENOH_RUNTIME_ENV: &str = "ZENOH_RUNTIME";

/// The binaries' Zenoh thread pools unless `ZENOH_RUNTIME` is set: two
/// transmit workers instead of Zenoh's one. With a thousand TLS links one
/// worker encrypts every command, state and keepalive in turn, and the
/// dispatch tail (bench-fleet --secure) waited on it: p99 1.5-2.6 ms with
/// one, 0.8-2.0 ms with two, on 2 vCPUs (BENCHMARKS.md).
pub const ZENOH_RUNTIME_DEFAULT: &str = "(tx: (worker_threads: 2))";

/// Runs `run` on a multi-threaded tokio runtime, Zenoh's pools set as
/// [`ZENOH_RUNTIME_DEFAULT`] unless the environment says otherwise. An error ends the process
/// with one clear line on stderr (with its causes, via the alternate
/// format) and exit code 1, never a panic or a backtrace dump.
pub fn main<F, Fut, E>(run: F) -> ExitCode
where
    F: FnOnce() -> Fut,
    Fut: Future<Output = Result<(), E>>,
    E: Display,
{
    set_zenoh_runtime_default();
    quiet_on_closed_stdout();
    let runtime = match tokio::runtime::Runtime::new() {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the async runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(run()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A reader that stops reading (`coordinator robots | head -1`) ends the
/// process quietly with success, as a C tool killed by SIGPIPE would,
/// instead of the panic `println!` raises on the closed pipe. Only that
/// panic: any other keeps the default hook.
fn quiet_on_closed_stdout() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let message = info.payload().downcast_ref::<String>().map(String::as_str).or_else(|| info.payload().downcast_ref::<&str>().copied());
        if message.is_some_and(|m| m.starts_with("failed printing to stdout") && m.contains("Broken pipe")) {
            std::process::exit(0);
        }
        default(info);
    }));
}

/// Sets [`ZENOH_RUNTIME_DEFAULT`] unless the environment says otherwise.
fn set_zenoh_runtime_default() {
    if std::env::var_os(ZENOH_RUNTIME_ENV).is_none() {
        // Before any thread exists: the variable is read once, on Zenoh's
        // first use.
        std::env::set_var(ZENOH_RUNTIME_ENV, ZENOH_RUNTIME_DEFAULT);
    }
}

/// [`main`] for a command that is not async itself (it may start runtimes
/// of its own, which a runtime around it would forbid): the same Zenoh
/// pools, the same one-line error and exit code.
pub fn main_sync<E: Display>(run: impl FnOnce() -> Result<(), E>) -> ExitCode {
    set_zenoh_runtime_default();
    quiet_on_closed_stdout();
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
