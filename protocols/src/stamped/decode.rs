//! Line decoder and the re-stamping adapter.

use crate::lines::LineBuffer;
use crate::{DecodeStats, Decoder, DeviceTime, Observation, TimeScale};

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
}

impl StampedDecoder {
    /// A decoder; it needs no configuration.
    pub fn new() -> Self {
        Self::default()
    }
}

fn hex(d: u8) -> Option<u8> {
    match d {
        b'0'..=b'9' => Some(d - b'0'),
        b'a'..=b'f' => Some(d - b'a' + 10),
        b'A'..=b'F' => Some(d - b'A' + 10),
        _ => None,
    }
}

fn parse(line: &[u8]) -> Option<Chunk> {
    let rest = line.strip_prefix(b"(")?;
    let close = rest.iter().position(|&b| b == b')')?;
    let (time, rest) = (&rest[..close], &rest[close + 1..]);
    let dot = time.iter().position(|&b| b == b'.')?;
    let (secs, frac) = (&time[..dot], &time[dot + 1..]);
    let all_digits = |s: &[u8]| !s.is_empty() && s.iter().all(u8::is_ascii_digit);
    if !all_digits(secs) || secs.len() > 12 || !(frac.len() == 6 || frac.len() == 9) {
        return None;
    }
    if !all_digits(frac) {
        return None;
    }
    let num = |s: &[u8]| s.iter().fold(0i64, |v, &d| v * 10 + i64::from(d - b'0'));
    let time_us = num(secs) * 1_000_000 + num(&frac[..6]);
    let data = rest.strip_prefix(b" ")?.trim_ascii_end();
    if data.len() % 2 != 0 {
        return None;
    }
    // Sized once: collecting an `Option` iterator grows the vector from nothing.
    let mut bytes = Vec::with_capacity(data.len() / 2);
    for p in data.chunks_exact(2) {
        bytes.push(hex(p[0])? << 4 | hex(p[1])?);
    }
    Some(Chunk { time_us, bytes })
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

/// Frames that map to the common observation (for [`Stamped::observation`]).
pub trait Observe {
    /// The frame's observation, if it has one.
    fn observation(&self) -> Option<Observation>;
}

impl Observe for crate::nivel::Reading {
    fn observation(&self) -> Option<Observation> {
        crate::nivel::Reading::observation(self)
    }
}

impl Observe for crate::jewell::Reading {
    fn observation(&self) -> Option<Observation> {
        crate::jewell::Reading::observation(self)
    }
}

impl Observe for crate::sagitta::Solution {
    fn observation(&self) -> Option<Observation> {
        crate::sagitta::Solution::observation(self)
    }
}

impl Observe for crate::native::Solution {
    fn observation(&self) -> Option<Observation> {
        crate::native::Solution::observation(self)
    }
}

impl Observe for crate::nmea::TimeSentence {
    fn observation(&self) -> Option<Observation> {
        crate::nmea::TimeSentence::observation(self)
    }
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
