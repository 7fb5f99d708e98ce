//! An independent check against the real sky: the tracker quaternions in
//! `data/independent_sky.json` come from ERFA's full astrometry (pyerfa's `apco` / `atioq` /
//! `aticq` / `atciqz`, the pieces of `atco13` — `scripts/independent_sky.py`), not from
//! `starfield`'s forward model, so a convention error shared by the forward model and the
//! `Reducer` (aberration sign, a transposed `C_e^i`, UTC for UT1, polar-motion sign, s′, the
//! quaternion convention) cannot cancel here.
//!
//! Each case is a 60 s window at 5 Hz of what a real tracker reports for a rig at a known
//! astronomical position and attitude; it goes through starfix's public API exactly as the
//! daemon uses it (`fix::solve_window`: reduce, Karcher, solve, two position passes) and the
//! recovered latitude, longitude and azimuth must equal the truth within 0.05″. Cases: level
//! and tilted rigs at 35° N, 69.65° N and 30.24° S, zenith, 30° off-zenith and yawed mounts,
//! EOP from `data/eop/finals2000A.all` (2019, 2024, 2026) or from an explicit table with
//! exaggerated values, and one window straddling the 2016 leap second (ERFA's `dtf2d` reads
//! 23:59:60 itself).
//!
//! Why 0.05″: ERFA's truth includes the Sun's light deflection, which starfix does not model
//! (and which a tracker does not correct either): 4.07 mas · cot(E/2) at elongation E, under
//! 10 mas for E > 45° — the script records it per case. Without deflection (`q_nodefl`, bound
//! 0.005″) what is left is a second-order effect of where the star field sits: a real
//! tracker's stars are spread evenly on its detector (apparent directions), starfix's virtual
//! fields evenly in catalogue directions; moving a field by 20″ of aberration moves its
//! best-fit rotation by ~20″ × 1e-4 ≈ 1 mas (the script prints this per case as "matrix vs
//! observed-place route", and confirms that placing the matrix route's field evenly in
//! apparent directions closes it to < 0.001 mas).
//!
//! The third set, `q_matrix`, is ERFA's matrix route with the field placed as starfix places
//! it (`c2tcio` transposed, then `ab` with `epv00` + `pvtob` velocity): against it starfix's
//! fix must agree within 0.001″ (the `Reducer`'s documented knot-reuse error) and its
//! `tracker_report` within 0.0002″ (the only difference left is the star pattern, rings
//! against the script's grid: 0.04 mas between a 3° and a 1° grid in the script, ×5).

use fusion::correct::Reducer;
use fusion::covariance::ErrorSpec;
use fusion::earth::Earth;
use fusion::eop::EopTable;
use fusion::fix::{solve_window, FixConfig, Frame};
use fusion::rotation;
use fusion::sky::{Refraction, Site};
use fusion::solver::{forward, Mount, Solution};
use fusion::starfield::tracker_report;
use fusion::tilt::Tilt;
use fusion::units::ARCSEC;
use fusion::Utc;
use nalgebra::Rotation3;
use serde_json::Value;

const DATA: &str = include_str!("data/independent_sky.json");
const FINALS: &str = include_str!("../../data/eop/finals2000A.all");
const LEAPS: &str = include_str!("../../data/eop/Leap_Second.dat");
/// One arcsecond in radians.
/// Against ERFA's full astrometry (see the module doc).
const BOUND_AS: f64 = 0.05;
/// Against ERFA without the Sun's light deflection.
const BOUND_NODEFL_AS: f64 = 0.005;
/// Against ERFA's matrix route (field placed as starfix places it): the knot-reuse error.
const BOUND_MATRIX_AS: f64 = 0.001;
/// `tracker_report` against ERFA's matrix route: the star-pattern dependence.
const BOUND_PATTERN_AS: f64 = 0.0002;
/// Bennett's formula is good to 0.07′ = 4.2″ at every altitude (Meeus, *Astronomical
/// Algorithms*, 2nd ed., ch. 16, eq. 16.4): the refraction-on case may not differ by more.
const BOUND_BENNETT_AS: f64 = 4.2;

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number"))
}

