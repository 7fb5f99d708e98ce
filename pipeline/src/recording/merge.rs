//! The k-way merge of every source's events into one time-ordered stream, holding back only
//! the look-ahead.

use std::collections::VecDeque;

use super::files::{FileError, Files};
use super::stream::{SourceStream, CHUNK, SNIFF};
use super::Event;
use crate::decoders::Decode;

/// The merge's look-ahead, µs of key: a source's event is handed on once every source has
/// been read this far past it, so a stamp up to this much older than the newest one read
/// of its source is still put in order. Five seconds is several frame intervals of the
/// slowest source (1 Hz time marks) and a typical NTP slew step; the events it holds are
/// a few hundred per source.
pub const LOOKAHEAD_US: i64 = 5_000_000;

/// What the merge reads from: one source's events, a batch at a time.
pub trait Lane {
    /// Appends the next events (in the order read) to `out`; `false` at the end (after the
    /// last events, if the end yielded any).
    fn fill(&mut self, out: &mut impl FnMut(Event)) -> Result<bool, FileError>;
    /// Counts an event that came in later than the look-ahead (see the module doc).
    fn count_late(&mut self) {}
}

/// A source read from its files: [`Files`] through a [`SourceStream`], read a [`CHUNK`] at a
/// time and fed [`FEED`] bytes a time.
#[derive(Debug)]
pub struct FileLane<D> {
    /// The files.
    pub files: Files,
    /// The decoding state.
    pub stream: SourceStream<D>,
    buf: Vec<u8>,
    /// `buf[pos..filled]`: read and not yet fed.
    pos: usize,
    filled: usize,
    /// Nothing read yet: the first read is [`FIRST_CHUNK`].
    first: bool,
}

/// Bytes of a read chunk fed to the stream per [`Lane::fill`]: the merge holds a fill's
/// events until it can hand them on, so a quarter chunk holds a quarter of the events (a
/// whole chunk of candump lines is ~1 300 events of 128 bytes, and their queue's pages are
/// fresh memory).
pub const FEED: usize = 16 * 1024;

/// A lane's first read: the merge's first event needs every lane's first events, and a run
/// waits for that event's day to read the EOP rows it needs (a whole [`CHUNK`] of each lane,
/// decoded, took 0.5 ms). The bytes `auto` tells a recording's format by, so that it sees
/// the same bytes as with any larger chunk.
pub const FIRST_CHUNK: usize = SNIFF;

impl<D: Decode> FileLane<D> {
    /// `stream` fed from `files`.
    pub fn new(files: Files, stream: SourceStream<D>) -> Self {
        FileLane {
            files,
            stream,
            buf: vec![0; CHUNK],
            pos: 0,
            filled: 0,
            first: true,
        }
    }
}

impl<D: Decode> Lane for FileLane<D> {
    fn fill(&mut self, out: &mut impl FnMut(Event)) -> Result<bool, FileError> {
        if self.pos >= self.filled {
            let len = if std::mem::take(&mut self.first) {
                FIRST_CHUNK
            } else {
                CHUNK
            };
            let n = self
                .files
                .read_chunk(self.buf.get_mut(..len).unwrap_or_default())?;
            if n == 0 {
                self.stream.finish(out);
                return Ok(false);
            }
            (self.pos, self.filled) = (0, n);
        }
        let end = self.filled.min(self.pos + FEED);
        self.stream
            .feed(self.buf.get(self.pos..end).unwrap_or_default(), out);
        self.pos = end;
        Ok(true)
    }

    fn count_late(&mut self) {
        self.stream.count_late();
    }
}

/// A read error of source `source`'s recording.
#[derive(Debug)]
pub struct LaneError {
    /// The source's index.
    pub source: usize,
    /// The file error.
    pub error: FileError,
}

/// The merge's state of one lane.
#[derive(Debug)]
struct Head<L> {
    lane: L,
    /// Events read and not yet handed on, in (key, source) order.
    held: VecDeque<Event>,
    /// The largest key read so far.
    high: i64,
    ended: bool,
}

/// The k-way merge over per-source lanes, ordered by `(key_us, source)` and, among equal
/// keys, by lane then read order: the order a stable sort of the concatenation of every
/// lane's events by `(key_us, source)` gives, as long as no event is late (see the module
/// doc). Pulls from a lane only when an event cannot be handed on without it.
#[derive(Debug)]
pub struct Merge<L> {
    heads: Vec<Head<L>>,
    lookahead_us: i64,
    /// The key of the last event handed on.
    released: i64,
    /// Events held across all lanes (for the memory test and reports).
    max_held: usize,
}

impl<L: Lane> Merge<L> {
    /// Merges `lanes` with the look-ahead [`LOOKAHEAD_US`].
    pub fn new(lanes: Vec<L>) -> Self {
        Self::with_lookahead(lanes, LOOKAHEAD_US)
    }

    /// Merges `lanes` holding events `lookahead_us` of key back.
    pub fn with_lookahead(lanes: Vec<L>, lookahead_us: i64) -> Self {
        Merge {
            heads: lanes
                .into_iter()
                .map(|lane| Head {
                    lane,
                    held: VecDeque::new(),
                    high: i64::MIN,
                    ended: false,
                })
                .collect(),
            lookahead_us,
            released: i64::MIN,
            max_held: 0,
        }
    }

    /// The lanes, in order (their counters).
    pub fn lanes(&self) -> impl Iterator<Item = &L> {
        self.heads.iter().map(|h| &h.lane)
    }

    /// The most events held at once so far (bounded by the chunk size and look-ahead).
    pub fn max_held(&self) -> usize {
        self.max_held
    }

    /// The next event in time order; `None` at the end of every lane.
    pub fn next_event(&mut self) -> Result<Option<Event>, LaneError> {
        let mut next = None;
        self.next_events(1, |e| next = Some(e))?;
        Ok(next)
    }

