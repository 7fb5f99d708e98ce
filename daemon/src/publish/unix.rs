//! The Unix-socket publisher: the same request language as TCP, on `[publish] unix`.

use std::path::Path;

use anyhow::Context;
use tokio::net::UnixListener;

use super::{client, Hub};

/// Binds the socket at `path`, replacing a stale socket file left by an earlier run.
pub fn bind(path: &Path) -> anyhow::Result<UnixListener> {
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        use std::os::unix::fs::FileTypeExt;
        if meta.file_type().is_socket() {
            let _ = std::fs::remove_file(path);
        }
    }
    UnixListener::bind(path)
        .with_context(|| format!("publish.unix: cannot listen on {}", path.display()))
}

/// Accepts clients until shutdown, then removes the socket file.
pub async fn serve(listener: UnixListener, path: std::path::PathBuf, hub: Hub) {
    let mut shutdown = hub.shutdown.clone();
    loop {
        tokio::select! {
            _ = shutdown.changed() => break,
            r = listener.accept() => match r {
                Ok((stream, _)) => {
                    let (rd, wr) = stream.into_split();
                    let hub = hub.clone();
                    tokio::spawn(async move {
                        client::serve(rd, wr, hub, "unix".into()).await;
                    });
                }
                Err(e) => {
                    tracing::warn!("unix accept: {e}");
                    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                }
            }
        }
    }
    let _ = std::fs::remove_file(&path);
}
