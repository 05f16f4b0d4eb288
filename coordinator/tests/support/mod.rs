//! What the binary tests share: free loopback endpoints, bounded waits and
//! the fill job they queue.

#![allow(dead_code)]

use std::time::Duration;

use protocol::*;

/// A `tcp/` endpoint on a free loopback port.
pub fn free_endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    format!("tcp/127.0.0.1:{port}")
}

/// Awaits `f` for at most `secs` seconds, failing the test otherwise.
pub async fn within<T>(secs: u64, what: &str, f: impl std::future::IntoFuture<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(secs), f).await.unwrap_or_else(|_| panic!("timed out after {secs} s: {what}"))
}

/// Fill the shelf at `aisle` of store-a with `program`.
pub fn fill_spec(program: &ShelfProgram, aisle: u16) -> JobSpec {
    JobSpec {
        store: StoreId::new("store-a").unwrap(),
        shelf: ShelfLocation { aisle, bay: 1, board: 1, geometry: ShelfGeometry::default() },
        program: program.id.clone(),
        program_version: None,
        quantity: Quantity::Fill,
        priority: 1,
        not_before_ms: None,
        deadline_ms: None,
    }
}
