//! The session adjustment: the windows of one station, measured in several faces (rig
//! azimuths), combined into one position while the body-fixed tilt bias is estimated instead
//! of carried as error.
//!
//! **The bias.** The inclinometer's zero offset and the tracker mount's misalignment about the
//! body's two horizontal axes act alike: both turn the body frame the solve assumes against
//! the one the tracker sees, by a rotation fixed in the body. Measurement cannot tell them
//! apart and need not: both are one offset `b = (b_roll, b_pitch)` of the tilt the solve
//! uses (eq. 12 with `Rx(φb − b_roll)ᵀ Ry(θb − b_pitch)ᵀ`). In the local level frame the same
//! `b` moves the solved position along a direction that turns with the rig's azimuth, so
//! windows 180° apart are moved oppositely, and the adjustment separates `b` from the
//! position.
//!
//! **The design is exact for each window's own attitude.** A window is entered by what it
//! solved: (φ, λ, ψb) and the tilt it used. Its Earth-fixed tracker attitude follows from them
//! exactly (`solver::forward`, the inverse of `solver::solve`), so the position the window
//! would have solved with its tilt corrected by `b` is
//! `q(b) = solve(forward(φ, λ, tilt, ψb), tilt − b)` ([`corrected`]) — the real solve, not a
//! level-rig approximation. Its Jacobian ([`tilt_design`]) is the analytic derivative of that
//! same solve. The adjustment is Gauss–Newton on `q_i(b) = p + e_i` over (p, b), relinearised at
//! each step (46″ of bias converges in two steps to below 1e-9″).
//!
//! **Weights and what stays in σ.** Each window is weighted by its white-noise covariance only
//! (tracker σc, σb and accelerometer σa, averaged over the window): these are independent
//! between windows. Level-frame biases are common to every window of the session and are not
//! cancelled by turning the rig: the gravity deflection σg and the clock σT move every window's
//! position the same way whatever its azimuth. Their covariance (the mean of the windows') is
//! added to the result. The misalignment about the body's vertical axis moves the azimuth; its
//! small leak into position on a tilted rig turns with the rig like `b` and is absorbed in it.
//!
//! **Modes.** Two or more faces: (p, b) estimated, `2n − 4` degrees of freedom. A known point
//! (astronomical φ, λ given): `b` estimated from any number of faces, `2n − 2` dof, and the
//! common level-frame covariance propagated into `b`. One face and no known point: `b` is
//! not separable from p; the weighted mean with every bias kept in σ, `2n − 2` dof.
//!
//! The residual χ² is tested with [`Consistency::test`] (Wilson–Hilferty; a flag when the
//! upper tail probability is below [`Consistency::ALPHA`] = 1e-3).
//!
//! **Equal weights.** An error model of zeros (noise-free data) leaves W singular: every
//! window is then weighted by the identity and the covariance is the unit-weight one times
//! the residuals' variance factor χ²/dof (zero without degrees of freedom), with no χ² test.
//!
//! **New station.** [`Session::station_test`] predicts a new window from the windows so far
//! with the body-fixed bias as a random effect of prior covariance σe² (it turns with the
//! rig, so two faces 180° apart differ by twice it) and tests the difference as χ² (2 dof).

use std::cell::Cell;

use nalgebra::{Matrix2, Matrix4, SMatrix, Vector2, Vector4};

use crate::covariance::{Consistency, EARTH_RADIUS_M};
use crate::solver::{wrap_pi, Mount, Solution};
use crate::tilt::Tilt;
use crate::Error;

mod design;

use design::offset;
pub use design::{calibrated_covariance, corrected, tilt_design};

/// One window as the adjustment needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// What the window solved: astronomical latitude, longitude and azimuth of body +x.
    pub solution: Solution,
    /// The tilt it solved with (`solution` is what `solver::solve` gives with it).
    pub tilt: Tilt,
    /// White-noise-only covariance of (north m, east m).
    pub white: Matrix2<f64>,
    /// Level-frame bias covariance (gravity, clock) of (north m, east m): common to a session.
    pub level: Matrix2<f64>,
    /// Every bias the window's published covariance carries (its covariance less `white`).
    pub bias: Matrix2<f64>,
    /// The face the window belongs to (index into the caller's faces).
    pub face: usize,
}

/// How the session was adjusted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Two or more faces: position and bias estimated.
    Faces,
    /// A known point: the bias estimated, the position given.
    KnownPoint,
    /// One face, no known point: the weighted mean, biases kept in σ.
    SingleFace,
}

/// The adjusted session.
#[derive(Debug, Clone, PartialEq)]
pub struct Adjustment {
    /// How it was adjusted.
    pub mode: Mode,
    /// Astronomical latitude and longitude, radians.
    pub lat: f64,
    /// Longitude, radians, (−π, π].
    pub lon: f64,
    /// Covariance of (north m, east m), the level-frame biases included.
    pub cov: Matrix2<f64>,
    /// The tilt bias found (roll, pitch), radians, relative to the tilt the windows used;
    /// `None` in [`Mode::SingleFace`].
    pub bias: Option<Vector2<f64>>,
    /// Its covariance, radians².
    pub bias_cov: Option<Matrix2<f64>>,
    /// Per window, the residual (north m, east m) after the adjustment.
    pub residuals: Vec<Vector2<f64>>,
    /// Per window, its χ² contribution `rᵀ W⁻¹ r`.
    pub chi2_per_window: Vec<f64>,
    /// Σ rᵀ W⁻¹ r.
    pub chi2: f64,
    /// Degrees of freedom.
    pub dof: usize,
    /// The χ² test (`None` without degrees of freedom, or with equal weights).
    pub consistency: Option<Consistency>,
    /// The windows were weighted equally: the error model is singular (every white term
    /// zero). `chi2` is then the residuals' sum of squares in m² and the covariance is
    /// scaled by it ([`Session::weights_equal`]).
    pub weights_equal: bool,
}

