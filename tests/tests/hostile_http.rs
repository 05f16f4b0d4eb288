//! The HTTP server against hostile clients, the coordinator a process of
//! its own: 20,000 half-open connections (each sends half a request and
//! stops) from two loopback addresses, while another client keeps using
//! the API; and a burst of wrong tokens. The server holds at most its
//! per-client cap of them, closes the rest at once, drops those it held at
//! the header deadline, keeps answering within a second, and its memory
//! and descriptors come back to where they were.

use std::process::Command;
use std::time::{Duration, Instant};

use test_support::{free_endpoint, free_port, within, workspace_binary, Spawned};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

const HEADER_TIMEOUT_MS: u64 = 2_000;
const PER_CLIENT: usize = 256;
const FLOOD: usize = 20_000;
const ATTACKERS: [[u8; 4]; 2] = [[127, 0, 0, 2], [127, 0, 0, 3]];

/// A field of /proc/PID/status, in kB.
fn status_kb(pid: u32, field: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status.lines().find(|l| l.starts_with(field)).unwrap_or_else(|| panic!("{field} in /proc/{pid}/status"));
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

fn open_descriptors(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd")).unwrap().count()
}

/// One request on a connection of its own: the status (0 when nothing
/// answered) and how long it took.
async fn request(port: u16, path: &str, token: Option<&str>) -> (u16, Duration) {
    let started = Instant::now();
    let Ok(mut stream) = TcpStream::connect(("127.0.0.1", port)).await else { return (0, started.elapsed()) };
    let auth = token.map_or(String::new(), |t| format!("Authorization: Bearer {t}\r\n"));
    stream.write_all(format!("GET {path} HTTP/1.1\r\nHost: localhost\r\n{auth}Connection: close\r\n\r\n").as_bytes()).await.unwrap();
    let mut answer = Vec::new();
    let _ = stream.read_to_end(&mut answer).await;
    let text = String::from_utf8_lossy(&answer);
    let status = text.split_whitespace().nth(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    (status, started.elapsed())
}

/// Drops the held connections the server has closed; returns how many
/// are still open.
fn cull(held: &mut Vec<TcpStream>) -> usize {
    let mut byte = [0u8; 64];
    held.retain(|s| match s.try_read(&mut byte) {
        Ok(0) => false,
        Ok(_) => false, // an answer (408 or 400): the server is done with it
        Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => true,
        Err(_) => false,
    });
    held.len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn twenty_thousand_half_open_connections_neither_hold_the_server_nor_its_memory() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("coordinator.json5");
    std::fs::write(
        &config,
        format!("{{ http_header_timeout_ms: {HEADER_TIMEOUT_MS}, http_connections_per_client: {PER_CLIENT}, http_max_connections: 4096 }}"),
    )
    .unwrap();
    let (port, endpoint) = (free_port(), free_endpoint());
    let mut command = Command::new(workspace_binary("coordinator"));
    command.args(["serve", "--config", config.to_str().unwrap(), "--data", dir.path().join("data").to_str().unwrap()]);
    command.args(["--listen", &endpoint, "--link-security", "none", "--http", &format!("127.0.0.1:{port}")]);
    let server = Spawned::start(command);
    let pid = server.id();
    within(30, "the API up", async {
        while request(port, "/api/openapi.json", None).await.0 != 200 {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    let (rss_before, fds_before) = (status_kb(pid, "VmRSS:"), open_descriptors(pid));

    // A keep-alive connection left idle after its request ends at the
    // header deadline too.
    let mut idle = TcpStream::connect(("127.0.0.1", port)).await.unwrap();
    idle.write_all(b"GET /api/openapi.json HTTP/1.1\r\nHost: localhost\r\n\r\n").await.unwrap();
    let mut answer = vec![0u8; 1 << 16];
    let n = idle.read(&mut answer).await.unwrap();
    assert!(String::from_utf8_lossy(&answer[..n]).starts_with("HTTP/1.1 200"), "{}", String::from_utf8_lossy(&answer[..n]));
    let idle_since = Instant::now();
    let ended = within(HEADER_TIMEOUT_MS / 1000 + 10, "the idle connection closed", async {
        loop {
            match idle.read(&mut answer).await {
                Ok(0) | Err(_) => break idle_since.elapsed(),
                Ok(_) => continue, // the rest of the first answer
            }
        }
    })
    .await;
    assert!(ended >= Duration::from_millis(HEADER_TIMEOUT_MS / 2), "closed after {ended:?}, before the deadline");

    // Wrong tokens from one address: 401 for a burst, then 429.
    let mut statuses = Vec::new();
    for _ in 0..30 {
        statuses.push(request(port, "/api/robots", Some("sft_not-a-token")).await.0);
    }
    assert!(statuses[..20].iter().all(|&s| s == 401), "{statuses:?}");
    assert!(statuses[20..].iter().all(|&s| s == 429), "{statuses:?}");

    // The flood, with a client using the API beside it.
    let (probe_stop, mut probe_stopped) = tokio::sync::watch::channel(false);
    let probe = tokio::spawn(async move {
        let mut worst = Duration::ZERO;
        let mut answers = 0;
        loop {
            let (status, took) = request(port, "/api/openapi.json", None).await;
            assert_eq!(status, 200, "the API answered {status} during the flood");
            worst = worst.max(took);
            answers += 1;
            if tokio::time::timeout(Duration::from_millis(100), probe_stopped.wait_for(|s| *s)).await.is_ok() {
                return (answers, worst);
            }
        }
    });
    let mut held = Vec::new();
    let mut most_held = 0;
    let started = Instant::now();
    for i in 0..FLOOD {
        let socket = TcpSocket::new_v4().unwrap();
        socket.bind((ATTACKERS[i % ATTACKERS.len()], 0).into()).unwrap();
        let Ok(mut stream) = socket.connect(([127, 0, 0, 1], port).into()).await else { continue };
        // Half a request: the headers never end.
        let _ = stream.write_all(b"GET /api/robots HTTP/1.1\r\nHost: localhost\r\nX-Slow: ").await;
        held.push(stream);
        if i % 200 == 199 {
            most_held = most_held.max(cull(&mut held));
        }
    }
    let flood_took = started.elapsed();
    let server_fds_in_flood = open_descriptors(pid);
    assert!(
        server_fds_in_flood <= fds_before + ATTACKERS.len() * PER_CLIENT + 16,
        "the server holds {server_fds_in_flood} descriptors (from {fds_before}), past its caps"
    );
    // At the deadline the server lets go of the ones it held.
    within(HEADER_TIMEOUT_MS / 1000 + 10, "the held connections closed by the header deadline", async {
        while cull(&mut held) > 0 {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    within(10, "the server's descriptors back", async {
        while open_descriptors(pid) > fds_before + 8 {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await;
    let _ = probe_stop.send(true);
    let (answers, worst) = probe.await.unwrap();
    assert!(answers >= 5 && worst < Duration::from_secs(1), "{answers} answers during the flood, the slowest in {worst:?}");
    let rss_after = status_kb(pid, "VmRSS:");
    assert!(rss_after <= rss_before + 50 * 1024, "RSS {rss_before} kB before, {rss_after} kB after");
    eprintln!(
        "flood of {FLOOD} in {flood_took:?}: the client saw at most {most_held} held, the server {server_fds_in_flood} descriptors (from {fds_before}); \
         {answers} API answers, the slowest {worst:?}; RSS {rss_before} → {rss_after} kB"
    );
    drop(server);
}
