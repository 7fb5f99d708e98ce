use std::collections::VecDeque;

use embedded_can::Id;
use fusion::time::LeapTable;
use fusion::Utc;
use protocols::{DeviceTime, Observation, Tilt, TimeScale};

use super::keys::{dat_us, utc_key_us, DAY_US};
use super::stream::DECODE_PIECE;
use super::*;
use crate::config::{CanFilter, ReplayFormat};
use crate::decoders::{Decode, SourceDecoder, Transport};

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
    fn stats(&self) -> protocols::DecodeStats {
        protocols::DecodeStats::default()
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
    assert_eq!(ev.iter().map(|e| e.obs.clone()).collect::<Vec<_>>(), want);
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
    fn fill(&mut self, out: &mut impl FnMut(Event)) -> Result<bool, FileError> {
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
fn the_first_file_is_read_from_the_handle_its_check_opened() {
    // A recording rotated away between the check and the read (a logger's rename) is still
    // the one read: the check's handle is kept, not the path opened again.
    let dir = std::env::temp_dir().join(format!("starfix-first-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("mkdir");
    let a = dir.join("a.log");
    std::fs::write(&a, b"checked").expect("write");
    let mut f = Files::open(std::slice::from_ref(&a)).expect("open");
    std::fs::rename(&a, dir.join("a.log.1")).expect("rename");
    std::fs::write(&a, b"replaced").expect("write");
    let mut buf = [0u8; 16];
    let n = f.read_chunk(&mut buf).expect("read");
    assert_eq!(&buf[..n], b"checked");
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
            let mut want: Vec<Event> = per.iter().flatten().cloned().collect();
            want.sort_by_key(|e| (e.key_us, e.source));
            let lanes = per.into_iter().map(|v| lane(v, batch)).collect();
            prop_assert_eq!(merged(Merge::new(lanes)), want);
        }

        /// Events taken `take` at a time are the ones the definition takes one at a time,
        /// late ones and their counts too (a look-ahead of 2 µs: keys span 6).
        #[test]
        fn next_events_is_the_definition_repeated(
            per in lists(),
            batch in 1usize..8,
            take in 1usize..12,
        ) {
            let make = |per: &Vec<Vec<Event>>| {
                let lanes = per.iter().map(|v| lane(v.clone(), batch)).collect();
                Merge::with_lookahead(lanes, 2)
            };
            let mut one = make(&per);
            let mut want = Vec::new();
            while let Some(e) = one.next_event_by_definition().expect("no file") {
                want.push(e);
            }
            let mut many = make(&per);
            let mut got = Vec::new();
            loop {
                let before = got.len();
                many.next_events(take, |e| got.push(e)).expect("no file");
                if got.len() - before < take {
                    break;
                }
            }
            prop_assert_eq!(got, want);
            let late = |m: &Merge<VecLane>| m.lanes().map(|l| l.late).collect::<Vec<_>>();
            prop_assert_eq!(late(&many), late(&one));
            prop_assert_eq!(many.max_held(), one.max_held());
        }
    }
}