/// One case of the JSON, read into starfix's types.
struct Case {
    name: String,
    lat: f64,
    lon: f64,
    height_m: f64,
    tilt: Tilt,
    azimuth: f64,
    mount: Mount,
    eop_table: Option<String>,
    refraction: Option<(f64, f64)>,
    deflection_rad: f64,
    frames: Vec<Frame>,
    frames_nodefl: Vec<Frame>,
    frames_matrix: Vec<Frame>,
}

fn cases() -> Vec<Case> {
    let doc: Value = serde_json::from_str(DATA).unwrap();
    doc["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            // Every frame's UTC date and second of day, as the script used them (a leap
            // second reads 86400.x).
            let times: Vec<Utc> = c["times"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| {
                    let t = t.as_array().unwrap();
                    let n = |i: usize| t[i].as_f64().unwrap();
                    Utc::from_calendar(n(0) as i32, n(1) as u8, n(2) as u8, n(3)).unwrap()
                })
                .collect();
            let frames = |key: &str| -> Vec<Frame> {
                c[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .enumerate()
                    .map(|(k, q)| {
                        let q: Vec<f64> = q
                            .as_array()
                            .unwrap()
                            .iter()
                            .map(|v| v.as_f64().unwrap())
                            .collect();
                        Frame::from_quaternion(times[k], [q[0], q[1], q[2], q[3]]).unwrap()
                    })
                    .collect()
            };
            let refraction = c["refraction"].as_object().map(|r| {
                (
                    r["pressure_hpa"].as_f64().unwrap() / 10.0,
                    r["temperature_c"].as_f64().unwrap(),
                )
            });
            Case {
                name: c["name"].as_str().unwrap().to_string(),
                lat: f(c, "lat_deg").to_radians(),
                lon: f(c, "lon_deg").to_radians(),
                height_m: f(c, "height_m"),
                tilt: Tilt::from_degrees(f(c, "tilt_roll_deg"), f(c, "tilt_pitch_deg")),
                azimuth: f(c, "azimuth_deg").to_radians(),
                mount: Mount::from_degrees(
                    f(c, "mount_roll_deg"),
                    f(c, "mount_pitch_deg"),
                    f(c, "mount_yaw_deg"),
                ),
                eop_table: c["eop_table"].as_str().map(str::to_string),
                refraction,
                deflection_rad: f(c, "deflection_rad"),
                frames: frames("q"),
                frames_nodefl: frames("q_nodefl"),
                frames_matrix: frames("q_matrix"),
            }
        })
        .collect()
}

impl Case {
    fn reducer(&self) -> Reducer {
        let finals = self.eop_table.as_deref().unwrap_or(FINALS);
        let earth = Earth::new(EopTable::from_files(finals, Some(LEAPS)).unwrap());
        let refraction = match self.refraction {
            None => Refraction::None,
            Some((pressure_kpa, temperature_c)) => Refraction::Bennett {
                pressure_kpa,
                temperature_c,
            },
        };
        Reducer::new(earth, refraction).unwrap()
    }

