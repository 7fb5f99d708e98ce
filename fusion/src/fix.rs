//! One window → one fix: the composition of the reduction, the Karcher mean, the tilt
//! average, the solve and the covariance.
//!
//! ```text
//! prepare ─► Karcher mean ─► annual aberration ─► solve ─► reduce(site) ─► mean ─► solve ─► … ─► covariance
//! ```
//!
//! The first pass removes only annual aberration (the position is not known yet), from the
//! mean of the frames (see `solve_with`); every later pass removes, frame by frame, annual
//! and diurnal aberration and refraction at the previous solution
//! ([`FixConfig::position_passes`], default 2: one pass leaves up to 0.025″ with a 30°
//! off-zenith mount, two converge below 0.0001″ — `fusion/tests/real_sky.rs`).
//!
//! Tilt samples come in as the paper's Euler roll and pitch ([`Tilt`]): a caller with slopes
//! converts them first with [`tilt::to_tilt`] (exact).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::correct::{Applied, Prepared, Reducer};
use crate::covariance::{self, Averaging, Consistency, ErrorSpec, Propagated, Rig, Sigmas, Source};
use crate::karcher::{self, Gate, Rejection};
use crate::sky::Site;
use crate::solver::{self, Deflection, Geodetic, Mount, Solution};
use crate::tilt::{self, Sensed, Tilt, TiltMean};
use crate::{rotation, Error, Utc};

/// How to turn a window into a fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixConfig {
    /// The nominal tracker mount.
    pub mount: Mount,
    /// 1σ sensor specifications (white terms are divided by the window).
    pub errors: ErrorSpec,
    /// Deflection of the vertical, for geodetic output.
    pub deflection: Option<Deflection>,
    /// Outlier gate of the Karcher mean (`None`: keep every frame).
    pub gate: Option<Gate>,
    /// Site height above the ellipsoid, m (diurnal aberration; refraction does not use it).
    pub height_m: f64,
    /// Reductions at the solved position after the first, site-less one (≥ 1).
    pub position_passes: usize,
}

impl FixConfig {
    /// A configuration with the default gate, height 0, two position passes, no deflection.
    pub fn new(mount: Mount, errors: ErrorSpec) -> Self {
        Self {
            mount,
            errors,
            deflection: None,
            gate: Some(Gate::default()),
            height_m: 0.0,
            position_passes: 2,
        }
    }
}

/// A time-stamped tracker attitude as reported: `C_s^i` against catalogue directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// UTC of the exposure.
    pub time: Utc,
    /// Reported sensor → ICRS rotation.
    pub c_s_i: Rotation3<f64>,
}

impl Frame {
    /// From a scalar-first Hamilton quaternion, validated ([`rotation::from_quaternion`]).
    pub fn from_quaternion(time: Utc, q: [f64; 4]) -> Result<Self, Error> {
        Ok(Self {
            time,
            c_s_i: rotation::from_quaternion(q)?,
        })
    }
}

/// The window's scatter against the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scatter {
    /// Sample sd of the tracker residuals per sensor axis (x, y, boresight), radians.
    pub tracker_rad: Vector3<f64>,
    /// Sample sd of the tilt residuals along body x and y, radians.
    pub tilt_rad: [f64; 2],
    /// The white-noise covariance the specification implies for this window.
    pub model_white: Matrix3<f64>,
    /// The white-noise covariance the measured scatter implies (same Jacobian).
    pub empirical_white: Matrix3<f64>,
}

/// A fix and everything needed to trust it.
#[derive(Debug, Clone, PartialEq)]
pub struct Fix {
    /// Astronomical latitude, longitude (radians) and azimuth of body +x (radians, [0, 2π)).
    pub solution: Solution,
    /// Geodetic position and azimuth, when a deflection is configured.
    pub geodetic: Option<Geodetic>,
    /// Covariance of (north m, east m, azimuth rad), 1σ².
    pub cov: Matrix3<f64>,
    /// Its square-rooted diagonal.
    pub sigmas: Sigmas,
    /// The covariance per error source.
    pub per_source: [(Source, Matrix3<f64>); 6],
    /// Tracker frames in the mean.
    pub frames: usize,
    /// Frames rejected, with index into the input and reason.
    pub rejected: Vec<Rejection>,
    /// The tilt average (samples used, scatter).
    pub tilt: TiltMean,
    /// Scatter of the window.
    pub scatter: Scatter,
    /// χ² of tracker and tilt residuals against the specified white noise (None without
    /// degrees of freedom or with a zero specification).
    pub consistency: Option<Consistency>,
    /// Corrections applied to the middle frame in the last pass.
    pub applied: Applied,
    /// Every frame, in input order, as the last pass reduced it: what a residual trend
    /// needs, so a caller need not reduce the frames again.
    pub reduced: Vec<UnitQuaternion<f64>>,
}

