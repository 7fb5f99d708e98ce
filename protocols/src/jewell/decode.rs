//! Stream decoder: start byte, length, checksum, command.

use super::frame::{bcd3, Reading, READING_CMD, READING_LEN, START};
use crate::lines::{Step, SyncBuffer};
use crate::{DecodeStats, Decoder};

/// Largest LEN accepted; longer claims are treated as a false start byte.
pub const MAX_LEN: u8 = 32;

/// Decodes Jewell frames into [`Reading`]s.
///
/// Counts: `bad_length` (a LEN under 4 or over [`MAX_LEN`], or a reading whose LEN is not
/// 13), `bad_checksum`, `ignored` (a checksummed frame of another command, e.g. the
/// acknowledgement of a mode command), `invalid` (a BCD digit above 9),
/// `resyncs`/`skipped_bytes`. After a bad length or checksum the search restarts one byte
/// after the false start byte, so a frame inside the rejected span is still found.
#[derive(Debug, Clone, Default)]
pub struct JewellDecoder {
    buf: SyncBuffer,
    stats: DecodeStats,
}

impl JewellDecoder {
    /// A decoder for any device address (the address is reported in each reading).
    pub fn new() -> Self {
        Self::default()
    }
}

fn step(b: &[u8], stats: &mut DecodeStats) -> Step<Reading> {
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
        stats.ignored += 1;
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
        self.buf.feed(bytes, &mut self.stats, step)
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
