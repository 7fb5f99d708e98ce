//! Covariance of a fix: every error source of the paper propagated through the solve at the
//! actual attitude, plus the window's consistency with that model.
//!
//! The sensor error model (paper §1):
//!
//! | source | perturbation | frame | kind |
//! |---|---|---|---|
//! | tracker cross, σc | `Ĉ_s^e = C_s^e exp([δθ×])`, δθx, δθy (eq. 1) | sensor | white, ÷ frames |
//! | tracker roll, σb | δθz (eq. 1) | sensor | white, ÷ frames |
//! | accelerometer, σa | `Â^b = A^b + δA`, per axis (eq. 6) | body | white, ÷ samples |
//! | alignment, σe | true `C_s^b = exp([δe×]) C_s^b(nominal)` (eq. 9) | body | bias |
//! | gravity, σg | `g^n = (δgN, δgE, γ)` (eq. 7) | NED | bias |
//! | clock, σT | `Ĉ_s^e = Rz(−ωe δT) C_s^e` (eq. 8) | Earth | bias (as configured) |
//!
//! [`Rig::measure`] builds the measured inputs from a true rig and a [`Perturbation`];
//! [`Rig::solve_perturbed`] runs them through [`solver::solve`]. The covariance is the
//! linearisation of exactly that: the solve's Jacobian `J` ([`Rig::jacobian`]) of (north m,
//! east m, azimuth rad) with respect to the 12 error components, `Σ = Σ_s J_s D_s J_sᵀ`. Position
//! errors are on a sphere of radius [`EARTH_RADIUS_M`], as in eq. 22: `N = RE δφ`,
//! `E = RE cos φ δλ`. At a level rig, zenith tracker and azimuth 0 this is eqs. 21–22.

use nalgebra::{Matrix3, Rotation3, SMatrix, Vector2, Vector3};

use crate::rotation::{exp, rz};
use crate::solver::{self, wrap_pi, Mount, Solution};
use crate::tilt::Tilt;
use crate::units::ARCSEC;
use crate::Error;

/// The radius for north/east metres: WGS 84's semi-major axis, the paper's RE (eq. 22).
pub const EARTH_RADIUS_M: f64 = 6_378_137.0;

/// Earth's rotation rate, rad/s: the Earth-rotation-angle rate `2π · 1.00273781191135448 /
/// 86400` (IERS Conventions 2010, eq. 5.15), the ωe of eq. 8.
pub const OMEGA_E: f64 = std::f64::consts::TAU * 1.002_737_811_911_354_5 / 86_400.0;

/// 1σ sensor specifications (docs/interface.md `[errors]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorSpec {
    /// Tracker cross-boresight error σc, arcseconds, per frame.
    pub tracker_cross_arcsec: f64,
    /// Tracker roll (about the boresight) error σb, arcseconds, per frame.
    pub tracker_roll_arcsec: f64,
    /// Accelerometer error σa per axis, µg, per sample.
    pub accel_ug: f64,
    /// Tracker-to-inclinometer misalignment σe per axis, degrees.
    pub alignment_deg: f64,
    /// Horizontal gravity deviation σg per component, µg.
    pub gravity_ug: f64,
    /// Clock error σT, seconds.
    pub clock_s: f64,
}

impl ErrorSpec {
    /// The paper's Table 1.
    pub fn paper_table1() -> Self {
        Self {
            tracker_cross_arcsec: 15.0,
            tracker_roll_arcsec: 100.0,
            accel_ug: 100.0,
            alignment_deg: 0.01,
            gravity_ug: 50.0,
            clock_s: 0.5,
        }
    }

    /// Checks every value is finite and non-negative.
    pub fn validated(self) -> Result<Self, Error> {
        let v = [
            self.tracker_cross_arcsec,
            self.tracker_roll_arcsec,
            self.accel_ug,
            self.alignment_deg,
            self.gravity_ug,
            self.clock_s,
        ];
        if v.iter().any(|x| !x.is_finite() || *x < 0.0) {
            return Err(Error::InvalidInput {
                what: "error spec",
                reason: format!("every 1σ must be finite and ≥ 0: {self:?}"),
            });
        }
        Ok(self)
    }

