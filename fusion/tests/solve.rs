//! The solve (eq. 12) at any attitude and mount, rotations (proptest), tilt conventions and
//! bad input.

use std::f64::consts::{PI, TAU};

use fusion::rotation::{self, EulerZyx};
use fusion::solver::{self, Deflection, Mount};
use fusion::tilt::{self, Convention, Slopes, Tilt};
use fusion::units::ARCSEC;
use fusion::Error;
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

fn ang_diff(a: f64, b: f64) -> f64 {
    solver::wrap_pi(a - b).abs()
}

proptest! {
    #[test]
    fn rotations_stay_orthonormal(
        x in -3.0f64..3.0, y in -3.0f64..3.0, z in -3.0f64..3.0,
        r in -PI..PI, p in -1.5f64..1.5, w in -PI..PI,
    ) {
        let v = Vector3::new(x, y, z);
        let e = EulerZyx { roll: r, pitch: p, yaw: w }.to_rotation();
        for m in [rotation::exp(&v), e, rotation::exp(&v) * e, rotation::rx(x) * rotation::ry(y) * rotation::rz(z)] {
            let m = m.matrix();
            prop_assert!((m.transpose() * m - Matrix3::identity()).amax() < 1e-14);
            prop_assert!((m.determinant() - 1.0).abs() < 1e-14);
        }
        // Quaternion round trip through the validated reader.
        let q = rotation::to_quaternion(&e);
        let back = rotation::from_quaternion(q).unwrap();
        prop_assert!((back.matrix() - e.matrix()).amax() < 1e-14);
        // Euler round trip away from gimbal lock.
        let ee = EulerZyx::from_rotation(&e);
        prop_assert!((ee.roll - r).abs() < 1e-9 && (ee.pitch - p).abs() < 1e-9 && ang_diff(ee.yaw, w) < 1e-9);
    }

    #[test]
    fn forward_then_solve_is_identity_at_any_attitude(
        lat in -85.0f64..85.0, lon in -180.0f64..180.0, az in 0.0f64..360.0,
        roll in -75.0f64..75.0, pitch in -75.0f64..75.0,
        m_roll in -180.0f64..180.0, m_pitch in -60.0f64..60.0, m_yaw in -180.0f64..180.0,
    ) {
        let mount = Mount::from_degrees(m_roll, m_pitch, m_yaw);
        let tilt = Tilt::from_degrees(roll, pitch);
        let (lat, lon, az) = (lat.to_radians(), lon.to_radians(), az.to_radians());
        let c = solver::forward(lat, lon, &tilt, az, &mount);
        let s = solver::solve(&c, &tilt, &mount).unwrap();
        // 1e-12 rad = 0.2 µas.
        prop_assert!((s.lat - lat).abs() < 1e-12);
        prop_assert!(ang_diff(s.lon, lon) < 1e-12 / lat.cos());
        prop_assert!(ang_diff(s.azimuth, az) < 1e-12 / lat.cos());
        prop_assert!((0.0..TAU).contains(&s.azimuth));
        prop_assert!(s.lon > -PI && s.lon <= PI);
    }

    #[test]
    fn slopes_euler_conversions_are_exact(roll in -85.0f64..85.0, pitch in -85.0f64..85.0) {
        let t = Tilt::from_degrees(roll, pitch);
        let s = t.to_slopes().unwrap();
        let back = tilt::to_tilt(Convention::Slopes, s.first, s.second).unwrap();
        prop_assert!((back.roll - t.roll).abs() < 1e-12 && (back.pitch - t.pitch).abs() < 1e-12);
        // Both conventions describe the same specific-force direction.
        let a = t.specific_force();
        prop_assert!((s.first - a.x.asin()).abs() < 1e-14);
        prop_assert!((s.second - (-a.y).asin()).abs() < 1e-14);
    }
}

#[test]
fn body_x_azimuth_is_clockwise_from_north() {
    // Level rig, body +x pointing east: azimuth 90°.
    let (lat, lon) = (0.6, -2.0);
    let mount = Mount::zenith();
    let level = Tilt::from_degrees(0.0, 0.0);
    let c = solver::forward(lat, lon, &level, PI / 2.0, &mount);
    // Body +x in ECEF is the local east (−sin λ, cos λ, 0).
    let x_e = c * mount.c_s_b.inverse() * Vector3::x();
    assert!((x_e - Vector3::new(-lon.sin(), lon.cos(), 0.0)).norm() < 1e-15);
    let s = solver::solve(&c, &level, &mount).unwrap();
    assert!((s.azimuth - PI / 2.0).abs() < 1e-15);
}

