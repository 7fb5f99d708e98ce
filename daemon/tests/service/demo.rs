//! `starfixd --demo` turns its rig by itself: fixes at face I, fixes at face II that disagree
//! with them by the mount's misalignment, then a SESSION of the two faces with a calibration
//! and a σ of tens of metres — within the four minutes a newcomer waits.
//!
//! Run at `--pace x4` so the test takes under a minute. The real-time claim follows from the
//! schedule (service/demo.rs): six 10 s windows at face I (0–60 s), a 20 s turn, and face II's
//! first window closing at ~90 s, the first two-face SESSION right after it. Both clocks are
//! checked: the SESSION must arrive within 240 s / 4 = 60 s of wall time (start-up, which does
//! not scale, is then counted four times over), and within 240 s of simulated time (its last
//! frame against the first FIX's first).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::support::{free_port, scratch, sigterm, wait_exit, Daemon};

/// The newcomer's patience, seconds.
const NEWCOMER_S: f64 = 240.0;
const PACE: f64 = 4.0;
/// The demo rig's position (no gravity deflection: astronomical = geodetic).
const TRUTH: (f64, f64) = (52.516, 13.378);

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v}"))
}

/// North and east offset from the truth, metres.
fn off_m(v: &Value) -> [f64; 2] {
    let r = 6_371_000.0;
    [
        (f(v, "lat") - TRUTH.0).to_radians() * r,
        (f(v, "lon") - TRUTH.1).to_radians() * r * TRUTH.0.to_radians().cos(),
    ]
}

fn seconds(iso: &str) -> f64 {
    pipeline::timefmt::parse_iso_posix_micros(iso).unwrap_or_else(|| panic!("time {iso}")) as f64
        * 1e-6
}

#[test]
fn the_demo_turns_its_rig_and_a_two_face_session_calibrates_within_four_minutes() {
    let dir = scratch("demo");
    let log = std::fs::File::create(dir.join("starfixd.log")).expect("log");
    let t0 = Instant::now();
    let child = Command::new(env!("CARGO_BIN_EXE_starfixd"))
        .args(["--demo", "--pace", "x4", "--tcp"])
        .arg(format!("127.0.0.1:{}", free_port()))
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .expect("starfixd");
    let mut d = Daemon { child };
    let stdout = d.child.stdout.take().expect("stdout");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });

    let deadline = t0 + Duration::from_secs_f64(NEWCOMER_S / PACE);
    let mut seen: Vec<Value> = Vec::new();
    let session = loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx.recv_timeout(left).unwrap_or_else(|_| {
            panic!(
                "no SESSION of two faces within {:.0} s (x{PACE}); stdout:\n{}\nstarfixd:\n{}",
                NEWCOMER_S / PACE,
                seen.iter()
                    .map(Value::to_string)
                    .collect::<Vec<_>>()
                    .join("\n"),
                std::fs::read_to_string(dir.join("starfixd.log")).unwrap_or_default()
            )
        });
        let v: Value = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
        let two = v["class"] == "SESSION" && v["faces"].as_array().is_some_and(|a| a.len() >= 2);
        seen.push(v.clone());
        if two {
            break v;
        }
    };
    let wall = t0.elapsed().as_secs_f64();
    sigterm(d.child.id());
    let st = wait_exit(&mut d.child, Duration::from_secs(10));
    assert!(st.is_some_and(|(s, _)| s.success()), "{st:?}");

    // The fixes so far: face I at 37°, then face II at 217°.
    let fixes: Vec<&Value> = seen.iter().filter(|v| v["class"] == "FIX").collect();
    let at = |az: f64| -> Vec<[f64; 2]> {
        fixes
            .iter()
            .filter(|v| ((f(v, "azimuth") - az + 180.0).rem_euclid(360.0) - 180.0).abs() < 1.0)
            .map(|v| off_m(v))
            .collect()
    };
    let (one, two) = (at(37.0), at(217.0));
    assert!(one.len() >= 3 && !two.is_empty(), "{fixes:#?}");
    assert_eq!(one.len() + two.len(), fixes.len(), "{fixes:#?}");
    let mean = |v: &[[f64; 2]]| {
        let n = v.len() as f64;
        [0, 1].map(|i| v.iter().map(|e| e[i]).sum::<f64>() / n)
    };
    let (m1, m2) = (mean(&one), mean(&two));
    // Each face off by the misalignment (1.5 km with the demo's seed), the other way round at
    // the other face; and every window's σ says so.
    let norm = |e: [f64; 2]| e[0].hypot(e[1]);
    assert!(norm(m1) > 800.0 && norm(m2) > 800.0, "{m1:?} {m2:?}");
    assert!(
        norm([m1[0] - m2[0], m1[1] - m2[1]]) > 1600.0,
        "{m1:?} {m2:?}"
    );
    assert!(
        fixes.iter().all(|v| f(v, "sigma_n_m") > 1000.0),
        "{fixes:#?}"
    );

    // The SESSION: two faces, a calibration, tens of metres, on the truth.
    let s = &session;
    let flags = s["flags"].as_array().expect("flags");
    assert!(!flags.iter().any(|x| x == "single-face"), "{s}");
    let cal = &s["calibration"];
    let b = [0, 1].map(|i| cal["tilt_offset_arcsec"][i].as_f64().expect("calibration"));
    assert!(b[0].hypot(b[1]) > 20.0, "{s}");
    let (sn, se) = (f(s, "sigma_n_m"), f(s, "sigma_e_m"));
    assert!(sn < 100.0 && se < 100.0, "{s}");
    let e = off_m(s);
    assert!(
        e[0].abs() < 5.0 * sn && e[1].abs() < 5.0 * se,
        "{e:?} in {s}"
    );

    // Within the newcomer's four minutes, in simulated time too.
    let first = seconds(fixes[0]["start"].as_str().expect("start"));
    let last = s["faces"]
        .as_array()
        .expect("faces")
        .iter()
        .map(|x| seconds(x["end"].as_str().expect("end")))
        .fold(f64::MIN, f64::max);
    let sim = last - first;
    eprintln!(
        "two-face SESSION after {wall:.1} s at x{PACE} ({sim:.1} simulated s): faces off by \
         {:.0} m and {:.0} m, session by {e:.1?} m, σ {sn:.1}/{se:.1} m, calibration {b:.1?}″",
        norm(m1),
        norm(m2)
    );
    assert!(sim < NEWCOMER_S - 30.0, "{sim} s simulated");
    assert!(wall * PACE < NEWCOMER_S, "{wall} s at x{PACE}");
}