    /// Tracker white noise per sensor axis `(σc, σc, σb)`, radians: the paper's `√W`.
    pub fn tracker_sigma_rad(&self) -> Vector3<f64> {
        Vector3::new(
            self.tracker_cross_arcsec,
            self.tracker_cross_arcsec,
            self.tracker_roll_arcsec,
        ) * ARCSEC
    }

    /// Accelerometer white noise as a tilt, radians (`σa / γ`).
    pub fn accel_rad(&self) -> f64 {
        self.accel_ug * 1e-6
    }
}

/// An error source of the paper (the rows of Table 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Source {
    /// σa.
    Accelerometer,
    /// σe.
    Alignment,
    /// σc.
    TrackerCross,
    /// σb.
    TrackerRoll,
    /// σg.
    Gravity,
    /// σT.
    Clock,
}

impl Source {
    /// Every source, in the interface's row order.
    pub const ALL: [Source; 6] = [
        Source::Accelerometer,
        Source::Alignment,
        Source::TrackerCross,
        Source::TrackerRoll,
        Source::Gravity,
        Source::Clock,
    ];

    /// The interface name of the row.
    pub fn name(&self) -> &'static str {
        match self {
            Source::Accelerometer => "accelerometer",
            Source::Alignment => "alignment",
            Source::TrackerCross => "tracker_cross",
            Source::TrackerRoll => "tracker_roll",
            Source::Gravity => "gravity",
            Source::Clock => "clock",
        }
    }

    /// Does averaging over a window shrink it?
    pub fn is_white(&self) -> bool {
        matches!(
            self,
            Source::Accelerometer | Source::TrackerCross | Source::TrackerRoll
        )
    }

    /// Indices of its components in the 12-vector of [`Perturbation::to_vector`].
    fn components(&self) -> &'static [usize] {
        match self {
            Source::TrackerCross => &[0, 1],
            Source::TrackerRoll => &[2],
            Source::Accelerometer => &[3, 4, 5],
            Source::Alignment => &[6, 7, 8],
            Source::Gravity => &[9, 10],
            Source::Clock => &[11],
        }
    }

    /// 1σ of each component (same order as `components`) for one frame/sample.
    fn sigma(&self, spec: &ErrorSpec) -> f64 {
        match self {
            Source::TrackerCross => spec.tracker_cross_arcsec * ARCSEC,
            Source::TrackerRoll => spec.tracker_roll_arcsec * ARCSEC,
            Source::Accelerometer => spec.accel_ug * 1e-6,
            Source::Alignment => spec.alignment_deg.to_radians(),
            Source::Gravity => spec.gravity_ug * 1e-6,
            Source::Clock => spec.clock_s,
        }
    }
}

/// One draw of every sensor error.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Perturbation {
    /// Tracker error δθ, sensor frame, radians.
    pub tracker: Vector3<f64>,
    /// Accelerometer error δA/γ, body frame.
    pub accel: Vector3<f64>,
    /// Misalignment δe, body frame, radians.
    pub alignment: Vector3<f64>,
    /// Horizontal gravity (δgN, δgE)/γ.
    pub gravity: Vector2<f64>,
    /// Clock error δT, seconds.
    pub clock_s: f64,
}

impl Perturbation {
    /// The 12 components: tracker 0–2, accel 3–5, alignment 6–8, gravity 9–10, clock 11.
    pub fn to_vector(&self) -> SMatrix<f64, 12, 1> {
        let mut v = SMatrix::<f64, 12, 1>::zeros();
        v.fixed_rows_mut::<3>(0).copy_from(&self.tracker);
        v.fixed_rows_mut::<3>(3).copy_from(&self.accel);
        v.fixed_rows_mut::<3>(6).copy_from(&self.alignment);
        v.fixed_rows_mut::<2>(9).copy_from(&self.gravity);
        v[11] = self.clock_s;
        v
    }

