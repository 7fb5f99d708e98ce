//! Reading `replay` recordings into time-ordered observations.
//!
//! Three kinds of file (CONTRACT; `protocols::stamped`, `protocols::candump`):
//! - a **raw serial capture** (the bytes as `cat /dev/ttyUSB0` keeps them): no receive
//!   times, frames are placed by their own time stamps;
//! - a **stamped serial recording** (`# starfix-stamped v1 …`, one `(secs.micros) HEX` read
//!   per line): each frame gets the time of the read that completed it as receive time;
//! - a **candump -l log** for CAN: the log time is the receive time.
//!
//! Every source is read through its own decoder; [`merge`] orders the observations of all
//! sources by time (receive time where the recording has one, else the frame's own time), on
//! one TAI count so that stamps of every time scale, and 23:59:60, compare.

use std::path::Path;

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
    /// The merge key, µs since 1970-01-01T00:00:00 TAI ([`receive_key_us`],
    /// [`own_time_us`]): the receive time, else the frame's own time.
    pub key_us: i64,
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
fn utc_key_us(u: Utc, leaps: &LeapTable) -> i64 {
    let dat_us = (leaps.tai_minus_utc(u.mjd).unwrap_or(0.0) * 1e6).round() as i64;
    u.mjd
        .saturating_sub(MJD_1970)
        .saturating_mul(DAY_US)
        .saturating_add((u.sod * 1e6).round() as i64)
        .saturating_add(dat_us)
}

/// The merge key of a receive time (host POSIX µs, which cannot name 23:59:60).
pub fn receive_key_us(posix_us: i64, leaps: &LeapTable) -> i64 {
    let day = posix_us.div_euclid(DAY_US) + MJD_1970;
    let dat_us = (leaps.tai_minus_utc(day).unwrap_or(0.0) * 1e6).round() as i64;
    posix_us.saturating_add(dat_us)
}

/// The merge key of an observation's own time (TAI µs since 1970, see [`Event::key_us`]), if
/// it carries one: a UTC stamp flagged as inside 23:59:60 keys between 23:59:59 and
/// 00:00:00, a TAI or GPS stamp where the UTC instant it names keys.
pub fn own_time_us(obs: &Observation, leaps: &LeapTable) -> Option<i64> {
    let device = |t: DeviceTime| match t.scale {
        TimeScale::Utc => {
            // A leap flag outside the first second of a day is malformed: key it unflagged
            // (the clock model reports it).
            let u = Utc::from_posix_micros(t.micros, t.leap)
                .or_else(|_| Utc::from_posix_micros(t.micros, false))
                .ok()?;
            Some(utc_key_us(u, leaps))
        }
        TimeScale::Gps => Some(t.micros.saturating_sub(GPS_MINUS_TAI_US)),
        // TAI (and, as in the clock model, any other continuous scale).
        _ => Some(t.micros),
    };
    match obs {
        Observation::Attitude(a) => a.time.and_then(device),
        Observation::Tilt(t) => t.time.and_then(device),
        Observation::Time(m) => {
            let u = Utc::from_calendar(m.year, m.month, m.day, m.second_of_day).ok()?;
            Some(utc_key_us(u, leaps))
        }
    }
}

/// Size of the chunks a raw capture is fed in (any chunking yields the same frames).
const CHUNK: usize = 64 * 1024;

