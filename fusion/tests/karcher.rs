//! Karcher mean on SO(3) (paper eqs. 24–32): convergence for large spreads, sign invariance,
//! robust gating of misidentified star fields.

use fusion::karcher::{self, Config, Gate, RejectReason};
use fusion::rotation::{exp, log_quat};
use fusion::units::ARCSEC;
use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

fn center() -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&exp(&Vector3::new(0.4, -1.1, 2.0)))
}

/// `n` frames about `center` with per-axis 1σ noise `sigma` (radians, sensor frame).
fn frames(n: usize, sigma: Vector3<f64>, seed: u64) -> Vec<UnitQuaternion<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    let c = center();
    (0..n)
        .map(|_| {
            let d = Vector3::new(
                rng.sample::<f64, _>(StandardNormal) * sigma.x,
                rng.sample::<f64, _>(StandardNormal) * sigma.y,
                rng.sample::<f64, _>(StandardNormal) * sigma.z,
            );
            c * UnitQuaternion::from_scaled_axis(d)
        })
        .collect()
}

/// The defining property (eq. 31): the residuals of the mean sum to zero.
fn gradient(mean: &UnitQuaternion<f64>, frames: &[UnitQuaternion<f64>]) -> f64 {
    let inv = mean.inverse();
    frames
        .iter()
        .map(|q| log_quat(&(inv * q)))
        .sum::<Vector3<f64>>()
        .norm()
        / frames.len() as f64
}

#[test]
fn converges_for_spreads_of_tens_of_degrees() {
    for spread_deg in [10.0, 30.0, 50.0] {
        let s = f64::to_radians(spread_deg);
        let f = frames(300, Vector3::repeat(s), 11);
        let cfg = Config {
            gate: None,
            ..Config::default()
        };
        let m = karcher::mean(&f, &cfg).unwrap();
        assert!(gradient(&m.mean, &f) < 1e-12, "spread {spread_deg}°");
        assert!(m.rejected.is_empty());
        // The chordal start and the geodesic mean differ for a wide spread, so iterations ran.
        assert!(m.iterations >= 2, "spread {spread_deg}°: {}", m.iterations);
    }
}

#[test]
fn sign_flips_change_nothing() {
    let f = frames(300, Vector3::new(15.0, 15.0, 100.0) * ARCSEC, 3);
    let flipped: Vec<_> = f
        .iter()
        .enumerate()
        .map(|(i, q)| {
            if i % 3 == 0 {
                UnitQuaternion::new_unchecked(-q.into_inner())
            } else {
                *q
            }
        })
        .collect();
    let a = karcher::mean(&f, &Config::default()).unwrap();
    let b = karcher::mean(&flipped, &Config::default()).unwrap();
    assert!(a.mean.angle_to(&b.mean) < 1e-15);
    assert_eq!(a.used, b.used);
}

#[test]
fn one_percent_outliers_at_one_to_three_degrees_are_rejected() {
    let sigma = Vector3::new(15.0, 15.0, 100.0) * ARCSEC;
    let clean = frames(300, sigma, 5);
    let mut rng = StdRng::seed_from_u64(99);
    let mut dirty = clean.clone();
    let bad = [17usize, 150, 290];
    for (k, &i) in bad.iter().enumerate() {
        // 1°, 2°, 3° about random axes: a misidentified star field.
        let axis = Vector3::new(
            rng.sample::<f64, _>(StandardNormal),
            rng.sample::<f64, _>(StandardNormal),
            rng.sample::<f64, _>(StandardNormal),
        )
        .normalize();
        let angle = ((k + 1) as f64).to_radians();
        dirty[i] *= UnitQuaternion::from_scaled_axis(axis * angle);
    }
    let reference = karcher::mean(
        &clean
            .iter()
            .enumerate()
            .filter(|(i, _)| !bad.contains(i))
            .map(|(_, q)| *q)
            .collect::<Vec<_>>(),
        &Config {
            gate: None,
            ..Config::default()
        },
    )
    .unwrap();
    let m = karcher::mean(&dirty, &Config::default()).unwrap();
    let rejected: Vec<usize> = m.rejected.iter().map(|r| r.index).collect();
    assert_eq!(rejected, bad);
    assert_eq!(m.used, 297);
    for r in &m.rejected {
        let RejectReason::Outlier {
            distance_rad,
            threshold_rad,
        } = r.reason
        else {
            panic!("unexpected reason {:?}", r.reason);
        };
        assert!(distance_rad > threshold_rad && distance_rad > 0.9f64.to_radians());
        assert!(r.reason.to_string().contains("outlier"));
    }
    let moved = m.mean.angle_to(&reference.mean) / ARCSEC;
    assert!(moved < 0.01, "moved {moved}\"");
    // Without the gate the outliers would pull the mean by ~(1+2+3)°/300 ≈ 72″ at most.
    let ungated = karcher::mean(
        &dirty,
        &Config {
            gate: None,
            ..Config::default()
        },
    )
    .unwrap();
    assert!(ungated.mean.angle_to(&reference.mean) / ARCSEC > 1.0);
}

#[test]
fn honest_noise_is_not_rejected_and_scatter_matches() {
    let sigma = Vector3::new(15.0, 15.0, 100.0) * ARCSEC;
    let f = frames(3000, sigma, 8);
    let cfg = Config {
        sigma: Some(sigma),
        ..Config::default()
    };
    let m = karcher::mean(&f, &cfg).unwrap();
    assert!(m.rejected.is_empty(), "{:?}", m.rejected.first());
    for i in 0..3 {
        // Sample sd of 3000 normals: relative 1σ 1.3 %; allow 5 %.
        assert!(
            (m.scatter[i] / sigma[i] - 1.0).abs() < 0.05,
            "{i}: {}",
            m.scatter[i] / sigma[i]
        );
    }
    // χ² with 3(n−1) dof: mean 8997, sd 134.
    let chi2 = m.chi2.unwrap();
    assert!((chi2 - 8997.0).abs() < 5.0 * 134.0, "{chi2}");
}

#[test]
fn noise_free_window_keeps_every_frame() {
    let f = vec![center(); 50];
    let m = karcher::mean(&f, &Config::default()).unwrap();
    assert_eq!(m.used, 50);
    assert!(m.mean.angle_to(&center()) < 1e-15);
}

#[test]
fn empty_and_non_finite_windows_are_errors() {
    assert!(matches!(
        karcher::mean(&[], &Config::default()),
        Err(fusion::Error::EmptyWindow(_))
    ));
    let nan = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
    assert!(matches!(
        karcher::mean(&[center(), nan], &Config::default()),
        Err(fusion::Error::InvalidInput { .. })
    ));
    // A degenerate gate (k = 0, no floor) yields a mean of what is left or a typed error.
    let g = Config {
        gate: Some(Gate {
            k: 0.0,
            floor_rad: 0.0,
            max_passes: 3,
        }),
        ..Config::default()
    };
    let f = frames(11, Vector3::repeat(1e-4), 1);
    let r = karcher::mean(&f, &g);
    assert!(
        matches!(r, Ok(ref m) if m.used >= 1) || matches!(r, Err(fusion::Error::EmptyWindow(_))),
        "{r:?}"
    );
}
