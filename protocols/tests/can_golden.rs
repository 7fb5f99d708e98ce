//! Golden tests: candump logs of the public worked frames (`src/*/testdata/*.log`, each citing
//! its source) decoded and printed, compared with the expected `.txt` written by hand from
//! the same source.

use embedded_can::{Id, StandardId};
use protocols::candump::{self, CanFrame, CandumpDecoder, Record};
use protocols::canopen_time::CanopenTimeDecoder;
use protocols::cia410::{Cia410Config, Cia410Decoder};
use protocols::j1939::{J1939Id, SlopeConfig, Ssi2Decoder, SsiDecoder, TimeDateDecoder};
use protocols::{CanDecoder, DecodeStats, Decoder, Observation};

fn stats_line(s: &DecodeStats) -> String {
    let mut line = String::from("stats");
    for (name, n) in s.counts() {
        if n != 0 {
            line += &format!(" {name}={n}");
        }
    }
    line
}

fn records(log: &str) -> (Vec<Record>, DecodeStats) {
    let mut d = CandumpDecoder::new();
    let mut recs = d.feed(log.as_bytes());
    recs.extend(d.finish());
    (recs, d.stats().clone())
}

fn observation_line(o: &Observation) -> String {
    match o {
        Observation::Tilt(t) => format!(
            "TILT {:.6} {:.6} {}",
            t.angles_deg[0],
            t.angles_deg[1],
            if t.degraded { "degraded" } else { "ok" }
        ),
        Observation::Time(t) => format!(
            "TIME {:04}-{:02}-{:02} {:.6} {}",
            t.year,
            t.month,
            t.day,
            t.second_of_day,
            if t.valid { "valid" } else { "invalid" }
        ),
        Observation::Attitude(a) => format!("ATTITUDE {:?}", a.q),
        Observation::Position(p) => format!("POSITION {:.9} {:.9}", p.lat_deg, p.lon_deg),
        Observation::Air(a) => format!("AIR {}", a.iter().count()),
    }
}

/// Runs every data frame of `log` through `handle` and compares the printed observations and
/// the decoder's counters with `expected`.
fn check<D: CanDecoder>(
    log: &str,
    expected: &str,
    mut dec: D,
    obs: impl Fn(&D::Frame) -> Observation,
) {
    let (recs, _) = records(log);
    let mut out = String::new();
    for r in &recs {
        if let Some((id, data)) = r.frame.data() {
            if let Some(f) = dec.handle(id, data) {
                out += &observation_line(&obs(&f));
                out.push('\n');
            }
        }
    }
    out += &stats_line(dec.stats());
    out.push('\n');
    assert_eq!(out, expected);
}

macro_rules! testdata {
    ($dir:literal, $name:literal) => {
        (
            include_str!(concat!("../src/", $dir, "/testdata/", $name, ".log")),
            include_str!(concat!("../src/", $dir, "/testdata/", $name, ".txt")),
        )
    };
}

#[test]
fn cia410_worked_frame_16_bit() {
    let (log, txt) = testdata!("cia410", "worked");
    let cfg = Cia410Config::new(0x10, 0.01).unwrap();
    check(log, txt, Cia410Decoder::new(cfg), |f| f.to_observation());
}

#[test]
fn cia410_worked_frame_32_bit() {
    let (log, txt) = testdata!("cia410", "worked32");
    let cfg = Cia410Config::new(0x10, 0.001).unwrap();
    check(log, txt, Cia410Decoder::new(cfg), |f| f.to_observation());
}

#[test]
fn j1939_ssi2_worked_frame() {
    let (log, txt) = testdata!("j1939", "ssi2");
    let cfg = SlopeConfig {
        source_address: Some(0xE2),
    };
    check(log, txt, Ssi2Decoder::new(cfg), |f| f.to_observation());
}

#[test]
fn j1939_ssi_worked_frame() {
    let (log, txt) = testdata!("j1939", "ssi");
    check(log, txt, SsiDecoder::default(), |f| f.to_observation());
}

#[test]
fn j1939_time_date_worked_frame() {
    let (log, txt) = testdata!("j1939", "time_date");
    check(log, txt, TimeDateDecoder::default(), |f| f.to_observation());
}

