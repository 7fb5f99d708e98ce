//! One window → one fix: reduce each tracker frame to a corrected Earth-fixed attitude,
//! average on SO(3) with outlier gating (paper section 4, eqs. 23–32), average the tilt,
//! solve equation 12, iterate once on the position (diurnal aberration and refraction
//! depend on it), and propagate the error specs through the solve at the actual attitude.

use fusion::correct::{Applied, Reducer, Site};
use fusion::covariance::{self, Averaging, Consistency, ErrorSpec, Rig, Source};
use fusion::karcher::{self, Gate, Mean};
use fusion::rotation::log_quat;
use fusion::solver::{self, Deflection, Mount, Solution};
use fusion::tilt::{self, TiltMean};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::window::{trend, Frame, Sample, Trend};

const AS2R: f64 = std::f64::consts::PI / (180.0 * 3600.0);

/// What the solve of a window yields.
#[derive(Debug, Clone)]
pub struct Solved {
    /// The astronomical solution.
    pub solution: Solution,
    /// Geodetic, when a deflection is configured.
    pub geodetic: Option<solver::Geodetic>,
    /// Covariance of (north m, east m, azimuth rad).
    pub cov: Matrix3<f64>,
    /// The white-noise part of `cov` from the specs.
    pub model_white: Matrix3<f64>,
    /// The white-noise covariance the window's scatter implies.
    pub empirical_white: Matrix3<f64>,
    /// The Karcher mean (used, rejected, scatter, χ²).
    pub mean: Mean,
    /// The mean tilt.
    pub tilt: TiltMean,
    /// χ² test of tracker and tilt residuals against the specs.
    pub consistency: Option<Consistency>,
    /// Corrections at the middle frame.
    pub applied: Applied,
    /// Per tracker sensor axis, the trend of the residuals (radians).
    pub tracker_trend: [Option<Trend>; 3],
    /// Per tilt angle (roll, pitch), the trend (radians).
    pub tilt_trend: [Option<Trend>; 2],
}

/// Solves one window.
pub fn solve(
    reducer: &Reducer,
    spec: &ErrorSpec,
    mount: &Mount,
    deflection: Option<&Deflection>,
    frames: &[Frame],
    samples: &[Sample],
) -> Result<Solved, fusion::Error> {
    let tilts: Vec<_> = samples.iter().map(|s| s.tilt).collect();
    let tm = tilt::average(&tilts)?;
    let sigma = spec.tracker_sigma_rad();
    let kcfg = karcher::Config {
        sigma: Some(sigma),
        gate: Some(Gate::default()),
        ..karcher::Config::default()
    };
    let reported: Vec<Rotation3<f64>> = frames
        .iter()
        .map(|f| {
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                f.q[0], f.q[1], f.q[2], f.q[3],
            ));
            q.to_rotation_matrix()
        })
        .collect();
    // Pass 1: annual aberration only (no position yet).
    let mut qs = Vec::with_capacity(frames.len());
    for (f, c) in frames.iter().zip(&reported) {
        let c_s_e = reducer.reduce(f.utc, c, None)?;
        qs.push(UnitQuaternion::from_rotation_matrix(&c_s_e));
    }
    let m0 = karcher::mean(&qs, &kcfg)?;
    let s0 = solver::solve(&m0.mean.to_rotation_matrix(), &tm.tilt, mount)?;
    // Pass 2: all corrections at the first position.
    let site = Site {
        lat_rad: s0.lat,
        lon_rad: s0.lon,
        height_m: 0.0,
    };
    let mid = frames.len() / 2;
    let mut applied = Applied::default();
    qs.clear();
    for (i, (f, c)) in frames.iter().zip(&reported).enumerate() {
        let r = reducer.reduce_detailed(f.utc, c, Some(&site))?;
        if i == mid {
            applied = r.applied;
        }
        qs.push(UnitQuaternion::from_rotation_matrix(&r.c_s_e));
    }
    let mean = karcher::mean(&qs, &kcfg)?;
    let solution = solver::solve(&mean.mean.to_rotation_matrix(), &tm.tilt, mount)?;

    let avg = Averaging {
        frames: mean.used.max(1),
        samples: tm.samples.max(1),
    };
    let rig = Rig::at(&solution, tm.tilt, *mount);
    let prop = covariance::propagate(&rig, spec, avg)?;
    let model_white = prop.source(Source::TrackerCross)
        + prop.source(Source::TrackerRoll)
        + prop.source(Source::Accelerometer);
    let empirical_white =
        covariance::empirical_white(&prop.jacobian, &mean.scatter, tm.scatter, avg);

    // χ²: tracker residuals (Karcher) plus tilt residuals against σa (as tilt, rad).
    let sa = spec.accel_rad();
    let consistency = match mean.chi2 {
        Some(c) if sa > 0.0 && tm.samples > 1 => {
            let chi2 = c + tm.sum_sq / (sa * sa);
            Consistency::test(
                chi2,
                3 * (mean.used.saturating_sub(1)) + 2 * (tm.samples - 1),
            )
        }
        Some(c) => Consistency::test(c, 3 * mean.used.saturating_sub(1)),
        None => None,
    };

    // Motion: residual trends of the used frames in the sensor frame, and of the tilt.
    let inv = mean.mean.inverse();
    let rejected: std::collections::HashSet<usize> =
        mean.rejected.iter().map(|r| r.index).collect();
    let mut axes: [Vec<(f64, f64)>; 3] = Default::default();
    for (i, (f, q)) in frames.iter().zip(&qs).enumerate() {
        if rejected.contains(&i) {
            continue;
        }
        let r: Vector3<f64> = log_quat(&(inv * q));
        for (k, a) in axes.iter_mut().enumerate() {
            a.push((f.t, r[k]));
        }
    }
    let tracker_trend = [
        trend(&axes[0], sigma[0]),
        trend(&axes[1], sigma[1]),
        trend(&axes[2], sigma[2]),
    ];
    let roll: Vec<_> = samples.iter().map(|s| (s.t, s.tilt.roll)).collect();
    let pitch: Vec<_> = samples.iter().map(|s| (s.t, s.tilt.pitch)).collect();
    let tilt_trend = [trend(&roll, sa), trend(&pitch, sa)];

    Ok(Solved {
        geodetic: deflection.map(|d| d.geodetic(&solution)),
        solution,
        cov: prop.total,
        model_white,
        empirical_white,
        mean,
        tilt: tm,
        consistency,
        applied,
        tracker_trend,
        tilt_trend,
    })
}

/// Arcseconds of radians.
pub fn arcsec(rad: f64) -> f64 {
    rad / AS2R
}
