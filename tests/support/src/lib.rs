//! What every crate's tests share, so that none keeps a copy.
//!
//! - [`within`]: an await bounded in time, failing the test with what it
//!   was waiting for.
//! - [`free_endpoint`]: a loopback `tcp/` endpoint for a server that cannot
//!   bind port 0 and report it (a Zenoh listener given on a command line).
//! - [`Spawned`]: a child process whose stdout and stderr are drained on
//!   threads of their own (a chatty child never blocks on a full pipe), the
//!   last [`KEPT_BYTES`] of each kept for the failure message; killed on
//!   drop.
//! - [`workspace_binary`]: a binary of another workspace crate, as
//!   `cargo test --workspace` builds it.
//!
//! Sample programs and job specs are `protocol::samples`.

use std::collections::VecDeque;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Awaits `future` for at most `secs` seconds, failing the test otherwise.
pub async fn within<T>(secs: u64, what: &str, future: impl std::future::IntoFuture<Output = T>) -> T {
    match tokio::time::timeout(Duration::from_secs(secs), future).await {
        Ok(value) => value,
        Err(_) => panic!("timed out after {secs} s: {what}"),
    }
}

/// A loopback port free when asked. Another process may take it before the
/// server binds it: servers that can bind port 0 and report the port they
/// got should (the coordinator's `start` does).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").expect("a loopback port").local_addr().expect("its address").port()
}

/// A `tcp/` endpoint on a free loopback port (see [`free_port`]).
pub fn free_endpoint() -> String {
    format!("tcp/127.0.0.1:{}", free_port())
}

/// How much of each stream a [`Spawned`] keeps: the tail, for messages.
pub const KEPT_BYTES: usize = 4 * 1024 * 1024;

/// The tail of one stream, and whether it has ended.
#[derive(Default)]
struct Tail {
    bytes: VecDeque<u8>,
    total: usize,
}

/// A child process with its output drained; killed (after SIGCONT, in case
/// a test stopped it) and reaped when dropped.
pub struct Spawned {
    child: Child,
    name: String,
    out: Arc<Mutex<Tail>>,
    err: Arc<Mutex<Tail>>,
    readers: Vec<JoinHandle<()>>,
}

fn drain(mut stream: impl Read + Send + 'static, tail: Arc<Mutex<Tail>>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let mut buffer = [0u8; 8192];
        while let Ok(n) = stream.read(&mut buffer) {
            if n == 0 {
                break;
            }
            let mut tail = tail.lock().expect("tail lock");
            tail.total += n;
            tail.bytes.extend(&buffer[..n]);
            let excess = tail.bytes.len().saturating_sub(KEPT_BYTES);
            tail.bytes.drain(..excess);
        }
    })
}

impl Spawned {
    /// Starts `command` with stdin closed and both outputs drained.
    pub fn start(mut command: Command) -> Spawned {
        let name = format!("{:?}", command.get_program());
        let mut child = command.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap_or_else(|e| panic!("{name} starts: {e}"));
        let (out, err) = (Arc::new(Mutex::new(Tail::default())), Arc::new(Mutex::new(Tail::default())));
        let readers = vec![drain(child.stdout.take().expect("piped stdout"), out.clone()), drain(child.stderr.take().expect("piped stderr"), err.clone())];
        Spawned { child, name, out, err, readers }
    }

    /// The process id.
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// Sends `signal` (a name such as `STOP`, `CONT`, `KILL`, `INT`).
    pub fn signal(&self, signal: &str) {
        let ok = Command::new("kill").args([&format!("-{signal}"), &self.child.id().to_string()]).status().is_ok_and(|s| s.success());
        assert!(ok, "kill -{signal} {} failed", self.name);
    }

    /// The kept tail of stdout so far, as text.
    pub fn stdout(&self) -> String {
        text(&self.out)
    }

    /// The kept tail of stderr so far, as text.
    pub fn stderr(&self) -> String {
        text(&self.err)
    }

    /// The exit status if the process has ended.
    pub fn try_status(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().expect("try_wait")
    }

    /// Waits at most `timeout` for the process to end by itself, then for
    /// its output to be read to the end; kills it and fails the test if it
    /// does not end in time. Returns the status, stdout and stderr.
    pub fn wait(mut self, timeout: Duration) -> (ExitStatus, String, String) {
        let deadline = Instant::now() + timeout;
        let status = loop {
            if let Some(status) = self.try_status() {
                break status;
            }
            if Instant::now() >= deadline {
                let _ = self.child.kill();
                panic!("{} did not end within {timeout:?}; stderr: {}", self.name, self.stderr());
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        for reader in self.readers.drain(..) {
            let _ = reader.join();
        }
        (status, self.stdout(), self.stderr())
    }
}

fn text(tail: &Mutex<Tail>) -> String {
    let tail = tail.lock().expect("tail lock");
    String::from_utf8_lossy(&tail.bytes.iter().copied().collect::<Vec<u8>>()).into_owned()
}

impl Drop for Spawned {
    fn drop(&mut self) {
        let _ = Command::new("kill").args(["-CONT", &self.child.id().to_string()]).status();
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs `command` to its end within `timeout` (failing the test
/// otherwise), its output drained as it comes.
pub fn run(command: Command, timeout: Duration) -> std::process::Output {
    let (status, stdout, stderr) = Spawned::start(command).wait(timeout);
    std::process::Output { status, stdout: stdout.into_bytes(), stderr: stderr.into_bytes() }
}

/// The binary `name` of another workspace crate, beside the test's own
/// `deps` folder, where `cargo test --workspace` builds every binary of
/// the workspace before any test runs.
pub fn workspace_binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's path");
    let profile_dir = exe.parent().and_then(Path::parent).expect("target/PROFILE/deps/TEST");
    let path = profile_dir.join(name);
    assert!(path.exists(), "{} is missing: run the tests with `cargo test --workspace` (it builds every binary first)", path.display());
    path
}