    /// Inverse of [`Perturbation::to_vector`].
    pub fn from_vector(v: &SMatrix<f64, 12, 1>) -> Self {
        Self {
            tracker: v.fixed_rows::<3>(0).into_owned(),
            accel: v.fixed_rows::<3>(3).into_owned(),
            alignment: v.fixed_rows::<3>(6).into_owned(),
            gravity: v.fixed_rows::<2>(9).into_owned(),
            clock_s: v[11],
        }
    }
}

/// A static rig as it truly is: position, attitude and nominal mount.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rig {
    /// Astronomical latitude, radians.
    pub lat: f64,
    /// Astronomical longitude, radians.
    pub lon: f64,
    /// Azimuth of body +x, radians.
    pub azimuth: f64,
    /// Body tilt.
    pub tilt: Tilt,
    /// Nominal mount (what the solve assumes).
    pub mount: Mount,
}

impl Rig {
    /// The rig a solution describes (for the covariance of a fix).
    pub fn at(s: &Solution, tilt: Tilt, mount: Mount) -> Self {
        Self {
            lat: s.lat,
            lon: s.lon,
            azimuth: s.azimuth,
            tilt,
            mount,
        }
    }

    /// The true Earth-fixed tracker attitude with misalignment `alignment`.
    fn true_c_s_e(&self, alignment: &Vector3<f64>) -> Rotation3<f64> {
        let mount = Mount {
            c_s_b: exp(alignment) * self.mount.c_s_b,
        };
        solver::forward(self.lat, self.lon, &self.tilt, self.azimuth, &mount)
    }

    /// The Earth-fixed attitude a tracker frame with error `tracker` yields, after a
    /// reduction with clock error `clock_s` (eqs. 1, 8, 9).
    pub fn measure_attitude(
        &self,
        tracker: &Vector3<f64>,
        alignment: &Vector3<f64>,
        clock_s: f64,
    ) -> Rotation3<f64> {
        rz(-OMEGA_E * clock_s) * self.true_c_s_e(alignment) * exp(tracker)
    }

    /// The specific force an inclinometer sample with errors measures, in units of γ
    /// (eqs. 3, 6, 7): `−C_n^b (δgN, δgE, 1) + δA`.
    pub fn measure_accel(&self, accel: &Vector3<f64>, gravity: &Vector2<f64>) -> Vector3<f64> {
        let c_n_b = solver::c_b_n(&self.tilt, self.azimuth).inverse();
        -(c_n_b * Vector3::new(gravity.x, gravity.y, 1.0)) + accel
    }

    /// Measured inputs for one draw of every error: `(Ĉ_s^e, Â^b/γ)`.
    pub fn measure(&self, p: &Perturbation) -> (Rotation3<f64>, Vector3<f64>) {
        (
            self.measure_attitude(&p.tracker, &p.alignment, p.clock_s),
            self.measure_accel(&p.accel, &p.gravity),
        )
    }

    /// Solves from the measured inputs of `p`, with the nominal mount.
    pub fn solve_perturbed(&self, p: &Perturbation) -> Result<Solution, Error> {
        let (c, a) = self.measure(p);
        solver::solve(&c, &Tilt::from_specific_force(&a)?, &self.mount)
    }

    /// Error of a solution against this rig: (north m, east m, azimuth rad).
    pub fn error(&self, s: &Solution) -> Vector3<f64> {
        Vector3::new(
            EARTH_RADIUS_M * (s.lat - self.lat),
            EARTH_RADIUS_M * self.lat.cos() * wrap_pi(s.lon - self.lon),
            wrap_pi(s.azimuth - self.azimuth),
        )
    }