#[test]
fn canopen_time_worked_frame() {
    let (log, txt) = testdata!("canopen_time", "worked");
    check(log, txt, CanopenTimeDecoder::default(), |f| {
        f.to_observation()
    });
}

#[test]
fn canopen_time_at_configured_cob_id() {
    // Object 0x1012 may move TIME: a decoder at 0x101 ignores 0x100.
    let mut d = CanopenTimeDecoder::new(StandardId::new(0x101).unwrap());
    let data = [0x00, 0x2E, 0x93, 0x02, 0x12, 0x39];
    assert!(d
        .handle(Id::Standard(StandardId::new(0x100).unwrap()), &data)
        .is_none());
    assert!(d
        .handle(Id::Standard(StandardId::new(0x101).unwrap()), &data)
        .is_some());
    assert_eq!(d.stats().ignored, 1);
}

#[test]
fn j1939_id_dbc_example() {
    // protocol-facts.md: DBC id 0x8CF029E2 is CAN id 0x0CF029E2 = priority 3, PGN 0xF029, SA 0xE2.
    let j = J1939Id::from_raw(0x8CF0_29E2);
    assert_eq!(
        (j.priority, j.pgn, j.source, j.destination),
        (3, 0xF029, 0xE2, None)
    );
    assert_eq!(j.raw(), 0x0CF0_29E2);
    // PDU1: the request PGN 0xEA00 to destination 0x00 from 0xF9 (PF 0xEA < 240).
    let r = J1939Id::from_raw(0x18EA_00F9);
    assert_eq!(
        (r.priority, r.pgn, r.destination, r.source),
        (6, 59904, Some(0x00), 0xF9)
    );
}

fn frame_line(r: &Record) -> String {
    let id = |id: &Id| match id {
        Id::Standard(s) => format!("std {:03X}", s.as_raw()),
        Id::Extended(e) => format!("ext {:08X}", e.as_raw()),
    };
    let hex = |d: &[u8]| d.iter().map(|b| format!("{b:02X}")).collect::<String>();
    let frame = match &r.frame {
        CanFrame::Data { id: i, data } => format!("DATA {} {}", id(i), hex(data.as_slice())),
        CanFrame::Remote { id: i, len } => format!("REMOTE {} len={len}", id(i)),
        CanFrame::Fd { id: i, flags, data } => {
            format!("FD {} flags={flags} {}", id(i), hex(data.as_slice()))
        }
        CanFrame::Error(e) => {
            let mut s = format!("ERROR class={:08X} {}", e.class, hex(e.data.as_slice()));
            for n in e.class_names() {
                s += " ";
                s += n;
            }
            s
        }
    };
    format!(
        "{}.{:09} {} {}",
        r.time.secs,
        r.time.nanos,
        r.iface.as_str(),
        frame
    )
}

#[test]
fn candump_line_forms() {
    let (log, txt) = testdata!("candump", "lines");
    let (recs, stats) = records(log);
    let mut out = String::new();
    for r in &recs {
        out += &frame_line(r);
        out.push('\n');
    }
    out += &stats_line(&stats);
    out.push('\n');
    assert_eq!(out, txt);
}

#[test]
fn candump_writer_matches_candump_l() {
    // candump -l prints `(%010llu.%06llu) %s %s`: seconds padded to 10 digits (candump.c).
    let r = candump::parse_line("(12.000005) can0 123#0a0B").unwrap();
    let mut out = Vec::new();
    candump::write_record(&mut out, &r);
    assert_eq!(out, b"(0000000012.000005) can0 123#0A0B\n");
    let r = candump::parse_line("(1.000000001) vcan0 1ABCDEF0#R3").unwrap();
    let mut out = Vec::new();
    candump::write_record(&mut out, &r);
    assert_eq!(out, b"(0000000001.000000001) vcan0 1ABCDEF0#R3\n");
}

#[test]
fn candump_time_to_device_time_is_posix_utc() {
    let r = candump::parse_line("(1436509052.249713) vcan0 044#").unwrap();
    let t = r.time.device_time();
    assert_eq!(t.micros, 1_436_509_052_249_713);
    assert_eq!(t.scale, protocols::TimeScale::Utc);
}
