//! A noise-free rig simulated at star level against the real sky: true attitude → star field
//! in the field of view → aberration and refraction forward → Wahba fit → reported attitude
//! (`starfield::tracker_report`), then back through `fix::solve_window` (reduce without a
//! site → Karcher mean → solve → reduce at that site → mean → solve, `position_passes`
//! times). Latitude, longitude and azimuth must come back within 0.01″ with the default two
//! position passes; one pass is printed (it is not enough off the zenith). The same window
//! is also solved through the lowest-level pieces (`Reducer::reduce`, `karcher::mean`,
//! `solver::solve`) as a cross-check of the composition.

use fusion::correct::Reducer;
use fusion::covariance::ErrorSpec;
use fusion::earth::Earth;
use fusion::fix::{self, FixConfig, Frame};
use fusion::karcher;
use fusion::sky::{Refraction, Site};
use fusion::solver::{forward, solve, Mount, Solution};
use fusion::starfield::tracker_report;
use fusion::tilt::Tilt;
use fusion::units::ARCSEC;
use fusion::{Error, Utc};
use nalgebra::{Rotation3, UnitQuaternion, Vector3};

/// The acceptance bound, arcseconds: a corrected fix's latitude, longitude and azimuth.
const BOUND_AS: f64 = 0.01;

fn reducer() -> Reducer {
    starfix_testkit::reducer(Refraction::Bennett {
        pressure_kpa: 101.0,
        temperature_c: 10.0,
    })
}

/// A rig: its true position, tilt, azimuth and mount.
struct Rig {
    lat_deg: f64,
    lon_deg: f64,
    height_m: f64,
    tilt: Tilt,
    azimuth_deg: f64,
    mount: Mount,
}

impl Rig {
    fn c_s_e(&self) -> Rotation3<f64> {
        forward(
            self.lat_deg.to_radians(),
            self.lon_deg.to_radians(),
            &self.tilt,
            self.azimuth_deg.to_radians(),
            &self.mount,
        )
    }
    fn site(&self) -> Site {
        Site {
            lat_rad: self.lat_deg.to_radians(),
            lon_rad: self.lon_deg.to_radians(),
            height_m: self.height_m,
        }
    }
}

/// 300 frames at 5 Hz from `start`, time-stamped the way a tracker sends them (POSIX µs plus
/// the leap flag) and read back through `Utc::from_posix_micros`.
fn frames(red: &Reducer, rig: &Rig, start: Utc) -> Vec<(Utc, Rotation3<f64>)> {
    let leaps = red.earth().leaps();
    (0..300)
        .map(|k| {
            let t = leaps.add_seconds(start, 0.2 * k as f64).unwrap();
            let (us, leap) = t.to_posix_micros();
            let t = Utc::from_posix_micros(us, leap).unwrap();
            (
                t,
                tracker_report(red, t, &rig.c_s_e(), &rig.site()).unwrap(),
            )
        })
        .collect()
}

/// The fix: `passes` reductions at the previous solution's position after the first,
/// site-less one.
fn fix(red: &Reducer, rig: &Rig, frames: &[(Utc, Rotation3<f64>)], passes: usize) -> Solution {
    let mean = |site: Option<&Site>| {
        let q: Vec<UnitQuaternion<f64>> = frames
            .iter()
            .map(|(t, r)| UnitQuaternion::from_rotation_matrix(&red.reduce(*t, r, site).unwrap()))
            .collect();
        let m = karcher::mean(&q, &karcher::Config::default()).unwrap();
        assert!(m.rejected.is_empty());
        m.mean.to_rotation_matrix()
    };
    let mut s = solve(&mean(None), &rig.tilt, &rig.mount).unwrap();
    for _ in 0..passes {
        let site = Site {
            lat_rad: s.lat,
            lon_rad: s.lon,
            height_m: rig.height_m,
        };
        s = solve(&mean(Some(&site)), &rig.tilt, &rig.mount).unwrap();
    }
    s
}

