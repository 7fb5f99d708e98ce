//! What each serial decoder counts when it drops input, one case per counter.

use protocols::{jewell, jsonl, nivel, nmea, sagitta, stamped, DecodeStats, Decoder};

fn nmea_line(body: &str) -> String {
    let sum = body.bytes().fold(0u8, |a, b| a ^ b);
    format!("${body}*{sum:02X}\r\n")
}

fn nmea_stats(text: &str) -> DecodeStats {
    let mut d = nmea::NmeaDecoder::new();
    assert!(d.feed(text.as_bytes()).is_empty(), "{text}");
    d.stats().clone()
}

#[test]
fn nmea_counters() {
    // A receiver without a fix sends empty time fields.
    assert_eq!(nmea_stats(&nmea_line("GPZDA,,,,,,")).not_available, 1);
    assert_eq!(
        nmea_stats(&nmea_line("GPRMC,,V,,,,,,,,,,N")).not_available,
        1
    );
    // 31 April does not exist; hour 24 neither.
    assert_eq!(
        nmea_stats(&nmea_line("GPZDA,120000,31,04,2024,00,00")).invalid,
        1
    );
    assert_eq!(
        nmea_stats(&nmea_line("GPZDA,240000,01,04,2024,00,00")).invalid,
        1
    );
    // A leap second only at 23:59.
    assert_eq!(
        nmea_stats(&nmea_line("GPZDA,120060,01,04,2024,00,00")).invalid,
        1
    );
    // Proprietary and other sentences.
    assert_eq!(
        nmea_stats(&nmea_line("PUBX,04,120000.00,010424")).ignored,
        1
    );
    // Missing checksum.
    assert_eq!(
        nmea_stats("$GPZDA,120000,01,04,2024,00,00\r\n").bad_checksum,
        1
    );
    // Over-long line.
    let long = format!("$GPZDA,{}\r\n", "0".repeat(nmea::MAX_LINE));
    assert_eq!(nmea_stats(&long).overflow, 1);
    // A sentence cut by the next `$` is counted, the next one decodes.
    let mut d = nmea::NmeaDecoder::new();
    let text = format!("$GPZDA,1200{}", nmea_line("GPZDA,120000,01,04,2024,00,00"));
    assert_eq!(d.feed(text.as_bytes()).len(), 1);
    assert_eq!(d.stats().bad_length, 1);
}

fn nivel_stats(bytes: &[u8]) -> DecodeStats {
    let mut d = nivel::NivelDecoder::new(nivel::NivelConfig::default());
    assert!(d.feed(bytes).is_empty());
    d.stats().clone()
}

#[test]
fn nivel_counters() {
    assert_eq!(nivel_stats(b"\x16\x02C1N1 E:12\x03\r\n").ignored, 1);
    assert_eq!(nivel_stats(b"\x16\x02C1N1 X:1.2.3 Y:1\x03\r\n").invalid, 1);
    assert_eq!(nivel_stats(b"\x16\x02C1N1 X:inf Y:1\x03\r\n").invalid, 1);
    let mut long = b"\x16\x02".to_vec();
    long.extend([b'x'; nivel::MAX_TEXT + 1]);
    assert_eq!(nivel_stats(&long).overflow, 1);
    let s = nivel_stats(b"noise");
    assert_eq!((s.resyncs, s.skipped_bytes), (1, 5));
}

#[test]
fn nivel_unit_conversions() {
    use nivel::NivelUnit::*;
    // 1 mrad = 0.18/π °; 1000 µrad = 1 mrad; 1 mm/m = atan(0.001); 3600″ = 1°.
    assert_eq!(Mrad.to_deg(1.0), 1e-3f64.to_degrees());
    assert!((Urad.to_deg(1000.0) - Mrad.to_deg(1.0)).abs() < 1e-18);
    assert_eq!(MmPerM.to_deg(1.0), 1e-3f64.atan().to_degrees());
    assert_eq!(Arcsec.to_deg(3600.0), 1.0);
    for u in [Mrad, Urad, MmPerM, Deg, Arcsec] {
        let d = 0.0123;
        assert!((u.to_deg(u.from_deg(d)) - d).abs() < 1e-15, "{u:?}");
    }
    assert_eq!(nivel::NivelUnit::parse("mm/m"), Some(MmPerM));
    assert_eq!(nivel::NivelUnit::parse("furlong"), None);
}

