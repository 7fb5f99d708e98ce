//! Covariance of the solve: equations 21–22 at the paper's attitude, Monte Carlo agreement
//! elsewhere (Fig. 5 behaviour), positive semi-definiteness, and the consistency statistic.

use fusion::budget;
use fusion::covariance::{self, Averaging, Consistency, ErrorSpec, Inconsistency, Rig, Source};
use fusion::karcher;
use fusion::solver::Mount;
use fusion::tilt::Tilt;
use fusion::units::ARCSEC;
use nalgebra::{SymmetricEigen, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

const RE: f64 = 6_378_137.0;

fn rig(lat: f64, roll: f64, pitch: f64, az: f64, mount: Mount) -> Rig {
    Rig {
        lat: lat.to_radians(),
        lon: 50f64.to_radians(),
        azimuth: az.to_radians(),
        tilt: Tilt::from_degrees(roll, pitch),
        mount,
    }
}

#[test]
fn level_zenith_azimuth_zero_is_equations_21_22_with_averaging() {
    let spec = ErrorSpec::paper_table1();
    let (n, m) = (300.0, 1200.0);
    let avg = Averaging {
        frames: 300,
        samples: 1200,
    };
    let r = rig(35.0, 0.0, 0.0, 0.0, Mount::zenith());
    let p = covariance::propagate(&r, &spec, avg).unwrap();
    // Eq. 21 with the white terms divided by the window (§4): σc²/N, σa²/M; σe, σg biases.
    let se = 0.01f64.to_radians();
    let sc = 15.0 * ARCSEC;
    let sb = 100.0 * ARCSEC;
    let (sa, sg) = (100e-6, 50e-6);
    let tilt_var = se * se + sc * sc / n + sa * sa / m + sg * sg;
    let omega = std::f64::consts::TAU / 86_164.090_5; // sidereal day, textbook value
    let phi = 35f64.to_radians();
    let var_n = RE * RE * tilt_var;
    // Eq. 22.
    let var_e = var_n + (RE * phi.cos() * omega * 0.5).powi(2);
    // Azimuth: a rotation δn of the local frame gives dψ = −δn_z − tan φ δn_x (from
    // C_n^e(φ+dφ, λ+dλ) = C_n^e (I + [(cos φ dλ, −dφ, −sin φ dλ)×])); the clock is a pure dλ
    // and leaves ψ alone; δn_z collects σb/√N and the vertical misalignment σe.
    let var_az = sb * sb / n + se * se + phi.tan().powi(2) * tilt_var;
    let c = p.total;
    assert!(
        (c[(0, 0)] / var_n - 1.0).abs() < 1e-6,
        "{} {}",
        c[(0, 0)],
        var_n
    );
    assert!(
        (c[(1, 1)] / var_e - 1.0).abs() < 1e-6,
        "{} {}",
        c[(1, 1)],
        var_e
    );
    assert!(
        (c[(2, 2)] / var_az - 1.0).abs() < 1e-6,
        "{} {}",
        c[(2, 2)],
        var_az
    );
    assert!(c[(0, 1)].abs() < 1e-6 * var_n);
    // σb does not reach the position at the zenith (Table 2 row σb = 0).
    let roll = p.source(Source::TrackerRoll);
    assert!(roll[(0, 0)] < 1e-12 && roll[(1, 1)] < 1e-12);
}

#[test]
fn matches_monte_carlo_at_a_tilted_attitude() {
    // Roll 10°, pitch 5°, azimuth 60°: σb now couples into position (Fig. 5).
    let r = rig(35.0, 10.0, 5.0, 60.0, Mount::zenith());
    let spec = ErrorSpec::paper_table1();
    let avg = Averaging {
        frames: 3,
        samples: 3,
    };
    let rows = budget::with_monte_carlo(&r, &spec, avg, 10_000, 41).unwrap();
    for row in &rows {
        let (n, e) = row.mc.unwrap();
        // 10 000 runs: the RMS has a relative 1σ of 0.7 %; 3 % is > 4σ.
        for (mc, an, what) in [(n, row.sigma_n_m, "N"), (e, row.sigma_e_m, "E")] {
            if an < 1.0 {
                assert!(mc < 1.0, "{} {what}: MC {mc} vs {an}", row.name());
            } else {
                assert!(
                    (mc / an - 1.0).abs() < 0.03,
                    "{} {what}: MC {mc} vs {an}",
                    row.name()
                );
            }
        }
    }
    let roll = rows
        .iter()
        .find(|r| r.source == Some(Source::TrackerRoll))
        .unwrap();
    // At zero tilt this row is 0; tilted ~11°, σb/√3 ≈ 58″ reaches the position:
    // ≈ RE · 58″ · sin(11°) ≈ 340 m, order of magnitude.
    assert!(roll.sigma_n_m.hypot(roll.sigma_e_m) > 100.0);
}

#[test]
fn fig5_behaviour_roll_and_pitch_grow_the_error_and_azimuth_swaps_it() {
    let spec = ErrorSpec::paper_table1();
    let one = Averaging {
        frames: 1,
        samples: 1,
    };
    let level = rig(35.0, 0.0, 0.0, 0.0, Mount::zenith());
    let base = covariance::propagate(&level, &spec, one).unwrap().total;
    let rolled = covariance::propagate(&rig(35.0, 30.0, 0.0, 0.0, Mount::zenith()), &spec, one)
        .unwrap()
        .total;
    let pitched = covariance::propagate(&rig(35.0, 0.0, 30.0, 0.0, Mount::zenith()), &spec, one)
        .unwrap()
        .total;
    assert!(rolled.trace() > base.trace() * 1.1);
    assert!(pitched.trace() > base.trace() * 1.1);
    // Azimuth sweep at roll 10°, pitch 15° (the paper's lower panel): σN and σE oscillate and
    // roughly trade places a quarter turn later.
    let pts = budget::sweep(
        &rig(35.0, 10.0, 15.0, 0.0, Mount::zenith()),
        &spec,
        one,
        budget::Axis::Azimuth,
        &[0.0, 90.0],
    )
    .unwrap();
    let d0 = pts[0].sigma_n_m - pts[0].sigma_e_m;
    let d90 = pts[1].sigma_n_m - pts[1].sigma_e_m;
    assert!(d0 * d90 < 0.0, "{pts:?}");
}

#[test]
fn consistency_flags_noise_worse_than_configured() {
    let sigma = Vector3::new(15.0, 15.0, 100.0) * ARCSEC;
    let mut rng = StdRng::seed_from_u64(4);
    let c = UnitQuaternion::from_scaled_axis(Vector3::new(0.1, 0.2, 0.3));
    let window = |scale: f64, rng: &mut StdRng| -> Vec<UnitQuaternion<f64>> {
        (0..300)
            .map(|_| {
                let d = Vector3::from_fn(|i, _| rng.sample::<f64, _>(StandardNormal) * sigma[i]);
                c * UnitQuaternion::from_scaled_axis(d * scale)
            })
            .collect()
    };
    let cfg = karcher::Config {
        sigma: Some(sigma),
        ..karcher::Config::default()
    };
    let honest = karcher::mean(&window(1.0, &mut rng), &cfg).unwrap();
    let t = Consistency::test(honest.chi2.unwrap(), 3 * (honest.used - 1)).unwrap();
    assert_eq!(t.flag, None, "{t:?}");
    let noisy = karcher::mean(&window(2.0, &mut rng), &cfg).unwrap();
    let t = Consistency::test(noisy.chi2.unwrap(), 3 * (noisy.used - 1)).unwrap();
    assert_eq!(t.flag, Some(Inconsistency::ScatterTooLarge));
}

#[test]
fn empirical_white_equals_model_when_scatter_is_the_spec() {
    let r = rig(
        20.0,
        7.0,
        -4.0,
        200.0,
        Mount::from_degrees(180.0, 30.0, 0.0),
    );
    let mut spec = ErrorSpec::paper_table1();
    spec.alignment_deg = 0.0;
    spec.gravity_ug = 0.0;
    spec.clock_s = 0.0;
    let avg = Averaging {
        frames: 300,
        samples: 300,
    };
    let p = covariance::propagate(&r, &spec, avg).unwrap();
    let emp = covariance::empirical_white(
        &p.jacobian,
        &spec.tracker_sigma_rad(),
        [spec.accel_rad(), spec.accel_rad()],
        avg,
    );
    assert!((emp - p.total).amax() < 1e-9 * p.total.amax());
}

#[test]
fn bad_specs_and_windows_are_errors() {
    let r = rig(35.0, 0.0, 0.0, 0.0, Mount::zenith());
    let mut spec = ErrorSpec::paper_table1();
    spec.accel_ug = f64::NAN;
    let avg = Averaging {
        frames: 1,
        samples: 1,
    };
    assert!(covariance::propagate(&r, &spec, avg).is_err());
    spec.accel_ug = -1.0;
    assert!(covariance::propagate(&r, &spec, avg).is_err());
    let zero = Averaging {
        frames: 0,
        samples: 1,
    };
    assert!(covariance::propagate(&r, &ErrorSpec::paper_table1(), zero).is_err());
}

proptest! {
    #[test]
    fn covariance_is_symmetric_positive_semidefinite(
        lat in -80.0f64..80.0,
        roll in -60.0f64..60.0,
        pitch in -60.0f64..60.0,
        az in 0.0f64..360.0,
        mount_pitch in -40.0f64..40.0,
        frames in 1usize..500,
    ) {
        let r = rig(lat, roll, pitch, az, Mount::from_degrees(180.0, mount_pitch, 10.0));
        let p = covariance::propagate(
            &r,
            &ErrorSpec::paper_table1(),
            Averaging { frames, samples: frames },
        )
        .unwrap();
        for c in p.per_source.iter().map(|(_, c)| *c).chain([p.total]) {
            prop_assert!((c - c.transpose()).amax() == 0.0);
            let eig = SymmetricEigen::new(c).eigenvalues;
            prop_assert!(eig.min() >= -1e-9 * c.amax().max(1e-30), "{eig:?}");
        }
    }
}
