//! Golden tests: the public worked examples (sources cited per test), and frames built by hand
//! from the documented byte offsets — never from the encoders under test.

use protocols::{
    jewell, jsonl, native, nivel, nmea, sagitta, stamped, CanDecoder, Decoder, Observation,
    TimeScale,
};

fn hex(s: &str) -> Vec<u8> {
    let s: String = s.split_whitespace().collect();
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("test hex"))
        .collect()
}

/// SLIP by hand (RFC 1055), independent of `protocols::slip`.
fn slip(body: &[u8]) -> Vec<u8> {
    let mut out = vec![0xC0];
    for &b in body {
        match b {
            0xC0 => out.extend([0xDB, 0xDC]),
            0xDB => out.extend([0xDB, 0xDD]),
            b => out.push(b),
        }
    }
    out.push(0xC0);
    out
}

fn testdata(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("src")
        .join(rel)
}

/// The committed capture must equal what the test builds by hand (regenerate with
/// `STARFIX_BLESS=1`); it then seeds the fuzzers.
fn check_capture(rel: &str, bytes: &[u8]) {
    let path = testdata(rel);
    if std::env::var_os("STARFIX_BLESS").is_some() {
        std::fs::write(&path, bytes).expect("write testdata");
    }
    let stored = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(stored, bytes, "{} differs from the hand-built bytes", rel);
}

// ---------------------------------------------------------------------------------- Sagitta

/// docs/interface.md "Sagitta frame", every offset written out by hand.
fn sagitta_hand_frame() -> Vec<u8> {
    let mut b = vec![0u8; 87];
    b[0] = 0x21; // address
    b[1] = 0x84; // asynchronous telemetry
    b[2] = 0x18; // solution
    b[3] = 0x05; // status
    b[4..8].copy_from_slice(&[0xC0, 0xDB, 0x00, 0x01]); // counter: bytes that need escaping
                                                        // 2024-06-15T13:45:30.250000Z = 1 718 459 130 s (POSIX) + 0.25 s
    b[8..16].copy_from_slice(&1_718_459_130_250_000u64.to_le_bytes());
    for (i, v) in [0.5f32, 0.5, -0.5, 0.5].iter().enumerate() {
        b[16 + 4 * i..20 + 4 * i].copy_from_slice(&v.to_le_bytes());
    }
    b[32..36].copy_from_slice(&0.875f32.to_le_bytes()); // tracking confidence
    for (i, v) in [0.0f32, 1.0, 0.0, 0.0].iter().enumerate() {
        b[36 + 4 * i..40 + 4 * i].copy_from_slice(&v.to_le_bytes());
    }
    b[52] = 2; // stars removed
    b[53] = 31; // centroided
    b[54] = 24; // matched
    for (i, v) in [0.0f32, 0.0, 1.0, 0.0].iter().enumerate() {
        b[55 + 4 * i..59 + 4 * i].copy_from_slice(&v.to_le_bytes());
    }
    b[71..75].copy_from_slice(&0.75f32.to_le_bytes()); // LISA percentage close
    b[75] = 9; // LISA close stars
    b[76] = 3; // mode
    b[77] = 1; // valid
    b[78..82].copy_from_slice(&1234u32.to_le_bytes()); // stable count
    b[82] = 7; // solution strategy
    let h = xxhash_rust::xxh32::xxh32(&b[..83], 1425);
    b[83..87].copy_from_slice(&h.to_le_bytes());
    b
}

#[test]
fn xxh32_reference_vector() {
    // xxHash's published test vector: XXH32 of the empty input with seed 0 is 0x02CC5D05.
    assert_eq!(xxhash_rust::xxh32::xxh32(b"", 0), 0x02CC_5D05);
}

