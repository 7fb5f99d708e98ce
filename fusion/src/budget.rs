//! The error budget (paper §3, Table 2; Fig. 5): per source and in all, analytic (the
//! linearised propagation of [`covariance`]) and by Monte Carlo.
//!
//! The Monte Carlo does not use the formula: each run draws sensor errors, builds the
//! measured inputs ([`Rig::measure_attitude`], [`Rig::measure_accel`]) for every frame and
//! sample of the window, and runs them through the fix's own code — [`karcher::mean`] of the
//! frames, [`tilt::average`] of the samples, [`solver::solve`] — then compares with the truth.
//! Biases (alignment, gravity, clock) are drawn once per run, white terms once per frame or
//! sample. The generator is a seeded `StdRng`: the same seed gives the same numbers.

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use crate::covariance::{self, Averaging, ErrorSpec, Rig, Sigmas, Source};
use crate::solver;
use crate::tilt::{self, Tilt};
use crate::{karcher, Error};

/// One row of the budget: a source (or all of them) and its 1σ north/east error.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// The source, or `None` for the row "all".
    pub source: Option<Source>,
    /// Analytic 1σ north, metres.
    pub sigma_n_m: f64,
    /// Analytic 1σ east, metres.
    pub sigma_e_m: f64,
    /// Analytic 1σ azimuth, radians.
    pub sigma_azimuth_rad: f64,
    /// Monte Carlo RMS north and east errors, metres, when run.
    pub mc: Option<(f64, f64)>,
}

impl Row {
    /// The CONTRACT name: a source name, or `all`.
    pub fn name(&self) -> &'static str {
        self.source.map_or("all", |s| s.name())
    }
}

/// The analytic rows, in CONTRACT order (the six sources, then `all`).
pub fn analytic(rig: &Rig, spec: &ErrorSpec, avg: Averaging) -> Result<Vec<Row>, Error> {
    let p = covariance::propagate(rig, spec, avg)?;
    let row = |source, cov: &nalgebra::Matrix3<f64>| {
        let s = Sigmas::of(cov);
        Row {
            source,
            sigma_n_m: s.north_m,
            sigma_e_m: s.east_m,
            sigma_azimuth_rad: s.azimuth_rad,
            mc: None,
        }
    };
    let mut rows: Vec<Row> = p.per_source.iter().map(|(s, c)| row(Some(*s), c)).collect();
    rows.push(row(None, &p.total));
    Ok(rows)
}

fn normal3(rng: &mut StdRng, s: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        rng.sample::<f64, _>(StandardNormal) * s.x,
        rng.sample::<f64, _>(StandardNormal) * s.y,
        rng.sample::<f64, _>(StandardNormal) * s.z,
    )
}

/// The 1σ of each error component drawn when only `sources` are on.
struct Draw {
    tracker: Vector3<f64>,
    accel: f64,
    alignment: f64,
    gravity: f64,
    clock: f64,
}

impl Draw {
    fn new(spec: &ErrorSpec, sources: &[Source]) -> Self {
        let on = |s| sources.contains(&s);
        let arcsec = (1.0f64 / 3600.0).to_radians();
        let cross = if on(Source::TrackerCross) {
            spec.tracker_cross_arcsec * arcsec
        } else {
            0.0
        };
        let roll = if on(Source::TrackerRoll) {
            spec.tracker_roll_arcsec * arcsec
        } else {
            0.0
        };
        let pick = |s, v: f64| if on(s) { v } else { 0.0 };
        Self {
            tracker: Vector3::new(cross, cross, roll),
            accel: pick(Source::Accelerometer, spec.accel_ug * 1e-6),
            alignment: pick(Source::Alignment, spec.alignment_deg.to_radians()),
            gravity: pick(Source::Gravity, spec.gravity_ug * 1e-6),
            clock: pick(Source::Clock, spec.clock_s),
        }
    }
}

