//! The shared `main` of the shelf-fleet binaries.

use std::fmt::Display;
use std::future::Future;
use std::process::ExitCode;

/// Runs `run` on a multi-threaded tokio runtime. An error ends the process
/// with one clear line on stderr (with its causes, via the alternate
/// format) and exit code 1, never a panic or a backtrace dump.
pub fn main<F, Fut, E>(run: F) -> ExitCode
where
    F: FnOnce() -> Fut,
    Fut: Future<Output = Result<(), E>>,
    E: Display,
{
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