    /// Hands the next events in time order to `f`, as many as [`Merge::next_event`] called
    /// `max` times would give: `max` of them, fewer only at the end of every lane.
    pub fn next_events(&mut self, max: usize, mut f: impl FnMut(Event)) -> Result<(), LaneError> {
        // No lane: the lane index of a front beats it.
        const NONE: (i64, usize, usize) = (i64::MAX, usize::MAX, usize::MAX);
        let mut n = 0;
        while n < max {
            // In one pass: the earliest held event and the earliest of the other lanes, as
            // (key, source, lane) (ties: the earlier lane); and of the lanes that may still
            // yield something, the least read (ties: the earlier lane).
            let (mut best, mut second) = (NONE, NONE);
            let mut low: Option<(i64, usize)> = None;
            for (j, h) in self.heads.iter().enumerate() {
                if let Some(e) = h.held.front() {
                    let k = (e.key_us, e.source, j);
                    if k < best {
                        second = best;
                        best = k;
                    } else if k < second {
                        second = k;
                    }
                }
                if !h.ended && low.is_none_or(|(l, _)| h.high < l) {
                    low = Some((h.high, j));
                }
            }
            // That lane is read next if it blocks the earliest event: not read the
            // look-ahead past it (then no lane read less far blocks, and it is the least
            // read of those that do).
            let held = best != NONE;
            let limit = best.0.saturating_add(self.lookahead_us);
            match low {
                Some((high, j)) if !held || high <= limit => self.pull(j)?,
                _ if held => {
                    let low = low.map_or(i64::MAX, |(high, _)| high);
                    n += self.release(best.2, max - n, second, low, &mut f);
                }
                _ => return Ok(()),
            }
        }
        Ok(())
    }

    /// Hands on the front events of lane `i`, the earliest held and releasable (no lane
    /// blocks it), up to `max` (≥ 1) of them: after the first, as long as the next one of
    /// the lane would again be the earliest and releasable, which is what `next_events`
    /// would find. No lane is read meanwhile, so `bound` (the least front of the other
    /// lanes, as (key, source, lane)) and `low` (the least `high` of the lanes not ended:
    /// none blocks a key the look-ahead below it) stay as they were. The number handed on.
    fn release(
        &mut self,
        i: usize,
        max: usize,
        bound: (i64, usize, usize),
        low: i64,
        f: &mut impl FnMut(Event),
    ) -> usize {
        let lookahead = self.lookahead_us;
        let Some(held) = self.heads.get_mut(i).map(|h| &mut h.held) else {
            return 0;
        };
        let mut n = 0;
        while let Some(e) = held.pop_front() {
            self.released = e.key_us;
            f(e);
            n += 1;
            let next = held.front().map(|e| (e.key_us, e.source));
            let Some((k, s)) = next.filter(|_| n < max) else {
                break;
            };
            if (k, s, i) >= bound || k.saturating_add(lookahead) >= low {
                break;
            }
        }
        n
    }

    /// The next event as `next_events` finds it, by the definition: the earliest held
    /// (ties: the earlier lane), once no lane blocks it (the least read of those that do is
    /// read first). The reference of the tests.
    #[cfg(test)]
    pub(super) fn next_event_by_definition(&mut self) -> Result<Option<Event>, LaneError> {
        loop {
            let mut best: Option<(usize, (i64, usize))> = None;
            for (i, h) in self.heads.iter().enumerate() {
                if let Some(e) = h.held.front() {
                    let k = (e.key_us, e.source);
                    if best.is_none_or(|(_, b)| k < b) {
                        best = Some((i, k));
                    }
                }
            }
            let limit = best.map(|(_, (k, _))| k.saturating_add(self.lookahead_us));
            let mut need: Option<usize> = None;
            for (i, h) in self.heads.iter().enumerate() {
                let blocks = !h.ended && limit.is_none_or(|l| h.high <= l);
                if blocks && need.is_none_or(|j| h.high < self.heads[j].high) {
                    need = Some(i);
                }
            }
            match need {
                None => {
                    let Some((i, _)) = best else {
                        return Ok(None);
                    };
                    let e = self.heads[i].held.pop_front();
                    if let Some(e) = &e {
                        self.released = e.key_us;
                    }
                    return Ok(e);
                }
                Some(i) => self.pull(i)?,
            }
        }
    }

    /// Reads lane `i` once: its events held in order, a late one placed at the front.
    fn pull(&mut self, i: usize) -> Result<(), LaneError> {
        let released = self.released;
        let Some(h) = self.heads.get_mut(i) else {
            return Ok(());
        };
        let mut late = 0u64;
        let (held, high) = (&mut h.held, &mut h.high);
        let more = h
            .lane
            .fill(&mut |mut e| {
                if e.key_us < released {
                    // Too late to be put in order: handed on next, keyed where it arrived.
                    late += 1;
                    e.key_us = released;
                }
                *high = (*high).max(e.key_us);
                let k = (e.key_us, e.source);
                if held.back().is_none_or(|b| (b.key_us, b.source) <= k) {
                    held.push_back(e);
                } else {
                    let at = held.partition_point(|b| (b.key_us, b.source) <= k);
                    held.insert(at, e);
                }
            })
            .map_err(|error| LaneError { source: i, error })?;
        for _ in 0..late {
            h.lane.count_late();
        }
        if !more {
            h.ended = true;
        }
        let held: usize = self.heads.iter().map(|h| h.held.len()).sum();
        self.max_held = self.max_held.max(held);
        Ok(())
    }
}

impl<L: Lane> Iterator for Merge<L> {
    type Item = Result<Event, LaneError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_event().transpose()
    }
}
