//! Line decoder and the re-stamping adapter.

use crate::hex::{HIGH, VALUE as HEX};
use crate::lines::LineBuffer;
use crate::{DecodeStats, Decoder, DeviceTime, Observation, Observe, TimeScale};

/// Most bytes one line carries.
pub const MAX_CHUNK: usize = 1024;
/// Longest line accepted: the time, a space and 2·[`MAX_CHUNK`] hex digits.
pub const MAX_LINE: usize = 2 * MAX_CHUNK + 32;

/// One recorded read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Chunk {
    /// Receive time, POSIX µs (UTC); 9-digit fractions are truncated to µs.
    pub time_us: i64,
    /// The bytes of the read.
    pub bytes: Vec<u8>,
}

/// Decodes the recording into [`Chunk`]s.
///
/// Counts: `invalid` (a line that is neither comment nor record: bad time, odd or non-hex
/// digits), `overflow` (a line over [`MAX_LINE`]).
#[derive(Debug, Clone, Default)]
pub struct StampedDecoder {
    lines: LineBuffer<MAX_LINE>,
    stats: DecodeStats,
    /// The bytes of the read last decoded by [`StampedDecoder::feed_each`].
    read: Vec<u8>,
}

impl StampedDecoder {
    /// A decoder; it needs no configuration.
    pub fn new() -> Self {
        Self::default()
    }
}

/// Eight hex digits (the first in the low byte, as `from_le_bytes` loads them) to their four
/// bytes, and a mask that is zero exactly when all eight were hex digits: the same as [`HEX`]
/// digit by digit (`hex8_is_the_table`), in about what the table costs for one pair.
fn hex8(w: u64) -> (u32, u64) {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const HIGH: u64 = 0x80 * ONES;
    // With the high bits cleared no byte can carry into the next, so adding `0x80 - lo`
    // sets a byte's high bit exactly when it is ≥ lo, and adding `0x7F - hi` when it is > hi.
    let x = w & !HIGH;
    let within = |x: u64, lo: u64, hi: u64| (x + (0x80 - lo) * ONES) & !(x + (0x7F - hi) * ONES);
    let digit = within(x, 0x30, 0x39);
    // `| 0x20` folds upper case onto lower case; only letters change meaning by it.
    let letter = within(x | (0x20 * ONES), 0x61, 0x66) & HIGH;
    // Bad: a byte with its own high bit set, or neither digit nor letter.
    let bad = (w | !(digit | letter)) & HIGH;
    // '0'–'9' hold their value in the low nibble; 'a'–'f' and 'A'–'F' hold 1–6, plus 9.
    let v = (x & (0x0F * ONES)) + (letter >> 7) * 9;
    // Pair the nibbles (each 16-bit lane's low byte = first << 4 | second), then close up
    // the four bytes.
    let v = ((v << 4) | (v >> 8)) & 0x00FF_00FF_00FF_00FF;
    let v = (v | (v >> 8)) & 0x0000_FFFF_0000_FFFF;
    let v = v | (v >> 16);
    (v as u32, bad)
}

/// The leading ASCII digits of `s`: their value (wrapping, so exact up to 18 digits) and count.
fn leading_digits(s: &[u8]) -> (i64, usize) {
    let (mut v, mut n) = (0i64, 0);
    for &b in s {
        let d = b.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        v = v.wrapping_mul(10).wrapping_add(i64::from(d));
        n += 1;
    }
    (v, n)
}

fn parse(line: &[u8]) -> Option<Chunk> {
    let mut bytes = Vec::new();
    let time_us = parse_into(line, &mut bytes)?;
    Some(Chunk { time_us, bytes })
}

/// [`parse`] with the bytes written to `bytes` (its length set to theirs): the receive time.
fn parse_into(line: &[u8], bytes: &mut Vec<u8>) -> Option<i64> {
    // `(` 1–12 digits `.` 6 or 9 digits `)`, read in one pass; any other byte before the
    // first `)` refuses the line.
    let rest = line.strip_prefix(b"(")?;
    let (secs, n) = leading_digits(rest);
    let rest = rest[n..]
        .strip_prefix(b".")
        .filter(|_| (1..=12).contains(&n))?;
    let (frac, f) = leading_digits(rest);
    let rest = rest[f..].strip_prefix(b")").filter(|_| f == 6 || f == 9)?;
    // A nine-digit fraction is truncated to µs.
    let time_us = secs * 1_000_000 + if f == 9 { frac / 1000 } else { frac };
    let data = rest.strip_prefix(b" ")?.trim_ascii_end();
    if data.len() % 2 != 0 {
        return None;
    }
    // Eight digits at a time, the few left through the table. A line is all hex or refused
    // whole, so the bytes are decoded first and the line rejected once at the end.
    // Every byte is written below: a length already right needs no zero fill.
    bytes.resize(data.len() / 2, 0);
    let (words, tail) = data.as_chunks::<8>();
    let (out_words, out_tail) = bytes.as_chunks_mut::<4>();
    let mut bad = 0;
    for (o, w) in out_words.iter_mut().zip(words) {
        let (v, b) = hex8(u64::from_le_bytes(*w));
        *o = v.to_le_bytes();
        bad |= b;
    }
    let mut seen = 0u8;
    for (b, p) in out_tail.iter_mut().zip(tail.chunks_exact(2)) {
        let (hi, lo) = (HEX[usize::from(p[0])], HEX[usize::from(p[1])]);
        seen |= hi | lo;
        *b = hi << 4 | lo;
    }
    if bad != 0 || seen & HIGH != 0 {
        return None;
    }
    Some(time_us)
}

