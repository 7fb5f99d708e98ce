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

use nalgebra::Matrix3;

use crate::covariance::{self, Averaging, ErrorSpec, Rig, Sigmas, Source};
use crate::tilt::{self, Tilt};
use crate::units::ARCSEC;
use crate::{karcher, Error};
use crate::{session, solver};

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
    /// The interface name: a source name, or `all`.
    pub fn name(&self) -> &'static str {
        self.source.map_or("all", |s| s.name())
    }
}

/// The analytic rows, in docs/interface.md order (the six sources, then `all`).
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
        let cross = if on(Source::TrackerCross) {
            spec.tracker_cross_arcsec * ARCSEC
        } else {
            0.0
        };
        let roll = if on(Source::TrackerRoll) {
            spec.tracker_roll_arcsec * ARCSEC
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

/// The bias draws of one set-up: misalignment (body, rad), gravity (N, E)/γ, clock (s).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Biases {
    /// Misalignment δe, body frame, radians.
    pub alignment: Vector3<f64>,
    /// Horizontal gravity (δgN, δgE)/γ.
    pub gravity: Vector2<f64>,
    /// Clock error δT, seconds.
    pub clock_s: f64,
}

impl Biases {
    fn draw(d: &Draw, rng: &mut StdRng) -> Self {
        let alignment = normal3(rng, Vector3::repeat(d.alignment));
        let gravity = Vector2::new(
            rng.sample::<f64, _>(StandardNormal) * d.gravity,
            rng.sample::<f64, _>(StandardNormal) * d.gravity,
        );
        let clock_s = rng.sample::<f64, _>(StandardNormal) * d.clock;
        Self {
            alignment,
            gravity,
            clock_s,
        }
    }
}

/// One simulated window with the biases `b` through the fix's averaging and solve: the
/// solution and the tilt it used.
fn window_with(
    rig: &Rig,
    d: &Draw,
    b: &Biases,
    avg: Averaging,
    rng: &mut StdRng,
    frames: &mut Vec<UnitQuaternion<f64>>,
    samples: &mut Vec<Tilt>,
) -> Result<(solver::Solution, Tilt), Error> {
    frames.clear();
    for _ in 0..avg.frames {
        let c = rig.measure_attitude(&normal3(rng, d.tracker), &b.alignment, b.clock_s);
        frames.push(UnitQuaternion::from_rotation_matrix(&c));
    }
    samples.clear();
    for _ in 0..avg.samples {
        let a = rig.measure_accel(&normal3(rng, Vector3::repeat(d.accel)), &b.gravity);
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
    Ok((s, tilt))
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
    let b = Biases::draw(d, rng);
    let (s, _) = window_with(rig, d, &b, avg, rng, frames, samples)?;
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
    sweep_with(rig, axis, angles_deg, |r| {
        let s = Sigmas::of(&covariance::propagate(r, spec, avg)?.total);
        Ok((s.north_m, s.east_m))
    })
}

/// [`sweep`] for a two-face session ([`two_face`]): at each angle, one window at that
/// attitude and one turned 180° in azimuth, adjusted.
pub fn sweep_two_face(
    rig: &Rig,
    spec: &ErrorSpec,
    avg: Averaging,
    axis: Axis,
    angles_deg: &[f64],
) -> Result<Vec<SweepPoint>, Error> {
    sweep_with(rig, axis, angles_deg, |r| {
        let t = two_face(r, spec, avg)?;
        Ok((t.sigma_n_m, t.sigma_e_m))
    })
}

/// `sigma(rig at angle)` → (σN, σE) over the swept angles.
fn sweep_with(
    rig: &Rig,
    axis: Axis,
    angles_deg: &[f64],
    sigma: impl Fn(&Rig) -> Result<(f64, f64), Error>,
) -> Result<Vec<SweepPoint>, Error> {
    angles_deg
        .iter()
        .map(|&a| {
            let (n, e) = sigma(&at_angle(rig, axis, a))?;
            Ok(SweepPoint {
                angle_deg: a,
                sigma_n_m: n,
                sigma_e_m: e,
            })
        })
        .collect()
}

/// `rig` with the swept angle set to `a` degrees.
fn at_angle(rig: &Rig, axis: Axis, a: f64) -> Rig {
    let mut r = *rig;
    match axis {
        Axis::Roll => r.tilt.roll = a.to_radians(),
        Axis::Pitch => r.tilt.pitch = a.to_radians(),
        Axis::Azimuth => r.azimuth = a.to_radians(),
    }
    r
}

/// What a two-face session buys: one window at the rig's azimuth and one turned 180°,
/// adjusted by [`session::adjust`] (the bias about the body's horizontal axes estimated; the
/// level-frame biases, gravity and clock, kept in σ).
#[derive(Debug, Clone, PartialEq)]
pub struct TwoFace {
    /// Analytic 1σ north of the session, metres.
    pub sigma_n_m: f64,
    /// Analytic 1σ east of the session, metres.
    pub sigma_e_m: f64,
    /// Monte Carlo, when run.
    pub mc: Option<TwoFaceMc>,
}

/// The Monte Carlo of two-face sessions: every run draws the biases once for the session and
/// the white noise per frame and sample, solves both windows with the fix's own averaging and
/// solve, adjusts them and compares with the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoFaceMc {
    /// Sessions simulated.
    pub runs: usize,
    /// RMS north error, metres.
    pub rms_n_m: f64,
    /// RMS east error, metres.
    pub rms_e_m: f64,
    /// RMS of the σ north each session reported, metres.
    pub reported_n_m: f64,
    /// RMS of the σ east each session reported, metres.
    pub reported_e_m: f64,
    /// Mean normalised estimation error squared `eᵀ C⁻¹ e` (2 for an honest 2×2 covariance).
    pub nees: f64,
}