/// Solves one window (see the module doc).
///
/// Errors, never a number: an empty window (no frames or no tilt samples), a non-finite or
/// non-orthonormal attitude, a tilt at or beyond 90°, a time outside the EOP table, a
/// solution at a pole, every frame rejected.
pub fn solve_window(
    reducer: &Reducer,
    cfg: &FixConfig,
    frames: &[Frame],
    tilts: &[Tilt],
) -> Result<Fix, Error> {
    let prepared = frames
        .iter()
        .map(|f| reducer.prepare(f.time, &f.c_s_i))
        .collect::<Result<Vec<_>, _>>()?;
    solve_with(reducer, cfg, &prepared, || tilt::average(tilts))
}

/// As [`solve_window`], from frames already rotated into the Earth frame
/// ([`Reducer::prepare`]) and samples whose forces are known ([`tilt::to_sensed`]): for a
/// caller that reduces the window again afterwards.
pub fn solve_prepared(
    reducer: &Reducer,
    cfg: &FixConfig,
    frames: &[Prepared],
    tilts: &[Sensed],
) -> Result<Fix, Error> {
    solve_with(reducer, cfg, frames, || tilt::average_sensed(tilts))
}

/// The solve, with the tilt average taken where its errors are reported.
fn solve_with(
    reducer: &Reducer,
    cfg: &FixConfig,
    frames: &[Prepared],
    average: impl FnOnce() -> Result<TiltMean, Error>,
) -> Result<Fix, Error> {
    if frames.is_empty() {
        return Err(Error::EmptyWindow("no tracker frames"));
    }
    let spec = cfg.errors.validated()?;
    let tm = average()?;
    let kcfg = karcher::Config {
        sigma: Some(spec.tracker_sigma_rad()).filter(|s| s.min() > 0.0),
        gate: cfg.gate,
        ..karcher::Config::default()
    };
    // The first, site-less solution: the mean of the uncorrected frames, corrected for
    // annual aberration at that attitude and the middle frame's time. A Karcher mean is
    // equivariant, and the correction moves by 4.2e-7 rad a minute (the Earth turns the 20″
    // aberration 0.25°) and by ~1e-4 of the frames' scatter, so this is the mean of the
    // corrected frames to ~1e-9 rad (the middle frame's time off the mean's a second or
    // two; `the_annual_correction_of_the_raw_mean_is_the_mean_of_the_corrected_frames`).
    // It only places the site of the passes that follow, whose corrections change by
    // refraction's gradient (< 1e-3) of that: < 1e-11 rad.
    let mut qs: Vec<UnitQuaternion<f64>> = frames.iter().map(Prepared::raw_earth).collect();
    let mut mean = karcher::mean(&qs, &kcfg)?;
    let middle = frames[frames.len() / 2].at_attitude(mean.mean);
    let annual = reducer.annual_correction(&middle)?;
    let mut solution = solver::solve(
        &(annual * mean.mean).to_rotation_matrix(),
        &tm.tilt,
        &cfg.mount,
    )?;
    let site_of = |s: &Solution| Site {
        lat_rad: s.lat,
        lon_rad: s.lon,
        height_m: cfg.height_m,
    };
    let mut site = site_of(&solution);
    for _ in 0..cfg.position_passes.max(1) {
        site = site_of(&solution);
        reducer.reduce_many(frames, Some(&site), &mut qs)?;
        mean = karcher::mean(&qs, &kcfg)?;
        solution = solver::solve(&mean.mean.to_rotation_matrix(), &tm.tilt, &cfg.mount)?;
    }
    // Reported, not applied again: fitted directly for the middle frame at the last pass's
    // site (a knot-free fit per window costs less than carrying magnitudes in every knot).
    let applied = reducer.applied_in(frames, frames.len() / 2, Some(&site))?;

    let avg = Averaging {
        frames: mean.used,
        samples: tm.samples,
    };
    let rig = Rig::at(&solution, tm.tilt, cfg.mount);
    let Propagated {
        per_source,
        total,
        jacobian,
    } = covariance::propagate(&rig, &spec, avg)?;
    let white = |s: Source| {
        per_source
            .iter()
            .find(|(x, _)| *x == s)
            .map_or_else(Matrix3::zeros, |(_, m)| *m)
    };
    let model_white =
        white(Source::TrackerCross) + white(Source::TrackerRoll) + white(Source::Accelerometer);
    let empirical_white = covariance::empirical_white(&jacobian, &mean.scatter, tm.scatter, avg);

    // One χ² over both sensors: tracker residuals in W⁻¹ units (3 dof per frame after the
    // mean), tilt residuals against σa (2 per sample after the mean).
    let sa = spec.accel_rad();
    let consistency = match mean.chi2 {
        Some(c) if sa > 0.0 => Consistency::test(
            c + tm.sum_sq / (sa * sa),
            3 * (mean.used - 1) + 2 * (tm.samples - 1),
        ),
        _ => None,
    };

    Ok(Fix {
        geodetic: cfg.deflection.map(|d| d.geodetic(&solution)),
        solution,
        cov: total,
        sigmas: Sigmas::of(&total),
        per_source,
        frames: mean.used,
        rejected: mean.rejected,
        scatter: Scatter {
            tracker_rad: mean.scatter,
            tilt_rad: tm.scatter,
            model_white,
            empirical_white,
        },
        consistency,
        applied,
        tilt: tm,
        reduced: qs,
    })
}
