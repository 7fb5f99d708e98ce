//! Reading `replay` recordings into time-ordered observations.
//!
//! Three kinds of file (docs/interface.md; `protocols::stamped`, `protocols::candump`):
//! - a **raw serial capture** (the bytes as `cat /dev/ttyUSB0` keeps them): no receive
//!   times, frames are placed by their own time stamps;
//! - a **stamped serial recording** (`# starfix-stamped v1 …`, one `(secs.micros) HEX` read
//!   per line): each frame gets the time of the read that completed it as receive time;
//! - a **candump -l log** for CAN: the log time is the receive time.
//!
//! A source's recording may be several files read in order as one byte stream ([`Files`]:
//! rotated logs, `.gz` ones decompressed as they are read), so a file boundary falls like any
//! chunk boundary. Every source is read in [`CHUNK`]-sized pieces through its own decoder
//! ([`SourceStream`]); [`Merge`] orders the observations of all sources by time (receive time
//! where the recording has one, else the frame's own time), on one TAI count so that stamps
//! of every time scale, and 23:59:60, compare. Memory is one chunk's events per source plus
//! the look-ahead, whatever the recording's length.
//!
//! **Out-of-order stamps.** A source's events are held back until every source has been
//! read [`LOOKAHEAD_US`] past them, and put in order. An event more than that older than
//! the newest already read of its source may arrive after later events were handed on: it
//! is **late**, counted in [`ReadStats::late`], and placed at once (handed on next, where it
//! arrived, as the service would see it live); the pipeline's clock model and windows take
//! it from there. Nothing is dropped for being out of order.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{self, Read};
use std::path::PathBuf;

use embedded_can::Id;
use fusion::time::LeapTable;
use fusion::Utc;
use protocols::candump::CandumpDecoder;
use protocols::stamped::{looks_stamped, StampedDecoder};
use protocols::{DecodeStats, Decoder, DeviceTime, Observation, TimeScale};

use crate::config::{CanFilter, ReplayFormat, Transport};
use crate::decoders::SourceDecoder;

/// What the reader needs of a protocol decoder (implemented by [`SourceDecoder`], and by
/// stand-ins in tests).
pub trait Decode {
    /// Serial bytes in, observations out.
    fn feed(&mut self, bytes: &[u8]) -> Vec<Observation>;
    /// One CAN frame in.
    fn handle_can(&mut self, id: Id, data: &[u8]) -> Option<Observation>;
}

impl Decode for SourceDecoder {
    fn feed(&mut self, bytes: &[u8]) -> Vec<Observation> {
        SourceDecoder::feed(self, bytes)
    }
    fn handle_can(&mut self, id: Id, data: &[u8]) -> Option<Observation> {
        SourceDecoder::handle_can(self, id, data)
    }
}

/// One decoded observation of one source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Index of the source in the configuration.
    pub source: usize,
    /// Receive time (POSIX µs) where the recording has one.
    pub receive_us: Option<i64>,
    /// The observation.
    pub obs: Observation,
    /// The merge key, µs since 1970-01-01T00:00:00 TAI ([`Keys::receive`],
    /// [`Keys::own`]): the receive time, else the frame's own time.
    pub key_us: i64,
}

impl Event {
    /// The day (MJD) of the merge key: the UTC day of the instant, but for the last TAI − UTC
    /// seconds of a day (at most 37 s), which key into the next.
    pub fn key_day(&self) -> i64 {
        day_of(self.key_us)
    }
}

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

/// µs per day.
const DAY_US: i64 = 86_400_000_000;
/// MJD of 1970-01-01.
const MJD_1970: i64 = 40_587;
/// µs from TAI to GPS time (GPS = TAI − 19 s).
const GPS_MINUS_TAI_US: i64 = -19_000_000;

/// The key of a UTC instant: µs since 1970-01-01T00:00:00 TAI, i.e. POSIX µs of the instant
/// (23:59:60.x as 86 400.x s into its day) plus TAI − UTC of its UTC day. Continuous through a
/// leap second, and the count TAI and GPS stamps are on. Before the table (1972) TAI − UTC is
/// taken as 0: the clock model cannot place such times anyway, the key only orders them.
fn utc_key_us(u: Utc, dat_us: i64) -> i64 {
    u.mjd
        .saturating_sub(MJD_1970)
        .saturating_mul(DAY_US)
        .saturating_add((u.sod * 1e6).round() as i64)
        .saturating_add(dat_us)
}

