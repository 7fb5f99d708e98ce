//! The face schedule: `tests/replay/scenarios/two_faces.toml` simulated and solved — each
//! face's fixes off by the body-fixed misalignment, the other face's the other way, and the
//! session of both estimating it as a calibration to within its σ — the tracker silent while
//! the rig turns, a schedule that changes nothing else, and the schedule's errors.

use std::path::{Path, PathBuf};

use protocols::{sagitta, Decoder};
use serde_json::Value;
use sim::{Recordings, Scenario};
use starfix_testkit::{fixes, scratch, solve_session};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn two_faces() -> Scenario {
    Scenario::from_file(&repo().join("tests/replay/scenarios/two_faces.toml")).expect("scenario")
}

fn file<'a>(rec: &'a Recordings, name: &str) -> &'a [u8] {
    &rec.files
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no file {name}"))
        .1
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} in {v:#}"))
}

/// North and east error of a FIX or SESSION against the truth, metres.
fn error_m(v: &Value, lat: f64, lon: f64) -> [f64; 2] {
    let r = fusion::covariance::EARTH_RADIUS_M;
    [
        (f(v, "lat") - lat).to_radians() * r,
        (f(v, "lon") - lon).to_radians() * r * lat.to_radians().cos(),
    ]
}

#[test]
fn two_faces_disagree_by_the_bias_and_the_session_recovers_it() {
    let sc = two_faces();
    let rec = sim::simulate(&sc).expect("simulate");
    let dir = scratch("sim-two-faces");
    rec.write(&dir).expect("write");
    let rig = std::fs::read_to_string(dir.join("rig.toml")).expect("rig.toml");
    assert!(rig.contains("[session]\n"), "{rig}");
    let (out, session) = solve_session(&dir.join("rig.toml"));
    let (lat, lon) = (rec.truth.lat, rec.truth.lon);
    let fx = fixes(&out);
    assert_eq!(fx.len(), 4, "{out:#?}");

    // Two fixes per face, at the face's azimuth.
    let face_of = |x: &Value| usize::from((f(x, "azimuth") - 120.0).rem_euclid(360.0) < 180.0);
    let mut by_face = [Vec::new(), Vec::new()];
    for x in &fx {
        by_face[face_of(x)].push(error_m(x, lat, lon));
    }
    assert_eq!([by_face[0].len(), by_face[1].len()], [2, 2], "{fx:#?}");
    let mean = |v: &[[f64; 2]]| {
        let n = v.len() as f64;
        [
            v.iter().map(|e| e[0]).sum::<f64>() / n,
            v.iter().map(|e| e[1]).sum::<f64>() / n,
        ]
    };
    let (m1, m2) = (mean(&by_face[0]), mean(&by_face[1]));
    let norm = |e: [f64; 2]| e[0].hypot(e[1]);
    // The misalignment about the two horizontal axes, as a distance on the ground.
    let d = &rec.truth.epochs[0].misalignment_arcsec;
    let bias_m = d[0].hypot(d[1]) * fusion::units::ARCSEC * fusion::covariance::EARTH_RADIUS_M;
    eprintln!("bias {bias_m:.0} m; face I off by {m1:.0?} m, face II by {m2:.0?} m");
    // Each face is off by the bias (the white noise of a window is ~50 m), the two faces
    // opposite ways.
    assert!(bias_m > 500.0, "the draw is too small to show: {bias_m} m");
    for m in [m1, m2] {
        assert!((norm(m) - bias_m).abs() < 150.0, "{m:?} against {bias_m} m");
    }
    assert!(
        norm([m1[0] + m2[0], m1[1] + m2[1]]) < 200.0,
        "{m1:?} {m2:?}"
    );
    // A window's σ carries the misalignment: more than a kilometre.
    assert!(fx.iter().all(|x| f(x, "sigma_n_m") > 1000.0), "{fx:#?}");

    let s = session.expect("a SESSION");
    assert_eq!(s["faces"].as_array().map(Vec::len), Some(2), "{s:#}");
    assert_eq!(s["windows"], 4, "{s:#}");
    let flags = s["flags"].as_array().expect("flags");
    assert!(flags.is_empty(), "{s:#}");
    // The session is the truth within 3σ, and its σ tens of metres.
    let e = error_m(&s, lat, lon);
    let (sn, se) = (f(&s, "sigma_n_m"), f(&s, "sigma_e_m"));
    eprintln!("session off by {e:.1?} m, σ {sn:.1} m N {se:.1} m E");
    assert!(sn < 60.0 && se < 60.0 && sn > 5.0 && se > 5.0, "{s:#}");
    assert!(
        e[0].abs() < 3.0 * sn && e[1].abs() < 3.0 * se,
        "{e:?} in {s:#}"
    );
    // Its calibration is the misalignment about the horizontal axes, within 3σ.
    let c = &s["calibration"];
    let b = [0, 1].map(|i| c["tilt_offset_arcsec"][i].as_f64().expect("offset"));
    let sb = [0, 1].map(|i| c["sigma_arcsec"][i].as_f64().expect("σ"));
    eprintln!("calibration {b:.2?}″ ± {sb:.2?}″; misalignment {d:.2?}″");
    // The tracker turned by δe about its x, y axes (the mount's roll of 180° takes sensor y
    // to body −y): the tilt reads the opposite way, (−δe_x, δe_y).
    let want = [-d[0], d[1]];
    for i in 0..2 {
        assert!(
            (b[i] - want[i]).abs() < 3.0 * sb[i] + 0.1,
            "calibration {b:?} ± {sb:?} against {want:?}"
        );
    }
}

