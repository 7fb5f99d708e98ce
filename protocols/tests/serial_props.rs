//! Properties of every serial decoder: encode → decode round trips over random values; any
//! chunking yields the same frames; random bytes never panic; garbage before and between
//! frames costs at most the frames it overlaps.

use proptest::collection::vec;
use proptest::prelude::*;
use protocols::{
    jewell, jsonl, native, nivel, nmea, sagitta, stamped, CanDecoder, Decoder, DeviceTime,
    TimeMark, TimeScale,
};

/// Feeds `bytes` cut at `cuts` (positions taken modulo the length).
fn feed_cut<D: Decoder>(d: &mut D, bytes: &[u8], cuts: &[usize]) -> Vec<D::Frame> {
    let mut at: Vec<usize> = cuts
        .iter()
        .map(|c| if bytes.is_empty() { 0 } else { c % bytes.len() })
        .collect();
    at.sort_unstable();
    at.dedup();
    let mut out = Vec::new();
    let mut prev = 0;
    for c in at.into_iter().chain([bytes.len()]) {
        out.extend(d.feed(&bytes[prev..c]));
        prev = c;
    }
    out
}

fn concat(parts: &[Vec<u8>]) -> Vec<u8> {
    parts.concat()
}

/// `a` frames, then `garbage`, then `b` frames. Everything in `a` decodes; of `b`, at least
/// the frames from `b[k..]` decode, where `k` is the first frame starting `window` bytes or
/// more after the garbage (the span a false start inside the garbage can claim), or
/// `min_index` for line protocols, whose first line after the garbage absorbs it.
#[allow(clippy::too_many_arguments)]
fn check_resync<D: Decoder>(
    mut d: D,
    a: &[Vec<u8>],
    fa: &[D::Frame],
    garbage: &[u8],
    b: &[Vec<u8>],
    fb: &[D::Frame],
    window: usize,
    min_index: usize,
) -> Result<(), TestCaseError>
where
    D::Frame: std::fmt::Debug + PartialEq,
{
    let mut stream = concat(a);
    stream.extend_from_slice(garbage);
    stream.extend(concat(b));
    let out = d.feed(&stream);
    prop_assert!(out.len() >= fa.len());
    prop_assert_eq!(&out[..fa.len()], fa);
    let mut off = 0;
    let mut k = fb.len();
    for (i, f) in b.iter().enumerate() {
        if off >= window && i >= min_index {
            k = i;
            break;
        }
        off += f.len();
    }
    prop_assert!(
        out.ends_with(&fb[k..]),
        "lost frames after garbage: k = {}, got {} frames",
        k,
        out.len()
    );
    Ok(())
}

/// Bytes mostly drawn from a protocol's special characters, to reach deep decoder states.
fn noise(alphabet: &'static [u8]) -> impl Strategy<Value = Vec<u8>> {
    vec(
        prop_oneof![3 => proptest::sample::select(alphabet), 1 => any::<u8>()],
        0..400,
    )
}

fn cuts() -> impl Strategy<Value = Vec<usize>> {
    vec(any::<usize>(), 0..12)
}

// ---------------------------------------------------------------------------------- Sagitta

fn quat32() -> impl Strategy<Value = [f32; 4]> {
    [any::<f32>(), any::<f32>(), any::<f32>(), any::<f32>()]
}

prop_compose! {
    fn sagitta_solution()(
        reply in any::<bool>(), status in any::<u8>(), counter in any::<u32>(),
        time_us in any::<u64>(), q in quat32(), conf in any::<f32>(), tq in quat32(),
        stars in any::<[u8; 3]>(), lq in quat32(), lp in any::<f32>(), lc in any::<u8>(),
        mode in any::<u8>(), valid in any::<u8>(), stable in any::<u32>(), strat in any::<u8>(),
    ) -> sagitta::Solution {
        sagitta::Solution {
            kind: if reply { sagitta::MessageType::Reply } else { sagitta::MessageType::Telemetry },
            status, counter, time_us, quaternion: q, tracking_confidence: conf,
            tracking_quaternion: tq, stars_removed: stars[0], stars_centroided: stars[1],
            stars_matched: stars[2], lisa_quaternion: lq, lisa_percentage_close: lp,
            lisa_close_stars: lc, mode, valid, stable_count: stable, solution_strategy: strat,
        }
    }
}