/// The day (MJD) of a count of µs since 1970-01-01 on its scale.
fn day_of(us: i64) -> i64 {
    us.div_euclid(DAY_US) + MJD_1970
}

/// TAI − UTC of UTC day `day`, µs (0 before the table: see [`utc_key_us`]).
fn dat_us(leaps: &LeapTable, day: i64) -> i64 {
    (leaps.tai_minus_utc(day).unwrap_or(0.0) * 1e6).round() as i64
}

/// Places merge keys ([`Event::key_us`]) with a leap-second table, keeping the last UTC
/// day's TAI − UTC in µs: a table lookup and a rounding per day, not per event (2.7 M
/// instructions an hour of `starfix solve`).
#[derive(Debug, Clone)]
pub struct Keys {
    leaps: LeapTable,
    /// (UTC day, TAI − UTC µs) of the last key placed.
    day: Option<(i64, i64)>,
}

impl Keys {
    /// Keys placed with `leaps`.
    pub fn new(leaps: &LeapTable) -> Self {
        Keys {
            leaps: leaps.clone(),
            day: None,
        }
    }

    fn dat_us(&mut self, day: i64) -> i64 {
        match self.day {
            Some((d, us)) if d == day => us,
            _ => {
                let us = dat_us(&self.leaps, day);
                self.day = Some((day, us));
                us
            }
        }
    }

    /// The merge key of a receive time (host POSIX µs, which cannot name 23:59:60).
    pub fn receive(&mut self, posix_us: i64) -> i64 {
        posix_us.saturating_add(self.dat_us(day_of(posix_us)))
    }

    /// The merge key of an observation's own time, if it carries one: a UTC stamp flagged as
    /// inside 23:59:60 keys between 23:59:59 and 00:00:00, a TAI or GPS stamp where the UTC
    /// instant it names keys.
    pub fn own(&mut self, obs: &Observation) -> Option<i64> {
        let mut device = |t: DeviceTime| match t.scale {
            // Unflagged, a POSIX µs count as a receive time is: the key is what
            // [`utc_key_us`] computes, whose second of the day is the stamp's µs times 1e-6
            // and back, within 2e-5 µs of them, and rounded (tested).
            TimeScale::Utc if !t.leap => Some(self.receive(t.micros)),
            TimeScale::Utc => {
                // A leap flag outside the first second of a day is malformed: key it
                // unflagged (the clock model reports it).
                let u = Utc::from_posix_micros(t.micros, t.leap)
                    .or_else(|_| Utc::from_posix_micros(t.micros, false))
                    .ok()?;
                Some(utc_key_us(u, self.dat_us(u.mjd)))
            }
            TimeScale::Gps => Some(t.micros.saturating_sub(GPS_MINUS_TAI_US)),
            // TAI (and, as in the clock model, any other continuous scale).
            _ => Some(t.micros),
        };
        match obs {
            Observation::Attitude(a) => a.time.and_then(&mut device),
            Observation::Tilt(t) => t.time.and_then(&mut device),
            Observation::Time(m) => {
                let u = Utc::from_calendar(m.year, m.month, m.day, m.second_of_day).ok()?;
                Some(utc_key_us(u, self.dat_us(u.mjd)))
            }
        }
    }
}

/// Size of the chunks a recording is read and fed in (any chunking yields the same frames; a
/// raw recording's chunk reaches its decoder 8 kB at a time).
pub const CHUNK: usize = 64 * 1024;

/// Bytes of a raw recording handed to its decoder at a time: the decoded frames of a piece
/// (and their observations, each a fresh `Vec`) stay well under glibc's trim threshold
/// (128 kB), so freeing them does not hand the arena's top back to the kernel, to be
/// faulted in again for the next piece (a whole 64 kB chunk of tracker frames did, once a
/// chunk: 23 pages each time).
const DECODE_PIECE: usize = 8 * 1024;

