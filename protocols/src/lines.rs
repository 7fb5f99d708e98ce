//! Framing shared by the stream decoders: a bounded line buffer (the line protocols) and a
//! sync-search buffer with resync accounting (the binary serial protocols).

use crate::DecodeStats;

/// Collects newline-terminated lines of at most `MAX` bytes across `feed` calls.
///
/// A line longer than `MAX` counts one `overflow` and is dropped up to its newline. A final
/// line without a newline is held until its newline arrives.
#[derive(Debug, Clone, Default)]
pub(crate) struct LineBuffer<const MAX: usize> {
    line: Vec<u8>,
    overflowed: bool,
}

impl<const MAX: usize> LineBuffer<MAX> {
    /// Feeds `bytes`; calls `on_line` with each complete line (without its `\n`, untrimmed)
    /// that did not overflow.
    pub(crate) fn feed(
        &mut self,
        bytes: &[u8],
        stats: &mut DecodeStats,
        mut on_line: impl FnMut(&[u8], &mut DecodeStats),
    ) {
        let mut rest = bytes;
        while !rest.is_empty() {
            let Some(i) = memchr::memchr(b'\n', rest) else {
                // No newline: hold the partial line for the next call.
                self.append(rest, stats);
                break;
            };
            let part = &rest[..i];
            rest = &rest[i + 1..];
            if self.line.is_empty() && !self.overflowed {
                // The whole line is in `bytes`: pass it without copying. The bound is the
                // one `append` applies to an empty buffer.
                if part.len() > MAX {
                    stats.overflow += 1;
                } else {
                    on_line(part, stats);
                }
            } else {
                self.append(part, stats);
                if !self.overflowed {
                    on_line(&self.line, stats);
                }
                self.line.clear();
            }
            self.overflowed = false;
        }
    }

    /// Adds `part` to the line, or drops the line (one `overflow`) when it would exceed `MAX`.
    fn append(&mut self, part: &[u8], stats: &mut DecodeStats) {
        if self.overflowed {
            return;
        }
        if self.line.len() + part.len() > MAX {
            stats.overflow += 1;
            self.overflowed = true;
            self.line.clear();
        } else {
            self.line.extend_from_slice(part);
        }
    }
}

/// What a sync-search step found at the front of the buffer.
pub(crate) enum Step<F> {
    /// Not enough bytes to decide.
    NeedMore,
    /// Drop this many bytes (no start, or a false start).
    Skip(usize),
    /// Consume a whole frame of this many bytes, yielding it or not.
    Frame(usize, Option<F>),
}

/// Buffers a byte stream and runs a decoder's `step` over it, counting one `resyncs` per run
/// of skipped bytes (whatever the chunking) and every skipped byte in `skipped_bytes`.
#[derive(Debug, Clone, Default)]
pub(crate) struct SyncBuffer {
    buf: Vec<u8>,
    /// Inside a run of skipped bytes.
    skipping: bool,
}

impl SyncBuffer {
    /// Appends `bytes` and steps until `step` needs more; keeps the undecided tail.
    pub(crate) fn feed<F>(
        &mut self,
        bytes: &[u8],
        stats: &mut DecodeStats,
        step: impl Fn(&[u8], &mut DecodeStats) -> Step<F>,
    ) -> Vec<F> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut pos = 0;
        loop {
            match step(&self.buf[pos..], stats) {
                Step::NeedMore => break,
                Step::Skip(n) => {
                    if !self.skipping {
                        stats.resyncs += 1;
                    }
                    self.skipping = true;
                    stats.skipped_bytes += n as u64;
                    pos += n;
                }
                Step::Frame(n, f) => {
                    self.skipping = false;
                    out.extend(f);
                    pos += n;
                }
            }
        }
        self.buf.drain(..pos);
        out
    }
}