/// Reads the recording `bytes` of source `source` (protocol transport `transport`) through
/// `decoder`; `leaps` places the merge keys. `progress` is called with the bytes consumed so
/// far.
#[allow(clippy::too_many_arguments)]
pub fn read_bytes(
    bytes: &[u8],
    source: usize,
    format: ReplayFormat,
    transport: Transport,
    filters: &[CanFilter],
    leaps: &LeapTable,
    decoder: &mut dyn Decode,
    progress: &mut dyn FnMut(u64),
) -> (Vec<Event>, ReadStats) {
    let mut stats = ReadStats {
        bytes: bytes.len() as u64,
        ..ReadStats::default()
    };
    let format = match (format, transport) {
        (ReplayFormat::Auto, Transport::Can) => ReplayFormat::Candump,
        (ReplayFormat::Auto, Transport::Serial) => {
            if looks_stamped(&bytes[..bytes.len().min(4096)]) {
                ReplayFormat::Stamped
            } else {
                ReplayFormat::Raw
            }
        }
        (f, _) => f,
    };
    let mut out = Vec::new();
    let push =
        |out: &mut Vec<Event>, obs: Observation, receive_us: Option<i64>, stats: &mut ReadStats| {
            match receive_us
                .map(|r| receive_key_us(r, leaps))
                .or_else(|| own_time_us(&obs, leaps))
            {
                Some(key_us) => out.push(Event {
                    source,
                    receive_us,
                    obs,
                    key_us,
                }),
                None => stats.untimed += 1,
            }
        };
    let mut done = 0u64;
    match format {
        ReplayFormat::Raw | ReplayFormat::Auto => {
            stats.format = Some("raw");
            for (i, chunk) in bytes.chunks(CHUNK).enumerate() {
                for obs in decoder.feed(chunk) {
                    push(&mut out, obs, None, &mut stats);
                }
                if i == 0 {
                    presize(&mut out, chunk.len(), bytes.len());
                }
                done += chunk.len() as u64;
                progress(done);
            }
        }
        ReplayFormat::Stamped => {
            stats.format = Some("stamped");
            let mut lines = StampedDecoder::new();
            for (i, chunk) in bytes.chunks(CHUNK).enumerate() {
                for c in lines.feed(chunk) {
                    for obs in decoder.feed(&c.bytes) {
                        push(&mut out, obs, Some(c.time_us), &mut stats);
                    }
                }
                if i == 0 {
                    presize(&mut out, chunk.len(), bytes.len());
                }
                done += chunk.len() as u64;
                progress(done);
            }
            // A last line without its newline.
            for c in lines.feed(b"\n") {
                for obs in decoder.feed(&c.bytes) {
                    push(&mut out, obs, Some(c.time_us), &mut stats);
                }
            }
            stats.container = lines.stats().clone();
        }
        ReplayFormat::Candump => {
            stats.format = Some("candump");
            let mut log = CandumpDecoder::new();
            let mut handle =
                |r: protocols::candump::Record, out: &mut Vec<Event>, stats: &mut ReadStats| {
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
                        push(out, obs, Some(t), stats);
                    }
                };
            for (i, chunk) in bytes.chunks(CHUNK).enumerate() {
                log.feed_each(chunk, |r| handle(r, &mut out, &mut stats));
                if i == 0 {
                    presize(&mut out, chunk.len(), bytes.len());
                }
                done += chunk.len() as u64;
                progress(done);
            }
            if let Some(r) = log.finish() {
                handle(r, &mut out, &mut stats);
            }
            stats.container = log.stats().clone();
        }
    }
    (out, stats)
}

/// After the first chunk, reserves room for the whole recording at that chunk's density
/// (an hour is ~10 MB of events; growing by doubling copied most of them again).
fn presize(out: &mut Vec<Event>, first: usize, total: usize) {
    if first > 0 && first < total {
        let est = out.len().saturating_mul(total / first + 1);
        out.reserve(est.saturating_sub(out.len()));
    }
}

/// Reads a recording file; see [`read_bytes`].
#[allow(clippy::too_many_arguments)]
pub fn read_file(
    path: &Path,
    source: usize,
    format: ReplayFormat,
    transport: Transport,
    filters: &[CanFilter],
    leaps: &LeapTable,
    decoder: &mut dyn Decode,
    progress: &mut dyn FnMut(u64),
) -> std::io::Result<(Vec<Event>, ReadStats)> {
    let bytes = std::fs::read(path)?;
    Ok(read_bytes(
        &bytes, source, format, transport, filters, leaps, decoder, progress,
    ))
}

