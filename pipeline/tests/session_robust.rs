//! Sessions that hold (docs/robustness.md): one station stays one station when its faces
//! differ by twice a body-fixed bias drawn from the configured `[errors]`, a real move still
//! starts a new one, and a session comes out whatever the error model — equal weights,
//! flagged, when every `[errors]` term is zero.

use starfix_testkit as support;

use fusion::covariance::EARTH_RADIUS_M;
use fusion::sky::Refraction;
use nalgebra::{Matrix2, Vector2};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use serde_json::Value;
use support::*;

const BENNETT: Refraction = Refraction::Bennett {
    pressure_kpa: 101.0,
    temperature_c: 10.0,
};

const ZERO_ERRORS: &str = "[errors]\ntracker_cross_arcsec = 0.0\ntracker_roll_arcsec = 0.0\n\
    accel_ug = 0.0\nalignment_deg = 0.0\ngravity_ug = 0.0\nclock_s = 0.0\n";

fn run(name: &str, rig: &Rig, azimuths: &[f64], extra: &str) -> (Vec<Value>, Option<Value>) {
    let red = reducer(BENNETT);
    let rec = record_faces(rig, azimuths, 30.0, &red);
    let dir = scratch(name);
    let cfg = write(&dir, rig, &rec, &format!("[window]\nframes = 150\n{extra}"));
    solve_session(&cfg)
}