/// One simulated window through the fix's averaging and solve; returns the error
/// (north m, east m, azimuth rad) against the truth.
fn run_once(
    rig: &Rig,
    d: &Draw,
    avg: Averaging,
    rng: &mut StdRng,
    frames: &mut Vec<UnitQuaternion<f64>>,
    samples: &mut Vec<Tilt>,
) -> Result<Vector3<f64>, Error> {
    let alignment = normal3(rng, Vector3::repeat(d.alignment));
    let gravity = Vector2::new(
        rng.sample::<f64, _>(StandardNormal) * d.gravity,
        rng.sample::<f64, _>(StandardNormal) * d.gravity,
    );
    let clock = rng.sample::<f64, _>(StandardNormal) * d.clock;
    frames.clear();
    for _ in 0..avg.frames {
        let c = rig.measure_attitude(&normal3(rng, d.tracker), &alignment, clock);
        frames.push(UnitQuaternion::from_rotation_matrix(&c));
    }
    samples.clear();
    for _ in 0..avg.samples {
        let a = rig.measure_accel(&normal3(rng, Vector3::repeat(d.accel)), &gravity);
        samples.push(Tilt::from_specific_force(&a)?);
    }
    let c_s_e = if frames.len() == 1 {
        frames[0]
    } else {
        karcher::mean(frames, &karcher::Config::default())?.mean
    };
    let tilt = if samples.len() == 1 {
        samples[0]
    } else {
        tilt::average(samples)?.tilt
    };
    let s = solver::solve(&c_s_e.to_rotation_matrix(), &tilt, &rig.mount)?;
    Ok(rig.error(&s))
}

/// Monte Carlo RMS (north m, east m) over `runs` simulated windows with only `sources` on.
pub fn monte_carlo_sources(
    rig: &Rig,
    spec: &ErrorSpec,
    avg: Averaging,
    sources: &[Source],
    runs: usize,
    seed: u64,
) -> Result<(f64, f64), Error> {
    let spec = spec.validated()?;
    if runs == 0 || avg.frames == 0 || avg.samples == 0 {
        return Err(Error::EmptyWindow(
            "Monte Carlo needs runs, frames and samples",
        ));
    }
    let d = Draw::new(&spec, sources);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut frames = Vec::with_capacity(avg.frames);
    let mut samples = Vec::with_capacity(avg.samples);
    let (mut sn, mut se) = (0.0, 0.0);
    for _ in 0..runs {
        let e = run_once(rig, &d, avg, &mut rng, &mut frames, &mut samples)?;
        sn += e.x * e.x;
        se += e.y * e.y;
    }
    Ok(((sn / runs as f64).sqrt(), (se / runs as f64).sqrt()))
}

/// The analytic rows with their Monte Carlo columns: each row its own seeded run.
pub fn with_monte_carlo(
    rig: &Rig,
    spec: &ErrorSpec,
    avg: Averaging,
    runs: usize,
    seed: u64,
) -> Result<Vec<Row>, Error> {
    let mut rows = analytic(rig, spec, avg)?;
    for (i, row) in rows.iter_mut().enumerate() {
        let sources: Vec<Source> = match row.source {
            Some(s) => vec![s],
            None => Source::ALL.to_vec(),
        };
        let seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15u64.wrapping_mul(i as u64 + 1));
        row.mc = Some(monte_carlo_sources(rig, spec, avg, &sources, runs, seed)?);
    }
    Ok(rows)
}

/// What a Fig. 5 sweep varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// Body roll φb.
    Roll,
    /// Body pitch θb.
    Pitch,
    /// Azimuth ψb of body +x.
    Azimuth,
}

/// A point of a sweep: the swept angle (degrees) and the total 1σ north/east, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepPoint {
    /// The swept angle, degrees.
    pub angle_deg: f64,
    /// Total 1σ north, metres.
    pub sigma_n_m: f64,
    /// Total 1σ east, metres.
    pub sigma_e_m: f64,
}

/// The total analytic σN, σE as one angle of `rig` takes each value of `angles_deg` (Fig. 5).
pub fn sweep(
    rig: &Rig,
    spec: &ErrorSpec,
    avg: Averaging,
    axis: Axis,
    angles_deg: &[f64],
) -> Result<Vec<SweepPoint>, Error> {
    angles_deg
        .iter()
        .map(|&a| {
            let mut r = *rig;
            match axis {
                Axis::Roll => r.tilt.roll = a.to_radians(),
                Axis::Pitch => r.tilt.pitch = a.to_radians(),
                Axis::Azimuth => r.azimuth = a.to_radians(),
            }
            let s = Sigmas::of(&covariance::propagate(&r, spec, avg)?.total);
            Ok(SweepPoint {
                angle_deg: a,
                sigma_n_m: s.north_m,
                sigma_e_m: s.east_m,
            })
        })
        .collect()
}
