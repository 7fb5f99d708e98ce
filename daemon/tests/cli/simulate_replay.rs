//! `starfix replay` end to end: a serial recording played into a pty arrives byte for byte;
//! a CAN replay without a usable interface fails with a clear error (the real SocketCAN
//! path runs in tests/vcan/run.sh's VM).

use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use std::process::{Command, Stdio};

use crate::support::{tempdir, BIN};

fn simulate(dir: &std::path::Path, sensor: &str) {
    let scen = dir.join("s.toml");
    std::fs::write(
        &scen,
        format!(
            r#"
start = "2025-06-21T20:00:00Z"
duration_s = 3.0
[site]
latitude_deg = 35.0
longitude_deg = 50.0
{sensor}
"#
        ),
    )
    .unwrap();
    crate::support::simulate(Path::new(BIN), &scen, &dir.join("out"));
}

#[test]
fn stamped_serial_recording_replays_into_a_pty_byte_for_byte() {
    let dir = tempdir("replay-pty");
    simulate(
        &dir,
        "[[sensor]]\nname = \"jw\"\nrole = \"inclinometer\"\nprotocol = \"jewell\"\nrate_hz = 10.0\n",
    );
    let rec = dir.join("out/jw.stamped");
    // The bytes the recording holds: its stamped chunks, concatenated.
    let mut want = Vec::new();
    for line in std::fs::read_to_string(&rec).unwrap().lines() {
        if let Some((_, hex)) = line.strip_prefix('(').and_then(|l| l.split_once(") ")) {
            for i in (0..hex.len()).step_by(2) {
                want.push(u8::from_str_radix(&hex[i..i + 2], 16).unwrap());
            }
        }
    }
    // 3 s at 10 Hz, 14-byte Jewell frames.
    assert_eq!(want.len(), 30 * 14);
    let mut child = Command::new(BIN)
        .args(["replay", "--pty", "--wait-s", "0.5"])
        .arg(&rec)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut path = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut path)
        .unwrap();
    let mut pty = std::fs::File::open(path.trim()).expect("open the pty");
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    let t = std::time::Instant::now();
    // Paced by the stamps: about 3 s. The read ends with EIO once the master closes.
    while got.len() < want.len() && t.elapsed().as_secs() < 20 {
        match pty.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => got.extend_from_slice(&buf[..n]),
        }
    }
    let status = child.wait().unwrap();
    assert!(status.success());
    assert_eq!(got, want);
    // Paced, not dumped: 30 frames over 2.9 s of stamps.
    assert!(t.elapsed().as_secs_f64() > 2.0, "{:?}", t.elapsed());
}

#[test]
fn can_replay_without_an_interface_fails_clearly() {
    let dir = tempdir("replay-can");
    simulate(
        &dir,
        "[[sensor]]\nname = \"tilt\"\nrole = \"inclinometer\"\nprotocol = \"cia410\"\nrate_hz = 5.0\n",
    );
    let out = Command::new(BIN)
        .args(["replay", "--fast", "--map", "can0=sfxnone0"])
        .arg(dir.join("out/tilt.log"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("cannot open CAN interface sfxnone0"), "{err}");
    if !std::path::Path::new("/proc/net/can").exists() {
        assert!(err.contains("no SocketCAN (AF_CAN)"), "{err}");
    }
    // A malformed mapping is a configuration error (exit 78).
    let out = Command::new(BIN)
        .args(["replay", "--map", "can0"])
        .arg(dir.join("out/tilt.log"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(78));
}