/// Sagitta frames compared by their bytes (f32 fields may be NaN).
fn sagitta_bytes(f: &[sagitta::Solution]) -> Vec<[u8; sagitta::SOLUTION_LEN]> {
    f.iter().map(sagitta::Solution::to_bytes).collect()
}

fn sagitta_wire(f: &[sagitta::Solution]) -> Vec<Vec<u8>> {
    f.iter()
        .map(|s| {
            let mut w = Vec::new();
            sagitta::encode(s, &mut w);
            w
        })
        .collect()
}

proptest! {
    #[test]
    fn sagitta_round_trip_any_chunking(frames in vec(sagitta_solution(), 0..8), c in cuts()) {
        let wire = concat(&sagitta_wire(&frames));
        let mut d = sagitta::SagittaDecoder::new();
        let out = feed_cut(&mut d, &wire, &c);
        prop_assert_eq!(sagitta_bytes(&out), sagitta_bytes(&frames));
        prop_assert_eq!(d.stats().frames, frames.len() as u64);
        prop_assert_eq!(d.stats().errors(), 0);
    }

    #[test]
    fn sagitta_resyncs(a in vec(sagitta_solution(), 0..3), g in noise(&[0xC0, 0xDB, 0xDC, 0xDD, 0x21, 0x84, 0x18]),
                       b in vec(sagitta_solution(), 1..4)) {
        // Compare via bytes: wrap the decoder's frames.
        let mut stream = concat(&sagitta_wire(&a));
        stream.extend(&g);
        stream.extend(concat(&sagitta_wire(&b)));
        let mut d = sagitta::SagittaDecoder::new();
        let out = sagitta_bytes(&d.feed(&stream));
        let mut want = sagitta_bytes(&a);
        want.extend(sagitta_bytes(&b));
        // SLIP's delimiter ends the garbage: nothing is lost (a forged frame would need a
        // matching XXH32).
        prop_assert_eq!(out, want);
    }

    #[test]
    fn sagitta_random_bytes(bytes in noise(&[0xC0, 0xDB, 0xDC, 0xDD, 0x21, 0x84, 0x18]), c in cuts()) {
        let mut d = sagitta::SagittaDecoder::new();
        let n = feed_cut(&mut d, &bytes, &c).len() as u64;
        prop_assert_eq!(n, d.stats().frames);
    }
}

// ----------------------------------------------------------------------------------- native

fn finite_f64() -> impl Strategy<Value = f64> {
    any::<f64>().prop_filter("finite", |v| v.is_finite())
}

prop_compose! {
    fn native_solution()(
        counter in any::<u32>(), scale in 0u8..3, micros in any::<i64>(), leap in any::<bool>(),
        q in [finite_f64(), finite_f64(), finite_f64(), finite_f64()],
        sigma in proptest::option::of([0.0f32..1e6, 0.0f32..1e6, 0.0f32..1e6]),
        stars in any::<u16>(), valid in any::<bool>(),
    ) -> native::Solution {
        let scale = native::scale_from_code(scale).unwrap_or(TimeScale::Utc);
        native::Solution {
            counter,
            time: DeviceTime { scale, micros, leap: leap && scale == TimeScale::Utc },
            q, sigma_arcsec: sigma, stars, valid,
        }
    }
}

fn native_wire(f: &[native::Solution]) -> Vec<Vec<u8>> {
    f.iter()
        .map(|s| {
            let mut w = Vec::new();
            native::encode_serial(s, &mut w).expect("generated solutions are encodable");
            w
        })
        .collect()
}

fn can_id(raw: u16) -> embedded_can::Id {
    embedded_can::Id::Standard(embedded_can::StandardId::new(raw).expect("11-bit id"))
}

