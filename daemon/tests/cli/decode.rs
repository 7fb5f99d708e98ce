//! `starfix decode` end to end: the real binary on recordings written here.

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn temp(name: &str, contents: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("starfix-decode-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, contents).unwrap();
    p
}

struct Run {
    code: i32,
    lines: Vec<Value>,
    stderr: String,
}

fn decode(protocol: &str, file: &PathBuf, opts: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_starfix"))
        .args(["decode", "--protocol", protocol])
        .arg(file)
        .args(opts)
        .output()
        .unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    Run {
        code: out.status.code().unwrap_or(-1),
        lines: stdout
            .lines()
            .map(|l| serde_json::from_str(l).expect("every line is JSON"))
            .collect(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn summary(r: &Run) -> &Value {
    let s = r.lines.last().unwrap();
    assert_eq!(s["class"], "SUMMARY");
    s
}

fn close(v: &Value, want: f64) {
    let got = v.as_f64().unwrap();
    assert!((got - want).abs() < 1e-9, "{got} != {want}");
}

/// 1 700 000 000 s after the POSIX epoch is 2023-11-14T22:13:20Z (19 675 days + 80 000 s).
const T0: &str = "2023-11-14T22:13:20.000000Z";

#[test]
fn cia410_log() {
    // protocol-facts.md worked frame: node 0x10, 0.01° → 0x190 [D2 04 0C FE] = +12.34°, −5.00°.
    let log = temp(
        "cia410.log",
        b"# header\n(1700000000.000000) can0 190#D2040CFE\n(1700000000.100000) can0 191#00000000\n",
    );
    let r = decode(
        "cia410",
        &log,
        &["--node-id", "0x10", "--resolution-deg", "0.01"],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(r.lines.len(), 2);
    let t = &r.lines[0];
    assert_eq!(t["class"], "TILT");
    assert_eq!(t["time"], T0);
    close(&t["angles_deg"][0], 12.34);
    close(&t["angles_deg"][1], -5.0);
    assert_eq!(t["degraded"], false);
    let s = summary(&r);
    assert_eq!(s["frames"], 1);
    // 0x191 is another node's TPDO: valid, not for us, so not an error.
    assert_eq!(s["ignored"], 1);
    assert_eq!(s["errors"], 0);
    // The deprecated name, kept a release.
    assert_eq!(s["unknown"], 1);
    assert_eq!(s["can_records"], 2);
    assert_eq!(s["log"]["skipped_bytes"], 1);
}

#[test]
fn ssi2_log_with_error_frames() {
    // protocol-facts.md worked frame: 0x0CF029E2 [00 C0 7D 00 A0 7C 11 00] = +1.5°, −0.75°.
    // Then an error frame with bus-off (0x40) and controller (0x04) class bits.
    let log = temp(
        "ssi2.log",
        b"(1700000000.000000) can0 0CF029E2#00C07D00A07C1100\n\
          (1700000000.500000) can0 20000044#0004000000000000\n\
          (1700000001.000000) can0 0CF029E2#FFFFFF00A07C1100\n",
    );
    let r = decode(
        "j1939-ssi2",
        &log,
        &["--source-address", "0xE2", "--swap-axes"],
    );
    assert_eq!(r.code, 0, "{}", r.stderr);
    let t = &r.lines[0];
    assert_eq!(t["class"], "TILT");
    // --swap-axes: roll first.
    close(&t["angles_deg"][0], -0.75);
    close(&t["angles_deg"][1], 1.5);
    let s = summary(&r);
    assert_eq!(s["frames"], 1);
    assert_eq!(s["not_available"], 1);
    assert_eq!(s["can_error_frames"], 1);
    assert_eq!(s["can_error_classes"]["bus-off"], 1);
    assert_eq!(s["can_error_classes"]["controller"], 1);
}

#[test]
fn time_logs() {
    // protocol-facts.md: J1939 0x18FEE600 [78 2D 0D 06 3C 27 7D 7D] = 2024-06-15 13:45:30;
    // CANopen 0x100 [00 2E 93 02 12 39] = 2024-01-01 12:00:00.000 (canopen-rs src/time.rs).
    let log = temp(
        "time.log",
        b"(1700000000.000000) can0 18FEE600#782D0D063C277D7D\n\
          (1700000000.000000) can0 100#002E93021239\n",
    );
    let r = decode("j1939-time", &log, &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(r.lines[0]["class"], "TIME");
    assert_eq!(r.lines[0]["time"], "2024-06-15T13:45:30.000000Z");
    assert_eq!(r.lines[0]["rx_time"], T0);
    assert_eq!(summary(&r)["ignored"], 1);
    let r = decode("canopen-time", &log, &["--cob-id", "0x100"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert_eq!(r.lines[0]["time"], "2024-01-01T12:00:00.000000Z");
    assert_eq!(r.lines[0]["valid"], true);
}

#[test]
fn real_receiver_nmea_counts_other_sentences_as_ignored() {
    // Three epochs of a Furuno GT-88 from gpsd's regression logs
    // (protocols/src/nmea/testdata/furuno-gt88.md): one $GNRMC, one $GPZDA and one $GNGGA
    // (a POSITION) per second among 17 or so other well-formed sentences
    // ($GNGNS, $GLGSV, $PERD…).
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../protocols/src/nmea/testdata/furuno-gt88.nmea");
    let sentences = std::fs::read_to_string(&file)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with('$'))
        .count() as u64;
    let r = decode("nmea", &file, &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let frames = &r.lines[..r.lines.len() - 1];
    let positions = frames.iter().filter(|l| l["class"] == "POSITION").count() as u64;
    assert_eq!(positions, 3);
    let times: Vec<&str> = frames
        .iter()
        .filter(|l| l["class"] != "POSITION")
        .map(|l| {
            assert_eq!(l["class"], "TIME");
            assert_eq!(l["valid"], true);
            l["time"].as_str().unwrap()
        })
        .collect();
    // The log's own times (RMC then ZDA each second, 2022-07-31 12:02:13 to :15).
    let want: Vec<String> = (13..=15)
        .flat_map(|s| std::iter::repeat_n(format!("2022-07-31T12:02:{s}.000000Z"), 2))
        .collect();
    assert_eq!(times, want);
    let s = summary(&r);
    assert_eq!(s["frames"], want.len() as u64 + positions);
    assert_eq!(s["errors"], 0, "{s}");
    assert_eq!(
        s["ignored"],
        sentences - want.len() as u64 - positions,
        "{s}"
    );
}

#[test]
fn gga_is_a_position() {
    // The log's first $GNGGA: 120213.000,5957.0062,N,01100.6429,E,2,00,1.3,168.9,M,39.5,M.
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../protocols/src/nmea/testdata/furuno-gt88.nmea");
    let r = decode("nmea", &file, &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let p = r
        .lines
        .iter()
        .find(|l| l["class"] == "POSITION")
        .expect("a POSITION");
    close(&p["lat"], 59.0 + 57.0062 / 60.0);
    close(&p["lon"], 11.0 + 0.6429 / 60.0);
    assert_eq!(p["quality"], 2);
    assert_eq!(p["fix"], "differential");
    assert_eq!(p["satellites"], 0);
    close(&p["hdop"], 1.3);
    close(&p["altitude_m"], 168.9);
    close(&p["geoid_separation_m"], 39.5);
    assert_eq!(p["time_of_day"], "12:02:13.000");
    // As a reference: HDOP × UERE (1 m differential) / √2.
    close(&p["reference_sigma_m"], 1.3 / std::f64::consts::SQRT_2);
    // It validates against its schema, whose required fields it has.
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/schema");
    let schema: Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("position.schema.json")).unwrap())
            .unwrap();
    let v = jsonschema::validator_for(&schema).unwrap();
    assert!(v.is_valid(p), "{p}");
    let mut bad = p.clone();
    bad["lat"] = serde_json::json!(91.0);
    assert!(!v.is_valid(&bad));
    bad = p.clone();
    bad.as_object_mut().unwrap().remove("quality");
    assert!(!v.is_valid(&bad));
}

#[test]
fn sagitta_capture() {
    use protocols::sagitta::{encode, Solution};
    // A raw capture: two solutions with garbage between them. 1 718 459 130.25 s is
    // 2024-06-15T13:45:30.25Z (19 889 days + 49 530.25 s).
    let mut wire = b"\x00\x13garbage".to_vec();
    let f = Solution {
        time_us: 1_718_459_130_250_000,
        quaternion: [0.5, 0.5, -0.5, 0.5],
        stars_matched: 17,
        ..Solution::default()
    };
    encode(&f, &mut wire);
    wire.extend_from_slice(b"\xC0\x01\x02");
    encode(&Solution { valid: 0, ..f }, &mut wire);
    let cap = temp("sagitta.bin", &wire);
    let r = decode("sagitta", &cap, &[]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let a = &r.lines[0];
    assert_eq!(a["class"], "ATTITUDE");
    assert_eq!(a["time"], "2024-06-15T13:45:30.250000Z");
    assert_eq!(a["q"], serde_json::json!([0.5, 0.5, -0.5, 0.5]));
    assert_eq!(a["valid"], true);
    assert_eq!(r.lines[1]["valid"], false);
    assert_eq!(summary(&r)["frames"], 2);
}

#[test]
fn bad_options_exit_78_naming_the_key() {
    let log = temp("empty.log", b"");
    let r = decode("cia410", &log, &["--node-id", "300"]);
    assert_eq!(r.code, 78);
    assert!(r.stderr.contains("--node-id"), "{}", r.stderr);
    let r = decode("cia410", &log, &["--node-id", "1", "--nod", "2"]);
    assert_eq!(r.code, 78);
    assert!(r.stderr.contains("--nod:"), "{}", r.stderr);
    let r = decode("cia410", &log, &[]);
    assert_eq!(r.code, 78);
    assert!(r.stderr.contains("--node-id"), "{}", r.stderr);
    let r = decode("cia999", &log, &[]);
    assert_eq!(r.code, 78);
    assert!(r.stderr.contains("--protocol"), "{}", r.stderr);
    // A missing file is not a configuration error.
    let r = decode("sagitta", &PathBuf::from("/nonexistent/x.bin"), &[]);
    assert_eq!(r.code, 1);
}
