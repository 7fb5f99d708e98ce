//! The append-only NDJSON file log: every published object, one per line.
//!
//! Lines are handed to the kernel as soon as the queue is momentarily empty, so a crash of
//! starfixd loses nothing already published; `fsync` decides what survives a power cut:
//! after every FIX, every `interval`, or never (left to the kernel). On shutdown the queue
//! is drained and the file synced before the process exits. SIGHUP reopens the file, for
//! logrotate.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use tokio::fs::{File, OpenOptions};
use tokio::io::AsyncWriteExt;
use tokio::sync::{mpsc, watch};

use crate::messages::Event;

/// When the log is synced to stable storage.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fsync {
    /// `fdatasync` after every FIX.
    EveryFix,
    /// `fdatasync` at most this often while there is something unsynced.
    Interval(Duration),
    /// Never explicitly (the kernel writes back on its own schedule).
    Never,
}

/// Opens (creating, appending) the log at `path`.
pub async fn open(path: &PathBuf) -> anyhow::Result<File> {
    OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .await
        .with_context(|| format!("publish.file: cannot open {}", path.display()))
}

/// Writes events until the channel closes, then syncs. `reopen` changes on SIGHUP.
pub async fn run(
    mut file: File,
    path: PathBuf,
    mut rx: mpsc::Receiver<Event>,
    fsync: Fsync,
    mut reopen: watch::Receiver<u64>,
) {
    let period = match fsync {
        Fsync::Interval(d) if !d.is_zero() => d,
        _ => Duration::from_secs(3600),
    };
    let mut ticker = tokio::time::interval(period);
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut dirty = false;
    let mut buf = Vec::with_capacity(4096);
    loop {
        tokio::select! {
            ev = rx.recv() => {
                let Some(e) = ev else { break };
                buf.clear();
                let mut fix = e.class == "FIX";
                push(&mut buf, &e);
                while let Ok(e) = rx.try_recv() {
                    fix |= e.class == "FIX";
                    push(&mut buf, &e);
                }
                if let Err(err) = file.write_all(&buf).await {
                    tracing::error!("file log {}: write failed: {err}", path.display());
                    continue;
                }
                dirty = true;
                if fix && fsync == Fsync::EveryFix {
                    sync(&mut file, &path).await;
                    dirty = false;
                }
            }
            _ = ticker.tick(), if matches!(fsync, Fsync::Interval(_)) && dirty => {
                sync(&mut file, &path).await;
                dirty = false;
            }
            r = reopen.changed() => {
                if r.is_err() {
                    // The signal handler is gone: shutting down; keep draining.
                    reopen = watch::channel(0).1;
                    continue;
                }
                sync(&mut file, &path).await;
                match open(&path).await {
                    Ok(f) => {
                        file = f;
                        tracing::info!("file log {} reopened", path.display());
                    }
                    Err(err) => tracing::error!("{err:#}; keeping the old file"),
                }
            }
        }
    }
    if fsync != Fsync::Never || dirty {
        sync(&mut file, &path).await;
    }
}

fn push(buf: &mut Vec<u8>, e: &Event) {
    buf.extend_from_slice(e.line.as_bytes());
    buf.push(b'\n');
}

async fn sync(file: &mut File, path: &std::path::Path) {
    let _ = file.flush().await;
    if let Err(e) = file.sync_data().await {
        tracing::warn!("file log {}: fdatasync failed: {e}", path.display());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages;

    #[tokio::test]
    async fn every_event_is_on_disk_when_the_channel_closes_and_reopen_appends() {
        let dir = std::env::temp_dir().join(format!("starfix-filelog-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("fix.ndjson");
        let _ = std::fs::remove_file(&path);
        let (tx, rx) = mpsc::channel(16);
        let (hup_tx, hup_rx) = watch::channel(0u64);
        let file = open(&path).await.expect("open");
        let task = tokio::spawn(run(file, path.clone(), rx, Fsync::EveryFix, hup_rx));
        for i in 0..10 {
            tx.send(messages::error(&format!("e{i}")))
                .await
                .expect("send");
        }
        // logrotate moves the file away, then SIGHUP: later lines go to a new file.
        tokio::time::sleep(Duration::from_millis(50)).await;
        let rotated = dir.join("fix.ndjson.1");
        std::fs::rename(&path, &rotated).expect("rename");
        hup_tx.send(1).expect("hup");
        tokio::time::sleep(Duration::from_millis(50)).await;
        tx.send(messages::error("after")).await.expect("send");
        drop(tx);
        task.await.expect("join");
        let old = std::fs::read_to_string(&rotated).expect("read");
        assert_eq!(old.lines().count(), 10);
        let new = std::fs::read_to_string(&path).expect("read");
        assert_eq!(new.lines().count(), 1);
        assert!(new.contains("after"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