#[test]
fn sagitta_hand_built_frame_every_field() {
    let wire = slip(&sagitta_hand_frame());
    check_capture("sagitta/testdata/solution.bin", &wire);
    let mut d = sagitta::SagittaDecoder::new();
    let frames = d.feed(&wire);
    assert_eq!(frames.len(), 1, "{:?}", d.stats());
    let f = frames[0];
    assert_eq!(f.kind, sagitta::MessageType::Telemetry);
    assert_eq!(f.status, 5);
    assert_eq!(f.counter, 0x0100_DBC0);
    assert_eq!(f.time_us, 1_718_459_130_250_000);
    assert_eq!(f.quaternion, [0.5, 0.5, -0.5, 0.5]);
    assert_eq!(f.tracking_confidence, 0.875);
    assert_eq!(f.tracking_quaternion, [0.0, 1.0, 0.0, 0.0]);
    assert_eq!(
        (f.stars_removed, f.stars_centroided, f.stars_matched),
        (2, 31, 24)
    );
    assert_eq!(f.lisa_quaternion, [0.0, 0.0, 1.0, 0.0]);
    assert_eq!(f.lisa_percentage_close, 0.75);
    assert_eq!(f.lisa_close_stars, 9);
    assert_eq!(f.mode, 3);
    assert!(f.is_valid());
    assert_eq!(f.stable_count, 1234);
    assert_eq!(f.solution_strategy, 7);
    let Some(Observation::Attitude(a)) = f.observation() else {
        panic!("not an attitude")
    };
    let t = a.time.expect("time");
    assert_eq!(
        (t.scale, t.micros, t.leap),
        (TimeScale::Utc, 1_718_459_130_250_000, false)
    );
    assert_eq!(a.q, [0.5, 0.5, -0.5, 0.5]);
    assert_eq!(a.stars, Some(24));
    // And the encoder writes the same bytes the hand did.
    let mut enc = Vec::new();
    sagitta::encode(&f, &mut enc);
    assert_eq!(enc, wire);
}

#[test]
fn sagitta_counts_checksum_length_ignored() {
    let good = sagitta_hand_frame();
    let mut bad_sum = good.clone();
    bad_sum[40] ^= 1;
    let mut short = good[..80].to_vec();
    let h = xxhash_rust::xxh32::xxh32(&short, 1425);
    short.extend(h.to_le_bytes());
    // A temperature telemetry (id 0x1B in c2a-aobc's list) with a valid hash: ignored (not for us).
    let mut other = vec![0x21, 0x84, 0x1B, 0, 1, 2, 3, 4];
    let h = xxhash_rust::xxh32::xxh32(&other, 1425);
    other.extend(h.to_le_bytes());
    let mut wire = Vec::new();
    for f in [&bad_sum, &short, &other, &good] {
        wire.extend(slip(f));
    }
    let mut d = sagitta::SagittaDecoder::new();
    assert_eq!(d.feed(&wire).len(), 1);
    let s = d.stats();
    assert_eq!(
        (s.frames, s.bad_checksum, s.bad_length, s.ignored),
        (1, 1, 1, 1)
    );
}

// ----------------------------------------------------------------------------------- Jewell

#[test]
fn jewell_worked_frame() {
    // tim-balloon/TIMflight mcp/sensors/inclinometer.c, via protocol-facts.md:
    // 68 0D 01 84 10 12 34 00 05 00 02 50 00 3F = X −1.234°, Y +0.500°, T +25.000.
    let frame = hex("68 0D 01 84 10 12 34 00 05 00 02 50 00 3F");
    let mut capture = hex("00 68 FF"); // noise, including a false start byte
    capture.extend(&frame);
    check_capture("jewell/testdata/reading.bin", &capture);
    let mut d = jewell::JewellDecoder::new();
    let r = d.feed(&capture);
    assert_eq!(r.len(), 1, "{:?}", d.stats());
    assert_eq!(
        (r[0].address, r[0].x_mdeg, r[0].y_mdeg, r[0].t_mc),
        (1, -1234, 500, 25000)
    );
    assert_eq!(r[0].angles_deg(), [-1.234, 0.5]);
    let mut enc = Vec::new();
    jewell::encode(&r[0], &mut enc);
    assert_eq!(enc, frame);
    let mut bad = frame.clone();
    bad[13] = 0x40;
    let mut d = jewell::JewellDecoder::new();
    assert!(d.feed(&bad).is_empty());
    assert_eq!(d.stats().bad_checksum, 1);
}

