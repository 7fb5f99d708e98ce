//! Stream decoder: start byte, length, checksum, command.

use super::frame::{bcd3, Reading, READING_CMD, READING_LEN, START};
use crate::{DecodeStats, Decoder};

/// Largest LEN accepted; longer claims are treated as a false start byte.
pub const MAX_LEN: u8 = 32;

/// Decodes Jewell frames into [`Reading`]s.
///
/// Counts: `bad_length` (a LEN under 4 or over [`MAX_LEN`], or a reading whose LEN is not
/// 13), `bad_checksum`, `unknown` (a checksummed frame of another command, e.g. the
/// acknowledgement of a mode command), `invalid` (a BCD digit above 9),
/// `resyncs`/`skipped_bytes`. After a bad length or checksum the search restarts one byte
/// after the false start byte, so a frame inside the rejected span is still found.
#[derive(Debug, Clone, Default)]
pub struct JewellDecoder {
    buf: Vec<u8>,
    stats: DecodeStats,
    skipping: bool,
}

impl JewellDecoder {
    /// A decoder for any device address (the address is reported in each reading).
    pub fn new() -> Self {
        Self::default()
    }
}

enum Step {
    NeedMore,
    Skip(usize),
    Frame(usize, Option<Reading>),
}

fn step(b: &[u8], stats: &mut DecodeStats) -> Step {
    let Some(start) = b.iter().position(|&c| c == START) else {
        return if b.is_empty() {
            Step::NeedMore
        } else {
            Step::Skip(b.len())
        };
    };
    if start > 0 {
        return Step::Skip(start);
    }
    let Some(&len) = b.get(1) else {
        return Step::NeedMore;
    };
    if !(4..=MAX_LEN).contains(&len) {
        stats.bad_length += 1;
        return Step::Skip(1);
    }
    let total = usize::from(len) + 1;
    if b.len() < total {
        return Step::NeedMore;
    }
    let sum = b[1..total - 1].iter().fold(0u8, |s, &c| s.wrapping_add(c));
    if sum != b[total - 1] {
        stats.bad_checksum += 1;
        return Step::Skip(1);
    }
    if b[3] != READING_CMD {
        stats.unknown += 1;
        return Step::Frame(total, None);
    }
    if len != READING_LEN {
        stats.bad_length += 1;
        return Step::Frame(total, None);
    }
    let reading = (|| {
        Some(Reading {
            address: b[2],
            x_mdeg: bcd3(&b[4..7])?,
            y_mdeg: bcd3(&b[7..10])?,
            t_mc: bcd3(&b[10..13])?,
        })
    })();
    match reading {
        Some(r) => {
            stats.frames += 1;
            Step::Frame(total, Some(r))
        }
        None => {
            stats.invalid += 1;
            Step::Frame(total, None)
        }
    }
}

impl Decoder for JewellDecoder {
    type Frame = Reading;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Reading> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut pos = 0;
        loop {
            match step(&self.buf[pos..], &mut self.stats) {
                Step::NeedMore => break,
                Step::Skip(n) => {
                    if !self.skipping {
                        self.stats.resyncs += 1;
                    }
                    self.skipping = true;
                    self.stats.skipped_bytes += n as u64;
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

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