/// Errors (arcsec) of latitude, longitude and azimuth.
fn errors(rig: &Rig, s: &Solution) -> [f64; 3] {
    let wrap = |a: f64| {
        (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    };
    [
        (s.lat - rig.lat_deg.to_radians()) / ARCSEC,
        wrap(s.lon - rig.lon_deg.to_radians()) / ARCSEC,
        wrap(s.azimuth - rig.azimuth_deg.to_radians()) / ARCSEC,
    ]
}

fn check(name: &str, rig: &Rig, start: Utc) {
    let red = reducer();
    let f = frames(&red, rig, start);
    // Without any correction the solve is off by up to ~40″: the test can fail.
    let c_e_i = red.earth().c_e_i(f[0].0).unwrap();
    let raw = solve(&(c_e_i.inverse() * f[0].1), &rig.tilt, &rig.mount).unwrap();
    let raw_err = errors(rig, &raw);
    let one = errors(rig, &fix(&red, rig, &f, 1));
    let two = errors(rig, &fix(&red, rig, &f, 2));
    // The library's composition, with its default of two position passes.
    let cfg = FixConfig {
        height_m: rig.height_m,
        ..FixConfig::new(rig.mount, ErrorSpec::paper_table1())
    };
    assert_eq!(cfg.position_passes, 2);
    let window: Vec<Frame> = f
        .iter()
        .map(|&(time, c_s_i)| Frame { time, c_s_i })
        .collect();
    let lib = fix::solve_window(&red, &cfg, &window, &[rig.tilt; 10]).unwrap();
    assert!(lib.rejected.is_empty());
    let lib = errors(rig, &lib.solution);
    println!(
        "{name}: uncorrected {raw_err:.3?}″, one position pass {one:.5?}″, two {two:.6?}″, fix::solve_window {lib:.6?}″"
    );
    assert!(
        raw_err.iter().any(|e| e.abs() > 1.0),
        "{name}: corrections too small to test"
    );
    for (e, what) in lib
        .iter()
        .chain(&two)
        .zip(["latitude", "longitude", "azimuth"].iter().cycle())
    {
        assert!(e.abs() <= BOUND_AS, "{name}: {what} off by {e}″");
    }
}

fn noon_2024() -> Utc {
    Utc::from_calendar(2024, 6, 15, 12.0 * 3600.0).unwrap()
}

#[test]
fn zenith_level_rig() {
    let rig = Rig {
        lat_deg: 35.0,
        lon_deg: 50.0,
        height_m: 1200.0,
        tilt: Tilt::from_degrees(0.0, 0.0),
        azimuth_deg: 30.0,
        mount: Mount::zenith(),
    };
    check("zenith", &rig, noon_2024());
}

#[test]
fn tilted_rig() {
    let rig = Rig {
        lat_deg: -30.24,
        lon_deg: -70.74,
        height_m: 2200.0,
        tilt: Tilt::from_degrees(12.0, -10.0),
        azimuth_deg: 200.0,
        mount: Mount::zenith(),
    };
    check("tilted 12°/−10°", &rig, noon_2024());
}

#[test]
fn thirty_degree_off_zenith_mount() {
    let rig = Rig {
        lat_deg: 52.0,
        lon_deg: 4.5,
        height_m: 0.0,
        tilt: Tilt::from_degrees(1.0, 2.0),
        azimuth_deg: 75.0,
        mount: Mount::from_degrees(180.0, 30.0, 0.0),
    };
    check(
        "30° off zenith",
        &rig,
        Utc::from_calendar(2021, 3, 20, 3600.0 * 22.5).unwrap(),
    );
}

#[test]
fn both_sides_of_the_2016_leap_second() {
    let rig = Rig {
        lat_deg: 35.0,
        lon_deg: 50.0,
        height_m: 1200.0,
        tilt: Tilt::from_degrees(8.0, 5.0),
        azimuth_deg: 300.0,
        mount: Mount::from_degrees(180.0, 15.0, 0.0),
    };
    // Before (ending in 23:59:60), across it, and after.
    for (name, start) in [
        (
            "before the leap second",
            Utc::from_calendar(2016, 12, 31, 86341.0).unwrap(),
        ),
        (
            "across the leap second",
            Utc::from_calendar(2016, 12, 31, 86371.0).unwrap(),
        ),
        (
            "after the leap second",
            Utc::from_calendar(2017, 1, 1, 0.0).unwrap(),
        ),
    ] {
        check(name, &rig, start);
    }
}

#[test]
fn frames_inside_the_leap_second_are_read_as_23_59_60() {
    let red = reducer();
    let leaps = red.earth().leaps();
    let start = Utc::from_calendar(2016, 12, 31, 86399.9).unwrap();
    let t = leaps.add_seconds(start, 0.5).unwrap();
    assert_eq!((t.mjd, t.to_calendar().second), (57753, 60));
    let (us, leap) = t.to_posix_micros();
    assert!(leap);
    // 2017-01-01T00:00:00.4Z is POSIX 1483228800.4 s: the flagged stamp repeats it.
    assert_eq!(us, 1_483_228_800_400_000);
}

#[test]
fn knot_reuse_ignores_roll_and_matches_the_direct_fit() {
    let red = reducer();
    let rig = Rig {
        lat_deg: 35.0,
        lon_deg: 50.0,
        height_m: 1200.0,
        tilt: Tilt::from_degrees(0.0, 0.0),
        azimuth_deg: 0.0,
        mount: Mount::from_degrees(180.0, 30.0, 0.0),
    };
    let site = rig.site();
    let t = noon_2024();
    // Frames 0.1° apart in roll and 300″ across the boresight (tracker noise is 15–100″)
    // reuse the first frame's knots through their first-order attitude term.
    let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.1f64.to_radians());
    let cross = Rotation3::new(Vector3::new(200.0, -220.0, 0.0) * ARCSEC);
    for (i, truth) in [rig.c_s_e(), rig.c_s_e() * roll, rig.c_s_e() * cross]
        .into_iter()
        .enumerate()
    {
        let rep = tracker_report(&red, t, &truth, &site).unwrap();
        let before = red.knots_computed();
        let cached = red.reduce(t, &rep, Some(&site)).unwrap();
        // The first frame computes the two knots around t; the others reuse them.
        assert_eq!(red.knots_computed() - before, if i == 0 { 2 } else { 0 });
        let direct = red.reduce_direct(t, &rep, Some(&site)).unwrap();
        let e = |r: &Rotation3<f64>| {
            let q = UnitQuaternion::from_rotation_matrix(&(truth.inverse() * r));
            2.0 * q.imag().norm() / ARCSEC
        };
        assert!(e(&cached) < 0.001, "cached {}″", e(&cached));
        assert!(e(&direct) < 0.001, "direct {}″", e(&direct));
    }
}