fn flags(o: &Value) -> Vec<String> {
    o["flags"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|f| f.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

/// The rig of `session_faces.rs`: inclinometer 25″/−40″ off, tracker 20″/−35″/45″ off.
fn biased() -> Rig {
    Rig {
        frames: 150,
        misalignment_arcsec: [20.0, -35.0, 45.0],
        tilt_offset_arcsec: [25.0, -40.0],
        ..Rig::zenith()
    }
}

fn norm(e: [f64; 2]) -> f64 {
    e[0].hypot(e[1])
}

/// Every number a SESSION's schema wants is a finite number (never null, NaN or ∞).
fn assert_numbers(s: &Value) {
    for k in ["lat", "lon", "sigma_n_m", "sigma_e_m"] {
        assert!(s[k].as_f64().is_some_and(f64::is_finite), "{k} in {s:#}");
    }
    let cov = s["cov"].as_array().expect("cov");
    assert!(
        cov.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)),
        "{s:#}"
    );
    if let Some(c) = s["calibration"].as_object() {
        for k in ["tilt_offset_arcsec", "sigma_arcsec"] {
            let v = c[k].as_array().expect("pair");
            assert!(
                v.iter().all(|v| v.as_f64().is_some_and(f64::is_finite)),
                "{s:#}"
            );
        }
    }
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

/// No null in a FIX but where the schema allows one (docs/schema/fix.schema.json).
fn assert_fix_numbers(f: &Value) {
    const MAY_BE_NULL: [&str; 6] = [
        "chi2",
        "dof",
        "p_upper",
        "calibration",
        "lat_geodetic",
        "lon_geodetic",
    ];
    fn walk(key: &str, v: &Value, f: &Value) {
        match v {
            Value::Null => assert!(MAY_BE_NULL.contains(&key), "{key} is null in {f:#}"),
            Value::Array(a) => a.iter().for_each(|x| walk(key, x, f)),
            Value::Object(o) => o.iter().for_each(|(k, x)| walk(k, x, f)),
            _ => {}
        }
    }
    walk("", f, f);
}

#[test]
fn every_errors_term_zero_still_gives_the_session_with_equal_weights() {
    let rig = biased();
    // Two faces.
    let (out, s) = run("zero-two", &rig, &[30.0, 210.0], ZERO_ERRORS);
    assert_eq!(fixes(&out).len(), 2, "{out:#?}");
    fixes(&out).into_iter().for_each(assert_fix_numbers);
    let s = s.expect("a SESSION with every [errors] term zero");
    assert_eq!(s["faces"].as_array().map(Vec::len), Some(2), "{s:#}");
    assert_eq!(s["station"], 1);
    assert!(flags(&s).contains(&"weights-equal".to_string()), "{s:#}");
    assert_numbers(&s);
    let e2 = norm(position_error_arcsec(&s, &rig));
    assert!(e2 <= 0.3, "two faces {e2}″ in {s:#}");

    // Four faces, 30° off the zenith.
    let tilted = Rig {
        mount_deg: [150.0, 0.0, 0.0],
        ..biased()
    };
    let (out, s) = run(
        "zero-four",
        &tilted,
        &[0.0, 90.0, 180.0, 270.0],
        ZERO_ERRORS,
    );
    assert_eq!(fixes(&out).len(), 4, "{out:#?}");
    let s = s.expect("session");
    assert_eq!(s["faces"].as_array().map(Vec::len), Some(4), "{s:#}");
    assert!(flags(&s).contains(&"weights-equal".to_string()), "{s:#}");
    assert_numbers(&s);
    let e4 = norm(position_error_arcsec(&s, &tilted));
    assert!(e4 <= 0.3, "four faces {e4}″ in {s:#}");

    // One face at a known point, its calibration applied at another azimuth.
    let known = format!(
        "{ZERO_ERRORS}[session]\nknown_lat_deg = {}\nknown_lon_deg = {}\n",
        rig.lat_deg, rig.lon_deg
    );
    let (_, s) = run("zero-known", &rig, &[30.0], &known);
    let s = s.expect("session");
    assert!(flags(&s).contains(&"known-point".to_string()), "{s:#}");
    assert_numbers(&s);
    let cal = calibration_toml(&s);
    let (out, _) = run(
        "zero-known-applied",
        &rig,
        &[250.0],
        &format!("{ZERO_ERRORS}{cal}"),
    );
    let f = fixes(&out);
    assert_eq!(f.len(), 1, "{out:#?}");
    let ec = norm(position_error_arcsec(f[0], &rig));
    assert!(ec <= 0.4, "calibrated FIX {ec}″ in {:#}", f[0]);
    eprintln!(
        "[errors] all zero: two faces {e2:.2e}″, four faces {e4:.2e}″, known-point \
         calibration applied at 250° {ec:.4}″"
    );
}

/// A noisy rig (Table 1 white noise) whose tracker mount is off by a misalignment drawn per
/// axis from σe = 0.01° (the `[errors]` default), one 300-frame window per face.
fn drawn(rng: &mut StdRng, seed: u64) -> Rig {
    let sigma_e_arcsec = 0.01 * 3600.0;
    let mut draw = || sigma_e_arcsec * rng.sample::<f64, _>(StandardNormal);
    Rig {
        frames: 300,
        sigma_cross_arcsec: 15.0,
        sigma_roll_arcsec: 100.0,
        sigma_accel_ug: 100.0,
        seed,
        misalignment_arcsec: [draw(), draw(), draw()],
        ..Rig::zenith()
    }
}

/// `[errors]` the Table 1 defaults (white noise and σe = 0.01°) but the terms the simulator
/// does not draw: gravity (the astronomical position is defined by the plumb line) and the
/// clock (the tracker's device stamps are exact).
const SIMULATED: &str = "[errors]\ngravity_ug = 0.0\nclock_s = 0.0\n";

fn appended(mut rec: Recordings, rig: &Rig, red: &fusion::correct::Reducer) -> Recordings {
    let r = record(rig, red);
    rec.sagitta.extend_from_slice(&r.sagitta);
    rec.candump.push_str(&r.candump);
    rec.nmea
        .push_str(r.nmea.split_once('\n').map_or("", |(_, rest)| rest));
    rec
}

#[test]
fn two_faces_with_drawn_biases_are_one_station_and_a_move_is_another() {
    const SESSIONS: usize = 24;
    let red = reducer(BENNETT);
    // Drawn once, before looking at any result.
    let mut rng = StdRng::seed_from_u64(2024);
    let (mut nees, mut sigma, mut worst_bias) = (0.0, 0.0, 0.0_f64);
    for k in 0..SESSIONS {
        let rig = drawn(&mut rng, 100 + 10 * k as u64);
        let a0: f64 = rng.random_range(0.0..180.0);
        let rig = Rig {
            azimuth_deg: a0,
            ..rig
        };
        worst_bias = worst_bias.max(norm([
            rig.misalignment_arcsec[0],
            rig.misalignment_arcsec[1],
        ]));
        let rec = record_faces(&rig, &[a0, a0 + 180.0], 30.0, &red);
        let dir = scratch(&format!("drawn-{k}"));
        let cfg = write(
            &dir,
            &rig,
            &rec,
            &format!("[window]\nframes = 300\n{SIMULATED}"),
        );
        let (out, s) = solve_session(&cfg);
        assert_eq!(fixes(&out).len(), 2, "session {k}: {out:#?}");
        let s = s.expect("session");
        assert_eq!(s["station"], 1, "session {k}: {s:#}");
        assert_eq!(
            s["faces"].as_array().map(Vec::len),
            Some(2),
            "session {k}: {s:#}"
        );
        assert_eq!(s["windows"], 2, "session {k}");
        let e = position_error_arcsec(&s, &rig);
        let m = EARTH_RADIUS_M * fusion::units::ARCSEC;
        let e = Vector2::new(e[0] * m, e[1] * m);
        let c: Vec<f64> = s["cov"]
            .as_array()
            .expect("cov")
            .iter()
            .map(|v| v.as_f64().expect("number"))
            .collect();
        let cov = Matrix2::new(c[0], c[1], c[2], c[3]);
        nees += (e.transpose() * cov.try_inverse().expect("invertible") * e)[(0, 0)];
        sigma += 0.5 * (s["sigma_n_m"].as_f64().expect("σ") + s["sigma_e_m"].as_f64().expect("σ"));

        // Every fourth session: the rig carried 0.02° (2.2 km) north and set up again at the
        // first face's azimuth — a move, a new station.
        if k % 4 == 0 {
            let moved = Rig {
                lat_deg: rig.lat_deg + 0.02,
                start_us: rig.start_us + 2 * (rig.end_us() - rig.start_us) + 60_000_000,
                seed: rig.seed + 5,
                ..rig.clone()
            };
            let rec = appended(rec, &moved, &red);
            let cfg = write(
                &dir,
                &rig,
                &rec,
                &format!("[window]\nframes = 300\n{SIMULATED}"),
            );
            let (out, s) = solve_session(&cfg);
            assert_eq!(fixes(&out).len(), 3, "session {k}: {out:#?}");
            let s = s.expect("session");
            assert_eq!(s["station"], 2, "moved {k}: {s:#}");
            assert_eq!(s["windows"], 1, "moved {k}: {s:#}");
        }
    }
    let (nees, sigma) = (nees / SESSIONS as f64, sigma / SESSIONS as f64);
    eprintln!(
        "{SESSIONS} two-face sessions, biases up to {worst_bias:.1}″: all one station; mean σ \
         {sigma:.1} m, mean NEES {nees:.2}"
    );
    assert!(sigma < 100.0, "mean σ {sigma} m");
    assert!((1.0..=3.2).contains(&nees), "NEES {nees}");
}

#[test]
fn a_move_between_faces_far_beyond_twice_the_bias_is_a_new_station() {
    // Two faces 180° apart cannot tell a move from twice a body-fixed bias: the test's σ of
    // the difference is ~2 × 1113 m per axis (σe = 0.01°), so 0.2° (22 km, ~10σ) is a move.
    let red = reducer(BENNETT);
    let rig = Rig {
        frames: 300,
        sigma_cross_arcsec: 15.0,
        sigma_roll_arcsec: 100.0,
        sigma_accel_ug: 100.0,
        misalignment_arcsec: [30.0, -20.0, 10.0],
        ..Rig::zenith()
    };
    let first = record(&rig, &red);
    let moved = Rig {
        lat_deg: rig.lat_deg + 0.2,
        azimuth_deg: rig.azimuth_deg + 180.0,
        start_us: rig.end_us() + 30_000_000,
        seed: 2,
        ..rig.clone()
    };
    let rec = appended(first, &moved, &red);
    let cfg = write(
        &scratch("move-between-faces"),
        &rig,
        &rec,
        &format!("[window]\nframes = 300\n{SIMULATED}"),
    );
    let (out, s) = solve_session(&cfg);
    assert_eq!(fixes(&out).len(), 2, "{out:#?}");
    let s = s.expect("session");
    assert_eq!(s["station"], 2, "{s:#}");
    assert_eq!(s["windows"], 1, "{s:#}");
}