// ------------------------------------------------------------------------------------- NMEA

fn nmea_one(line: &str) -> (Vec<nmea::TimeSentence>, protocols::DecodeStats) {
    let mut d = nmea::NmeaDecoder::new();
    let out = d.feed(format!("{line}\r\n").as_bytes());
    let times = out
        .iter()
        .filter_map(nmea::Sentence::time)
        .copied()
        .collect();
    (times, d.stats().clone())
}

fn gga_one(line: &str) -> (Vec<nmea::Gga>, protocols::DecodeStats) {
    let mut d = nmea::NmeaDecoder::new();
    let out = d.feed(format!("{line}\r\n").as_bytes());
    let ggas = out
        .iter()
        .filter_map(nmea::Sentence::gga)
        .copied()
        .collect();
    (ggas, d.stats().clone())
}

#[test]
fn nmea_gga_vector() {
    // The widely used GGA example (checksum 0x47): 12:35:19 UTC, 48°07.038′ N 11°31.000′ E,
    // quality 1, 8 satellites, HDOP 0.9, 545.4 m above the geoid, geoid 46.9 m above WGS84.
    let (g, st) = gga_one("$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47");
    assert_eq!(st.frames, 1, "{st:?}");
    let p = g[0].position;
    assert!((p.lat_deg - (48.0 + 7.038 / 60.0)).abs() < 1e-12);
    assert!((p.lon_deg - (11.0 + 31.0 / 60.0)).abs() < 1e-12);
    assert_eq!((p.quality, p.satellites, p.hdop), (1, Some(8), Some(0.9)));
    assert_eq!(
        (p.altitude_m, p.geoid_separation_m),
        (Some(545.4), Some(46.9))
    );
    assert_eq!(p.second_of_day, Some(45319.0));
    assert_eq!(g[0].talker, *b"GP");
    // Southern and western hemispheres; an encoded GGA reads back.
    let mut w = Vec::new();
    let mut s = g[0];
    s.position.lat_deg = -33.8568;
    s.position.lon_deg = -151.2153;
    nmea::encode_gga(&s, 7, &mut w).expect("encode");
    let (back, _) = gga_one(std::str::from_utf8(&w).expect("ascii").trim_end());
    assert!((back[0].position.lat_deg + 33.8568).abs() < 1e-9);
    assert!((back[0].position.lon_deg + 151.2153).abs() < 1e-9);
}

#[test]
fn nmea_gga_capture() {
    // nmea/testdata/gga.nmea: the classic example, then an RTK fixed, an RTK float and a DGPS
    // fix south and west, and two without a fix (quality 0, with and without coordinates).
    let log = std::fs::read(testdata("nmea/testdata/gga.nmea")).unwrap();
    let mut d = nmea::NmeaDecoder::new();
    let out = d.feed(&log);
    let q: Vec<u8> = out
        .iter()
        .filter_map(nmea::Sentence::gga)
        .map(|g| g.position.quality)
        .collect();
    assert_eq!(q, vec![1, 4, 5, 2]);
    let p = out[1].gga().expect("gga").position;
    assert!((p.lat_deg + (33.0 + 51.408 / 60.0)).abs() < 1e-12);
    assert!((p.lon_deg + (151.0 + 12.918 / 60.0)).abs() < 1e-12);
    assert_eq!(p.second_of_day, Some(72900.0));
    let st = d.stats();
    assert_eq!(
        (st.frames, st.not_available, st.invalid),
        (4, 2, 0),
        "{st:?}"
    );
}