fn invert2(m: &Matrix2<f64>, what: &'static str) -> Result<Matrix2<f64>, Error> {
    m.try_inverse()
        .filter(|i| i.iter().all(|v| v.is_finite()))
        // Lazily: the message is built only on failure (eagerly it was most of a session's cost).
        .ok_or_else(|| Error::InvalidInput {
            what,
            reason: format!("covariance {m:?} is singular"),
        })
}

/// Inverts the (p, b) information matrix, refusing a geometry that cannot separate them: with
/// b scaled to metres (× RE) the unknowns are commensurate, and an eigenvalue below 1e-9 of
/// the largest (faces within ~0.01° of each other's azimuth) is no information.
fn invert_separable(info: &Matrix4<f64>) -> Result<Matrix4<f64>, Error> {
    let s = Matrix4::from_diagonal(&Vector4::new(
        1.0,
        1.0,
        1.0 / EARTH_RADIUS_M,
        1.0 / EARTH_RADIUS_M,
    ));
    let scaled = s * info * s;
    let e = scaled.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    let inv = (hi > 0.0 && lo > 1e-9 * hi)
        .then(|| info.try_inverse())
        .flatten()
        .filter(|m| m.iter().all(|v| v.is_finite()));
    inv.ok_or(Error::InvalidInput {
        what: "session",
        reason: "the faces cannot separate the bias from the position (their azimuths are \
                 too close)"
            .into(),
    })
}

fn to_position(reference: &Solution, p: &Vector2<f64>) -> (f64, f64) {
    (
        reference.lat + p.x / EARTH_RADIUS_M,
        wrap_pi(reference.lon + p.y / (EARTH_RADIUS_M * reference.lat.cos())),
    )
}

/// Adjusts a session (see the module doc). `faces` is how many faces the windows span;
/// `known` the station's astronomical (latitude, longitude), radians, when known; `prior`
/// the tilt bias (roll, pitch, radians) already known — a configured calibration: the
/// starting point of the estimate, and in [`Mode::SingleFace`] the correction applied to every
/// window. The bias found is the total, relative to the windows' tilts.
///
/// Errors: no window, two faces whose geometry cannot separate the bias (azimuths too
/// close), or a solve that fails (a pole). Windows whose white covariance is singular (an
/// error model of zeros) are weighted equally ([`Session::weights_equal`]).
pub fn adjust(
    windows: &[Window],
    faces: usize,
    mount: &Mount,
    known: Option<(f64, f64)>,
    prior: &Vector2<f64>,
) -> Result<Adjustment, Error> {
    let mut session = Session::new(*mount, *prior);
    for w in windows {
        session.push(*w)?;
    }
    session.adjust(faces, known)
}

/// A session's windows with what every later adjustment of it needs computed once, as each
/// window arrives: its inverse white covariance, its position at the prior bias, and the
/// running sums of the single-face mean. A session that gains a window each minute for
/// months is re-adjusted after every window; [`Mode::SingleFace`] then costs no solve per
/// window already in ([`adjust`] over n windows n times was quadratic in solves). The
/// other modes relinearise at a moving bias and re-solve every window (their sessions are
/// a few faces of minutes each).
#[derive(Debug, Clone)]
pub struct Session {
    mount: Mount,
    prior: Vector2<f64>,
    /// The first window's solution: the origin of the local metres every window's `q` is
    /// taken in. It stays when that window is removed ([`Session::remove`]), so the windows
    /// kept need no new solve.
    reference: Option<Solution>,
    windows: Vec<Window>,
    /// Per window, W⁻¹ (zero where W is singular: see [`Session::weights_equal`]).
    winv: Vec<Matrix2<f64>>,
    /// Windows whose white covariance is singular (an error model of zeros).
    singular: usize,
    /// Per window, `q(prior)` against the first window's solution.
    q_prior: Vec<Vector2<f64>>,
    /// Per window, `∂q/∂b` at the prior (the station test's design).
    d_prior: Vec<Matrix2<f64>>,
    /// Σ W⁻¹, Σ W⁻¹ q(prior), Σ q(prior), Σ level, Σ bias (summed in window order, as
    /// [`adjust`] did).
    info: Matrix2<f64>,
    rhs: Vector2<f64>,
    sum_q: Vector2<f64>,
    level: Matrix2<f64>,
    bias: Matrix2<f64>,
    /// The station test's filter state after the windows so far, for the `bias_cov` it was
    /// run with: a test runs the filter over the windows added since, not all of them (the
    /// same steps on the same state, so the same bits). Cleared by [`Session::remove`].
    station: Cell<Option<StationFilter>>,
}

/// The station test's Kalman filter after its first `n` windows, run with `bias_cov`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StationFilter {
    bias_cov: Matrix2<f64>,
    n: usize,
    x: Vector4<f64>,
    p: Matrix4<f64>,
}

/// The new-station test of one window against a session ([`Session::station_test`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationTest {
    /// The window's position less the session's prediction of it (north m, east m).
    pub difference: Vector2<f64>,
    /// The covariance of that difference.
    pub cov: Matrix2<f64>,
    /// `dᵀ S⁻¹ d`: χ² with 2 degrees of freedom when the window is of the same station.
    pub chi2: f64,
}

/// The station test never resolves positions closer than this, metres: its floor on every
/// window's white variance keeps an error model of zeros (noise-free data) from calling the
/// rounding of a solve a move.
pub const STATION_FLOOR_M: f64 = 1.0;