proptest! {
    #[test]
    fn native_round_trip_any_chunking(frames in vec(native_solution(), 0..8), c in cuts()) {
        let wire = concat(&native_wire(&frames));
        let mut d = native::NativeDecoder::new();
        prop_assert_eq!(feed_cut(&mut d, &wire, &c), frames);
        prop_assert_eq!(d.stats().errors(), 0);
    }

    #[test]
    fn native_resyncs(a in vec(native_solution(), 0..3), g in noise(&[0xF5, 0x7A, 0x01, 60]),
                      b in vec(native_solution(), 1..4)) {
        // A false sync is abandoned one byte later on any header or CRC-32C mismatch.
        check_resync(native::NativeDecoder::new(), &native_wire(&a), &a, &g, &native_wire(&b), &b, 0, 0)?;
    }

    #[test]
    fn native_random_bytes(bytes in noise(&[0xF5, 0x7A, 0x01, 60]), c in cuts()) {
        let mut d = native::NativeDecoder::new();
        let n = feed_cut(&mut d, &bytes, &c).len() as u64;
        prop_assert_eq!(n, d.stats().frames);
    }

    #[test]
    fn native_can_round_trip_with_drops(
        frames in vec(native_solution(), 1..6),
        drop in vec(proptest::option::of(0usize..9), 1..6),
        shuffle in any::<u64>(),
    ) {
        let base = can_id(native::DEFAULT_BASE_ID);
        let mut d = native::NativeCanDecoder::new(native::NativeCanConfig::default()).expect("cfg");
        let mut want = Vec::new();
        for (i, s) in frames.iter().enumerate() {
            let mut set = native::encode_can(s, i as u8).expect("encodable").to_vec();
            // Any order within the set.
            let r = (shuffle.rotate_left(i as u32) % 9) as usize;
            set.rotate_left(r);
            let dropped = drop.get(i).copied().flatten();
            let mut got = None;
            for (j, f) in set.iter().enumerate() {
                if Some(j) == dropped {
                    continue;
                }
                got = d.handle(base, f).or(got);
            }
            prop_assert_eq!(got.is_some(), dropped.is_none());
            if dropped.is_none() {
                want.push(*s);
            }
            prop_assert_eq!(got.map(|g| vec![g]).unwrap_or_default(),
                            if dropped.is_none() { vec![*s] } else { vec![] });
        }
        prop_assert_eq!(d.stats().frames, want.len() as u64);
        // FD: one frame each.
        let fd = can_id(native::DEFAULT_BASE_ID + 1);
        for s in &frames {
            let data = native::encode_fd(s).expect("encodable");
            prop_assert_eq!(d.handle(fd, &data), Some(*s));
        }
    }

    #[test]
    fn native_can_random_frames(
        frames in vec((0u16..0x800, vec(any::<u8>(), 0..65)), 0..64),
    ) {
        let mut d = native::NativeCanDecoder::new(native::NativeCanConfig::default()).expect("cfg");
        let mut n = 0;
        for (id, data) in &frames {
            // Steer half the frames onto the decoder's own ids.
            let id = if id % 2 == 0 { native::DEFAULT_BASE_ID + id % 4 / 2 } else { *id };
            n += u64::from(d.handle(can_id(id), data).is_some());
        }
        prop_assert_eq!(n, d.stats().frames);
    }
}

// ------------------------------------------------------------------------------------ JSONL

fn jsonl_wire(f: &[native::Solution]) -> Vec<Vec<u8>> {
    f.iter()
        .map(|s| {
            let mut w = Vec::new();
            jsonl::encode(s, &mut w).expect("generated solutions are encodable");
            w
        })
        .collect()
}