#[test]
fn nmea_gga_without_a_fix_or_broken_is_counted_not_decoded() {
    let line = |b: &str| format!("${b}*{:02X}", nmea::checksum(b.as_bytes()));
    // Quality 0 (with or without coordinates), and empty coordinates: no fix.
    for body in [
        "GPGGA,123519,4807.038,N,01131.000,E,0,08,0.9,545.4,M,46.9,M,,",
        "GPGGA,123519,,,,,0,00,,,M,,M,,",
        "GPGGA,123519,,,,,1,00,,,M,,M,,",
    ] {
        let (g, st) = gga_one(&line(body));
        assert!(g.is_empty(), "{body}");
        assert_eq!((st.not_available, st.frames), (1, 0), "{body}: {st:?}");
    }
    // Minutes ≥ 60, latitude past 90°, a bad hemisphere, a non-numeric HDOP, too few fields.
    for body in [
        "GPGGA,123519,4860.000,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,",
        "GPGGA,123519,9100.000,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,",
        "GPGGA,123519,4807.038,X,01131.000,E,1,08,0.9,545.4,M,46.9,M,,",
        "GPGGA,123519,4807.038,N,01131.000,E,1,08,inf,545.4,M,46.9,M,,",
        "GPGGA,123519,4807.038,N,01131.000,E,1",
    ] {
        let (g, st) = gga_one(&line(body));
        assert!(g.is_empty(), "{body}");
        assert_eq!((st.invalid, st.frames), (1, 0), "{body}: {st:?}");
    }
}

#[test]
fn nmea_zda_vector() {
    // gpsd driver_nmea0183.c / nmea crate docs (protocol-facts.md): valid checksum 0x7D.
    let (s, st) = nmea_one("$GPZDA,160012.71,11,03,2004,-1,00*7D");
    assert_eq!(st.frames, 1, "{st:?}");
    let m = s[0].mark;
    assert_eq!((m.year, m.month, m.day, m.valid), (2004, 3, 11, true));
    assert!((m.second_of_day - (16.0 * 3600.0 + 12.71)).abs() < 1e-9);
    assert_eq!(s[0].local_offset_min, Some(-60));
    assert_eq!(s[0].talker, *b"GP");
}

#[test]
fn nmea_rmc_vector() {
    // The classic RMC example (protocol-facts.md): 12:35:19 UTC, 23 March 1994, status A.
    let (s, st) = nmea_one("$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A");
    assert_eq!(st.frames, 1, "{st:?}");
    let m = s[0].mark;
    assert_eq!((m.year, m.month, m.day, m.valid), (1994, 3, 23, true));
    assert_eq!(m.second_of_day, 12.0 * 3600.0 + 35.0 * 60.0 + 19.0);
}

#[test]
fn nmea_fields_past_the_ones_read_change_nothing() {
    // The decoder keeps the first 16 fields on the stack; a receiver appending fields (the
    // NMEA 4.1 RMC has 13) to a sentence must decode as the classic one does.
    let body = "GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W";
    let long = format!("{body}{}", ",X".repeat(40));
    let line = |b: &str| format!("${b}*{:02X}", nmea::checksum(b.as_bytes()));
    let (short, _) = nmea_one(&line(body));
    let (long, st) = nmea_one(&line(&long));
    assert_eq!(st.frames, 1, "{st:?}");
    assert_eq!(long, short);
}

#[test]
fn nmea_widely_copied_zda_has_wrong_checksum() {
    // protocol-facts.md: `*60` is wrong, the XOR is 0x68.
    let (s, st) = nmea_one("$GPZDA,201530.18,04,07,2002,01,00*60");
    assert!(s.is_empty());
    assert_eq!(st.bad_checksum, 1);
    let (s, st) = nmea_one("$GPZDA,201530.18,04,07,2002,01,00*68");
    assert_eq!(st.frames, 1);
    assert_eq!(
        (s[0].mark.year, s[0].mark.month, s[0].mark.day),
        (2002, 7, 4)
    );
    assert_eq!(s[0].local_offset_min, Some(60));
}