/// The merge's look-ahead, µs of key: a source's event is handed on once every source has
/// been read this far past it, so a stamp up to this much older than the newest one read
/// of its source is still put in order. Five seconds is several frame intervals of the
/// slowest source (1 Hz time marks) and a typical NTP slew step; the events it holds are
/// a few hundred per source.
pub const LOOKAHEAD_US: i64 = 5_000_000;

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

    /// The next bytes of the recording; each timed observation goes to `out` in the order
    /// it was decoded.
    pub fn feed(&mut self, chunk: &[u8], out: &mut dyn FnMut(Event)) {
        if let Container::Undecided = self.container {
            // The stamped header is the recording's first line.
            self.container = if looks_stamped(&chunk[..chunk.len().min(4096)]) {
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
                    for obs in decoder.feed(piece) {
                        push(source, keys, stats, obs, None, out);
                    }
                }
            }
            Container::Stamped(lines) => {
                stats.format = Some("stamped");
                for c in lines.feed(chunk) {
                    for obs in decoder.feed(&c.bytes) {
                        push(source, keys, stats, obs, Some(c.time_us), out);
                    }
                }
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
    pub fn finish(&mut self, out: &mut dyn FnMut(Event)) {
        if std::mem::replace(&mut self.finished, true) {
            return;
        }
        let (source, keys) = (self.source, &mut self.keys);
        let stats = &mut self.stats;
        let decoder = &mut self.decoder;
        match &mut self.container {
            Container::Undecided | Container::Raw => {}
            Container::Stamped(lines) => {
                for c in lines.feed(b"\n") {
                    for obs in decoder.feed(&c.bytes) {
                        push(source, keys, stats, obs, Some(c.time_us), out);
                    }
                }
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
fn push(
    source: usize,
    keys: &mut Keys,
    stats: &mut ReadStats,
    obs: Observation,
    receive_us: Option<i64>,
    out: &mut dyn FnMut(Event),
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
    decoder: &mut dyn Decode,
    out: &mut dyn FnMut(Event),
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
/// `starfix solve` streams through [`Merge`].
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

impl<D: Decode + ?Sized> Decode for &mut D {
    fn feed(&mut self, bytes: &[u8]) -> Vec<Observation> {
        (**self).feed(bytes)
    }
    fn handle_can(&mut self, id: Id, data: &[u8]) -> Option<Observation> {
        (**self).handle_can(id, data)
    }
}

/// A read error of a recording file, naming it.
#[derive(Debug)]
pub struct FileError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub error: io::Error,
}

impl std::fmt::Display for FileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot read {}: {}", self.path.display(), self.error)
    }
}

impl std::error::Error for FileError {}

/// The file being read, counting the bytes taken from disk (for progress).
#[derive(Debug)]
struct Counted {
    file: File,
    bytes: u64,
}

impl Read for Counted {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.file.read(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
}

/// The open file: plain, or through a gzip decoder (`flate2`'s multi-member decoder, so a
/// `cat a.gz b.gz` concatenation reads as gzip does).
#[derive(Debug)]
enum Open {
    Plain(Counted),
    Gz(Box<flate2::read::MultiGzDecoder<Counted>>),
}

impl Open {
    fn disk_bytes(&self) -> u64 {
        match self {
            Open::Plain(c) => c.bytes,
            Open::Gz(g) => g.get_ref().bytes,
        }
    }
}

/// Several files read in order as one byte stream; a name ending in `.gz` is decompressed
/// as it is read. One file is open at a time (a month of hourly logs is hundreds of files).
#[derive(Debug)]
pub struct Files {
    paths: Vec<PathBuf>,
    next: usize,
    open: Option<Open>,
    done_bytes: u64,
}

impl Files {
    /// The files `paths`, each checked to open now, so a missing or unreadable one is
    /// reported before anything is read (they are opened again in turn).
    pub fn open(paths: &[PathBuf]) -> Result<Files, FileError> {
        for p in paths {
            File::open(p).map_err(|error| FileError {
                path: p.clone(),
                error,
            })?;
        }
        Ok(Files {
            paths: paths.to_vec(),
            next: 0,
            open: None,
            done_bytes: 0,
        })
    }

    /// Total size on disk (compressed files count as stored), for progress.
    pub fn disk_size(&self) -> u64 {
        self.paths
            .iter()
            .filter_map(|p| std::fs::metadata(p).ok())
            .map(|m| m.len())
            .sum()
    }

    /// Bytes read from disk so far.
    pub fn disk_read(&self) -> u64 {
        self.done_bytes + self.open.as_ref().map_or(0, Open::disk_bytes)
    }

    /// Fills `buf` as far as the files go (across file boundaries): the bytes read, 0 at
    /// the end of the last file.
    pub fn read_chunk(&mut self, buf: &mut [u8]) -> Result<usize, FileError> {
        let mut n = 0;
        while n < buf.len() {
            if self.open.is_none() {
                let Some(path) = self.paths.get(self.next) else {
                    break;
                };
                let file = File::open(path).map_err(|error| FileError {
                    path: path.clone(),
                    error,
                })?;
                let c = Counted { file, bytes: 0 };
                let gz = path.extension().is_some_and(|e| e == "gz");
                self.open = Some(if gz {
                    Open::Gz(Box::new(flate2::read::MultiGzDecoder::new(c)))
                } else {
                    Open::Plain(c)
                });
            }
            let Some(open) = self.open.as_mut() else {
                break;
            };
            let rest = buf.get_mut(n..).unwrap_or_default();
            let got = match open {
                Open::Plain(c) => c.read(rest),
                Open::Gz(g) => g.read(rest),
            };
            match got {
                Ok(0) => {
                    self.done_bytes += open.disk_bytes();
                    self.open = None;
                    self.next += 1;
                }
                Ok(k) => n += k,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(error) => {
                    return Err(FileError {
                        path: self.paths.get(self.next).cloned().unwrap_or_default(),
                        error,
                    })
                }
            }
        }
        Ok(n)
    }
}

/// What the merge reads from: one source's events, a batch at a time.
pub trait Lane {
    /// Appends the next events (in the order read) to `out`; `false` at the end (after the
    /// last events, if the end yielded any).
    fn fill(&mut self, out: &mut dyn FnMut(Event)) -> Result<bool, FileError>;
    /// Counts an event that came in later than the look-ahead (see the module doc).
    fn count_late(&mut self) {}
}

/// A source read from its files: [`Files`] through a [`SourceStream`], a [`CHUNK`] a time.
#[derive(Debug)]
pub struct FileLane<D> {
    /// The files.
    pub files: Files,
    /// The decoding state.
    pub stream: SourceStream<D>,
    buf: Vec<u8>,
}

impl<D: Decode> FileLane<D> {
    /// `stream` fed from `files`.
    pub fn new(files: Files, stream: SourceStream<D>) -> Self {
        FileLane {
            files,
            stream,
            buf: vec![0; CHUNK],
        }
    }
}

impl<D: Decode> Lane for FileLane<D> {
    fn fill(&mut self, out: &mut dyn FnMut(Event)) -> Result<bool, FileError> {
        let n = self.files.read_chunk(&mut self.buf)?;
        if n == 0 {
            self.stream.finish(out);
            return Ok(false);
        }
        self.stream.feed(self.buf.get(..n).unwrap_or_default(), out);
        Ok(true)
    }

    fn count_late(&mut self) {
        self.stream.stats.late += 1;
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
        loop {
            // The earliest held event (ties: the earlier lane).
            let mut best: Option<(usize, (i64, usize))> = None;
            for (i, h) in self.heads.iter().enumerate() {
                if let Some(e) = h.held.front() {
                    let k = (e.key_us, e.source);
                    if best.is_none_or(|(_, b)| k < b) {
                        best = Some((i, k));
                    }
                }
            }
            // A lane that may still yield something earlier: not ended and not read
            // the look-ahead past it. The least read of them is read next.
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

/// Every source of `cfg` (all `replay` recordings: [`crate::config::Config::for_solve`]) as one merged
/// stream, each through its [`SourceDecoder`]; `leaps` places the keys. A file that cannot
/// be opened is a configuration error naming it and `source[i].replay`.
pub fn open_sources(
    cfg: &crate::config::Config,
    leaps: &LeapTable,
) -> Result<Merge<FileLane<SourceDecoder>>, crate::ConfigError> {
    let file = cfg.file.display().to_string();
    let mut lanes = Vec::with_capacity(cfg.sources.len());
    for (i, s) in cfg.sources.iter().enumerate() {
        let key = format!("source[{i}]");
        let decoder = SourceDecoder::new(&s.protocol, &s.protocol_keys)
            .map_err(|e| e.into_config_error(&file, &key))?;
        let crate::config::Input::Replay { paths, format, .. } = &s.input else {
            return Err(crate::ConfigError {
                file: file.clone(),
                key: format!("{key}.replay"),
                reason: "missing: every source needs a recording here".into(),
            });
        };
        let files = Files::open(paths).map_err(|e| crate::ConfigError {
            file: file.clone(),
            key: format!("{key}.replay"),
            reason: e.to_string(),
        })?;
        let stream = SourceStream::new(i, *format, s.transport(), &s.filters, leaps, decoder);
        lanes.push(FileLane::new(files, stream));
    }
    Ok(Merge::new(lanes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocols::{DeviceTime, Tilt, TimeScale};

    /// A level inclinometer sample with device time `time` (the tests care only for times).
    fn level(time: Option<DeviceTime>) -> Observation {
        Observation::Tilt(Tilt {
            time,
            angles_deg: [0.0, 0.0],
            temperature_c: None,
            degraded: false,
        })
    }

    /// A decoder that turns each byte into a tilt with that many seconds, and each CAN
    /// frame into a tilt without time.
    struct Fake;
    impl Decode for Fake {
        fn feed(&mut self, bytes: &[u8]) -> Vec<Observation> {
            bytes
                .iter()
                .map(|&b| {
                    level((b != 0).then_some(DeviceTime {
                        scale: TimeScale::Utc,
                        micros: i64::from(b) * 1_000_000,
                        leap: false,
                    }))
                })
                .collect()
        }
        fn handle_can(&mut self, _id: Id, data: &[u8]) -> Option<Observation> {
            let mut o = self.feed(data).pop()?;
            if let Observation::Tilt(t) = &mut o {
                t.time = None;
            }
            Some(o)
        }
    }

    #[test]
    fn raw_capture_is_placed_by_own_time() {
        let (ev, st) = read_bytes(
            &[3, 0, 1],
            0,
            ReplayFormat::Auto,
            Transport::Serial,
            &[],
            &LeapTable::builtin(),
            &mut Fake,
        );
        assert_eq!(st.format, Some("raw"));
        assert_eq!(st.untimed, 1);
        assert_eq!(
            ev.iter().map(|e| e.key_us).collect::<Vec<_>>(),
            [3_000_000, 1_000_000]
        );
    }

    /// A raw recording longer than a chunk is decoded a piece at a time ([`DECODE_PIECE`]):
    /// frames that straddle a piece or a chunk boundary come out as one decode of the whole
    /// recording gives them, in order, none lost.
    #[test]
    fn raw_recording_decoded_in_pieces_gives_the_whole_recordings_frames() {
        use protocols::sagitta::{self, Solution};
        let mut bytes = Vec::new();
        let n = 1_500u32;
        for k in 0..n {
            let sol = Solution {
                counter: k,
                time_us: 1_781_000_000_000_000 + u64::from(k) * 200_000,
                quaternion: [1.0, 0.0, 0.0, 0.0],
                stars_matched: 20,
                ..Solution::default()
            };
            sagitta::encode(&sol, &mut bytes);
        }
        // More than one chunk, so pieces and chunks both cut frames.
        assert!(bytes.len() > CHUNK + DECODE_PIECE, "{} bytes", bytes.len());
        let keys = toml::Table::new();
        let leaps = LeapTable::builtin();
        let mut whole = SourceDecoder::new("sagitta", &keys).unwrap();
        let want: Vec<Observation> = whole.feed(&bytes);
        let mut pieces = SourceDecoder::new("sagitta", &keys).unwrap();
        let (ev, st) = read_bytes(
            &bytes,
            0,
            ReplayFormat::Raw,
            Transport::Serial,
            &[],
            &leaps,
            &mut pieces,
        );
        assert_eq!(st.format, Some("raw"));
        assert_eq!(want.len(), n as usize);
        assert_eq!(ev.iter().map(|e| e.obs).collect::<Vec<_>>(), want);
        assert_eq!(pieces.stats().frames, u64::from(n));
        assert_eq!(pieces.stats().errors(), 0);
    }

    #[test]
    fn stamped_recording_gives_receive_times() {
        let text = b"# starfix-stamped v1 protocol=x\n(1.500000) 0102\n(2.000000) 00\n";
        let (ev, st) = read_bytes(
            text,
            1,
            ReplayFormat::Auto,
            Transport::Serial,
            &[],
            &LeapTable::builtin(),
            &mut Fake,
        );
        assert_eq!(st.format, Some("stamped"));
        assert_eq!(
            ev.iter().map(|e| e.receive_us).collect::<Vec<_>>(),
            [Some(1_500_000), Some(1_500_000), Some(2_000_000)]
        );
        assert!(ev.iter().all(|e| e.source == 1));
    }

    #[test]
    fn candump_log_is_filtered_and_stamped() {
        let text = b"(0000000010.250000) can0 190#05\n(0000000011.000000) can0 191#06\n(0000000012.000000) can0 190#R\n(0000000013.000000) can0 190#07";
        let filters = [CanFilter {
            id: 0x190,
            mask: 0x7FF,
        }];
        let (ev, st) = read_bytes(
            text,
            0,
            ReplayFormat::Auto,
            Transport::Can,
            &filters,
            &LeapTable::builtin(),
            &mut Fake,
        );
        assert_eq!(st.format, Some("candump"));
        assert_eq!(st.filtered, 1);
        assert_eq!(st.not_data, 1);
        assert_eq!(
            ev.iter().map(|e| e.key_us).collect::<Vec<_>>(),
            [10_250_000, 13_000_000]
        );
    }

    /// A lane of given events, handed to the merge `batch` at a time.
    struct VecLane {
        events: VecDeque<Event>,
        batch: usize,
        late: u64,
        fills: usize,
    }
    impl Lane for VecLane {
        fn fill(&mut self, out: &mut dyn FnMut(Event)) -> Result<bool, FileError> {
            self.fills += 1;
            if self.events.is_empty() {
                return Ok(false);
            }
            for _ in 0..self.batch {
                if let Some(e) = self.events.pop_front() {
                    out(e);
                }
            }
            Ok(true)
        }
        fn count_late(&mut self) {
            self.late += 1;
        }
    }
    fn lane(events: Vec<Event>, batch: usize) -> VecLane {
        VecLane {
            events: events.into(),
            batch,
            late: 0,
            fills: 0,
        }
    }
    fn merged(m: Merge<VecLane>) -> Vec<Event> {
        m.map(|e| e.expect("no file")).collect()
    }
    fn ev(source: usize, key_us: i64) -> Event {
        Event {
            source,
            receive_us: None,
            obs: level(None),
            key_us,
        }
    }

    #[test]
    fn merge_orders_by_time_then_source() {
        let m = Merge::new(vec![
            lane(vec![ev(0, 5), ev(0, 9)], 1),
            lane(vec![ev(1, 5), ev(1, 1)], 1),
        ]);
        let got: Vec<_> = merged(m).iter().map(|e| (e.source, e.key_us)).collect();
        assert_eq!(got, [(1, 1), (0, 5), (1, 5), (0, 9)]);
    }

    #[test]
    fn merge_reads_lanes_only_as_far_as_the_lookahead() {
        // Two 10 Hz sources over 100 s (1000 events each, 1 per fill), a 1 s look-ahead:
        // the merge may hold what is read in 1 s past the event handed on plus one fill per
        // lane, so ≤ 2 · (10 + 1) + 2 events, however long the recording.
        let hz10 = |s| (0..1000).map(|i| ev(s, i * 100_000)).collect::<Vec<_>>();
        let mut m = Merge::with_lookahead(vec![lane(hz10(0), 1), lane(hz10(1), 1)], 1_000_000);
        let mut n = 0;
        let mut last = i64::MIN;
        while let Some(e) = m.next_event().expect("no file") {
            assert!(e.key_us >= last);
            last = e.key_us;
            n += 1;
        }
        assert_eq!(n, 2000);
        assert!(m.max_held() <= 24, "held {}", m.max_held());
    }

    #[test]
    fn late_stamps_within_the_lookahead_are_ordered_and_older_ones_counted_and_placed() {
        // Look-ahead 10 µs, one event per fill. Source 0: 0, 20, 15 (5 behind its newest:
        // in order), 40, 50, 12 (38 behind: late), 60. Source 1: 30, 45.
        let a = lane([0, 20, 15, 40, 50, 12, 60].map(|k| ev(0, k)).to_vec(), 1);
        let b = lane([30, 45].map(|k| ev(1, k)).to_vec(), 1);
        let mut m = Merge::with_lookahead(vec![a, b], 10);
        let got: Vec<_> = merged_ref(&mut m);
        // The late 12 is placed after what had been handed on when it was read (30: lane 1
        // read past 40 only once 40 was next), keyed at that point.
        assert_eq!(
            got,
            [
                (0, 0),
                (0, 15),
                (0, 20),
                (1, 30),
                (0, 30),
                (0, 40),
                (1, 45),
                (0, 50),
                (0, 60)
            ]
        );
        let lanes: Vec<&VecLane> = m.lanes().collect();
        assert_eq!((lanes[0].late, lanes[1].late), (1, 0));
    }
    fn merged_ref(m: &mut Merge<VecLane>) -> Vec<(usize, i64)> {
        let mut v = Vec::new();
        while let Some(e) = m.next_event().expect("no file") {
            v.push((e.source, e.key_us));
        }
        v
    }

    #[test]
    fn files_read_as_one_stream_across_plain_and_gzip() {
        use std::io::Write;
        let dir = std::env::temp_dir().join(format!("starfix-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("mkdir");
        let (a, b, c) = (dir.join("a.log"), dir.join("b.log.gz"), dir.join("c.log"));
        std::fs::write(&a, b"hello ").expect("write");
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        gz.write_all(b"gzipped ").expect("gz");
        std::fs::write(&b, gz.finish().expect("gz")).expect("write");
        std::fs::write(&c, b"world").expect("write");
        let mut f = Files::open(&[a.clone(), b.clone(), c.clone()]).expect("open");
        // A 4-byte buffer: every file boundary falls inside a chunk.
        let mut got = Vec::new();
        let mut buf = [0u8; 4];
        loop {
            let n = f.read_chunk(&mut buf).expect("read");
            if n == 0 {
                break;
            }
            got.extend_from_slice(&buf[..n]);
        }
        assert_eq!(got, b"hello gzipped world");
        assert_eq!(f.disk_read(), f.disk_size());
        let missing = dir.join("missing.log");
        let e = Files::open(&[a, missing.clone()]).expect_err("missing");
        assert_eq!(e.path, missing);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn keys_are_tai_through_a_leap_second_on_every_scale() {
        // Leap_Second.dat: TAI − UTC = 36 s through 2016-12-31 23:59:60, 37 s from
        // 2017-01-01 (POSIX 1483228800); GPS = TAI − 19 s. Keys in µs since 1970 TAI.
        let leaps = LeapTable::builtin();
        let us = |s: f64| (s * 1e6).round() as i64;
        let tilt = |scale, secs: f64, leap| {
            level(Some(DeviceTime {
                scale,
                micros: us(secs),
                leap,
            }))
        };
        // A fresh `Keys` per key, and one kept across them all (its day cache in use).
        let mut kept = Keys::new(&leaps);
        let mut key = |o: Observation| {
            let k = Keys::new(&leaps).own(&o).expect("timed");
            assert_eq!(kept.own(&o), Some(k));
            k
        };
        let mid = 1_483_228_800.5; // POSIX of 00:00:00.5, and of 23:59:60.5 when flagged
        let before = key(tilt(TimeScale::Utc, mid - 1.0, false)); // 23:59:59.5
        let inside = key(tilt(TimeScale::Utc, mid, true)); // 23:59:60.5
        let after = key(tilt(TimeScale::Utc, mid, false)); // 00:00:00.5
        assert_eq!(before, us(mid - 1.0 + 36.0));
        assert_eq!(inside, us(mid + 36.0));
        assert_eq!(after, us(mid + 37.0));
        // The same instant 23:59:60.5 on TAI, on GPS, as a ZDA mark.
        assert_eq!(key(tilt(TimeScale::Tai, mid + 36.0, false)), inside);
        assert_eq!(key(tilt(TimeScale::Gps, mid + 36.0 - 19.0, false)), inside);
        let zda = Observation::Time(protocols::TimeMark {
            year: 2016,
            month: 12,
            day: 31,
            second_of_day: 86_400.5,
            valid: true,
        });
        assert_eq!(key(zda), inside);
        // A receive time (POSIX, no leap second to name) on the same count.
        let mut keys = Keys::new(&leaps);
        assert_eq!(keys.receive(us(mid - 1.0)), before);
        assert_eq!(keys.receive(us(mid)), after);
    }

    mod props {
        use super::*;
        use proptest::prelude::*;

        proptest! {
            /// An unflagged UTC stamp keys as its instant does through [`utc_key_us`] (the
            /// path of flagged stamps and time marks), at any µs of any day from before the
            /// leap-second table to far past it, with the day cache kept or fresh.
            #[test]
            fn unflagged_utc_keys_are_the_instants(
                micros in prop_oneof![
                    -1i64 << 52..1i64 << 52,
                    // Around the day boundaries of 1972–2017 leap seconds, to the µs.
                    (0i64..20_000, -2_000_000i64..2_000_000)
                        .prop_map(|(d, us)| d * DAY_US + us),
                ],
                earlier in -1i64 << 40..1i64 << 40,
            ) {
                let leaps = LeapTable::builtin();
                let stamp = |micros| level(Some(DeviceTime {
                    scale: TimeScale::Utc,
                    micros,
                    leap: false,
                }));
                let u = Utc::from_posix_micros(micros, false).expect("unflagged");
                let general = utc_key_us(u, dat_us(&leaps, u.mjd));
                prop_assert_eq!(Keys::new(&leaps).own(&stamp(micros)), Some(general));
                let mut kept = Keys::new(&leaps);
                let _ = kept.own(&stamp(micros.saturating_sub(earlier)));
                prop_assert_eq!(kept.own(&stamp(micros)), Some(general));
            }
        }

        fn event(source: usize, key_us: i64, tag: u8) -> Event {
            // `tag` tells events with equal keys apart, so the order among them is checked.
            Event {
                source,
                receive_us: Some(i64::from(tag)),
                obs: level(None),
                key_us,
            }
        }

        /// Lists of events with few distinct keys (many ties), sources mostly the list's
        /// own index but sometimes another, some lists sorted and some not.
        fn lists() -> impl Strategy<Value = Vec<Vec<Event>>> {
            prop::collection::vec(
                (
                    prop::collection::vec((0i64..6, 0usize..4, any::<u8>()), 0..40),
                    any::<bool>(),
                    any::<bool>(),
                ),
                0..5,
            )
            .prop_map(|ls| {
                ls.into_iter()
                    .enumerate()
                    .map(|(i, (evs, sorted, own_source))| {
                        let mut v: Vec<Event> = evs
                            .into_iter()
                            .map(|(k, s, tag)| event(if own_source { i } else { s }, k, tag))
                            .collect();
                        if sorted {
                            v.sort_by_key(|e| e.key_us);
                        }
                        v
                    })
                    .collect()
            })
        }

        proptest! {
            #[test]
            fn k_way_merge_is_the_stable_sort(per in lists(), batch in 1usize..8) {
                // The definition: a stable sort of the concatenation by (key, source). Keys
                // span 6 µs, within the 5 s look-ahead, so nothing is late.
                let mut want: Vec<Event> = per.iter().flatten().copied().collect();
                want.sort_by_key(|e| (e.key_us, e.source));
                let lanes = per.into_iter().map(|v| lane(v, batch)).collect();
                prop_assert_eq!(merged(Merge::new(lanes)), want);
            }
        }
    }
}