/// The W⁻¹ of a white covariance, or `None` if it is not positive definite (zero: an error
/// model of zeros).
fn white_inverse(w: &Matrix2<f64>) -> Option<Matrix2<f64>> {
    let ok = w[(0, 0)] > 0.0 && w.determinant() > 0.0;
    ok.then(|| w.try_inverse())
        .flatten()
        .filter(|i| i.iter().all(|v| v.is_finite()))
}

impl Session {
    /// An empty session of a rig with `mount` and the known tilt bias `prior` (see [`adjust`]).
    pub fn new(mount: Mount, prior: Vector2<f64>) -> Self {
        Session {
            mount,
            prior,
            reference: None,
            windows: Vec::new(),
            winv: Vec::new(),
            singular: 0,
            q_prior: Vec::new(),
            d_prior: Vec::new(),
            info: Matrix2::zeros(),
            rhs: Vector2::zeros(),
            sum_q: Vector2::zeros(),
            level: Matrix2::zeros(),
            bias: Matrix2::zeros(),
            station: Cell::new(None),
        }
    }

    /// The windows so far, in order.
    pub fn windows(&self) -> &[Window] {
        &self.windows
    }

    /// Whether the windows are weighted equally: some window's white covariance is singular
    /// (every `[errors]` term zero, noise-free data), so no weighting can be formed from the
    /// error model. The adjustment then weights every window by the identity (m⁻²) and takes
    /// its covariance from the residuals' scatter instead of the model (zero without
    /// degrees of freedom); there is no χ² test.
    pub fn weights_equal(&self) -> bool {
        self.singular > 0
    }