#[test]
fn nmea_capture_and_counts() {
    let text = concat!(
        "$GPZDA,160012.71,11,03,2004,-1,00*7D\r\n",
        "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n",
        "$GPZDA,201530.18,04,07,2002,01,00*60\r\n",
        "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A\r\n",
    );
    check_capture("nmea/testdata/time.nmea", text.as_bytes());
    let mut d = nmea::NmeaDecoder::new();
    assert_eq!(d.feed(text.as_bytes()).len(), 3);
    let s = d.stats();
    // The GGA line is the widely used example with checksum 0x47: a position.
    assert_eq!((s.frames, s.ignored, s.bad_checksum), (3, 0, 1));
}

#[test]
fn nmea_real_receiver_sentences_are_ignored_not_errors() {
    // Three epochs of a Furuno GT-88, verbatim from gpsd's regression log (provenance in
    // nmea/testdata/furuno-gt88.md): per second one $GNRMC and one $GPZDA among GNS, GGA,
    // GSA, GSV of three constellations and proprietary $PERD… sentences, all checksummed.
    let log = std::fs::read(testdata("nmea/testdata/furuno-gt88.nmea")).unwrap();
    let sentences = log
        .split(|&b| b == b'\n')
        .filter(|l| l.starts_with(b"$"))
        .count();
    let mut d = nmea::NmeaDecoder::new();
    let out = d.feed(&log);
    // The log's own epochs: 2022-07-31 (RMC 310722, ZDA 31,07,2022) at 12:02:13, 14 and 15.
    let ggas: Vec<_> = out.iter().filter_map(nmea::Sentence::gga).collect();
    // One $GNGGA per epoch: 59°57.0062′ N 11°00.6429′ E, DGPS, HDOP 1.3, 168.9 m + 39.5 m.
    assert_eq!(ggas.len(), 3);
    for g in &ggas {
        let p = g.position;
        assert!((p.lat_deg - (59.0 + 57.0062 / 60.0)).abs() < 1e-12);
        assert!((p.lon_deg - (11.0 + 0.6429 / 60.0)).abs() < 1e-12);
        assert_eq!((p.quality, p.hdop), (2, Some(1.3)));
        assert_eq!(
            (p.altitude_m, p.geoid_separation_m),
            (Some(168.9), Some(39.5))
        );
    }
    let out: Vec<_> = out.iter().filter_map(nmea::Sentence::time).collect();
    let got: Vec<_> = out
        .iter()
        .map(|s| (s.kind, s.talker, s.mark.second_of_day, s.mark.valid))
        .collect();
    let mut want = Vec::new();
    for sec in 13..=15 {
        let t = f64::from(12 * 3600 + 2 * 60 + sec);
        want.push((nmea::SentenceKind::Rmc, *b"GN", t, true));
        want.push((nmea::SentenceKind::Zda, *b"GP", t, true));
    }
    assert_eq!(got, want);
    assert!(out
        .iter()
        .all(|s| (s.mark.year, s.mark.month, s.mark.day) == (2022, 7, 31)));
    // ZDA's zone "+00,00".
    assert!(out
        .iter()
        .filter(|s| s.kind == nmea::SentenceKind::Zda)
        .all(|s| s.local_offset_min == Some(0)));
    let st = d.stats();
    assert_eq!(st.errors(), 0, "{st:?}");
    assert_eq!(
        st.ignored,
        (sentences - want.len() - ggas.len()) as u64,
        "{st:?}"
    );
    assert_eq!(st.frames + st.dropped(), sentences as u64);
}

#[test]
fn nmea_leap_second_is_kept() {
    // 2016-12-31 23:59:60 UTC was a leap second (IERS Bulletin C 52).
    let body = "GPZDA,235960.50,31,12,2016,00,00";
    let sum = body.bytes().fold(0u8, |a, b| a ^ b);
    let (s, st) = nmea_one(&format!("${body}*{sum:02X}"));
    assert_eq!(st.frames, 1);
    assert_eq!(s[0].mark.second_of_day, 86400.5);
}

// ------------------------------------------------------------------------------------ Nivel