proptest! {
    #[test]
    fn jsonl_round_trip_any_chunking(frames in vec(native_solution(), 0..8), c in cuts()) {
        let wire = concat(&jsonl_wire(&frames));
        let mut d = jsonl::JsonlDecoder::new();
        prop_assert_eq!(feed_cut(&mut d, &wire, &c), frames);
        prop_assert_eq!(d.stats().errors(), 0);
    }

    #[test]
    fn jsonl_resyncs(a in vec(native_solution(), 0..3), g in noise(b"{}[]\",:\n qtimevalid0123456789.-"),
                     b in vec(native_solution(), 2..5)) {
        // Garbage without a newline joins the first line after it: that line may be lost.
        check_resync(jsonl::JsonlDecoder::new(), &jsonl_wire(&a), &a, &g, &jsonl_wire(&b), &b, 0, 1)?;
    }

    #[test]
    fn jsonl_random_bytes(bytes in noise(b"{}[]\",:\n qtimevalid0123456789.-"), c in cuts()) {
        let mut d = jsonl::JsonlDecoder::new();
        let n = feed_cut(&mut d, &bytes, &c).len() as u64;
        prop_assert_eq!(n, d.stats().frames);
    }
}

// ------------------------------------------------------------------------------------ Nivel

prop_compose! {
    fn nivel_reading()(channel in 0u16..100, node in 0u16..100, x in -1e4f64..1e4, y in -1e4f64..1e4,
                       t in proptest::option::of(-60f64..100.0)) -> nivel::Reading {
        nivel::Reading { channel, node, x, y, temperature_c: t, unit: nivel::NivelUnit::Mrad }
    }
}

fn nivel_wire(f: &[nivel::Reading]) -> Vec<Vec<u8>> {
    f.iter()
        .map(|s| {
            let mut w = Vec::new();
            nivel::encode(s, &mut w).expect("generated readings are encodable");
            w
        })
        .collect()
}

proptest! {
    #[test]
    fn nivel_round_trip_any_chunking(frames in vec(nivel_reading(), 0..8), c in cuts()) {
        let wire = concat(&nivel_wire(&frames));
        let mut d = nivel::NivelDecoder::new(nivel::NivelConfig::default());
        prop_assert_eq!(feed_cut(&mut d, &wire, &c), frames);
        prop_assert_eq!(d.stats().errors(), 0);
        prop_assert_eq!(d.stats().skipped_bytes, 0);
    }

    #[test]
    fn nivel_resyncs(a in vec(nivel_reading(), 0..3), g in noise(b"\x16\x02\x03CNXYT: -.0123456789"),
                     b in vec(nivel_reading(), 1..4)) {
        // A SYN STX inside a frame restarts it, so a false start in the garbage loses nothing.
        check_resync(nivel::NivelDecoder::new(nivel::NivelConfig::default()),
                     &nivel_wire(&a), &a, &g, &nivel_wire(&b), &b, 0, 0)?;
    }

    #[test]
    fn nivel_random_bytes(bytes in noise(b"\x16\x02\x03CNXYT: -.0123456789"), c in cuts()) {
        let mut d = nivel::NivelDecoder::new(nivel::NivelConfig::default());
        let n = feed_cut(&mut d, &bytes, &c).len() as u64;
        prop_assert_eq!(n, d.stats().frames);
    }
}

// ----------------------------------------------------------------------------------- Jewell

prop_compose! {
    fn jewell_reading()(address in any::<u8>(), x in -99_999i32..=99_999, y in -99_999i32..=99_999,
                        t in -99_999i32..=99_999) -> jewell::Reading {
        jewell::Reading { address, x_mdeg: x, y_mdeg: y, t_mc: t }
    }
}

fn jewell_wire(f: &[jewell::Reading]) -> Vec<Vec<u8>> {
    f.iter()
        .map(|s| {
            let mut w = Vec::new();
            jewell::encode(s, &mut w);
            w
        })
        .collect()
}

