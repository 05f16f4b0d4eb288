//! A WAN link the demo (and its tests) control: a TCP proxy on 127.0.0.1
//! between a store's chain router and headquarters', which counts the bytes
//! it carries and can be cut (every connection closed, new ones refused)
//! and healed.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;

/// Bytes the link carried, each way.
#[derive(Debug, Default)]
pub struct WanBytes {
    /// From the store to headquarters.
    pub up: AtomicU64,
    /// From headquarters to the store.
    pub down: AtomicU64,
}

/// One proxied link; dropped, it stops.
pub struct WanLink {
    /// Where the store's router connects (`tcp/<addr>`).
    pub addr: SocketAddr,
    pub bytes: Arc<WanBytes>,
    cut: watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
}

impl WanLink {
    /// Listens on a free port of 127.0.0.1 and forwards to `upstream`.
    pub async fn start(upstream: SocketAddr) -> std::io::Result<Self> {
        let listener = TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let bytes = Arc::new(WanBytes::default());
        let (cut, cut_rx) = watch::channel(false);
        let task = tokio::spawn(accept(listener, upstream, bytes.clone(), cut_rx));
        Ok(WanLink { addr, bytes, cut, task })
    }

    /// The endpoint for a Zenoh `connect` list.
    pub fn endpoint(&self) -> String {
        format!("tcp/{}", self.addr)
    }

    /// Cuts the link: open connections close, new ones are refused.
    pub fn cut(&self) {
        let _ = self.cut.send(true);
    }

    pub fn heal(&self) {
        let _ = self.cut.send(false);
    }

    pub fn is_cut(&self) -> bool {
        *self.cut.borrow()
    }

    /// Bytes carried so far, up and down.
    pub fn carried(&self) -> (u64, u64) {
        (self.bytes.up.load(Ordering::Relaxed), self.bytes.down.load(Ordering::Relaxed))
    }
}

impl Drop for WanLink {
    fn drop(&mut self) {
        self.task.abort();
        // Closes the connections too.
        let _ = self.cut.send(true);
    }
}

async fn accept(listener: TcpListener, upstream: SocketAddr, bytes: Arc<WanBytes>, cut: watch::Receiver<bool>) {
    loop {
        let Ok((inbound, _)) = listener.accept().await else { continue };
        if *cut.borrow() {
            drop(inbound);
            continue;
        }
        let Ok(outbound) = TcpStream::connect(upstream).await else { continue };
        let _ = (inbound.set_nodelay(true), outbound.set_nodelay(true));
        let (bytes, mut cut) = (bytes.clone(), cut.clone());
        tokio::spawn(async move {
            let (mut in_read, mut in_write) = inbound.into_split();
            let (mut out_read, mut out_write) = outbound.into_split();
            let up = pump(&mut in_read, &mut out_write, &bytes.up);
            let down = pump(&mut out_read, &mut in_write, &bytes.down);
            tokio::select! {
                _ = up => {}
                _ = down => {}
                _ = cut.wait_for(|c| *c) => {}
            }
            // Dropping both halves closes both connections.
        });
    }
}

/// Copies until either side closes, counting into `counter`.
async fn pump(from: &mut (impl AsyncReadExt + Unpin), to: &mut (impl AsyncWriteExt + Unpin), counter: &AtomicU64) {
    let mut buffer = vec![0u8; 16 * 1024];
    loop {
        match from.read(&mut buffer).await {
            Ok(0) | Err(_) => return,
            Ok(n) => {
                if to.write_all(&buffer[..n]).await.is_err() {
                    return;
                }
                counter.fetch_add(n as u64, Ordering::Relaxed);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn the_link_carries_counts_cuts_and_heals() {
        let echo = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let upstream = echo.local_addr().unwrap();
        tokio::spawn(async move {
            loop {
                let (mut s, _) = echo.accept().await.unwrap();
                tokio::spawn(async move {
                    let mut b = [0u8; 64];
                    while let Ok(n) = s.read(&mut b).await {
                        if n == 0 || s.write_all(&b[..n]).await.is_err() {
                            break;
                        }
                    }
                });
            }
        });
        let link = WanLink::start(upstream).await.unwrap();
        let mut client = TcpStream::connect(link.addr).await.unwrap();
        client.write_all(b"hello").await.unwrap();
        let mut back = [0u8; 5];
        client.read_exact(&mut back).await.unwrap();
        assert_eq!(&back, b"hello");
        assert_eq!(link.carried(), (5, 5));
        link.cut();
        // The open connection ends, and a new one is closed at once.
        let mut rest = [0u8; 1];
        let ended = tokio::time::timeout(std::time::Duration::from_secs(5), client.read(&mut rest)).await.unwrap();
        assert!(matches!(ended, Ok(0) | Err(_)));
        let mut refused = TcpStream::connect(link.addr).await.unwrap();
        let ended = tokio::time::timeout(std::time::Duration::from_secs(5), refused.read(&mut rest)).await.unwrap();
        assert!(matches!(ended, Ok(0) | Err(_)));
        link.heal();
        let mut again = TcpStream::connect(link.addr).await.unwrap();
        again.write_all(b"x").await.unwrap();
        again.read_exact(&mut rest).await.unwrap();
        assert_eq!(&rest, b"x");
    }
}