#[test]
fn nivel_response_line() {
    // applied-geodesy/nivel Nivel.java (protocol-facts.md); the two trailing bytes are
    // undocumented there, here 0x0D 0x0A.
    let mut capture = vec![0x16, 0x02];
    capture.extend(b"C5N7 X:-12.43 Y:587.54 T: 23.3");
    capture.extend([0x03, 0x0D, 0x0A]);
    check_capture("nivel/testdata/response.bin", &capture);
    let mut d = nivel::NivelDecoder::new(nivel::NivelConfig::default());
    let r = d.feed(&capture);
    assert_eq!(r.len(), 1, "{:?}", d.stats());
    assert_eq!(
        d.stats().skipped_bytes,
        0,
        "trailing bytes are tolerated silently"
    );
    assert_eq!((r[0].channel, r[0].node), (5, 7));
    assert_eq!(
        (r[0].x, r[0].y, r[0].temperature_c),
        (-12.43, 587.54, Some(23.3))
    );
    // Default unit mrad: −12.43 mrad = −12.43e-3 rad · 180/π deg.
    let deg = r[0].angles_deg();
    assert!((deg[0] - (-12.43e-3 * 180.0 / std::f64::consts::PI)).abs() < 1e-15);
    let mut d = nivel::NivelDecoder::new(nivel::NivelConfig {
        unit: nivel::NivelUnit::Arcsec,
    });
    let r = d.feed(&capture);
    assert_eq!(r[0].angles_deg()[1], 587.54 / 3600.0);
}

// ----------------------------------------------------------------------------------- native

/// docs/protocols/serial.md, "Native frame, worked example", byte by byte.
fn native_hand_payload() -> Vec<u8> {
    let mut p = vec![0u8; 60];
    p[0] = 1; // TAI
    p[1] = 0b101; // valid, sigma present, no leap
    p[2..4].copy_from_slice(&23u16.to_le_bytes());
    p[4..8].copy_from_slice(&7u32.to_le_bytes());
    // 2024-06-15T13:46:07.250000 TAI = 13:45:30.25 UTC + 37 s (TAI−UTC since 2017).
    p[8..16].copy_from_slice(&1_718_459_167_250_000i64.to_le_bytes());
    for (i, v) in [0.5f64, 0.5, -0.5, 0.5].iter().enumerate() {
        p[16 + 8 * i..24 + 8 * i].copy_from_slice(&v.to_le_bytes());
    }
    for (i, v) in [2.0f32, 2.5, 15.0].iter().enumerate() {
        p[48 + 4 * i..52 + 4 * i].copy_from_slice(&v.to_le_bytes());
    }
    p
}

#[test]
fn crc_check_values() {
    // The catalogue check values (CRC of ASCII "123456789"), Greg Cook's CRC RevEng catalogue.
    assert_eq!(native::CRC32C.checksum(b"123456789"), 0xE306_9283);
    assert_eq!(native::CRC16.checksum(b"123456789"), 0x29B1);
}

fn check_native(s: &native::Solution) {
    assert_eq!(s.time.scale, TimeScale::Tai);
    assert_eq!(s.time.micros, 1_718_459_167_250_000);
    assert!(!s.time.leap);
    assert_eq!(s.q, [0.5, 0.5, -0.5, 0.5]);
    assert_eq!(s.sigma_arcsec, Some([2.0, 2.5, 15.0]));
    assert_eq!((s.stars, s.counter, s.valid), (23, 7, true));
}

#[test]
fn native_serial_hand_built() {
    let p = native_hand_payload();
    let mut f = vec![0xF5, 0x7A, 1, 60];
    f.extend(&p);
    let crc = native::CRC32C.checksum(&f[2..]);
    f.extend(crc.to_le_bytes());
    check_capture("native/testdata/solution.bin", &f);
    let mut d = native::NativeDecoder::new();
    let s = d.feed(&f);
    assert_eq!(s.len(), 1, "{:?}", d.stats());
    check_native(&s[0]);
    let mut enc = Vec::new();
    native::encode_serial(&s[0], &mut enc).expect("encodable");
    assert_eq!(enc, f);
}