fn face_window(
    rig: &Rig,
    spec: &ErrorSpec,
    avg: Averaging,
    s: &solver::Solution,
    tilt: Tilt,
    face: usize,
) -> Result<session::Window, Error> {
    let p = covariance::propagate(&covariance::Rig::at(s, tilt, rig.mount), spec, avg)?;
    let block = |m: Matrix3<f64>| m.fixed_view::<2, 2>(0, 0).into_owned();
    let white = block(
        p.source(Source::TrackerCross)
            + p.source(Source::TrackerRoll)
            + p.source(Source::Accelerometer),
    );
    Ok(session::Window {
        solution: *s,
        tilt,
        white,
        level: block(p.source(Source::Gravity) + p.source(Source::Clock)),
        bias: block(p.total) - white,
        face,
    })
}

fn turned(rig: &Rig) -> Rig {
    let mut r = *rig;
    r.azimuth = solver::wrap_2pi(rig.azimuth + std::f64::consts::PI);
    r
}

/// The analytic two-face figures at the rig's attitude (face II: azimuth + 180°).
pub fn two_face(rig: &Rig, spec: &ErrorSpec, avg: Averaging) -> Result<TwoFace, Error> {
    let spec = spec.validated()?;
    let ws = [rig, &turned(rig)]
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let s = solver::Solution {
                lat: r.lat,
                lon: r.lon,
                azimuth: r.azimuth,
            };
            face_window(rig, &spec, avg, &s, r.tilt, i)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let a = session::adjust(&ws, 2, &rig.mount, None, &Vector2::zeros())?;
    Ok(TwoFace {
        sigma_n_m: a.cov[(0, 0)].max(0.0).sqrt(),
        sigma_e_m: a.cov[(1, 1)].max(0.0).sqrt(),
        mc: None,
    })
}