    /// Jacobian of [`Rig::error`]∘[`Rig::solve_perturbed`] with respect to the 12 error
    /// components at zero error, from the solve's equations.
    ///
    /// Every error turns `C* = C_n^e Rz(ψb)` (eq. 12) on the left by a small NED rotation ε:
    /// differentiating `Rz(λ) Ry(−φ − π/2) Rz(ψb)` gives `ε = δλ ẑ_e − δφ E + δψb D`, i.e.
    /// `δφ = −ε_E`, `δλ = ε_N / cos φ`, `δψb = ε_D + tan φ ε_N`. The tracker's δθ is
    /// `ε = C_s^n δθ` (eq. 1), the misalignment's `C_b^n δe` (eq. 9), the clock's
    /// `−ωe δT ẑ_e` (eq. 8); a tilt change `Ry(θ+δθ) Rx(φ+δφ) = exp([τ×]) Ry(θ) Rx(φ)`,
    /// `τ = (δφ cos θ, δθ, −δφ sin θ)`, gives `ε = −Rz(ψb) τ`, with δφ, δθ the derivatives of
    /// [`Tilt::from_specific_force`]'s `atan2(−Ay, −Az)` and `asin(Ax/|A|)`.
    pub fn jacobian(&self) -> Result<SMatrix<f64, 3, 12>, Error> {
        let c_b_n = solver::c_b_n(&self.tilt, self.azimuth);
        let c_n_b = c_b_n.inverse();
        let a = -(c_n_b * Vector3::z());
        let tilt = Tilt::from_specific_force(&a)?;
        // The unperturbed solve: the same errors (tilt, pole) as the perturbed ones.
        solver::solve(&self.true_c_s_e(&Vector3::zeros()), &tilt, &self.mount)?;
        let (sl, cl) = self.lat.sin_cos();
        #[rustfmt::skip]
        let to_error = Matrix3::new(
            0.0, -EARTH_RADIUS_M, 0.0,
            EARTH_RADIUS_M, 0.0, 0.0,
            sl / cl, 0.0, 1.0,
        );
        let h2 = a.y * a.y + a.z * a.z;
        let d_roll = Vector3::new(0.0, a.z, -a.y) / h2;
        let d_pitch = (Vector3::x() - a * (a.x / a.norm_squared())) / h2.sqrt();
        let (sp, cp) = tilt.pitch.sin_cos();
        let tau =
            Vector3::new(cp, 0.0, -sp) * d_roll.transpose() + Vector3::y() * d_pitch.transpose();
        let accel = -(rz(self.azimuth) * tau);
        let mut j = SMatrix::<f64, 3, 12>::zeros();
        let c_s_n = c_b_n * self.mount.c_s_b;
        j.fixed_columns_mut::<3>(0)
            .copy_from(&(to_error * c_s_n.matrix()));
        j.fixed_columns_mut::<3>(3).copy_from(&(to_error * accel));
        j.fixed_columns_mut::<3>(6)
            .copy_from(&(to_error * c_b_n.matrix()));
        let gravity = -(accel * c_n_b.matrix().fixed_columns::<2>(0));
        j.fixed_columns_mut::<2>(9).copy_from(&(to_error * gravity));
        j.set_column(11, &(to_error * Vector3::new(cl, 0.0, -sl) * -OMEGA_E));
        // What is below the rotation matrices' rounding (a few ε of the entry's scale) is a
        // zero of the solve, e.g. the roll about a boresight at the zenith: kept exact.
        for c in 0..12 {
            let col = if c == 11 { OMEGA_E } else { 1.0 };
            for (r, row) in [EARTH_RADIUS_M, EARTH_RADIUS_M, 1.0]
                .into_iter()
                .enumerate()
            {
                if j[(r, c)].abs() < 1e-14 * row * col {
                    j[(r, c)] = 0.0;
                }
            }
        }
        Ok(j)
    }
}