    /// Adds a window. Errors (the session unchanged): a solve that fails at the prior bias
    /// (or a non-finite white covariance). A singular one is taken, weighted equally
    /// ([`Session::weights_equal`]).
    pub fn push(&mut self, w: Window) -> Result<(), Error> {
        if w.white.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidInput {
                what: "window white covariance",
                reason: format!("{:?} is not finite", w.white),
            });
        }
        let wi = white_inverse(&w.white);
        let reference = self.reference.unwrap_or(w.solution);
        let s = corrected(&w.solution, &w.tilt, &self.mount, &self.prior)?;
        let q = offset(&s, &reference).fixed_rows::<2>(0).into_owned();
        let d = self.design_at_prior(&s, &w.tilt)?;
        self.reference = Some(reference);
        let wi = wi.unwrap_or_else(|| {
            self.singular += 1;
            Matrix2::zeros()
        });
        self.info += wi;
        self.rhs += wi * q;
        self.sum_q += q;
        self.level += w.level;
        self.bias += w.bias;
        self.windows.push(w);
        self.winv.push(wi);
        self.q_prior.push(q);
        self.d_prior.push(d);
        Ok(())
    }

    /// `∂q/∂b` at the prior of a window whose solve at the prior is `s` (as `linearised` in
    /// [`Session::adjust`]: `q(b + δ) ≈ q(b) + D δ`).
    fn design_at_prior(&self, s: &Solution, tilt: &Tilt) -> Result<Matrix2<f64>, Error> {
        let t = Tilt {
            roll: tilt.roll - self.prior.x,
            pitch: tilt.pitch - self.prior.y,
        };
        Ok(-tilt_design(s, &t, &self.mount)?
            .fixed_rows::<2>(0)
            .into_owned())
    }

    /// Removes window `i` (a bounded session dropping its oldest): the sums are formed again
    /// from the windows kept, in order (arithmetic only; no window is solved again). Out of
    /// range: nothing.
    pub fn remove(&mut self, i: usize) {
        if i >= self.windows.len() {
            return;
        }
        self.station.set(None);
        self.windows.remove(i);
        self.winv.remove(i);
        self.q_prior.remove(i);
        self.d_prior.remove(i);
        self.singular = self
            .windows
            .iter()
            .filter(|w| white_inverse(&w.white).is_none())
            .count();
        self.info = self.winv.iter().sum();
        self.rhs = self
            .winv
            .iter()
            .zip(&self.q_prior)
            .fold(Vector2::zeros(), |acc, (wi, q)| acc + wi * q);
        self.sum_q = self.q_prior.iter().sum();
        self.level = self.windows.iter().map(|w| w.level).sum();
        self.bias = self.windows.iter().map(|w| w.bias).sum();
    }

    /// The new-station test: window `w` against the windows so far, under the hypothesis that
    /// it was measured at the same station. Each window `i` solved, at the prior bias b₀,
    /// `q_i = p − D_i β + w_i` (position p, body-fixed bias error `β = b − b₀`, white noise
    /// `w_i ~ N(0, W_i)`; level-frame errors are common to the station and cancel in a
    /// difference). With the prior `β ~ N(0, bias_cov)` (the configured alignment σ, or a
    /// calibration's σ) and p unknown, the windows so far predict the new one's position;
    /// the difference `d = q − q̂` has covariance `S = H P Hᵀ + W`, `H = [I, −D]`, P the
    /// posterior covariance of (p, β) — the bias term is what makes two faces 180° apart,
    /// which differ by `2 D β`, one station. `χ² = dᵀ S⁻¹ d` has 2 degrees of freedom.
    /// The posterior is formed by a Kalman filter in covariance form (Joseph update), so a
    /// zero `bias_cov` or white covariance needs no inverse; every W is floored at
    /// [`STATION_FLOOR_M`]². `change_cov` is how far the new window's bias may have moved
    /// from the others' (the rig knocked, an inclinometer re-zeroed: a change of bias is not a
    /// change of station, and one window cannot tell them apart): `D change_cov Dᵀ` is added
    /// to S. `None` without windows.
    pub fn station_test(
        &self,
        w: &Window,
        bias_cov: &Matrix2<f64>,
        change_cov: &Matrix2<f64>,
    ) -> Result<Option<StationTest>, Error> {
        let Some(reference) = self.reference else {
            return Ok(None);
        };
        let floor = Matrix2::identity() * STATION_FLOOR_M.powi(2);
        let s = corrected(&w.solution, &w.tilt, &self.mount, &self.prior)?;
        let q_new = offset(&s, &reference).fixed_rows::<2>(0).into_owned();
        let d_new = self.design_at_prior(&s, &w.tilt)?;
        let h_of = |d: &Matrix2<f64>| {
            let mut h = SMatrix::<f64, 2, 4>::zeros();
            h.fixed_view_mut::<2, 2>(0, 0)
                .copy_from(&Matrix2::identity());
            h.fixed_view_mut::<2, 2>(0, 2).copy_from(&(-d));
            h
        };
        let (mut x, mut p, from) = match self.station.get() {
            Some(f) if f.bias_cov == *bias_cov && f.n <= self.windows.len() => (f.x, f.p, f.n),
            _ => (Vector4::zeros(), Matrix4::zeros(), 0),
        };
        for (i, ((q, d), win)) in self
            .q_prior
            .iter()
            .zip(&self.d_prior)
            .zip(&self.windows)
            .enumerate()
            .skip(from)
        {
            let r = win.white + floor;
            if i == 0 {
                // p = q₀ + D₀ β − w₀: the first window fixes p up to its bias and noise.
                x.fixed_rows_mut::<2>(0).copy_from(q);
                p.fixed_view_mut::<2, 2>(0, 0)
                    .copy_from(&(d * bias_cov * d.transpose() + r));
                p.fixed_view_mut::<2, 2>(0, 2).copy_from(&(d * bias_cov));
                p.fixed_view_mut::<2, 2>(2, 0)
                    .copy_from(&(bias_cov * d.transpose()));
                p.fixed_view_mut::<2, 2>(2, 2).copy_from(bias_cov);
                continue;
            }
            let h = h_of(d);
            let sv = h * p * h.transpose() + r;
            let si = invert2(&sv, "station test innovation")?;
            let k = p * h.transpose() * si;
            x += k * (q - h * x);
            let ikh = Matrix4::identity() - k * h;
            p = ikh * p * ikh.transpose() + k * r * k.transpose();
            p = (p + p.transpose()) * 0.5;
        }
        self.station.set(Some(StationFilter {
            bias_cov: *bias_cov,
            n: self.windows.len(),
            x,
            p,
        }));
        let h = h_of(&d_new);
        let cov = h * p * h.transpose() + d_new * change_cov * d_new.transpose() + w.white + floor;
        let cov = (cov + cov.transpose()) * 0.5;
        let difference = q_new - h * x;
        let chi2 = (difference.transpose() * invert2(&cov, "station test")? * difference)[(0, 0)];
        Ok(Some(StationTest {
            difference,
            cov,
            chi2,
        }))
    }

    /// Adjusts the session as [`adjust`] does.
    pub fn adjust(&self, faces: usize, known: Option<(f64, f64)>) -> Result<Adjustment, Error> {
        let windows = &self.windows[..];
        let (Some(reference), false) = (self.reference, windows.is_empty()) else {
            return Err(Error::EmptyWindow("a session needs at least one window"));
        };
        let (mount, prior) = (&self.mount, &self.prior);
        let n = windows.len();
        // Equal weights where the error model cannot weigh (see `weights_equal`).
        let equal = self.weights_equal();
        let unit = vec![Matrix2::identity(); if equal { n } else { 0 }];
        let winv = if equal { &unit } else { &self.winv };
        let level = self.level / n as f64;
        let mode = match (known, faces) {
            (Some(_), _) => Mode::KnownPoint,
            (None, f) if f >= 2 => Mode::Faces,
            _ => Mode::SingleFace,
        };
        let q_at = |s: &Solution| offset(s, &reference).fixed_rows::<2>(0).into_owned();
        let q_of = |i: usize, w: &Window, b: &Vector2<f64>| -> Result<Vector2<f64>, Error> {
            if b == prior {
                return Ok(self.q_prior[i]);
            }
            Ok(q_at(&corrected(&w.solution, &w.tilt, mount, b)?))
        };
        // q(b) and its design D from one solve of the window at b.
        let linearised = |i: usize,
                          w: &Window,
                          b: &Vector2<f64>|
         -> Result<(Vector2<f64>, Matrix2<f64>), Error> {
            let s = corrected(&w.solution, &w.tilt, mount, b)?;
            let t = Tilt {
                roll: w.tilt.roll - b.x,
                pitch: w.tilt.pitch - b.y,
            };
            // q(b + δ) ≈ q(b) − D δ (D: a tilt added; b is removed).
            let d = -tilt_design(&s, &t, mount)?.fixed_rows::<2>(0).into_owned();
            let q = if b == prior {
                self.q_prior[i]
            } else {
                q_at(&s)
            };
            Ok((q, d))
        };

        let mut b = *prior;
        // (p, its covariance from the weights, what is added to it, and the same two for b):
        // with equal weights the first part is scaled by the residuals' variance factor.
        let (p, cov_w, cov_add, bias_cov) = match mode {
            Mode::SingleFace => {
                let (info, rhs) = if equal {
                    (Matrix2::identity() * n as f64, self.sum_q)
                } else {
                    (self.info, self.rhs)
                };
                let c = invert2(&info, "session information")?;
                (c * rhs, c, self.bias / n as f64, None)
            }
            Mode::Faces => {
                let mut p = Vector2::zeros();
                let mut c = Matrix4::zeros();
                for _ in 0..6 {
                    let mut info = Matrix4::<f64>::zeros();
                    let mut rhs = Vector4::<f64>::zeros();
                    for (i, (w, wi)) in windows.iter().zip(winv).enumerate() {
                        // Unknowns (p, δ) with q_i(b + δ) ≈ q_i(b) + J_i δ = p, J_i = ∂q/∂b:
                        // the observation q_i(b) = p − J_i δ, the row [I, −J_i].
                        let (q, j) = linearised(i, w, &b)?;
                        let mut a = SMatrix::<f64, 2, 4>::zeros();
                        a.fixed_view_mut::<2, 2>(0, 0)
                            .copy_from(&Matrix2::identity());
                        a.fixed_view_mut::<2, 2>(0, 2).copy_from(&(-j));
                        info += a.transpose() * wi * a;
                        rhs += a.transpose() * wi * q;
                    }
                    c = invert_separable(&info)?;
                    let x = c * rhs;
                    p = x.fixed_rows::<2>(0).into_owned();
                    let step = x.fixed_rows::<2>(2).into_owned();
                    b += step;
                    if step.norm() < 1e-13 {
                        break;
                    }
                }
                (
                    p,
                    c.fixed_view::<2, 2>(0, 0).into_owned(),
                    level,
                    Some((c.fixed_view::<2, 2>(2, 2).into_owned(), Matrix2::zeros())),
                )
            }
            Mode::KnownPoint => {
                let (klat, klon) = known.unwrap_or((reference.lat, reference.lon));
                let pk = offset(
                    &Solution {
                        lat: klat,
                        lon: klon,
                        azimuth: reference.azimuth,
                    },
                    &reference,
                )
                .fixed_rows::<2>(0)
                .into_owned();
                let mut c = Matrix2::zeros();
                let mut g = Matrix2::zeros();
                for _ in 0..6 {
                    let mut info = Matrix2::<f64>::zeros();
                    let mut rhs = Vector2::<f64>::zeros();
                    let mut jw = Matrix2::<f64>::zeros();
                    for (i, (w, wi)) in windows.iter().zip(winv).enumerate() {
                        // q_i(b) − p_known = −J_i δ: δ = −(Σ JᵀW⁻¹J)⁻¹ Σ JᵀW⁻¹ (q_i − p_known).
                        let (q, j) = linearised(i, w, &b)?;
                        info += j.transpose() * wi * j;
                        rhs += j.transpose() * wi * (q - pk);
                        jw += j.transpose() * wi;
                    }
                    c = invert2(&info, "known-point information")?;
                    let step = -(c * rhs);
                    // Error of δ from an error e common to every window: −C Σ JᵀW⁻¹ e.
                    g = -(c * jw);
                    b += step;
                    if step.norm() < 1e-13 {
                        break;
                    }
                }
                (
                    pk,
                    Matrix2::zeros(),
                    level,
                    Some((c, g * level * g.transpose())),
                )
            }
        };

        let mut residuals = Vec::with_capacity(n);
        let mut chi2_per_window = Vec::with_capacity(n);
        for (i, (w, wi)) in windows.iter().zip(winv).enumerate() {
            let r = q_of(i, w, &b)? - p;
            chi2_per_window.push((r.transpose() * wi * r)[(0, 0)]);
            residuals.push(r);
        }
        let chi2: f64 = chi2_per_window.iter().sum();
        let unknowns = match mode {
            Mode::Faces => 4,
            Mode::KnownPoint | Mode::SingleFace => 2,
        };
        let dof = (2 * n).saturating_sub(unknowns);
        // Equal weights: the unit-weight covariance times the a-posteriori variance factor
        // σ̂₀² = χ²/dof (m², the windows' own scatter); without degrees of freedom nothing
        // measures it, and only the model's terms remain (zero for an error model of zeros).
        let factor = match (equal, dof) {
            (false, _) => 1.0,
            (true, 0) => 0.0,
            (true, f) => chi2 / f as f64,
        };
        let cov = cov_w * factor + cov_add;
        let bias_cov = bias_cov.map(|(c, add)| c * factor + add);
        let (lat, lon) = to_position(&reference, &p);
        Ok(Adjustment {
            mode,
            lat,
            lon,
            cov: (cov + cov.transpose()) * 0.5,
            bias: (mode != Mode::SingleFace).then_some(b),
            bias_cov: bias_cov.map(|m| (m + m.transpose()) * 0.5),
            residuals,
            chi2_per_window,
            chi2,
            dof,
            // No test of the residuals against a model that has none.
            consistency: if equal {
                None
            } else {
                Consistency::test(chi2, dof)
            },
            weights_equal: equal,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver;

    use crate::units::ARCSEC;

    fn window(lat: f64, lon: f64, az_deg: f64, tilt: Tilt, bias: Vector2<f64>) -> Window {
        // A noise-free window of a rig at (lat, lon) whose tilt reads `bias` too much: what
        // it solves is the truth moved by the bias.
        let mount = Mount::zenith();
        let truth = Solution {
            lat,
            lon,
            azimuth: az_deg.to_radians(),
        };
        let c = solver::forward(lat, lon, &tilt, truth.azimuth, &mount);
        let read = Tilt {
            roll: tilt.roll + bias.x,
            pitch: tilt.pitch + bias.y,
        };
        Window {
            solution: solver::solve(&c, &read, &mount).unwrap(),
            tilt: read,
            white: Matrix2::identity() * 900.0,
            level: Matrix2::zeros(),
            bias: Matrix2::identity() * 1.2e6,
            face: usize::from(az_deg >= 90.0),
        }
    }

    /// Step of the central differences, radians (truncation ~h² relative, rounding ~1e-10).
    const H: f64 = 1e-6;

    /// [`tilt_design`] as a central difference of the solve, step [`H`].
    fn design_by_central_difference(
        solution: &Solution,
        tilt: &Tilt,
        mount: &Mount,
    ) -> SMatrix<f64, 3, 2> {
        let mut d = SMatrix::<f64, 3, 2>::zeros();
        for k in 0..2 {
            let mut b = Vector2::zeros();
            b[k] = -H;
            let plus = corrected(solution, tilt, mount, &b).unwrap();
            b[k] = H;
            let minus = corrected(solution, tilt, mount, &b).unwrap();
            d.set_column(
                k,
                &((offset(&plus, solution) - offset(&minus, solution)) / (2.0 * H)),
            );
        }
        d
    }

    /// The analytic design against the central difference of the real solve, over tilted and
    /// level rigs, mounts, azimuths and latitudes. The difference's own error bounds the
    /// tolerance: its truncation, `f‴ H² / 6` (`f‴` of order 1 for these angles, 2e-13), is
    /// below its rounding, each solve's angle (at most 2π) good to 64 ulps through the
    /// forward model and back, over the step `2H`: `64 ε 2π / 2H` ≈ 4.5e-8 rad a rad, `RE`
    /// times that in metres a rad.
    #[test]
    fn analytic_design_is_the_central_difference() {
        let tol = 64.0 * f64::EPSILON * std::f64::consts::TAU / (2.0 * H);
        let mut worst: f64 = 0.0;
        for (mount, tilt) in [
            (Mount::zenith(), Tilt::from_degrees(0.4, -0.3)),
            (Mount::zenith(), Tilt::from_degrees(0.0, 0.0)),
            (
                Mount::from_degrees(150.0, 0.0, 0.0),
                Tilt::from_degrees(2.0, -1.5),
            ),
            (
                Mount::from_degrees(180.0, 10.0, 30.0),
                Tilt::from_degrees(-5.0, 8.0),
            ),
        ] {
            for (lat, lon) in [(35.0, 50.0), (-62.0, -170.0), (1.0, 179.9)] {
                for az in [0.5, 30.0, 190.0, 359.0] {
                    let s = Solution {
                        lat: f64::to_radians(lat),
                        lon: f64::to_radians(lon),
                        azimuth: f64::to_radians(az),
                    };
                    let a = tilt_design(&s, &tilt, &mount).unwrap();
                    let c = design_by_central_difference(&s, &tilt, &mount);
                    for k in 0..2 {
                        for (i, scale) in [EARTH_RADIUS_M, EARTH_RADIUS_M, 1.0].iter().enumerate() {
                            let e = (a[(i, k)] - c[(i, k)]).abs() / scale;
                            worst = worst.max(e);
                            assert!(e <= tol, "{lat} {lon} {az}: {a} vs {c}");
                        }
                    }
                }
            }
        }
        assert!(worst > 0.0 && worst <= tol, "{worst} {tol}");
    }

    #[test]
    fn design_is_the_derivative_of_the_solve() {
        // A tilted rig 30° off the zenith: the difference of the real solve for a 10″ tilt
        // offset against the design times the offset; the residual is second order
        // (10″ = 4.8e-5 rad, squared ~2e-9 rad ~ 0.015 m).
        let mount = Mount::from_degrees(150.0, 0.0, 0.0);
        let tilt = Tilt::from_degrees(2.0, -1.5);
        let s = Solution {
            lat: 0.6,
            lon: 0.9,
            azimuth: 1.1,
        };
        let d = tilt_design(&s, &tilt, &mount).unwrap();
        let b = Vector2::new(10.0 * ARCSEC, -7.0 * ARCSEC);
        let moved = corrected(&s, &tilt, &mount, &(-b)).unwrap();
        let real = offset(&moved, &s);
        let lin = d * b;
        assert!(
            (real - lin).fixed_rows::<2>(0).norm() < 0.05,
            "{real} {lin}"
        );
        // A level rig: the bias about body x (roll) moves the zenith along body y, and at
        // azimuth 0 body y is east — ~1 arcsec of tilt is RE·ARCSEC = 30.9 m of position.
        let level = Solution {
            lat: 0.6,
            lon: 0.9,
            azimuth: 0.0,
        };
        let d = tilt_design(&level, &Tilt::from_degrees(0.0, 0.0), &Mount::zenith()).unwrap();
        let m = EARTH_RADIUS_M * ARCSEC;
        assert!(
            (d[(0, 0)] * ARCSEC).abs() < 1e-6 * m
                && ((d[(1, 0)] * ARCSEC).abs() - m).abs() < 1e-6 * m
        );
        assert!(
            ((d[(0, 1)] * ARCSEC).abs() - m).abs() < 1e-6 * m
                && (d[(1, 1)] * ARCSEC).abs() < 1e-6 * m
        );
    }

    #[test]
    fn two_faces_recover_position_and_bias_exactly() {
        let (lat, lon) = (35f64.to_radians(), 50f64.to_radians());
        let tilt = Tilt::from_degrees(0.4, -0.3);
        let bias = Vector2::new(45.0 * ARCSEC, -5.0 * ARCSEC);
        let ws = [
            window(lat, lon, 10.0, tilt, bias),
            window(lat, lon, 190.0, tilt, bias),
        ];
        // Each face is ~45″ off.
        let off = ((ws[0].solution.lat - lat).powi(2)
            + (lat.cos() * (ws[0].solution.lon - lon)).powi(2))
        .sqrt()
            / ARCSEC;
        assert!(off > 40.0, "{off}");
        let a = adjust(&ws, 2, &Mount::zenith(), None, &Vector2::zeros()).unwrap();
        assert_eq!(a.mode, Mode::Faces);
        assert!((a.lat - lat).abs() < 1e-4 * ARCSEC && (a.lon - lon).abs() < 1e-4 * ARCSEC);
        let found = a.bias.unwrap();
        assert!((found - bias).norm() < 1e-4 * ARCSEC, "{found}");
        // The white covariance of two windows of 900 m² each, halved.
        assert!((a.cov[(0, 0)] - 450.0).abs() < 1.0, "{}", a.cov);
        assert_eq!(a.dof, 0);
    }

    #[test]
    fn a_removed_window_leaves_the_session_of_the_windows_kept() {
        // Windows of two stations 0.1″ apart, the first two at the other: once they are
        // removed, the session is that of the kept ones (adjusted fresh: same position to
        // well below a millimetre, same covariance and χ²), though its reference, the first
        // window's solution, stays.
        let tilt = Tilt::from_degrees(0.4, -0.3);
        let bias = Vector2::new(45.0 * ARCSEC, -5.0 * ARCSEC);
        let (lat, lon) = (35f64.to_radians(), 50f64.to_radians());
        let mut ws: Vec<Window> = [10.0, 190.0]
            .iter()
            .map(|&az| window(lat + 0.1 * ARCSEC, lon, az, tilt, bias))
            .collect();
        for az in [10.0, 190.0, 12.0, 188.0] {
            ws.push(window(lat, lon, az, tilt, bias));
        }
        for faces in [1, 2] {
            let mut s = Session::new(Mount::zenith(), Vector2::zeros());
            for w in &ws {
                s.push(*w).unwrap();
            }
            s.remove(0);
            s.remove(0);
            s.remove(99); // out of range: nothing
            assert_eq!(s.windows(), &ws[2..]);
            let kept = s.adjust(faces, None).unwrap();
            let fresh = adjust(&ws[2..], faces, &Mount::zenith(), None, &Vector2::zeros()).unwrap();
            let metres = |a: &Adjustment, b: &Adjustment| {
                EARTH_RADIUS_M * ((a.lat - b.lat).hypot(a.lat.cos() * (a.lon - b.lon)))
            };
            assert!(
                metres(&kept, &fresh) < 1e-6,
                "{faces}: {}",
                metres(&kept, &fresh)
            );
            assert!(
                (kept.cov - fresh.cov).norm() < 1e-9 * fresh.cov.norm(),
                "{faces}"
            );
            assert!(
                (kept.chi2 - fresh.chi2).abs() < 1e-6 * (1.0 + fresh.chi2),
                "{faces}"
            );
            // And not the session of all six: the first two moved it by ~0.1″/3 (1 m).
            let all = adjust(&ws, faces, &Mount::zenith(), None, &Vector2::zeros()).unwrap();
            assert!(
                metres(&all, &fresh) > 0.5,
                "{faces}: {}",
                metres(&all, &fresh)
            );
        }
    }

    #[test]
    fn known_point_calibrates_from_one_face_and_single_face_keeps_the_bias() {
        let (lat, lon) = (48.21f64.to_radians(), 16.37f64.to_radians());
        let tilt = Tilt::from_degrees(-0.2, 0.6);
        let bias = Vector2::new(25.0 * ARCSEC, -40.0 * ARCSEC);
        let ws = [
            window(lat, lon, 70.0, tilt, bias),
            window(lat, lon, 70.0, tilt, bias),
        ];
        let k = adjust(
            &ws,
            1,
            &Mount::zenith(),
            Some((lat, lon)),
            &Vector2::zeros(),
        )
        .unwrap();
        assert_eq!(k.mode, Mode::KnownPoint);
        assert!((k.bias.unwrap() - bias).norm() < 1e-4 * ARCSEC);
        assert_eq!(k.dof, 2);
        let s = adjust(&ws, 1, &Mount::zenith(), None, &Vector2::zeros()).unwrap();
        assert_eq!(s.mode, Mode::SingleFace);
        assert!(s.bias.is_none());
        // The mean (450 m²) plus the carried bias (1.2e6 m²).
        assert!((s.cov[(0, 0)] - 1.2e6 - 450.0).abs() < 1.0);
    }

    #[test]
    fn faces_too_close_are_an_error_and_disagreeing_faces_fail_chi2() {
        let (lat, lon) = (0.6, 0.9);
        let tilt = Tilt::from_degrees(0.0, 0.0);
        let b = Vector2::new(30.0 * ARCSEC, 0.0);
        let same = [
            window(lat, lon, 0.0, tilt, b),
            window(lat, lon, 0.0, tilt, b),
        ];
        assert!(adjust(&same, 2, &Mount::zenith(), None, &Vector2::zeros()).is_err());
        // Four windows, two faces, one window 10″ (~310 m, 10σ of its 30 m white σ) off.
        let mut ws = vec![
            window(lat, lon, 0.0, tilt, b),
            window(lat, lon, 0.0, tilt, b),
            window(lat, lon, 180.0, tilt, b),
            window(lat, lon, 180.0, tilt, b),
        ];
        ws[3].solution.lat += 10.0 * ARCSEC;
        let a = adjust(&ws, 2, &Mount::zenith(), None, &Vector2::zeros()).unwrap();
        assert_eq!(a.dof, 4);
        assert!(a.consistency.unwrap().flag.is_some(), "{a:?}");
    }

    #[test]
    fn station_test_keeps_two_faces_of_one_station_and_sees_a_move() {
        let (lat, lon) = (35f64.to_radians(), 50f64.to_radians());
        let tilt = Tilt::from_degrees(0.4, -0.3);
        // A 2σ bias of σe = 0.01° per axis: two faces 180° apart differ by ~4.4 km.
        let sigma_e = 0.01f64.to_radians();
        let bias = Vector2::new(2.0 * sigma_e, -2.0 * sigma_e);
        let prior = Matrix2::identity() * sigma_e * sigma_e;
        let mut s = Session::new(Mount::zenith(), Vector2::zeros());
        let first = window(lat, lon, 10.0, tilt, bias);
        assert!(s
            .station_test(&first, &prior, &Matrix2::zeros())
            .unwrap()
            .is_none());
        s.push(first).unwrap();
        let other = window(lat, lon, 190.0, tilt, bias);
        let t = s
            .station_test(&other, &prior, &Matrix2::zeros())
            .unwrap()
            .unwrap();
        assert!(t.difference.norm() > 4000.0, "{t:?}");
        // (2·2)² + (2·2)² over 2σe-per-axis-doubled: χ² = 8, far below 25.
        assert!(t.chi2 < 9.0, "{t:?}");
        // Without the bias term the same difference is a "move".
        let blind = s
            .station_test(&other, &Matrix2::zeros(), &Matrix2::zeros())
            .unwrap()
            .unwrap();
        assert!(blind.chi2 > 1e3, "{blind:?}");
        // Once both faces are in, the bias is known to the white noise (30 m): a window of
        // the first face 1 km away is a move (χ² ~ 1000² / (2 × 900)).
        s.push(other).unwrap();
        let mut far = window(lat, lon, 10.0, tilt, bias);
        far.solution.lat += 1000.0 / EARTH_RADIUS_M;
        let t = s
            .station_test(&far, &prior, &Matrix2::zeros())
            .unwrap()
            .unwrap();
        assert!(t.chi2 > 100.0, "{t:?}");
        // A bias that may have changed by σe/4 hides the 1 km (RE σe/4 = 278 m per axis).
        let t = s
            .station_test(&far, &prior, &(prior / 16.0))
            .unwrap()
            .unwrap();
        assert!(t.chi2 < 25.0, "{t:?}");
        let near = window(lat, lon, 12.0, tilt, bias);
        let t = s
            .station_test(&near, &prior, &Matrix2::zeros())
            .unwrap()
            .unwrap();
        assert!(t.chi2 < 1.0, "{t:?}");
    }

    /// The kept filter state gives the bits of a filter run over every window: after each
    /// push, with the prior changing between tests, and after a window is removed.
    #[test]
    fn station_test_from_the_kept_filter_is_the_full_run() {
        let (lat, lon) = (35f64.to_radians(), 50f64.to_radians());
        let tilt = Tilt::from_degrees(0.4, -0.3);
        let bias = Vector2::new(20.0 * ARCSEC, -10.0 * ARCSEC);
        let priors = [
            Matrix2::identity() * (0.01f64.to_radians()).powi(2),
            Matrix2::identity() * (0.02f64.to_radians()).powi(2),
        ];
        let mut kept = Session::new(Mount::zenith(), Vector2::zeros());
        let mut all = Vec::new();
        let full = |ws: &[Window], w: &Window, prior: &Matrix2<f64>| {
            let mut s = Session::new(Mount::zenith(), Vector2::zeros());
            for x in ws {
                s.push(*x).unwrap();
            }
            s.station_test(w, prior, &(prior / 16.0)).unwrap()
        };
        for i in 0..12 {
            let mut w = window(lat, lon, if i % 3 == 0 { 190.0 } else { 10.0 }, tilt, bias);
            w.solution.lat += f64::from(i) * 3.0 / EARTH_RADIUS_M;
            for prior in [&priors[0], &priors[i as usize % 2], &priors[0]] {
                let t = kept.station_test(&w, prior, &(prior / 16.0)).unwrap();
                assert_eq!(t, full(&all, &w, prior), "window {i}");
            }
            kept.push(w).unwrap();
            all.push(w);
            if i == 7 {
                kept.remove(2);
                all.remove(2);
            }
        }
    }

    #[test]
    fn a_singular_error_model_weighs_the_windows_equally() {
        let (lat, lon) = (35f64.to_radians(), 50f64.to_radians());
        let tilt = Tilt::from_degrees(0.4, -0.3);
        let bias = Vector2::new(45.0 * ARCSEC, -5.0 * ARCSEC);
        let zero = |w: Window| Window {
            white: Matrix2::zeros(),
            bias: Matrix2::zeros(),
            ..w
        };
        let ws = [
            zero(window(lat, lon, 10.0, tilt, bias)),
            zero(window(lat, lon, 190.0, tilt, bias)),
        ];
        let a = adjust(&ws, 2, &Mount::zenith(), None, &Vector2::zeros()).unwrap();
        assert!(a.weights_equal);
        assert!((a.lat - lat).abs() < 1e-4 * ARCSEC && (a.lon - lon).abs() < 1e-4 * ARCSEC);
        assert!((a.bias.unwrap() - bias).norm() < 1e-4 * ARCSEC);
        // No degrees of freedom, no model: nothing measures the σ.
        assert_eq!(a.cov, Matrix2::zeros());
        assert!(a.consistency.is_none());
        // With degrees of freedom the scatter does: one window 10 m off.
        let mut more = ws.to_vec();
        more.push(zero(window(lat, lon, 10.0, tilt, bias)));
        more[2].solution.lat += 10.0 / EARTH_RADIUS_M;
        let a = adjust(&more, 2, &Mount::zenith(), None, &Vector2::zeros()).unwrap();
        assert!(
            a.cov[(0, 0)] > 1.0 && a.cov[(0, 0)].is_finite(),
            "{}",
            a.cov
        );
        // A single face and a known point as well.
        let one = adjust(&ws[..1], 1, &Mount::zenith(), None, &Vector2::zeros()).unwrap();
        assert_eq!(one.mode, Mode::SingleFace);
        let k = adjust(
            &ws[..1],
            1,
            &Mount::zenith(),
            Some((lat, lon)),
            &Vector2::zeros(),
        )
        .unwrap();
        assert!((k.bias.unwrap() - bias).norm() < 1e-4 * ARCSEC);
    }
}
