//! One source's recording as a stream: chunks of bytes in, through the container (raw,
//! stamped, candump) and the source's protocol decoder, time-keyed events out.

use embedded_can::Id;
use fusion::time::LeapTable;
use protocols::candump::CandumpDecoder;
use protocols::stamped::{looks_stamped, StampedDecoder};
use protocols::{DecodeStats, Decoder, Observation};

use super::keys::Keys;
use super::Event;
use crate::config::{CanFilter, ReplayFormat};
use crate::decoders::{Decode, Transport};

/// Counts of a read that are not the decoder's.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadStats {
    /// Bytes read from the file.
    pub bytes: u64,
    /// Which format was read.
    pub format: Option<&'static str>,
    /// Observations with no time at all (raw capture of a protocol without time stamps).
    pub untimed: u64,
    /// CAN frames the filters dropped.
    pub filtered: u64,
    /// Remote and error frames of a candump log.
    pub not_data: u64,
    /// The container's own counters (stamped lines or candump lines).
    pub container: DecodeStats,
    /// Events older than the look-ahead when they were read, placed where they arrived
    /// (see the module doc).
    pub late: u64,
}

/// Size of the chunks a recording is read and fed in (any chunking yields the same frames; a
/// raw recording's chunk reaches its decoder 8 kB at a time).
pub const CHUNK: usize = 64 * 1024;

/// The first bytes of a recording that `auto` tells its format by (a stamped header is its
/// first line).
pub(super) const SNIFF: usize = 4096;

/// Bytes of a raw recording handed to its decoder at a time: the decoded frames of a piece
/// (and their observations, each a fresh `Vec`) stay well under glibc's trim threshold
/// (128 kB), so freeing them does not hand the arena's top back to the kernel, to be
/// faulted in again for the next piece (a whole 64 kB chunk of tracker frames did, once a
/// chunk: 23 pages each time).
pub(super) const DECODE_PIECE: usize = 8 * 1024;

/// How a recording's bytes are read: the format chosen from the first chunk where it is
/// `auto`, and the container decoder's state.
#[derive(Debug)]
enum Container {
    /// Not known yet (`auto` on a serial protocol: decided on the first bytes).
    Undecided,
    Raw,
    Stamped(StampedDecoder),
    /// Boxed: the decoder (with its memo of recent lines) is the largest variant by far.
    Candump(Box<CandumpDecoder>),
}

/// One source's recording as a stream: chunks of bytes in, time-keyed [`Event`]s out,
/// through the source's protocol decoder `D` (owned; see [`SourceStream::decoder`]).
#[derive(Debug)]
pub struct SourceStream<D> {
    source: usize,
    container: Container,
    filters: Vec<CanFilter>,
    keys: Keys,
    decoder: D,
    stats: ReadStats,
    finished: bool,
}

impl<D: Decode> SourceStream<D> {
    /// Source `source` recorded as `format` (its protocol's transport `transport`), CAN
    /// frames passed through `filters`, merge keys placed with `leaps`.
    pub fn new(
        source: usize,
        format: ReplayFormat,
        transport: Transport,
        filters: &[CanFilter],
        leaps: &LeapTable,
        decoder: D,
    ) -> Self {
        let container = match (format, transport) {
            (ReplayFormat::Auto, Transport::Can) | (ReplayFormat::Candump, _) => {
                Container::Candump(Box::new(CandumpDecoder::new()))
            }
            (ReplayFormat::Auto, Transport::Serial) => Container::Undecided,
            (ReplayFormat::Raw, _) => Container::Raw,
            (ReplayFormat::Stamped, _) => Container::Stamped(StampedDecoder::new()),
        };
        SourceStream {
            source,
            container,
            filters: filters.to_vec(),
            keys: Keys::new(leaps),
            decoder,
            stats: ReadStats::default(),
            finished: false,
        }
    }

    /// The protocol decoder (its counters).
    pub fn decoder(&self) -> &D {
        &self.decoder
    }

    /// The reader's own counters.
    pub fn stats(&self) -> &ReadStats {
        &self.stats
    }

    /// Counts an event the merge placed late (see the module doc of `recording`).
    pub(super) fn count_late(&mut self) {
        self.stats.late += 1;
    }