proptest! {
    #[test]
    fn jewell_round_trip_any_chunking(frames in vec(jewell_reading(), 0..8), c in cuts()) {
        let wire = concat(&jewell_wire(&frames));
        let mut d = jewell::JewellDecoder::new();
        prop_assert_eq!(feed_cut(&mut d, &wire, &c), frames);
        prop_assert_eq!(d.stats().errors(), 0);
    }

    #[test]
    fn jewell_resyncs(a in vec(jewell_reading(), 0..3), g in noise(&[0x68, 0x0D, 0x01, 0x84]),
                      b in vec(jewell_reading(), 1..6)) {
        // The 8-bit checksum lets a false start in the garbage pass 1 time in 256 and claim
        // up to MAX_LEN + 1 bytes; frames beyond that span always decode.
        check_resync(jewell::JewellDecoder::new(), &jewell_wire(&a), &a, &g, &jewell_wire(&b), &b,
                     usize::from(jewell::MAX_LEN) + 1, 0)?;
    }

    #[test]
    fn jewell_random_bytes(bytes in noise(&[0x68, 0x0D, 0x01, 0x84]), c in cuts()) {
        let mut d = jewell::JewellDecoder::new();
        let n = feed_cut(&mut d, &bytes, &c).len() as u64;
        prop_assert_eq!(n, d.stats().frames);
    }
}

// ------------------------------------------------------------------------------------- NMEA

prop_compose! {
    fn nmea_sentence()(rmc in any::<bool>(), talker in "[A-NQ-Z][A-Z]", year in 1980i32..2080,
                       month in 1u8..=12, day in 1u8..=28, cs in 0u32..8_640_100, valid in any::<bool>(),
                       off_h in -13i16..=13, off_m in 0i16..60) -> nmea::TimeSentence {
        // cs ≥ 8 640 000: inside a leap second (only written at 23:59:60).
        let t = talker.as_bytes();
        nmea::TimeSentence {
            kind: if rmc { nmea::SentenceKind::Rmc } else { nmea::SentenceKind::Zda },
            talker: [t[0], t[1]],
            mark: TimeMark { year, month, day, second_of_day: f64::from(cs) / 100.0, valid: valid || !rmc },
            local_offset_min: (!rmc).then_some(if off_h < 0 { off_h * 60 - off_m } else { off_h * 60 + off_m }),
        }
    }
}

prop_compose! {
    /// A GGA of a fix (quality 1–8) anywhere on the Earth, minutes to 7 decimals.
    fn gga_sentence()(talker in "[A-NQ-Z][A-Z]", lat_u in -900_000_000i64..=900_000_000,
                      lon_u in -1_800_000_000i64..=1_800_000_000, quality in 1u8..=8,
                      sats in proptest::option::of(0u8..=40), hdop in proptest::option::of(0u16..500),
                      alt in proptest::option::of(-4000i32..90000), sep in proptest::option::of(-1100i32..900),
                      cs in proptest::option::of(0u32..8_640_000)) -> nmea::Gga {
        let t = talker.as_bytes();
        nmea::Gga {
            talker: [t[0], t[1]],
            position: protocols::Position {
                second_of_day: cs.map(|c| f64::from(c) / 100.0),
                lat_deg: lat_u as f64 * 1e-7,
                lon_deg: lon_u as f64 * 1e-7,
                quality,
                satellites: sats,
                hdop: hdop.map(|h| f64::from(h) / 10.0),
                altitude_m: alt.map(|a| f64::from(a) / 10.0),
                geoid_separation_m: sep.map(|g| f64::from(g) / 10.0),
            },
        }
    }
}

fn gga_wire(f: &[nmea::Gga]) -> Vec<Vec<u8>> {
    f.iter()
        .map(|g| {
            let mut w = Vec::new();
            nmea::encode_gga(g, 7, &mut w).expect("generated GGAs are encodable");
            w
        })
        .collect()
}

fn nmea_wire(f: &[nmea::TimeSentence]) -> Vec<Vec<u8>> {
    f.iter()
        .map(|s| {
            let mut w = Vec::new();
            nmea::encode(s, 2, &mut w).expect("generated sentences are encodable");
            w
        })
        .collect()
}