/// Merges per-source event lists into one stream, ordered by time (ties: source order,
/// then the order within the source): the order a stable sort of the concatenation by
/// `(key_us, source)` gives, in O(n) when each list is already in time order (the usual
/// case; a list that is not is stable-sorted first). Lazy: a merged copy of an hour's
/// events (~12 MB, page-faulted fresh each time) cost more than the merge itself.
pub fn merge(per_source: Vec<Vec<Event>>) -> Merge {
    let key = |e: &Event| (e.key_us, e.source);
    let left = per_source.iter().map(Vec::len).sum();
    let lists = per_source
        .into_iter()
        .map(|mut v| {
            if !v.is_sorted_by_key(key) {
                v.sort_by_key(key);
            }
            (v, 0)
        })
        .collect();
    Merge { lists, left }
}

/// The iterator of [`merge`].
#[derive(Debug)]
pub struct Merge {
    /// Each list with the index of its next event.
    lists: Vec<(Vec<Event>, usize)>,
    left: usize,
}

impl Iterator for Merge {
    type Item = Event;

    fn next(&mut self) -> Option<Event> {
        // A linear scan of the heads: a rig has a handful of sources. Strict `<` keeps the
        // earlier list on ties, as the stable sort of the concatenation does.
        let mut best: Option<(usize, (i64, usize))> = None;
        for (i, (v, at)) in self.lists.iter().enumerate() {
            if let Some(e) = v.get(*at) {
                let k = (e.key_us, e.source);
                if best.is_none_or(|(_, b)| k < b) {
                    best = Some((i, k));
                }
            }
        }
        let (v, at) = self.lists.get_mut(best?.0)?;
        let e = v.get(*at).copied();
        *at += 1;
        self.left = self.left.saturating_sub(1);
        e
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.left, Some(self.left))
    }
}

impl ExactSizeIterator for Merge {}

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
            &mut |_| {},
        );
        assert_eq!(st.format, Some("raw"));
        assert_eq!(st.untimed, 1);
        assert_eq!(
            ev.iter().map(|e| e.key_us).collect::<Vec<_>>(),
            [3_000_000, 1_000_000]
        );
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
            &mut |_| {},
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
            &mut |_| {},
        );
        assert_eq!(st.format, Some("candump"));
        assert_eq!(st.filtered, 1);
        assert_eq!(st.not_data, 1);
        assert_eq!(
            ev.iter().map(|e| e.key_us).collect::<Vec<_>>(),
            [10_250_000, 13_000_000]
        );
    }

    #[test]
    fn merge_orders_by_time_then_source() {
        let e = |source, key_us| Event {
            source,
            receive_us: None,
            obs: level(None),
            key_us,
        };
        let m: Vec<Event> = merge(vec![vec![e(0, 5), e(0, 9)], vec![e(1, 5), e(1, 1)]]).collect();
        let got: Vec<_> = m.iter().map(|e| (e.source, e.key_us)).collect();
        assert_eq!(got, [(1, 1), (0, 5), (1, 5), (0, 9)]);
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
        let key = |o: Observation| own_time_us(&o, &leaps).expect("timed");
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
        assert_eq!(receive_key_us(us(mid - 1.0), &leaps), before);
        assert_eq!(receive_key_us(us(mid), &leaps), after);
    }

    mod props {
        use super::*;
        use proptest::prelude::*;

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
            fn k_way_merge_is_the_stable_sort(per in lists()) {
                // The definition: a stable sort of the concatenation by (key, source).
                let mut want: Vec<Event> = per.iter().flatten().copied().collect();
                want.sort_by_key(|e| (e.key_us, e.source));
                prop_assert_eq!(merge(per.clone()).len(), want.len());
                prop_assert_eq!(merge(per).collect::<Vec<_>>(), want);
            }
        }
    }
}
