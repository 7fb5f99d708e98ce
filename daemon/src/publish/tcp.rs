//! The TCP publisher: gpsd-style NDJSON on `[publish] tcp` (loopback by default).

use anyhow::Context;
use tokio::net::TcpListener;

use super::{client, Hub};

/// Binds `addr`; the listener is then served by [`serve`].
pub async fn bind(addr: &str) -> anyhow::Result<TcpListener> {
    TcpListener::bind(addr)
        .await
        .with_context(|| format!("publish.tcp: cannot listen on {addr}"))
}

/// Accepts clients until shutdown; each client is its own task.
pub async fn serve(listener: TcpListener, hub: Hub) {
    let mut shutdown = hub.shutdown.clone();
    loop {
        tokio::select! {
            _ = shutdown.changed() => return,
            r = listener.accept() => match r {
                Ok((stream, peer)) => {
                    // Fixes are small and rare: send each at once.
                    let _ = stream.set_nodelay(true);
                    let (rd, wr) = stream.into_split();
                    let hub = hub.clone();
                    tokio::spawn(async move {
                        client::serve(rd, wr, hub, peer.to_string()).await;
                    });
                }
                Err(e) => {
                    // EMFILE and friends: back off briefly rather than spin.
                    tracing::warn!("tcp accept: {e}");
                    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                }
            }
        }
    }
}
