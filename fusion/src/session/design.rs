//! A window's position under a tilt bias ([`corrected`]) and its derivative, the session's
//! design ([`tilt_design`]).

use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2};

use crate::covariance::{Rig, EARTH_RADIUS_M};
use crate::solver::{self, wrap_pi, Mount, Solution};
use crate::tilt::Tilt;
use crate::Error;

/// The position a window would have solved with its tilt corrected by `b` (roll, pitch, rad):
/// `solve(forward(φ, λ, tilt, ψb), tilt − b)`, exact.
pub fn corrected(
    solution: &Solution,
    tilt: &Tilt,
    mount: &Mount,
    b: &Vector2<f64>,
) -> Result<Solution, Error> {
    let c_s_e = solver::forward(solution.lat, solution.lon, tilt, solution.azimuth, mount);
    let t = Tilt {
        roll: tilt.roll - b.x,
        pitch: tilt.pitch - b.y,
    };
    solver::solve(&c_s_e, &t, mount)
}

/// (north m, east m, azimuth rad) of `s` relative to `reference` (east at the reference's
/// latitude, as [`Rig::error`]).
pub(super) fn offset(s: &Solution, reference: &Solution) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(
        EARTH_RADIUS_M * (s.lat - reference.lat),
        EARTH_RADIUS_M * reference.lat.cos() * wrap_pi(s.lon - reference.lon),
        wrap_pi(s.azimuth - reference.azimuth),
    )
}

/// `∂(north m, east m, azimuth rad) / ∂(tilt roll, tilt pitch)` of the window's solve, at its
/// own attitude (the sign of a tilt *added* to the one used: [`corrected`] moves by `−D b`).
///
/// Analytic: `solver::solve` takes the angles of `C = A Rx(φb)ᵀ Ry(θb)ᵀ` with
/// `A = C_s^e C_b^s` fixed by the window's attitude (eq. 12), so `∂C/∂φb = A (dRx/dφb)ᵀ Ry(θb)ᵀ`
/// and `∂C/∂θb = A Rx(φb)ᵀ (dRy/dθb)ᵀ`, and the angles' derivatives follow from those of
/// `atan2(y, x)`, `(x dy − y dx) / (x² + y²)`. Errors as the solve's: a tilt at or beyond 90°,
/// a non-finite attitude, a pole.
pub fn tilt_design(
    solution: &Solution,
    tilt: &Tilt,
    mount: &Mount,
) -> Result<SMatrix<f64, 3, 2>, Error> {
    let tilt = tilt.validated()?;
    let c_s_e = solver::forward(solution.lat, solution.lon, &tilt, solution.azimuth, mount);
    if c_s_e.matrix().iter().any(|v| !v.is_finite()) {
        return Err(Error::InvalidInput {
            what: "attitude",
            reason: "non-finite C_s^e".into(),
        });
    }
    let a = c_s_e.matrix() * mount.c_s_b.matrix().transpose();
    let (sr, cr) = tilt.roll.sin_cos();
    let (sp, cp) = tilt.pitch.sin_cos();
    // Rx(φ)ᵀ, Ry(θ)ᵀ (`rotation::rx`, `ry` transposed) and their derivatives.
    let rxt = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, sr, 0.0, -sr, cr);
    let ryt = Matrix3::new(cp, 0.0, -sp, 0.0, 1.0, 0.0, sp, 0.0, cp);
    let drxt = Matrix3::new(0.0, 0.0, 0.0, 0.0, -sr, cr, 0.0, -cr, -sr);
    let dryt = Matrix3::new(-sp, 0.0, -cp, 0.0, 0.0, 0.0, cp, 0.0, -sp);
    let m = a * rxt * ryt;
    let h2 = m[(2, 0)].powi(2) + m[(2, 1)].powi(2);
    let h = h2.sqrt();
    if h < 1e-12 {
        return Err(Error::InvalidInput {
            what: "attitude",
            reason: "the plumb line is along the Earth's axis (a pole): longitude undefined".into(),
        });
    }
    let q2 = m[(0, 2)].powi(2) + m[(1, 2)].powi(2);
    let east = EARTH_RADIUS_M * solution.lat.cos();
    let mut d = SMatrix::<f64, 3, 2>::zeros();
    for (k, dm) in [a * drxt * ryt, a * rxt * dryt].iter().enumerate() {
        // lat = atan2(−m₂₂, h), h = |(m₂₀, m₂₁)|; lon = atan2(−m₁₂, −m₀₂); az = atan2(−m₂₁, m₂₀).
        let dh = (m[(2, 0)] * dm[(2, 0)] + m[(2, 1)] * dm[(2, 1)]) / h;
        let dlat = (m[(2, 2)] * dh - h * dm[(2, 2)]) / (h2 + m[(2, 2)].powi(2));
        let dlon = (m[(0, 2)] * dm[(1, 2)] - m[(1, 2)] * dm[(0, 2)]) / q2;
        let daz = (m[(2, 1)] * dm[(2, 0)] - m[(2, 0)] * dm[(2, 1)]) / h2;
        d[(0, k)] = EARTH_RADIUS_M * dlat;
        d[(1, k)] = east * dlon;
        d[(2, k)] = daz;
    }
    Ok(d)
}

/// A fix's covariance once a calibration of 1σ `sigma` (roll, pitch, radians) has been
/// removed from its tilt: the misalignment about the body's horizontal axes (σe, the
/// `alignment` source's x and y components) replaced by the calibration's own σ, propagated
/// through [`tilt_design`]. The misalignment about body z stays.
pub fn calibrated_covariance(
    cov: &Matrix3<f64>,
    rig: &Rig,
    alignment_rad: f64,
    sigma: &Vector2<f64>,
) -> Result<Matrix3<f64>, Error> {
    let j = rig.jacobian()?;
    let s = Solution {
        lat: rig.lat,
        lon: rig.lon,
        azimuth: rig.azimuth,
    };
    let d = tilt_design(&s, &rig.tilt, &rig.mount)?;
    let mut out = *cov;
    for c in [6, 7] {
        let col = j.column(c);
        out -= col * col.transpose() * alignment_rad.powi(2);
    }
    out += d * Matrix2::from_diagonal(&sigma.component_mul(sigma)) * d.transpose();
    Ok((out + out.transpose()) * 0.5)
}
