//! One window → one fix: [`fusion::fix::solve_prepared`] (the single composition of
//! reduction, Karcher mean with outlier gating, tilt average, solve and covariance; paper
//! section 4, eqs. 23–32), plus what only the pipeline needs: the residual trends its motion
//! check reads.

use fusion::correct::Reducer;
use fusion::fix::{self, FixConfig};
use fusion::karcher;
use fusion::rotation::log_quat;
use fusion::tilt::Sensed;
use fusion::units::ARCSEC;
use nalgebra::Vector3;

use crate::window::{trend, Frame, Sample, Trend};

/// What the solve of a window yields.
#[derive(Debug, Clone)]
pub struct Solved {
    /// The fix as fusion composes it.
    pub fix: fix::Fix,
    /// Per tracker sensor axis, the trend of the residuals of the used frames (radians).
    pub tracker_trend: [Option<Trend>; 3],
    /// Per tilt angle (roll, pitch), the trend (radians).
    pub tilt_trend: [Option<Trend>; 2],
}

/// Solves one window. `frames` carry validated quaternions (the pipeline drops the rest
/// before they reach a window).
pub fn solve(
    reducer: &Reducer,
    cfg: &FixConfig,
    frames: &[Frame],
    samples: &[Sample],
) -> Result<Solved, fusion::Error> {
    let mut input = Vec::with_capacity(frames.len());
    let mut cursor = fusion::earth::Cursor::default();
    for f in frames {
        let q = fusion::rotation::unit_quaternion(f.q)?;
        input.push(reducer.prepare_unit_near(f.utc, &q, &mut cursor)?);
    }
    let tilts: Vec<Sensed> = samples
        .iter()
        .map(|s| Sensed {
            tilt: s.tilt,
            force: s.force,
        })
        .collect();
    let fix = fix::solve_prepared(reducer, cfg, &input, &tilts)?;

    // Motion: trends of the used frames' residuals in the sensor frame, as the solve's last
    // pass reduced them (kept in the fix).
    let mut rejected = vec![false; frames.len()];
    for r in &fix.rejected {
        if let Some(x) = rejected.get_mut(r.index) {
            *x = true;
        }
    }
    let mut used = Vec::with_capacity(frames.len());
    let mut qs = Vec::with_capacity(frames.len());
    for ((f, q), out) in frames.iter().zip(&fix.reduced).zip(&rejected) {
        if *out {
            continue;
        }
        qs.push(*q);
        used.push(f.t);
    }
    let inv = karcher::chordal(&qs)?.inverse();
    let mut axes: [Vec<(f64, f64)>; 3] = Default::default();
    for (t, q) in used.iter().zip(&qs) {
        let r: Vector3<f64> = log_quat(&(inv * q));
        for (k, a) in axes.iter_mut().enumerate() {
            a.push((*t, r[k]));
        }
    }
    let sigma = cfg.errors.tracker_sigma_rad();
    let tracker_trend = [
        trend(&axes[0], sigma[0]),
        trend(&axes[1], sigma[1]),
        trend(&axes[2], sigma[2]),
    ];
    let sa = cfg.errors.accel_rad();
    let roll: Vec<_> = samples.iter().map(|s| (s.t, s.tilt.roll)).collect();
    let pitch: Vec<_> = samples.iter().map(|s| (s.t, s.tilt.pitch)).collect();
    let tilt_trend = [trend(&roll, sa), trend(&pitch, sa)];

    Ok(Solved {
        fix,
        tracker_trend,
        tilt_trend,
    })
}

/// Arcseconds of radians.
pub fn arcsec(rad: f64) -> f64 {
    rad / ARCSEC
}