impl StampedDecoder {
    /// [`Decoder::feed`] without collecting: `on_read` gets each read's receive time and
    /// bytes as its line completes (no allocation per line).
    pub fn feed_each(&mut self, bytes: &[u8], mut on_read: impl FnMut(i64, &[u8])) {
        let read = &mut self.read;
        self.lines.feed(bytes, &mut self.stats, |line, stats| {
            let l = line.trim_ascii();
            if l.is_empty() || l.starts_with(b"#") {
                return;
            }
            match parse_into(l, read) {
                Some(t) => {
                    stats.frames += 1;
                    on_read(t, read);
                }
                None => stats.invalid += 1,
            }
        });
    }
}

impl Decoder for StampedDecoder {
    type Frame = Chunk;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Chunk> {
        let mut out = Vec::new();
        self.lines.feed(bytes, &mut self.stats, |line, stats| {
            let l = line.trim_ascii();
            if l.is_empty() || l.starts_with(b"#") {
                return;
            }
            match parse(l) {
                Some(c) => {
                    stats.frames += 1;
                    out.push(c);
                }
                None => stats.invalid += 1,
            }
        });
        out
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}

/// Whether a file that starts with `head` is a stamped recording rather than a raw capture:
/// its first line is the [`super::HEADER`] or a record `(digits.digits) …`. For tools that
/// accept either (`starfix decode`, `replay`).
pub fn looks_stamped(head: &[u8]) -> bool {
    let first = head.split(|&b| b == b'\n').next().unwrap_or_default();
    first.starts_with(super::HEADER.as_bytes())
        || (first.starts_with(b"(") && parse(first.trim_ascii_end()).is_some())
}

/// A frame with the receive time of the read that completed it.
#[derive(Debug, Clone, PartialEq)]
pub struct Stamped<F> {
    /// Receive time (UTC, POSIX µs).
    pub time: DeviceTime,
    /// The inner protocol's frame.
    pub frame: F,
}

impl<F: Observe> Stamped<F> {
    /// The inner observation, with the receive time filled in where the frame has none.
    pub fn observation(&self) -> Option<Observation> {
        Some(match self.frame.observation()? {
            Observation::Tilt(mut t) => {
                t.time = t.time.or(Some(self.time));
                Observation::Tilt(t)
            }
            Observation::Attitude(mut a) => {
                a.time = a.time.or(Some(self.time));
                Observation::Attitude(a)
            }
            o => o,
        })
    }
}

/// Runs a stream decoder over a stamped recording: feed the file's bytes, get the inner
/// frames each with the time of the line that completed it. Stats are the container's and the
/// inner decoder's, merged.
#[derive(Debug, Clone)]
pub struct Restamp<D> {
    lines: StampedDecoder,
    inner: D,
    stats: DecodeStats,
}

impl<D: Decoder> Restamp<D> {
    /// Wraps `inner` (e.g. a `JewellDecoder`).
    pub fn new(inner: D) -> Self {
        Self {
            lines: StampedDecoder::new(),
            inner,
            stats: DecodeStats::default(),
        }
    }

    /// The inner decoder.
    pub fn inner(&self) -> &D {
        &self.inner
    }
}

impl<D: Decoder> Decoder for Restamp<D> {
    type Frame = Stamped<D::Frame>;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Self::Frame> {
        let mut out = Vec::new();
        for chunk in self.lines.feed(bytes) {
            let time = DeviceTime {
                scale: TimeScale::Utc,
                micros: chunk.time_us,
                leap: false,
            };
            out.extend(
                self.inner
                    .feed(&chunk.bytes)
                    .into_iter()
                    .map(|frame| Stamped { time, frame }),
            );
        }
        let mut stats = self.lines.stats().clone();
        // Container lines are not frames of the protocol: report the inner frame count.
        stats.frames = 0;
        stats.merge(self.inner.stats());
        self.stats = stats;
        out
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `hex8` agrees with the table for every byte value in every one of the eight places
    /// (the others holding hex digits), so the word-at-a-time path accepts and decodes exactly
    /// what the pair-at-a-time path does.
    #[test]
    fn hex8_is_the_table() {
        let fill = *b"0aF9fA5c";
        for place in 0..8 {
            for b in 0..=255u8 {
                let mut w = fill;
                w[place] = b;
                let (v, bad) = hex8(u64::from_le_bytes(w));
                let table: Option<Vec<u8>> = w
                    .chunks_exact(2)
                    .map(|p| {
                        let (hi, lo) = (HEX[usize::from(p[0])], HEX[usize::from(p[1])]);
                        ((hi | lo) & HIGH == 0).then_some(hi << 4 | lo)
                    })
                    .collect();
                match table {
                    Some(t) => {
                        assert_eq!(bad, 0, "{w:?}");
                        assert_eq!(v.to_le_bytes().to_vec(), t, "{w:?}");
                    }
                    None => assert_ne!(bad, 0, "{w:?}"),
                }
            }
        }
    }
}
