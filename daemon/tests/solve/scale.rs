//! `starfix solve` at campaign scale, end to end through the real binary: windows solved on
//! a second thread give byte for byte the serial output; a recording cut into three files
//! per source (the middle one gzipped; a list, and a glob) solves to the same fixes as the
//! whole files; a missing file or a glob that matches nothing is exit 78 naming it and the
//! key.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Output};

use crate::support::*;
use fusion::sky::Refraction;

fn solve_raw(config: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_starfix"))
        .arg("solve")
        .args(args)
        .arg("--config")
        .arg(config)
        .output()
        .expect("run starfix")
}

/// A rig of 5 Hz frames in 300-frame windows: `frames / 300` fixes (and a partial one).
fn rig_dir(name: &str, frames: usize) -> (std::path::PathBuf, std::path::PathBuf) {
    let mut rig = Rig::zenith();
    rig.frames = frames;
    rig.sigma_cross_arcsec = 15.0;
    rig.sigma_roll_arcsec = 100.0;
    rig.sigma_accel_ug = 100.0;
    // An outlier, so the gate's choices are part of what must match.
    rig.faults.misidentified = vec![(40, 1.5)];
    let red = reducer(Refraction::Bennett {
        pressure_kpa: 101.0,
        temperature_c: 10.0,
    });
    let rec = record(&rig, &red);
    let dir = scratch(name);
    let cfg = write(&dir, &rig, &rec, "[window]\nframes = 300\n");
    (dir, cfg)
}

#[test]
fn windows_solved_on_a_second_thread_are_byte_identical_to_the_serial_solve() {
    let (_dir, cfg) = rig_dir("scale-threads", 1500);
    let threaded = solve_raw(&cfg, &["--quiet"]);
    let serial = solve_raw(&cfg, &["--quiet", "--serial"]);
    assert_eq!(threaded.status.code(), Some(0));
    assert_eq!(serial.status.code(), Some(0));
    let text = String::from_utf8(serial.stdout.clone()).expect("utf8");
    // 1500 frames / 300 = 5 windows, every one a FIX.
    assert_eq!(text.lines().filter(|l| l.contains("\"FIX\"")).count(), 5);
    assert_eq!(threaded.stdout, serial.stdout);
}

/// Cuts `dir/rec/NAME` at a third and two thirds of its bytes (inside a frame or a line,
/// wherever that falls) into `NAME.1`, `NAME.2.gz` (gzipped) and `NAME.3`.
fn cut_in_three(dir: &Path, name: &str) {
    let path = dir.join("rec").join(name);
    let bytes = std::fs::read(&path).expect("read");
    let (a, b) = (bytes.len() / 3, 2 * bytes.len() / 3);
    std::fs::write(dir.join(format!("rec/{name}.1")), &bytes[..a]).expect("write");
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(&bytes[a..b]).expect("gzip");
    std::fs::write(
        dir.join(format!("rec/{name}.2.gz")),
        gz.finish().expect("gzip"),
    )
    .expect("write");
    std::fs::write(dir.join(format!("rec/{name}.3")), &bytes[b..]).expect("write");
}

#[test]
fn a_recording_cut_into_three_files_middle_gzipped_solves_to_the_same_fixes() {
    let (dir, cfg) = rig_dir("scale-split", 900);
    let whole = solve_raw(&cfg, &["--quiet"]);
    assert_eq!(whole.status.code(), Some(0));
    for name in ["tracker.bin", "tilt.log", "gps.stamped"] {
        cut_in_three(&dir, name);
    }
    let text = std::fs::read_to_string(&cfg).expect("read");
    // The tracker and the time source as lists, the inclinometer as a glob (sorted by
    // name: .1, .2.gz, .3).
    let split = text
        .replace(
            "replay = \"rec/tracker.bin\"",
            "replay = [\"rec/tracker.bin.1\", \"rec/tracker.bin.2.gz\", \"rec/tracker.bin.3\"]",
        )
        .replace("replay = \"rec/tilt.log\"", "replay = \"rec/tilt.log.*\"")
        .replace(
            "replay = \"rec/gps.stamped\"",
            "replay = [\"rec/gps.stamped.1\", \"rec/gps.stamped.2.gz\", \"rec/gps.stamped.3\"]",
        );
    assert_eq!(split.matches("replay = [").count(), 2);
    let split_cfg = dir.join("split.toml");
    std::fs::write(&split_cfg, &split).expect("write");
    let parts = solve_raw(&split_cfg, &["--quiet"]);
    assert_eq!(parts.status.code(), Some(0));
    let fixes = String::from_utf8(whole.stdout.clone()).expect("utf8");
    assert_eq!(fixes.lines().filter(|l| l.contains("\"FIX\"")).count(), 3);
    assert_eq!(parts.stdout, whole.stdout);

    // A missing file of a list: exit 78, naming the file and the key.
    let missing = dir.join("missing.toml");
    std::fs::write(
        &missing,
        split.replace("rec/tracker.bin.3", "rec/tracker.bin.4"),
    )
    .expect("write");
    let out = solve_raw(&missing, &["--quiet"]);
    assert_eq!(out.status.code(), Some(78));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("source[0].replay") && err.contains("tracker.bin.4"),
        "{err}"
    );
    // A glob that matches nothing: also 78, naming the pattern and the key.
    let none = dir.join("none.toml");
    std::fs::write(&none, split.replace("rec/tilt.log.*", "rec/tilt-*.log")).expect("write");
    let out = solve_raw(&none, &["--quiet"]);
    assert_eq!(out.status.code(), Some(78));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("source[1].replay") && err.contains("tilt-*.log"),
        "{err}"
    );
}