/// Elevation of the tracker's boresight (sensor +z) above the horizon, radians: where the
/// tracker looks through the air, for the refraction it sees.
pub fn boresight_elevation(rig: &Rig) -> f64 {
    let b = rig.true_c_s_e(&Vector3::zeros()) * Vector3::z();
    let (sl, cl) = rig.lat.sin_cos();
    let (so, co) = rig.lon.sin_cos();
    let up = Vector3::new(cl * co, cl * so, sl);
    up.dot(&b).clamp(-1.0, 1.0).asin()
}

/// Covariance of (north m, east m, azimuth rad) from a refraction error of 1σ `sigma_rad`:
/// refraction turns the apparent field about the horizontal axis `up × b` (b the boresight,
/// sensor +z, in the Earth frame), i.e. `Ĉ_s^e = exp([δR h×]) C_s^e = C_s^e exp([δR C_s^eᵀh ×])`,
/// a cross-boresight tracker error along `C_s^eᵀh`, propagated with [`Rig::jacobian`]'s tracker
/// columns. Zero with the boresight at the zenith.
pub fn refraction(rig: &Rig, sigma_rad: f64) -> Result<Matrix3<f64>, Error> {
    let c = rig.true_c_s_e(&Vector3::zeros());
    let (sl, cl) = rig.lat.sin_cos();
    let (so, co) = rig.lon.sin_cos();
    let up = Vector3::new(cl * co, cl * so, sl);
    let h = up.cross(&(c * Vector3::z()));
    if h.norm() < 1e-9 || sigma_rad == 0.0 {
        return Ok(Matrix3::zeros());
    }
    let a = c.inverse() * h.normalize();
    let j = rig.jacobian()?;
    let v = j.fixed_columns::<3>(0) * a * sigma_rad;
    Ok(v * v.transpose())
}

/// How many independent frames and samples a window averaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Averaging {
    /// Tracker frames in the mean.
    pub frames: usize,
    /// Inclinometer samples in the mean.
    pub samples: usize,
}

/// 1σ of a covariance: north m, east m, azimuth rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sigmas {
    /// North, metres.
    pub north_m: f64,
    /// East, metres.
    pub east_m: f64,
    /// Azimuth, radians.
    pub azimuth_rad: f64,
}

impl Sigmas {
    /// Square roots of the diagonal of `cov`.
    pub fn of(cov: &Matrix3<f64>) -> Self {
        Self {
            north_m: cov[(0, 0)].max(0.0).sqrt(),
            east_m: cov[(1, 1)].max(0.0).sqrt(),
            azimuth_rad: cov[(2, 2)].max(0.0).sqrt(),
        }
    }
}

/// The propagated covariance, per source and in all, of (north m, east m, azimuth rad).
#[derive(Debug, Clone, PartialEq)]
pub struct Propagated {
    /// Per source, in [`Source::ALL`] order.
    pub per_source: [(Source, Matrix3<f64>); 6],
    /// The sum: sources are independent.
    pub total: Matrix3<f64>,
    /// The Jacobian it came from.
    pub jacobian: SMatrix<f64, 3, 12>,
}

impl Propagated {
    /// The covariance of one source.
    pub fn source(&self, s: Source) -> Matrix3<f64> {
        self.per_source
            .iter()
            .find(|(x, _)| *x == s)
            .map(|(_, m)| *m)
            .unwrap_or_else(Matrix3::zeros)
    }
}

fn project(j: &SMatrix<f64, 3, 12>, var: &SMatrix<f64, 12, 1>) -> Matrix3<f64> {
    // J D column by column: the product with a diagonal D adds only exact zeros.
    let mut jd = *j;
    for (mut col, v) in jd.column_iter_mut().zip(var.iter()) {
        col *= *v;
    }
    let c = jd * j.transpose();
    // Exactly symmetric (PSD by construction: J D Jᵀ with D ≥ 0).
    (c + c.transpose()) * 0.5
}