#[test]
fn native_can_hand_built() {
    let p = native_hand_payload();
    let mut set = vec![1u8];
    set.extend(&p);
    let crc = native::CRC16.checksum(&set);
    set.extend(crc.to_le_bytes());
    assert_eq!(set.len(), 63);
    let base = embedded_can::Id::Standard(embedded_can::StandardId::new(0x6A0).expect("id"));
    let fd_id = embedded_can::Id::Standard(embedded_can::StandardId::new(0x6A1).expect("id"));
    let mut d = native::NativeCanDecoder::new(native::NativeCanConfig::default()).expect("cfg");
    // Set counter 3, frames sent in reverse order.
    let mut got = None;
    for i in (0..9u8).rev() {
        let mut data = vec![3 << 4 | i];
        data.extend(&set[usize::from(i) * 7..usize::from(i) * 7 + 7]);
        got = d.handle(base, &data).or(got);
    }
    check_native(&got.expect("set reassembled"));
    // FD: version, three reserved zero bytes, payload.
    let mut fd = vec![1, 0, 0, 0];
    fd.extend(&p);
    check_native(&d.handle(fd_id, &fd).expect("fd"));
    // An incomplete set (frames 0–4) abandoned by counter 4.
    for i in 0..5u8 {
        let mut data = vec![3 << 4 | i];
        data.extend(&set[usize::from(i) * 7..usize::from(i) * 7 + 7]);
        assert!(d.handle(base, &data).is_none());
    }
    assert!(d.handle(base, &[4 << 4, 0, 0, 0, 0, 0, 0, 0]).is_none());
    let s = d.stats();
    assert_eq!((s.frames, s.bad_length), (2, 1));
}

// ------------------------------------------------------------------------------------ JSONL

#[test]
fn jsonl_line() {
    let text = concat!(
        r#"{"time_us":1718459167250000,"scale":"TAI","q":[0.5,0.5,-0.5,0.5],"#,
        r#""sigma_arcsec":[2.0,2.5,15.0],"stars":23,"valid":true,"counter":7}"#,
        "\n",
        "{\"class\":\"SKY\"}\n",
        "not json\n",
        "\n",
        r#"{"time_us":1,"q":[1,0,0],"valid":true}"#,
        "\n",
    );
    check_capture("jsonl/testdata/solutions.jsonl", text.as_bytes());
    let mut d = jsonl::JsonlDecoder::new();
    let s = d.feed(text.as_bytes());
    assert_eq!(s.len(), 1);
    check_native(&s[0]);
    let st = d.stats();
    assert_eq!((st.frames, st.ignored, st.invalid), (1, 1, 2));
}

// ---------------------------------------------------------------------------------- stamped

#[test]
fn stamped_jewell_frame_takes_the_time_of_its_last_byte() {
    let text = concat!(
        "# starfix-stamped v1 protocol=jewell\n",
        "(1718459130.250000) 680D0184101234000500025000\n",
        "(1718459130.251042) 3f\n",
    );
    check_capture("stamped/testdata/jewell.stamped", text.as_bytes());
    let mut d = stamped::Restamp::new(jewell::JewellDecoder::new());
    let r = d.feed(text.as_bytes());
    assert_eq!(r.len(), 1, "{:?}", d.stats());
    assert_eq!(r[0].time.micros, 1_718_459_130_251_042);
    assert_eq!(r[0].frame.x_mdeg, -1234);
    let Some(Observation::Tilt(t)) = r[0].observation() else {
        panic!("tilt")
    };
    assert_eq!(t.time.map(|t| t.micros), Some(1_718_459_130_251_042));
    // 9-digit fractions (candump -N style) are accepted and truncated to µs.
    let mut c = stamped::StampedDecoder::new();
    let chunks = c.feed(b"(0000000001.123456789) 00\n(1.5) 00\n");
    assert_eq!(chunks[0].time_us, 1_123_456);
    assert_eq!(c.stats().invalid, 1);
}
