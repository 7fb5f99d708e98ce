//! Sessions at star level: a rig whose inclinometer reads 25″/−40″ off and whose
//! tracker sits 20″/−35″/45″ off its nominal mount, measured in several faces. Every window
//! of a face is tens of arcseconds off; the session removes the body-fixed bias and lands
//! within 0.3″; its calibration, applied to a later single face at another azimuth, brings
//! that FIX within 0.4″, as does a calibration from one face at a known point. Noise-free
//! recordings (white noise is the Monte Carlo's job, fusion::budget), Bennett refraction,
//! Sagitta + J1939 SSI2 + NMEA, the faces 30 s apart with the tracker silent while it turns.

use fusion::sky::Refraction;
use serde_json::Value;
use starfix_testkit::{
    fixes, position_error_arcsec, record, record_faces, reducer, scratch, solve_session, write,
    Recordings, Rig,
};

const BENNETT: Refraction = Refraction::Bennett {
    pressure_kpa: 101.0,
    temperature_c: 10.0,
};

/// The biased rig above (inclinometer and tracker mount off), one 150-frame window (30 s)
/// per face.
fn biased() -> Rig {
    Rig {
        frames: 150,
        misalignment_arcsec: [20.0, -35.0, 45.0],
        tilt_offset_arcsec: [25.0, -40.0],
        ..Rig::zenith()
    }
}

fn run(name: &str, rig: &Rig, azimuths: &[f64], extra: &str) -> (Vec<Value>, Option<Value>) {
    let red = reducer(BENNETT);
    let rec = record_faces(rig, azimuths, 30.0, &red);
    let dir = scratch(name);
    let cfg = write(&dir, rig, &rec, &format!("[window]\nframes = 150\n{extra}"));
    solve_session(&cfg)
}

fn norm(e: [f64; 2]) -> f64 {
    e[0].hypot(e[1])
}

fn calibration_toml(s: &Value) -> String {
    let c = &s["calibration"];
    format!(
        "[calibration]\ntilt_offset_arcsec = [{}, {}]\nsigma_arcsec = [{}, {}]\n",
        c["tilt_offset_arcsec"][0],
        c["tilt_offset_arcsec"][1],
        c["sigma_arcsec"][0],
        c["sigma_arcsec"][1]
    )
}

#[test]
fn two_faces_cancel_the_bias_and_the_calibration_carries_to_a_third_azimuth() {
    let rig = biased();
    let (out, session) = run("two-faces", &rig, &[30.0, 210.0], "");
    let f = fixes(&out);
    assert_eq!(f.len(), 2, "{out:#?}");
    let e: Vec<[f64; 2]> = f.iter().map(|x| position_error_arcsec(x, &rig)).collect();
    // Each face is tens of arcseconds off (the bias), and the other face the other way.
    for x in &e {
        assert!(norm(*x) > 20.0, "face error {x:?}");
    }
    assert!(
        norm([e[0][0] + e[1][0], e[0][1] + e[1][1]]) < 0.1 * norm(e[0]),
        "{e:?}"
    );
    let s = session.expect("session");
    assert_eq!(s["class"], "SESSION");
    assert_eq!(s["faces"].as_array().map(Vec::len), Some(2), "{s:#}");
    assert_eq!(s["windows"], 2);
    let es = position_error_arcsec(&s, &rig);
    assert!(
        norm(es) <= 0.3,
        "session error {es:?}\" (faces {e:?}) in {s:#}"
    );
    assert!(s["calibration"].is_object(), "{s:#}");
    assert!(!s["flags"]
        .as_array()
        .expect("flags")
        .iter()
        .any(|x| x == "single-face"));
    // The window's 1.16 km (misalignment 1112 m and gravity 319 m, Table 2) falls to the
    // level-frame part the faces cannot cancel: gravity's 319 m (σg = 50 µg is in the
    // default [errors]) and the white noise (tens of metres).
    let fs = f[0]["sigma_n_m"].as_f64().expect("σ");
    let ss = s["sigma_n_m"].as_f64().expect("σ");
    assert!(
        fs > 1100.0 && ss > 319.0 && ss < 330.0,
        "window {fs} m, session {ss} m"
    );
    eprintln!(
        "faces off by {:.1}″ and {:.1}″; session {es:?}″",
        norm(e[0]),
        norm(e[1])
    );

    // The calibration applied to a later single face at a third azimuth.
    let cal = calibration_toml(&s);
    let (out3, s3) = run("third-azimuth", &rig, &[120.0], &cal);
    let f3 = fixes(&out3);
    assert_eq!(f3.len(), 1, "{out3:#?}");
    let e3 = position_error_arcsec(f3[0], &rig);
    assert!(
        norm(e3) <= 0.4,
        "calibrated FIX error {e3:?}\" in {:#}",
        f3[0]
    );
    eprintln!("calibrated single face at 120°: {:.4}″", norm(e3));
    assert!(f3[0]["flags"]
        .as_array()
        .expect("flags")
        .iter()
        .any(|x| x == "calibrated"));
    // Its σ: the misalignment about the horizontal axes replaced by the calibration's σ.
    assert!(f3[0]["sigma_n_m"].as_f64().expect("σ") < 0.5 * fs);
    let s3 = s3.expect("session");
    assert_eq!(s3["flags"][0], "single-face");
    assert!(s3["calibration"].is_null());
}