/// The Monte Carlo of [`TwoFaceMc`] over `runs` sessions with every source on.
pub fn two_face_monte_carlo(
    rig: &Rig,
    spec: &ErrorSpec,
    avg: Averaging,
    runs: usize,
    seed: u64,
) -> Result<TwoFaceMc, Error> {
    let spec = spec.validated()?;
    if runs == 0 || avg.frames == 0 || avg.samples == 0 {
        return Err(Error::EmptyWindow(
            "Monte Carlo needs runs, frames and samples",
        ));
    }
    let d = Draw::new(&spec, &Source::ALL);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut frames = Vec::with_capacity(avg.frames);
    let mut samples = Vec::with_capacity(avg.samples);
    let faces = [*rig, turned(rig)];
    let (mut sn, mut se, mut rn, mut re, mut nees) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for _ in 0..runs {
        // One set-up: the same biases in both faces (the body-fixed misalignment turns with
        // the rig; gravity and the clock stay in the level frame).
        let b = Biases::draw(&d, &mut rng);
        let mut ws = Vec::with_capacity(2);
        for (i, r) in faces.iter().enumerate() {
            let (s, tilt) = window_with(r, &d, &b, avg, &mut rng, &mut frames, &mut samples)?;
            ws.push(face_window(rig, &spec, avg, &s, tilt, i)?);
        }
        let a = session::adjust(&ws, 2, &rig.mount, None, &Vector2::zeros())?;
        let e = rig.error(&solver::Solution {
            lat: a.lat,
            lon: a.lon,
            azimuth: rig.azimuth,
        });
        let e2 = Vector2::new(e.x, e.y);
        sn += e.x * e.x;
        se += e.y * e.y;
        rn += a.cov[(0, 0)];
        re += a.cov[(1, 1)];
        let ci = a.cov.try_inverse().ok_or(Error::InvalidInput {
            what: "session covariance",
            reason: "singular".into(),
        })?;
        nees += (e2.transpose() * ci * e2)[(0, 0)];
    }
    let k = runs as f64;
    Ok(TwoFaceMc {
        runs,
        rms_n_m: (sn / k).sqrt(),
        rms_e_m: (se / k).sqrt(),
        reported_n_m: (rn / k).sqrt(),
        reported_e_m: (re / k).sqrt(),
        nees: nees / k,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::Mount;

    fn table1_rig() -> Rig {
        // Table 1: φ = 35°, λ = 50°, level, tracker at the zenith, azimuth 0.
        Rig {
            lat: 35f64.to_radians(),
            lon: 50f64.to_radians(),
            azimuth: 0.0,
            tilt: Tilt {
                roll: 0.0,
                pitch: 0.0,
            },
            mount: Mount::zenith(),
        }
    }

    /// Table 1 white noise (σc 15″, σb 100″, σa 100 µg) over 300-frame windows, the
    /// misalignment σe = 0.01° drawn per session; no gravity term (the output is
    /// astronomical: the plumb line defines it) and the clock measured by a time source
    /// (σT 0). Expected: per window white σN = RE·√(σc²/300 + σa²/300) = 45.6 m (σc/√300 =
    /// 0.866″, σa/√300 = 1.19″), two windows → 32 m: "tens of metres", against 1.11 km per
    /// window. The scatter must match the σ: variance ratio within 15 % (the sampling sd of
    /// a variance ratio over 400 runs is √(2/400) = 7 %), NEES within 2 ± 0.3 (its sampling
    /// sd is √(4/400) = 0.1). About 80 s in a debug build: run in release
    /// (`cargo test --release -p starfix-fusion --lib budget`, as `.ci/run` does).
    #[test]
    #[cfg_attr(debug_assertions, ignore = "80 s in debug; run in release")]
    fn two_face_monte_carlo_matches_its_sigma_and_is_tens_of_metres() {
        let spec = ErrorSpec {
            gravity_ug: 0.0,
            clock_s: 0.0,
            ..ErrorSpec::paper_table1()
        };
        let avg = Averaging {
            frames: 300,
            samples: 300,
        };
        let rig = table1_rig();
        let one = covariance::propagate(&rig, &spec, avg).unwrap();
        assert!(Sigmas::of(&one.total).north_m > 1000.0);
        let mc = two_face_monte_carlo(&rig, &spec, avg, 400, 11).unwrap();
        for (rms, rep) in [(mc.rms_n_m, mc.reported_n_m), (mc.rms_e_m, mc.reported_e_m)] {
            let ratio = (rms / rep).powi(2);
            assert!((ratio - 1.0).abs() < 0.15, "{mc:?}");
            assert!(rep > 10.0 && rep < 100.0, "{mc:?}");
        }
        assert!((mc.nees - 2.0).abs() < 0.3, "{mc:?}");
        let an = two_face(&rig, &spec, avg).unwrap();
        assert!(
            (an.sigma_n_m - mc.reported_n_m).abs() < 0.05 * an.sigma_n_m,
            "{an:?} {mc:?}"
        );
    }

    /// With gravity and clock on (Table 1 in full) they stay in σ: the session is then
    /// 320 m N (σg 319 m) and 370 m E (σg and σT 190 m), and the scatter still matches it.
    #[test]
    fn two_face_keeps_the_level_frame_biases_in_sigma() {
        let spec = ErrorSpec::paper_table1();
        let avg = Averaging {
            frames: 100,
            samples: 100,
        };
        let rig = table1_rig();
        let mc = two_face_monte_carlo(&rig, &spec, avg, 300, 5).unwrap();
        let an = two_face(&rig, &spec, avg).unwrap();
        assert!(an.sigma_n_m > 300.0 && an.sigma_n_m < 340.0, "{an:?}");
        assert!(an.sigma_e_m > 350.0 && an.sigma_e_m < 400.0, "{an:?}");
        for (rms, rep) in [(mc.rms_n_m, mc.reported_n_m), (mc.rms_e_m, mc.reported_e_m)] {
            assert!(((rms / rep).powi(2) - 1.0).abs() < 0.2, "{mc:?}");
        }
    }
}