#[test]
fn applied_magnitudes_follow_the_physics() {
    // A 2° field: the fitted correction is the boresight's own displacement.
    let red = reducer().with_fov_deg(2.0).unwrap();
    let rig = Rig {
        lat_deg: 35.0,
        lon_deg: 50.0,
        height_m: 0.0,
        tilt: Tilt::from_degrees(0.0, 0.0),
        azimuth_deg: 0.0,
        mount: Mount::from_degrees(180.0, 30.0, 0.0),
    };
    let site = rig.site();
    let t = noon_2024();
    let rep = tracker_report(&red, t, &rig.c_s_e(), &site).unwrap();
    let d = red.reduce_detailed(t, &rep, Some(&site)).unwrap().applied;
    let sky = red.sky(t, Some(&site)).unwrap();
    let b = sky.c_e_i * rig.c_s_e() * Vector3::z();
    // Aberration to first order: |v/c × b| radians (v/c ≈ 1e-4: second order 1e-8).
    let annual = sky.v_earth.cross(&b).norm() / ARCSEC;
    assert!(
        (d.annual_arcsec - annual).abs() < 0.01,
        "{} vs {annual}",
        d.annual_arcsec
    );
    let diurnal_total = (sky.v_earth + sky.v_site).cross(&b).norm() / ARCSEC;
    assert!(d.diurnal_arcsec <= 0.32 && d.diurnal_arcsec >= (diurnal_total - annual).abs() - 0.01);
    // Refraction: paper eq. (2) at the boresight's elevation (60°, P = 101 kPa, T = 10 °C,
    // zero-point at the zenith removed), Bennett's cot in arcmin.
    let el = b.dot(&sky.up.unwrap()).asin().to_degrees();
    let cot = |h: f64| 1.0 / (h + 7.31 / (h + 4.4)).to_radians().tan();
    let r = (cot(el) - cot(90.0)) * 60.0; // arcsec (P/101 = 283/(273+T) = 1)
    assert!(
        (d.refraction_arcsec - r).abs() < 0.05,
        "{} vs {r}",
        d.refraction_arcsec
    );
    assert!((30.0..40.0).contains(&r));
}

#[test]
fn bad_input_is_a_typed_error() {
    let red = reducer();
    let t = noon_2024();
    let site = Site {
        lat_rad: 0.6,
        lon_rad: 0.9,
        height_m: 0.0,
    };
    let nan = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_element(f64::NAN));
    assert!(matches!(
        red.reduce(t, &nan, None),
        Err(Error::InvalidInput { .. })
    ));
    let skew = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0,
    ));
    assert!(matches!(
        red.reduce(t, &skew, Some(&site)),
        Err(Error::InvalidInput { .. })
    ));
    let ok = Rotation3::identity();
    let far = Utc::from_calendar(2035, 1, 1, 0.0).unwrap();
    assert!(matches!(
        red.reduce(far, &ok, None),
        Err(Error::OutsideEop { .. })
    ));
    let early = Utc::from_calendar(1972, 6, 1, 0.0).unwrap();
    assert!(matches!(
        red.reduce(early, &ok, None),
        Err(Error::OutsideEop { .. })
    ));
    // 23:59:60 on a day without a leap second.
    let no_leap = Utc::from_calendar(2024, 6, 15, 86400.5).unwrap();
    assert!(matches!(
        red.reduce(no_leap, &ok, None),
        Err(Error::InvalidInput { .. })
    ));
    let bad_site = Site {
        lat_rad: f64::NAN,
        ..site
    };
    assert!(red.reduce(t, &ok, Some(&bad_site)).is_err());
    assert!(tracker_report(&red, t, &nan, &site).is_err());
    assert!(Reducer::new(
        Earth::new(red.earth().eop().clone()),
        Refraction::Bennett {
            pressure_kpa: f64::NAN,
            temperature_c: 10.0
        }
    )
    .is_err());
    // A field of view reaching below the horizon cannot be refracted.
    let down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let c_e_i = red.earth().c_e_i(t).unwrap();
    let up_e = Vector3::new(
        0.6f64.cos() * 0.9f64.cos(),
        0.6f64.cos() * 0.9f64.sin(),
        0.6f64.sin(),
    );
    // An attitude whose boresight points at the nadir.
    let nadir =
        Rotation3::rotation_between(&Vector3::z(), &(-up_e)).unwrap() * down.inverse() * down;
    assert!(matches!(
        red.reduce(t, &(c_e_i * nadir), Some(&site)),
        Err(Error::InvalidInput { .. })
    ));
}