#[test]
fn four_faces_thirty_degrees_off_zenith() {
    let rig = Rig {
        mount_deg: [150.0, 0.0, 0.0],
        ..biased()
    };
    let (out, session) = run("four-faces", &rig, &[0.0, 90.0, 180.0, 270.0], "");
    let f = fixes(&out);
    assert_eq!(f.len(), 4, "{out:#?}");
    let s = session.expect("session");
    assert_eq!(s["faces"].as_array().map(Vec::len), Some(4), "{s:#}");
    let es = position_error_arcsec(&s, &rig);
    assert!(norm(es) <= 0.3, "session error {es:?}\" in {s:#}");
    eprintln!("four faces, 30° off the zenith: session {:.4}″", norm(es));
    assert_eq!(s["dof"], 4);
    assert!(
        !s["flags"]
            .as_array()
            .expect("flags")
            .iter()
            .any(|x| x == "faces-inconsistent"),
        "{s:#}"
    );
}

#[test]
fn one_face_at_a_known_point_calibrates() {
    let rig = biased();
    let known = format!(
        "[session]\nknown_lat_deg = {}\nknown_lon_deg = {}\n",
        rig.lat_deg, rig.lon_deg
    );
    let (_, s) = run("known-point", &rig, &[30.0], &known);
    let s = s.expect("session");
    assert!(
        s["flags"]
            .as_array()
            .expect("flags")
            .iter()
            .any(|x| x == "known-point"),
        "{s:#}"
    );
    let cal = calibration_toml(&s);
    let (out, _) = run("known-applied", &rig, &[250.0], &cal);
    let f = fixes(&out);
    assert_eq!(f.len(), 1, "{out:#?}");
    let e = position_error_arcsec(f[0], &rig);
    assert!(norm(e) <= 0.4, "calibrated FIX error {e:?}\" in {:#}", f[0]);
    eprintln!("known-point calibration applied at 250°: {:.4}″", norm(e));
}

#[test]
fn faces_that_disagree_are_flagged() {
    // Three faces, the rig re-levelled between the second and the third so that its
    // inclinometer offset changed by 30″: no single body-fixed bias explains all three, and
    // 30″ (~900 m) is ~20σ of a window's white σ (45 m with the default [errors]).
    let rig = biased();
    let red = reducer(BENNETT);
    let first = record_faces(&rig, &[0.0, 120.0], 30.0, &red);
    let mut moved = rig.clone();
    moved.tilt_offset_arcsec[0] += 30.0;
    moved.start_us = rig.start_us + 2 * (rig.end_us() - rig.start_us) + 60_000_000;
    moved.azimuth_deg = 240.0;
    let third = record(&moved, &red);
    let rec = Recordings {
        sagitta: [first.sagitta, third.sagitta].concat(),
        candump: first.candump + &third.candump,
        nmea: first.nmea
            + third
                .nmea
                .lines()
                .skip(1)
                .map(|l| format!("{l}\n"))
                .collect::<String>()
                .as_str(),
    };
    let dir = scratch("disagree");
    let cfg = write(&dir, &rig, &rec, "[window]\nframes = 150\n");
    let (out, s) = solve_session(&cfg);
    assert_eq!(fixes(&out).len(), 3, "{out:#?}");
    let s = s.expect("session");
    assert_eq!(s["faces"].as_array().map(Vec::len), Some(3), "{s:#}");
    assert!(
        s["flags"]
            .as_array()
            .expect("flags")
            .iter()
            .any(|x| x == "faces-inconsistent"),
        "{s:#}"
    );
}