    /// Errors (arcsec) of latitude, longitude and azimuth of starfix's fix of `frames`.
    fn fix_errors(&self, red: &Reducer, frames: &[Frame]) -> [f64; 3] {
        let mut cfg = FixConfig::new(self.mount, ErrorSpec::paper_table1());
        cfg.height_m = self.height_m;
        let tilts = vec![self.tilt; frames.len()];
        let fix = solve_window(red, &cfg, frames, &tilts).unwrap();
        assert!(fix.rejected.is_empty(), "{}: frames rejected", self.name);
        let s: Solution = fix.solution;
        let wrap = |a: f64| {
            (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        };
        [
            (s.lat - self.lat) / ARCSEC,
            wrap(s.lon - self.lon) / ARCSEC,
            wrap(s.azimuth - self.azimuth) / ARCSEC,
        ]
    }

    /// Largest angle (arcsec) between starfix's forward model (`tracker_report` at the true
    /// attitude) and the ERFA-derived quaternions, over the first, middle and last frames.
    fn forward_model_gap(&self, red: &Reducer, frames: &[Frame]) -> f64 {
        let c_s_e = forward(self.lat, self.lon, &self.tilt, self.azimuth, &self.mount);
        let site = Site {
            lat_rad: self.lat,
            lon_rad: self.lon,
            height_m: self.height_m,
        };
        [0, frames.len() / 2, frames.len() - 1]
            .iter()
            .map(|&k| {
                let fr = &frames[k];
                let ours = tracker_report(red, fr.time, &c_s_e, &site).unwrap();
                angle(&ours, &fr.c_s_i) / ARCSEC
            })
            .fold(0.0, f64::max)
    }
}

fn angle(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    rotation::log(&(a.inverse() * b)).norm()
}

/// The uncorrected solve is tens of arcseconds off (aberration alone is up to 20.5″), so the
/// check has teeth: prints it, with every residual.
#[test]
fn starfix_recovers_the_erfa_sky() {
    let cases = cases();
    assert!(cases.len() >= 5);
    for c in cases.iter().filter(|c| c.refraction.is_none()) {
        let red = c.reducer();
        let e = c.fix_errors(&red, &c.frames);
        let e0 = c.fix_errors(&red, &c.frames_nodefl);
        let gap = c.forward_model_gap(&red, &c.frames);
        let gap0 = c.forward_model_gap(&red, &c.frames_nodefl);
        let em = c.fix_errors(&red, &c.frames_matrix);
        let gapm = c.forward_model_gap(&red, &c.frames_matrix);
        println!(
            "{}: ERFA matrix route: fix − truth {em:.6?}″, tracker_report vs it {gapm:.6}″",
            c.name
        );
        println!(
            "{}: fix − truth (lat, lon, az) {e:.5?}″; without deflection {e0:.5?}″; \
             tracker_report vs ERFA {gap:.5}″ ({gap0:.5}″ without deflection; ERFA's \
             deflection here {:.5}″)",
            c.name,
            c.deflection_rad / ARCSEC
        );
        for (what, (v, v0)) in ["latitude", "longitude", "azimuth"]
            .iter()
            .zip(e.iter().zip(&e0))
        {
            assert!(v.abs() <= BOUND_AS, "{}: {what} off by {v}″", c.name);
            assert!(
                v0.abs() <= BOUND_NODEFL_AS,
                "{}: {what} off by {v0}″ without deflection",
                c.name
            );
        }
        for (what, v) in ["latitude", "longitude", "azimuth"].iter().zip(&em) {
            assert!(
                v.abs() <= BOUND_MATRIX_AS,
                "{}: {what} off by {v}″ against ERFA's matrix route",
                c.name
            );
        }
        assert!(
            gapm <= BOUND_PATTERN_AS,
            "{}: tracker_report {gapm}″ from ERFA's matrix route",
            c.name
        );
        // The forward model differs from ERFA's observed places by the deflection it leaves
        // out, plus the ~1 mas field-placement term of the module doc.
        assert!(
            gap <= c.deflection_rad / ARCSEC + 0.002,
            "{}: tracker_report {gap}″ from ERFA",
            c.name
        );
        assert!(
            gap0 <= 0.002,
            "{}: tracker_report {gap0}″ from ERFA without deflection",
            c.name
        );
    }
}

/// ERFA's refraction (`refco`, 1010 hPa, 10 °C, dry, 0.55 µm) against starfix's Bennett at the
/// same pressure and temperature, with a 30° off-zenith mount: measured and printed; bounded
/// only by Bennett's stated accuracy.
#[test]
fn bennett_against_erfa_refraction() {
    let c = cases()
        .into_iter()
        .find(|c| c.refraction.is_some())
        .unwrap();
    let red = c.reducer();
    let e = c.fix_errors(&red, &c.frames);
    let gap = c.forward_model_gap(&red, &c.frames);
    println!(
        "{}: fix − truth (lat, lon, az) {e:.4?}″; tracker_report (Bennett) vs ERFA {gap:.4}″",
        c.name
    );
    for v in e {
        assert!(v.abs() <= BOUND_BENNETT_AS, "{}: {v}″", c.name);
    }
}

/// A synthetic-EOP case solved with one Earth-orientation convention broken in starfix's input
/// (the table rewritten): how far the fix moves. Each must be far outside the 0.005″ bound,
/// so the check would catch that error in the code.
fn broken_eop_error(c: &Case, xp: f64, yp: f64, dut1: f64, dx_mas: f64, dy_mas: f64) -> f64 {
    let table = c.eop_table.as_deref().unwrap();
    let mut text = String::new();
    for line in table.lines() {
        // Columns per ReadMe.finals2000A (1-based, inclusive), as the script writes them.
        let mut l = line.to_string();
        l.replace_range(18..27, &format!("{xp:9.6}"));
        l.replace_range(37..46, &format!("{yp:9.6}"));
        l.replace_range(58..68, &format!("{dut1:10.7}"));
        l.replace_range(97..106, &format!("{dx_mas:9.3}"));
        l.replace_range(116..125, &format!("{dy_mas:9.3}"));
        text.push_str(&l);
        text.push('\n');
    }
    let earth = Earth::new(EopTable::from_files(&text, Some(LEAPS)).unwrap());
    let red = Reducer::new(earth, Refraction::None).unwrap();
    let e = c.fix_errors(&red, &c.frames_nodefl);
    e.iter().map(|v| v.abs()).fold(0.0, f64::max)
}

#[test]
fn the_check_detects_broken_earth_orientation() {
    let doc: Value = serde_json::from_str(DATA).unwrap();
    let eop = &doc["synthetic_eop"];
    let (xp, yp, dut1, dx, dy) = (
        f(eop, "xp"),
        f(eop, "yp"),
        f(eop, "dut1"),
        f(eop, "dx_mas"),
        f(eop, "dy_mas"),
    );
    let cases = cases();
    let c = cases.iter().find(|c| c.eop_table.is_some()).unwrap();
    // The unbroken table reproduces the truth (the main test's bound).
    let ok = broken_eop_error(c, xp, yp, dut1, dx, dy);
    assert!(ok <= BOUND_NODEFL_AS, "unbroken table: {ok}″");
    // Polar motion with the wrong sign: the plumb line moves by 2 |(xp, yp)| ≈ 1.2″.
    let pm = broken_eop_error(c, -xp, -yp, dut1, dx, dy);
    // CIP offsets with the wrong sign: 2 × 75 mas on the pole.
    let cip = broken_eop_error(c, xp, yp, dut1, -dx, -dy);
    // UTC used for UT1: 0.65 s of Earth rotation, 9.8″ along the equator.
    let ut1 = broken_eop_error(c, xp, yp, 0.0, dx, dy);
    println!("broken EOP: polar-motion sign {pm:.4}″, dX/dY sign {cip:.4}″, UT1 = UTC {ut1:.4}″");
    assert!(pm > 0.5, "polar-motion sign error moved the fix by {pm}″");
    assert!(cip > 0.05, "dX/dY sign error moved the fix by {cip}″");
    assert!(ut1 > 5.0, "UTC for UT1 moved the fix by {ut1}″");
}

/// The check can fail: a tracker quaternion from the wrong convention (its conjugate, i.e.
/// `C_i^s` sent as `C_s^i`) or stamped one second late (one second is 15″ of longitude) is
/// far outside the bound.
#[test]
fn the_check_detects_convention_errors() {
    let c = cases().into_iter().next().unwrap();
    let red = c.reducer();
    let late: Vec<Frame> = c
        .frames
        .iter()
        .map(|fr| Frame {
            time: red.earth().leaps().add_seconds(fr.time, 1.0).unwrap(),
            c_s_i: fr.c_s_i,
        })
        .collect();
    let e = c.fix_errors(&red, &late);
    assert!(
        e[1].abs() > 10.0,
        "one second late moved longitude by {}″",
        e[1]
    );
    let mut cfg = FixConfig::new(c.mount, ErrorSpec::paper_table1());
    cfg.height_m = c.height_m;
    let conj: Vec<Frame> = c
        .frames
        .iter()
        .map(|fr| Frame {
            time: fr.time,
            c_s_i: fr.c_s_i.inverse(),
        })
        .collect();
    let tilts = vec![c.tilt; conj.len()];
    if let Ok(fix) = solve_window(&red, &cfg, &conj, &tilts) {
        let d = (fix.solution.lat - c.lat).abs() + (fix.solution.lon - c.lon).abs();
        assert!(d > 1e-3, "a conjugated quaternion solved to the truth");
    }
}