proptest! {
    #[test]
    fn nmea_round_trip_any_chunking(frames in vec(nmea_sentence(), 0..8), c in cuts()) {
        let wire = concat(&nmea_wire(&frames));
        let mut d = nmea::NmeaDecoder::new();
        let out = feed_cut(&mut d, &wire, &c);
        prop_assert_eq!(out.len(), frames.len());
        let times: Vec<&nmea::TimeSentence> = out.iter().filter_map(nmea::Sentence::time).collect();
        prop_assert_eq!(times.len(), frames.len());
        for (o, f) in times.iter().zip(&frames) {
            prop_assert_eq!((o.kind, o.talker, o.local_offset_min), (f.kind, f.talker, f.local_offset_min));
            let (a, b) = (o.mark, f.mark);
            prop_assert_eq!((a.year, a.month, a.day, a.valid), (b.year, b.month, b.day, b.valid));
            // Decimal text: equal to within the f64 rounding of hhmmss.ss.
            prop_assert!((a.second_of_day - b.second_of_day).abs() < 1e-9);
        }
        // And chunking does not change a single bit.
        let mut whole = nmea::NmeaDecoder::new();
        prop_assert_eq!(whole.feed(&wire), out);
        prop_assert_eq!(d.stats().errors(), 0);
    }

    #[test]
    fn nmea_resyncs(a in vec(nmea_sentence(), 0..3), g in noise(b"$*,\r\nGPZDARMC0123456789ABCDEF"),
                    b in vec(nmea_sentence(), 1..4)) {
        // Every '$' starts a sentence afresh, so nothing after the garbage is lost.
        let mut d = nmea::NmeaDecoder::new();
        let mut stream = concat(&nmea_wire(&a));
        stream.extend(&g);
        stream.extend(concat(&nmea_wire(&b)));
        let out = d.feed(&stream);
        let key = |s: &nmea::TimeSentence| (s.kind, s.talker, s.mark.year, s.mark.month, s.mark.day);
        let got: Vec<_> = out.iter().filter_map(nmea::Sentence::time).map(key).collect();
        let head: Vec<_> = a.iter().map(key).collect();
        let tail: Vec<_> = b.iter().map(key).collect();
        prop_assert!(got.starts_with(&head) && got.ends_with(&tail), "{:?}", got);
    }

    #[test]
    fn gga_round_trip_any_chunking(frames in vec(gga_sentence(), 0..8), c in cuts()) {
        let wire = concat(&gga_wire(&frames));
        let mut d = nmea::NmeaDecoder::new();
        let out = feed_cut(&mut d, &wire, &c);
        prop_assert_eq!(out.len(), frames.len());
        for (o, f) in out.iter().zip(&frames) {
            let o = o.gga().expect("a GGA");
            let (a, b) = (o.position, f.position);
            prop_assert_eq!(o.talker, f.talker);
            prop_assert_eq!((a.quality, a.satellites), (b.quality, b.satellites));
            // 7 decimals of minutes: 1/6e8 degree, and the f64 rounding of the text.
            prop_assert!((a.lat_deg - b.lat_deg).abs() < 1e-9, "{} {}", a.lat_deg, b.lat_deg);
            prop_assert!((a.lon_deg - b.lon_deg).abs() < 1e-9, "{} {}", a.lon_deg, b.lon_deg);
            for (x, y) in [(a.hdop, b.hdop), (a.altitude_m, b.altitude_m), (a.geoid_separation_m, b.geoid_separation_m), (a.second_of_day, b.second_of_day)] {
                prop_assert_eq!(x.is_some(), y.is_some());
                if let (Some(x), Some(y)) = (x, y) {
                    prop_assert!((x - y).abs() < 1e-9);
                }
            }
        }
        let mut whole = nmea::NmeaDecoder::new();
        prop_assert_eq!(whole.feed(&wire), out);
        prop_assert_eq!(d.stats().errors(), 0);
    }

    #[test]
    fn gga_never_panics_on_any_field(fields in vec(noise(b"-+.0123456789NSEWM,"), 0..16)) {
        // Bytes that end or restart a sentence are the line decoder's business, not GGA's.
        let fields = fields.into_iter().map(|f| f.into_iter().filter(|b| !b"$*\r\n".contains(b)).collect::<Vec<u8>>());
        let body: Vec<u8> = [b"GPGGA".to_vec()].into_iter().chain(fields).collect::<Vec<_>>().join(&b',');
        let mut line = b"$".to_vec();
        line.extend(&body);
        line.extend(format!("*{:02X}\r\n", nmea::checksum(&body)).as_bytes());
        let mut d = nmea::NmeaDecoder::new();
        let n = d.feed(&line).len() as u64;
        prop_assert_eq!(n, d.stats().frames);
        prop_assert_eq!(n + d.stats().dropped(), 1);
    }

    #[test]
    fn nmea_random_bytes(bytes in noise(b"$*,\r\nGPZDARMCGA0123456789ABCDEFNSW."), c in cuts()) {
        let mut d = nmea::NmeaDecoder::new();
        let n = feed_cut(&mut d, &bytes, &c).len() as u64;
        prop_assert_eq!(n, d.stats().frames);
    }
}