#[test]
fn mount_and_tilt_that_are_wrong_move_the_answer() {
    // The solve uses what it is told: a 1″ pitch error of the inclinometer moves latitude by
    // 1″ at azimuth 0 (body +x north: pitching up tilts the sensed zenith south).
    let lat = 0.7;
    let mount = Mount::from_degrees(180.0, 30.0, 0.0);
    let t = Tilt::from_degrees(3.0, -2.0);
    let c = solver::forward(lat, 0.3, &t, 0.0, &mount);
    let wrong = Tilt {
        roll: t.roll,
        pitch: t.pitch + ARCSEC,
    };
    let s = solver::solve(&c, &wrong, &mount).unwrap();
    assert!(
        ((s.lat - lat).abs() / ARCSEC - 1.0).abs() < 0.01,
        "{}",
        (s.lat - lat) / ARCSEC
    );
}

#[test]
fn geodetic_from_deflection() {
    let lat = 35f64.to_radians();
    let c = solver::forward(
        lat,
        0.5,
        &Tilt::from_degrees(0.0, 0.0),
        1.0,
        &Mount::zenith(),
    );
    let s = solver::solve(&c, &Tilt::from_degrees(0.0, 0.0), &Mount::zenith()).unwrap();
    let d = Deflection::from_arcsec(10.0, -20.0);
    let g = d.geodetic(&s);
    assert!(((s.lat - g.lat) / ARCSEC - 10.0).abs() < 1e-9);
    assert!(((s.lon - g.lon) * lat.cos() / ARCSEC + 20.0).abs() < 1e-9);
    assert!(((s.azimuth - g.azimuth) / ARCSEC + 20.0 * lat.tan()).abs() < 1e-9);
}

#[test]
fn bad_input_is_a_typed_error() {
    let mount = Mount::zenith();
    let c = solver::forward(0.5, 0.5, &Tilt::from_degrees(0.0, 0.0), 0.0, &mount);
    for t in [
        Tilt::from_degrees(95.0, 0.0),
        Tilt::from_degrees(0.0, 90.0),
        Tilt {
            roll: f64::NAN,
            pitch: 0.0,
        },
    ] {
        assert!(matches!(
            solver::solve(&c, &t, &mount),
            Err(Error::InvalidInput { what: "tilt", .. })
        ));
    }
    let nan = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_element(f64::NAN));
    assert!(solver::solve(&nan, &Tilt::from_degrees(0.0, 0.0), &mount).is_err());
    // At a pole longitude is undefined: an error, not a number.
    let pole = solver::forward(PI / 2.0, 0.0, &Tilt::from_degrees(0.0, 0.0), 0.0, &mount);
    assert!(solver::solve(&pole, &Tilt::from_degrees(0.0, 0.0), &mount).is_err());
    assert!(Slopes::from_degrees(70.0, 30.0).to_tilt().is_err());
    assert!(rotation::from_quaternion([0.9, 0.0, 0.0, 0.0]).is_err());
    assert!(rotation::from_quaternion([f64::INFINITY, 0.0, 0.0, 0.0]).is_err());
    assert!(tilt::average(&[Tilt::from_degrees(0.0, 100.0)]).is_err());
}

#[test]
fn tilt_average_of_a_symmetric_pair_is_the_middle() {
    let m = tilt::average(&[Tilt::from_degrees(10.0, 5.0), Tilt::from_degrees(12.0, 5.0)]).unwrap();
    assert_eq!(m.samples, 2);
    // The mean of the unit specific forces (sin θ, −sin φ cos θ, −cos φ cos θ) of φ = 10°, 12°
    // and θ = 5° lies at φ = 11° exactly; its y-z part shrinks by cos 1°, so
    // θ = asin(sin 5° / √(sin²5° + cos²5° cos²1°)).
    assert!((m.tilt.roll - 11f64.to_radians()).abs() < 1e-12);
    let (s5, c5, c1) = (
        5f64.to_radians().sin(),
        5f64.to_radians().cos(),
        1f64.to_radians().cos(),
    );
    let pitch = (s5 / (s5 * s5 + c5 * c5 * c1 * c1).sqrt()).asin();
    assert!((m.tilt.pitch - pitch).abs() < 1e-12);
}

mod window {
    //! `fix::solve_window` on a noise-free rig simulated at star level (h2's
    //! `starfield::tracker_report`), with faults, and its typed errors.

    use fusion::correct::Reducer;
    use fusion::covariance::ErrorSpec;
    use fusion::fix::{self, FixConfig, Frame};
    use fusion::sky::{Refraction, Site};
    use fusion::solver::{forward, wrap_pi, Deflection, Mount};
    use fusion::starfield::tracker_report;
    use fusion::tilt::Tilt;
    use fusion::units::ARCSEC;
    use fusion::{Error, Utc};
    use nalgebra::{Rotation3, Vector3};

    fn reducer() -> Reducer {
        starfix_testkit::reducer(Refraction::Bennett {
            pressure_kpa: 101.0,
            temperature_c: 10.0,
        })
    }

    struct Truth {
        lat: f64,
        lon: f64,
        az: f64,
        tilt: Tilt,
        mount: Mount,
    }