#[test]
fn jewell_counters() {
    // An acknowledgement-style frame (another command) with a good sum: ignored (not for us).
    let mut ack = vec![0x68, 0x04, 0x01, 0x8C];
    ack.push(ack[1..].iter().fold(0u8, |s, &b| s.wrapping_add(b)));
    let mut d = jewell::JewellDecoder::new();
    assert!(d.feed(&ack).is_empty());
    assert_eq!(d.stats().ignored, 1);
    // A BCD digit 0xA: invalid.
    let mut f = vec![0x68, 0x0D, 0x01, 0x84, 0x0A, 0, 0, 0, 0, 0, 0, 0, 0];
    f.push(f[1..].iter().fold(0u8, |s, &b| s.wrapping_add(b)));
    let mut d = jewell::JewellDecoder::new();
    assert!(d.feed(&f).is_empty());
    assert_eq!(d.stats().invalid, 1);
    // LEN 0xFF: a false start byte, bad length.
    let mut d = jewell::JewellDecoder::new();
    assert!(d.feed(&[0x68, 0xFF, 0x00]).is_empty());
    assert_eq!(d.stats().bad_length, 1);
}

#[test]
fn sagitta_overflow_and_escape() {
    let mut d = sagitta::SagittaDecoder::new();
    let mut wire = vec![0xC0];
    wire.extend(vec![0x21; sagitta::MAX_FRAME + 1]);
    wire.extend([0xC0, 0x21, 0xDB, 0x01, 0xC0]);
    assert!(d.feed(&wire).is_empty());
    assert_eq!((d.stats().overflow, d.stats().invalid), (1, 1));
}

#[test]
fn jsonl_counters() {
    let mut d = jsonl::JsonlDecoder::new();
    let mut text = Vec::new();
    text.extend(vec![b' '; jsonl::MAX_LINE + 1]);
    text.extend(b"\n{\"time_us\":1,\"q\":[1,0,0,0],\"valid\":true,\"scale\":\"TT\"}\n");
    text.extend(
        b"{\"time_us\":1,\"q\":[1,0,0,0],\"valid\":true,\"leap\":true,\"scale\":\"GPS\"}\n",
    );
    text.extend(b"{\"time_us\":1,\"q\":[1,0,0,0],\"valid\":true,\"stars\":70000}\n");
    text.extend(b"{\"time_us\":1,\"q\":[1,0,0,0],\"valid\":true}\r\n");
    let out = d.feed(&text);
    assert_eq!(out.len(), 1);
    let s = d.stats();
    // Unknown scale, leap outside UTC, stars beyond u16: invalid.
    assert_eq!((s.overflow, s.invalid, s.frames), (1, 3, 1));
}

#[test]
fn stamped_counters() {
    let mut d = stamped::StampedDecoder::new();
    let text = b"# header\n(12.34) 00\n(12.345678) 0\n(12.345678) zz\n12.345678 00\n\n";
    assert!(d.feed(text).is_empty());
    assert_eq!(d.stats().invalid, 4);
    let mut out = Vec::new();
    assert!(stamped::encode(-1, b"x", &mut out).is_err());
}

#[test]
fn stamped_sniffing() {
    assert!(stamped::looks_stamped(
        b"# starfix-stamped v1 protocol=nivel\n(1.000000) 00\n"
    ));
    assert!(stamped::looks_stamped(b"(1718459130.250000) 680D\n"));
    // The Jewell worked frame as a raw capture, and a Nivel response.
    assert!(!stamped::looks_stamped(&[
        0x68, 0x0D, 0x01, 0x84, 0x10, 0x12
    ]));
    assert!(!stamped::looks_stamped(
        b"\x16\x02C5N7 X:-12.43 Y:587.54 T: 23.3\x03"
    ));
}