// ---------------------------------------------------------------------------------- stamped

fn stamped_wire(f: &[stamped::Chunk]) -> Vec<Vec<u8>> {
    f.iter()
        .map(|c| {
            let mut w = Vec::new();
            stamped::encode(c.time_us, &c.bytes, &mut w).expect("non-negative time");
            w
        })
        .collect()
}

fn chunk() -> impl Strategy<Value = stamped::Chunk> {
    (0i64..4_000_000_000_000_000, vec(any::<u8>(), 1..300))
        .prop_map(|(time_us, bytes)| stamped::Chunk { time_us, bytes })
}

proptest! {
    #[test]
    fn stamped_round_trip_any_chunking(chunks in vec(chunk(), 0..8), c in cuts()) {
        let wire = concat(&stamped_wire(&chunks));
        let mut d = stamped::StampedDecoder::new();
        prop_assert_eq!(feed_cut(&mut d, &wire, &c), chunks);
        prop_assert_eq!(d.stats().errors(), 0);
    }

    #[test]
    fn stamped_resyncs(a in vec(chunk(), 0..3), g in noise(b"()#. \n0123456789ABCDEF"), b in vec(chunk(), 2..5)) {
        check_resync(stamped::StampedDecoder::new(), &stamped_wire(&a), &a, &g, &stamped_wire(&b), &b, 0, 1)?;
    }

    #[test]
    fn stamped_random_bytes(bytes in noise(b"()#. \n0123456789ABCDEF"), c in cuts()) {
        let mut d = stamped::Restamp::new(jewell::JewellDecoder::new());
        let n = feed_cut(&mut d, &bytes, &c).len() as u64;
        prop_assert_eq!(n, d.stats().frames);
    }

    #[test]
    fn restamp_gives_each_frame_the_time_of_its_last_byte(
        frames in vec(jewell_reading(), 1..6), splits in vec(1usize..14, 1..6),
    ) {
        // Record the Jewell stream as reads of varying size, one µs apart.
        let wire = concat(&jewell_wire(&frames));
        let mut rec = Vec::new();
        let mut ends = Vec::new(); // (end offset, time) of every read
        let (mut at, mut t) = (0usize, 1_000_000i64);
        let mut i = 0;
        while at < wire.len() {
            let n = splits[i % splits.len()].min(wire.len() - at);
            stamped::encode(t, &wire[at..at + n], &mut rec).expect("time ≥ 0");
            at += n;
            ends.push((at, t));
            t += 1;
            i += 1;
        }
        let mut d = stamped::Restamp::new(jewell::JewellDecoder::new());
        let out = d.feed(&rec);
        prop_assert_eq!(out.len(), frames.len());
        for (k, s) in out.iter().enumerate() {
            let frame_end = 14 * (k + 1);
            let want = ends.iter().find(|(e, _)| *e >= frame_end).map(|(_, t)| *t);
            prop_assert_eq!(Some(s.time.micros), want);
            prop_assert_eq!(s.frame, frames[k]);
        }
    }
}