/// Propagates `spec` through the solve of `rig`, white terms divided by `avg`.
pub fn propagate(rig: &Rig, spec: &ErrorSpec, avg: Averaging) -> Result<Propagated, Error> {
    let spec = spec.validated()?;
    if avg.frames == 0 || avg.samples == 0 {
        return Err(Error::EmptyWindow("no frames or samples to propagate over"));
    }
    let j = rig.jacobian()?;
    let mut total = Matrix3::zeros();
    let per_source = Source::ALL.map(|s| {
        let mut var = SMatrix::<f64, 12, 1>::zeros();
        let n = match s {
            Source::TrackerCross | Source::TrackerRoll => avg.frames as f64,
            Source::Accelerometer => avg.samples as f64,
            _ => 1.0,
        };
        for &c in s.components() {
            var[c] = s.sigma(&spec).powi(2) / n;
        }
        let cov = project(&j, &var);
        total += cov;
        (s, cov)
    });
    Ok(Propagated {
        per_source,
        total,
        jacobian: j,
    })
}

/// The white-noise covariance a window's empirical scatter implies: the same Jacobian with
/// the measured per-axis tracker scatter (radians, sensor frame) and tilt scatter (body x, y,
/// radians) in place of the specification.
pub fn empirical_white(
    jacobian: &SMatrix<f64, 3, 12>,
    tracker_scatter: &Vector3<f64>,
    tilt_scatter: [f64; 2],
    avg: Averaging,
) -> Matrix3<f64> {
    let mut var = SMatrix::<f64, 12, 1>::zeros();
    let nf = avg.frames.max(1) as f64;
    let ns = avg.samples.max(1) as f64;
    for i in 0..3 {
        var[i] = tracker_scatter[i].powi(2) / nf;
    }
    // The residual of a unit specific force is the accelerometer error across it; its z
    // component is second order, so z gets the mean of x and y.
    var[3] = tilt_scatter[0].powi(2) / ns;
    var[4] = tilt_scatter[1].powi(2) / ns;
    var[5] = 0.5 * (var[3] + var[4]);
    project(jacobian, &var)
}

/// Which way a window contradicts the noise model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Inconsistency {
    /// The scatter is larger than the configured white noise explains (motion, vibration, a
    /// sensor worse than its specification).
    ScatterTooLarge,
    /// The scatter is much smaller than configured: the published σ is pessimistic.
    ScatterTooSmall,
}

/// A χ² test of a window's residuals against the configured white noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Consistency {
    /// `Σ rᵀ W⁻¹ r`.
    pub chi2: f64,
    /// Degrees of freedom.
    pub dof: usize,
    /// Probability of a χ² at least this large if the model holds.
    pub p_upper: f64,
    /// Set when either tail probability is below [`Consistency::ALPHA`].
    pub flag: Option<Inconsistency>,
}

impl Consistency {
    /// Two-sided significance of the flag: 1e-3 per tail.
    pub const ALPHA: f64 = 1e-3;

    /// Tests `chi2` with `dof` degrees of freedom (Wilson–Hilferty normal approximation of
    /// the χ² distribution, good to ~1e-3 in probability for dof ≥ 3). `None` for dof 0.
    pub fn test(chi2: f64, dof: usize) -> Option<Self> {
        if dof == 0 || !chi2.is_finite() {
            return None;
        }
        let k = dof as f64;
        let v = 2.0 / (9.0 * k);
        let z = ((chi2 / k).cbrt() - (1.0 - v)) / v.sqrt();
        let p_upper = 0.5 * erfc(z / std::f64::consts::SQRT_2);
        let flag = if p_upper < Self::ALPHA {
            Some(Inconsistency::ScatterTooLarge)
        } else if 1.0 - p_upper < Self::ALPHA {
            Some(Inconsistency::ScatterTooSmall)
        } else {
            None
        };
        Some(Self {
            chi2,
            dof,
            p_upper,
            flag,
        })
    }
}

