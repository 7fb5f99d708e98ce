//! The stdout publisher: FIX lines (or every object) on standard output, for pipes and
//! `starfixd --demo`. Logs go to stderr or the journal, never here.

use tokio::io::AsyncWriteExt;
use tokio::sync::mpsc;

use crate::messages::Event;

/// Which objects go to stdout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Select {
    /// Only FIX objects.
    Fixes,
    /// Every published object.
    All,
}

/// Writes events until the channel closes (the fusion task ended), then flushes.
pub async fn run(mut rx: mpsc::Receiver<Event>, select: Select) {
    let mut out = tokio::io::stdout();
    let mut buf = Vec::with_capacity(4096);
    while let Some(e) = rx.recv().await {
        buf.clear();
        push(&mut buf, &e, select);
        while let Ok(e) = rx.try_recv() {
            push(&mut buf, &e, select);
        }
        if buf.is_empty() {
            continue;
        }
        if out.write_all(&buf).await.is_err() || out.flush().await.is_err() {
            // stdout closed (a pipe whose reader left): keep draining so fusion never waits.
            while rx.recv().await.is_some() {}
            return;
        }
    }
    let _ = out.flush().await;
}

fn push(buf: &mut Vec<u8>, e: &Event, select: Select) {
    if select == Select::All || e.class == "FIX" {
        buf.extend_from_slice(e.line.as_bytes());
        buf.push(b'\n');
    }
}