    /// The next bytes of the recording; each timed observation goes to `out` in the order
    /// it was decoded.
    pub fn feed(&mut self, chunk: &[u8], out: &mut impl FnMut(Event)) {
        if let Container::Undecided = self.container {
            // The stamped header is the recording's first line.
            self.container = if looks_stamped(&chunk[..chunk.len().min(SNIFF)]) {
                Container::Stamped(StampedDecoder::new())
            } else {
                Container::Raw
            };
        }
        self.stats.bytes += chunk.len() as u64;
        let (source, keys) = (self.source, &mut self.keys);
        let stats = &mut self.stats;
        let decoder = &mut self.decoder;
        match &mut self.container {
            Container::Undecided | Container::Raw => {
                stats.format = Some("raw");
                for piece in chunk.chunks(DECODE_PIECE) {
                    decoder.feed_each(piece, &mut |obs| {
                        push(source, keys, stats, obs, None, out);
                    });
                }
            }
            Container::Stamped(lines) => {
                stats.format = Some("stamped");
                lines.feed_each(chunk, |time_us, read| {
                    decoder.feed_each(read, &mut |obs| {
                        push(source, keys, stats, obs, Some(time_us), out);
                    });
                });
                stats.container = lines.stats().clone();
            }
            Container::Candump(log) => {
                stats.format = Some("candump");
                let filters = &self.filters;
                log.feed_each(chunk, |r| {
                    can_record(r, filters, source, keys, stats, decoder, out)
                });
                stats.container = log.stats().clone();
            }
        }
    }

    /// End of the recording: a last line without its newline is read.
    pub fn finish(&mut self, out: &mut impl FnMut(Event)) {
        if std::mem::replace(&mut self.finished, true) {
            return;
        }
        let (source, keys) = (self.source, &mut self.keys);
        let stats = &mut self.stats;
        let decoder = &mut self.decoder;
        match &mut self.container {
            Container::Undecided | Container::Raw => {}
            Container::Stamped(lines) => {
                lines.feed_each(b"\n", |time_us, read| {
                    decoder.feed_each(read, &mut |obs| {
                        push(source, keys, stats, obs, Some(time_us), out);
                    });
                });
                stats.container = lines.stats().clone();
            }
            Container::Candump(log) => {
                if let Some(r) = log.finish() {
                    can_record(r, &self.filters, source, keys, stats, decoder, out);
                }
                stats.container = log.stats().clone();
            }
        }
    }
}

/// Keys an observation and hands it on, or counts it untimed.
#[inline]
fn push(
    source: usize,
    keys: &mut Keys,
    stats: &mut ReadStats,
    obs: Observation,
    receive_us: Option<i64>,
    out: &mut impl FnMut(Event),
) {
    match receive_us
        .map(|r| keys.receive(r))
        .or_else(|| keys.own(&obs))
    {
        Some(key_us) => out(Event {
            source,
            receive_us,
            obs,
            key_us,
        }),
        None => stats.untimed += 1,
    }
}

/// One candump record: remote and error frames counted, the filters applied, decoded.
fn can_record(
    r: protocols::candump::Record,
    filters: &[CanFilter],
    source: usize,
    keys: &mut Keys,
    stats: &mut ReadStats,
    decoder: &mut (impl Decode + ?Sized),
    out: &mut impl FnMut(Event),
) {
    let Some((id, data)) = r.frame.data() else {
        stats.not_data += 1;
        return;
    };
    let raw = match id {
        Id::Standard(s) => u32::from(s.as_raw()),
        Id::Extended(e) => e.as_raw(),
    };
    if !filters.is_empty() && !filters.iter().any(|f| f.matches(raw)) {
        stats.filtered += 1;
        return;
    }
    let t = r.time.device_time().micros;
    if let Some(obs) = decoder.handle_can(id, data) {
        push(source, keys, stats, obs, Some(t), out);
    }
}

/// Reads the whole recording `bytes` of source `source` (see [`SourceStream::new`]) in
/// [`CHUNK`]s: its events in decoded order, and the counters. For tests and small inputs;
/// `starfix solve` streams through [`super::Merge`].
#[allow(clippy::too_many_arguments)]
pub fn read_bytes(
    bytes: &[u8],
    source: usize,
    format: ReplayFormat,
    transport: Transport,
    filters: &[CanFilter],
    leaps: &LeapTable,
    decoder: &mut dyn Decode,
) -> (Vec<Event>, ReadStats) {
    let mut s = SourceStream::new(source, format, transport, filters, leaps, decoder);
    let mut out = Vec::new();
    for chunk in bytes.chunks(CHUNK) {
        s.feed(chunk, &mut |e| out.push(e));
    }
    s.finish(&mut |e| out.push(e));
    (out, s.stats)
}