#[test]
fn the_tracker_is_silent_while_the_rig_turns_and_the_rest_keeps_reporting() {
    let sc = two_faces();
    let rec = sim::simulate(&sc).expect("simulate");
    let t = &rec.truth;
    assert_eq!(t.faces.len(), 2);
    assert_eq!(t.faces[1].azimuth, 210.0);
    assert_eq!(t.faces[1].turn_start, "2025-06-21T20:01:00.000000Z");
    assert_eq!(t.faces[1].start, "2025-06-21T20:01:20.000000Z");
    let start = sc.start_us().expect("start");
    let turn = start + 60_000_000..start + 80_000_000;
    let frames = sagitta::SagittaDecoder::new().feed(file(&rec, "tracker.bin"));
    // 5 Hz for the two 60 s faces, none during the turn.
    assert_eq!(frames.len(), 600);
    assert!(!frames.iter().any(|s| turn.contains(&(s.time_us as i64))));
    // The inclinometer reports through the turn (one SSI2 frame a sample).
    let tilt = std::str::from_utf8(file(&rec, "tilt.log")).expect("text");
    let during = tilt
        .lines()
        .filter_map(|l| protocols::candump::parse_line(l).ok())
        .filter(|r| turn.contains(&r.time.device_time().micros))
        .count();
    assert_eq!(during, 100, "tilt samples during the turn");
}

#[test]
fn a_schedule_that_never_turns_changes_no_byte() {
    let base = std::fs::read_to_string(repo().join("tests/replay/scenarios/two_faces.toml"))
        .expect("scenario");
    let cut = base.find("[[face]]").expect("faces");
    let end = base.find("[[sensor]]").expect("sensors");
    let none = format!("{}{}", &base[..cut], &base[end..]);
    // One face at the [attitude] azimuth for the whole recording: the same rig.
    let one = format!(
        "{}[[face]]\nazimuth_deg = 30.0\nduration_s = 140.0\n\n{}",
        &base[..cut],
        &base[end..]
    );
    let a = sim::simulate(&Scenario::from_toml(&none, "none.toml").expect("none")).expect("sim");
    let b = sim::simulate(&Scenario::from_toml(&one, "one.toml").expect("one")).expect("sim");
    assert_eq!(a.files, b.files);
    assert!(a.truth.faces.is_empty() && b.truth.faces.len() == 1);
    let json = serde_json::to_string(&a.truth).expect("json");
    assert!(!json.contains("faces"), "{json}");
    assert!(!a.rig_toml.contains("[session]"), "{}", a.rig_toml);
}

#[test]
fn bad_schedules_name_the_face_and_the_reason() {
    let base = std::fs::read_to_string(repo().join("tests/replay/scenarios/two_faces.toml"))
        .expect("scenario");
    let cut = base.find("[[face]]").expect("faces");
    let end = base.find("[[sensor]]").expect("sensors");
    let with = |faces: &str| {
        let text = format!("{}{faces}\n{}", &base[..cut], &base[end..]);
        match Scenario::from_toml(&text, "faces.toml") {
            Ok(_) => panic!("accepted: {faces}"),
            Err(e) => e.to_string(),
        }
    };
    let cases = [
        (
            "[[face]]\nazimuth_deg = 0.0\nduration_s = -5.0\n",
            ["face[0].duration_s", "must be > 0"],
        ),
        (
            "[[face]]\nazimuth_deg = 0.0\nduration_s = 60.0\n\
             [[face]]\nazimuth_deg = 180.0\nstart_s = 70.0\nturn_s = 20.0\nduration_s = 30.0\n",
            ["face[1].start_s", "overlaps face[0]"],
        ),
        (
            "[[face]]\nazimuth_deg = 0.0\nstart_s = 5.0\nturn_s = 10.0\nduration_s = 60.0\n",
            ["face[0].turn_s", "before the recording starts"],
        ),
        (
            "[[face]]\nazimuth_deg = 0.0\nduration_s = 100.0\n\
             [[face]]\nazimuth_deg = 180.0\nturn_s = 20.0\nduration_s = 60.0\n",
            ["face[1].duration_s", "after the recording"],
        ),
        (
            "[[face]]\nazimuth_deg = 0.0\nduration_s = 60.0\n\
             [[face]]\nazimuth_deg = 180.0\nturn_s = 0.3\nduration_s = 60.0\n",
            ["face[1].turn_s", "shorter than two tracker frames"],
        ),
        (
            "[[face]]\nazimuth_deg = 0.0\nduration_s = 60.0\nturn_s = -1.0\n",
            ["face[0].turn_s", "must be ≥ 0"],
        ),
        (
            "[[face]]\nazimuth = 0.0\nduration_s = 60.0\n",
            ["unknown field", "azimuth"],
        ),
    ];
    for (faces, want) in cases {
        let e = with(faces);
        for w in want {
            assert!(e.contains(w), "{faces}: {e} lacks {w:?}");
        }
        assert!(e.contains("faces.toml"), "{e}");
    }
}