    fn window(red: &Reducer, t: &Truth, n: usize) -> Vec<Frame> {
        let start = Utc::from_calendar(2024, 6, 15, 43_200.0).unwrap();
        let c = forward(t.lat, t.lon, &t.tilt, t.az, &t.mount);
        let site = Site {
            lat_rad: t.lat,
            lon_rad: t.lon,
            height_m: 0.0,
        };
        (0..n)
            .map(|k| {
                let time = red
                    .earth()
                    .leaps()
                    .add_seconds(start, 0.2 * k as f64)
                    .unwrap();
                Frame {
                    time,
                    c_s_i: tracker_report(red, time, &c, &site).unwrap(),
                }
            })
            .collect()
    }

    fn truth() -> Truth {
        Truth {
            lat: 35f64.to_radians(),
            lon: 50f64.to_radians(),
            az: 1.0,
            tilt: Tilt::from_degrees(12.0, -5.0),
            mount: Mount::from_degrees(180.0, 30.0, 0.0),
        }
    }

    #[test]
    fn noise_free_tilted_off_zenith_rig_within_a_hundredth_of_an_arcsecond() {
        let red = reducer();
        let t = truth();
        let frames = window(&red, &t, 60);
        let mut cfg = FixConfig::new(t.mount, ErrorSpec::paper_table1());
        cfg.deflection = Some(Deflection::from_arcsec(10.0, -20.0));
        let tilts = vec![t.tilt; 30];
        let f = fix::solve_window(&red, &cfg, &frames, &tilts).unwrap();
        let e = [
            (f.solution.lat - t.lat) / ARCSEC,
            wrap_pi(f.solution.lon - t.lon) / ARCSEC,
            wrap_pi(f.solution.azimuth - t.az) / ARCSEC,
        ];
        assert!(e.iter().all(|x| x.abs() < 0.01), "{e:?}″");
        assert_eq!((f.frames, f.tilt.samples), (60, 30));
        assert!(f.rejected.is_empty());
        // The corrections were applied (annual aberration alone is up to 20″).
        assert!(f.applied.total_arcsec > 1.0, "{:?}", f.applied);
        let g = f.geodetic.unwrap();
        assert!(((f.solution.lat - g.lat) / ARCSEC - 10.0).abs() < 1e-9);
        // Noise-free: far less scatter than specified.
        assert!(f.scatter.tracker_rad.norm() < 1e-3 * ARCSEC);
        assert!(f.sigmas.north_m > 0.0 && f.cov == f.cov.transpose());
    }

    #[test]
    fn misidentified_fields_and_sign_flips_are_handled() {
        let red = reducer();
        let t = truth();
        let mut frames = window(&red, &t, 100);
        for (i, deg) in [(10usize, 1.0f64), (50, 2.0), (80, 1.5)] {
            frames[i].c_s_i *= Rotation3::new(Vector3::new(0.6, -0.8, 0.0) * deg.to_radians());
        }
        let cfg = FixConfig::new(t.mount, ErrorSpec::paper_table1());
        let f = fix::solve_window(&red, &cfg, &frames, &[t.tilt]).unwrap();
        let idx: Vec<usize> = f.rejected.iter().map(|r| r.index).collect();
        assert_eq!(idx, [10, 50, 80]);
        assert_eq!(f.frames, 97);
        assert!(((f.solution.lat - t.lat) / ARCSEC).abs() < 0.01);
        // A quaternion and its negation are the same frame.
        let q = fusion::rotation::to_quaternion(&frames[0].c_s_i);
        let neg = Frame::from_quaternion(frames[0].time, q.map(|c| -c)).unwrap();
        assert!((neg.c_s_i.matrix() - frames[0].c_s_i.matrix()).amax() < 1e-15);
    }

    #[test]
    fn bad_windows_are_typed_errors() {
        let red = reducer();
        let t = truth();
        let frames = window(&red, &t, 5);
        let cfg = FixConfig::new(t.mount, ErrorSpec::paper_table1());
        let ok = [t.tilt];
        assert!(matches!(
            fix::solve_window(&red, &cfg, &[], &ok),
            Err(Error::EmptyWindow(_))
        ));
        assert!(matches!(
            fix::solve_window(&red, &cfg, &frames, &[]),
            Err(Error::EmptyWindow(_))
        ));
        assert!(matches!(
            fix::solve_window(&red, &cfg, &frames, &[Tilt::from_degrees(0.0, 95.0)]),
            Err(Error::InvalidInput { what: "tilt", .. })
        ));
        assert!(Frame::from_quaternion(frames[0].time, [f64::NAN, 0.0, 0.0, 1.0]).is_err());
        assert!(Frame::from_quaternion(frames[0].time, [0.7, 0.0, 0.0, 0.0]).is_err());
        let mut nan = frames.clone();
        nan[2].c_s_i = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_element(f64::NAN));
        assert!(fix::solve_window(&red, &cfg, &nan, &ok).is_err());
        let mut late = frames.clone();
        late[0].time = Utc::from_calendar(2199, 1, 1, 0.0).unwrap();
        assert!(matches!(
            fix::solve_window(&red, &cfg, &late, &ok),
            Err(Error::OutsideEop { .. })
        ));
    }
}