/// Complementary error function (Numerical Recipes' `erfcc`, Chebyshev fit, |ε| < 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`Rig::jacobian`] by central differences of [`Rig::solve_perturbed`].
    fn jacobian_by_differences(rig: &Rig) -> Result<SMatrix<f64, 3, 12>, Error> {
        let mut j = SMatrix::<f64, 3, 12>::zeros();
        for c in 0..12 {
            // Steps of ~1e-6 rad: truncation O(h²) ~ 1e-12 relative, rounding ~1e-10.
            let h = if c == 11 { 1e-6 / OMEGA_E } else { 1e-6 };
            let mut v = SMatrix::<f64, 12, 1>::zeros();
            v[c] = h;
            let plus = rig.error(&rig.solve_perturbed(&Perturbation::from_vector(&v))?);
            v[c] = -h;
            let minus = rig.error(&rig.solve_perturbed(&Perturbation::from_vector(&v))?);
            j.set_column(c, &((plus - minus) / (2.0 * h)));
        }
        Ok(j)
    }

    #[test]
    fn jacobian_matches_central_differences() {
        // The differences' own error: truncation h²/6 |f'''| ~ 2e-13 of a column (f''' of an
        // angle in a rotation is O(1), tan φ ≤ 2 here) and rounding ε_solve / h, the solve's
        // angles good to ~1e-15 rad (a dozen unit-size roundings of 1.1e-16): ~1e-9 of a
        // column. Bound: 1e-8 of the row's scale (RE for north/east, 1 for azimuth) times the
        // column's (ωe for the clock, 1 otherwise).
        let mounts = [
            Mount::zenith(),
            Mount::from_degrees(150.0, 20.0, -35.0),
            Mount::from_degrees(0.0, 0.0, 0.0),
        ];
        let mut worst = 0f64;
        for (lat, lon, az, roll, pitch) in [
            (35.0, 50.0, 0.0, 0.0, 0.0),
            (-60.0, -120.0, 200.0, 1.5, -2.0),
            (10.0, 179.0, 90.0, -5.0, 8.0),
            (62.0, 3.0, 330.0, 0.3, 0.1),
        ] {
            for mount in mounts {
                let rig = Rig {
                    lat: f64::to_radians(lat),
                    lon: f64::to_radians(lon),
                    azimuth: f64::to_radians(az),
                    tilt: Tilt::from_degrees(roll, pitch),
                    mount,
                };
                let (ja, jd) = (
                    rig.jacobian().unwrap(),
                    jacobian_by_differences(&rig).unwrap(),
                );
                for r in 0..3 {
                    for c in 0..12 {
                        let row = if r < 2 { EARTH_RADIUS_M } else { 1.0 };
                        let col = if c == 11 { OMEGA_E } else { 1.0 };
                        let e = (ja[(r, c)] - jd[(r, c)]).abs() / (row * col);
                        worst = worst.max(e);
                        assert!(
                            e < 1e-8,
                            "{rig:?} ({r}, {c}): {} vs {}",
                            ja[(r, c)],
                            jd[(r, c)]
                        );
                    }
                }
            }
        }
        eprintln!("worst {worst:e}");
    }

    #[test]
    fn erfc_known_values() {
        // erfc(0) = 1, erfc(1) = 0.157299207050285, erfc(2) = 0.004677734981047 (A&S Table 7.1).
        assert!((erfc(0.0) - 1.0).abs() < 2e-7);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 2e-7);
        assert!((erfc(2.0) - 0.004_677_735).abs() < 2e-7);
        assert!((erfc(-1.0) - 1.842_700_793).abs() < 2e-7);
    }

    #[test]
    fn chi2_test_flags_the_tails() {
        // dof 897 (300 frames): the mean is 897, sd √(2·897) ≈ 42.4.
        assert!(Consistency::test(897.0, 897).unwrap().flag.is_none());
        assert_eq!(
            Consistency::test(897.0 * 1.5, 897).unwrap().flag,
            Some(Inconsistency::ScatterTooLarge)
        );
        assert_eq!(
            Consistency::test(897.0 * 0.5, 897).unwrap().flag,
            Some(Inconsistency::ScatterTooSmall)
        );
        assert!(Consistency::test(1.0, 0).is_none());
    }
}
