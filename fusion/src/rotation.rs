//! Rotations: single-axis matrices, the so(3) exponential and logarithm, z-y-x Euler angles,
//! scalar-first Hamilton quaternions, and validation of untrusted input.
//!
//! Convention throughout (paper §1, docs/interface.md): `C_x^y` maps vectors expressed in frame x into
//! frame y. A quaternion `q = (w, x, y, z)` read from a tracker builds, with the Hamilton
//! formula, the matrix `C_s^i`.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

use crate::Error;

/// How far the norm of an input quaternion may be from 1 before it is refused.
///
/// A tracker that sends f32 components rounds them to about 6e-8; a frame corrupted in
/// transit gives norms anywhere. 1e-3 accepts every honest rounding with a margin of four
/// orders of magnitude and still refuses garbage; an accepted quaternion is normalised.
pub const UNIT_NORM_TOLERANCE: f64 = 1e-3;

/// How far `CᵀC` may be from `I` (max abs element) for a matrix to count as a rotation.
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-9;

/// Rotation about x by `a` radians: `[[1,0,0],[0,c,−s],[0,s,c]]`.
pub fn rx(a: f64) -> Rotation3<f64> {
    let (s, c) = a.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c))
}

/// Rotation about y by `a` radians: `[[c,0,s],[0,1,0],[−s,0,c]]`.
pub fn ry(a: f64) -> Rotation3<f64> {
    let (s, c) = a.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c))
}

/// Rotation about z by `a` radians: `[[c,−s,0],[s,c,0],[0,0,1]]`.
pub fn rz(a: f64) -> Rotation3<f64> {
    let (s, c) = a.sin_cos();
    Rotation3::from_matrix_unchecked(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
}

/// The skew-symmetric matrix `[v×]`, so that `[v×] u = v × u`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The so(3) exponential: the rotation by `|v|` radians about `v` (Rodrigues).
pub fn exp(v: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::new(*v)
}

/// The so(3) logarithm: the rotation vector `v` with `|v| ∈ [0, π]` and `exp(v) = r`.
///
/// Computed through the quaternion, `2 atan2(|v|, w)`: robust at every angle, near π (where
/// the matrix formula loses the axis) and for tiny angles (where the trace loses everything
/// below ~1e-8 rad). The closed form rather than [`log_quat`]'s series (the same to a few
/// ulps): the reducer's corrections are taken with it, and its knots are compared bit for bit.
pub fn log(r: &Rotation3<f64>) -> Vector3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(r);
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let n = v.norm();
    if n < 1e-300 {
        return Vector3::zeros();
    }
    v * (2.0 * n.atan2(w) / n)
}

/// The logarithm of a unit quaternion as a rotation vector; `q` and `−q` give the same.
///
/// Below 0.02 rad (every residual and correction a fix takes the logarithm of) by the series
/// of `2 atan(x)/x`, `x = |v|/w`, without `atan2`, `sqrt` or a division by `|v|`.
pub fn log_quat(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let t = v.norm_squared() / (w * w);
    if t < 1e-4 {
        // 2 atan(x)/x, x² = t: 2 (1 − t/3 + t²/5 − t³/7 + t⁴/9); the next term is < 1e-20.
        v * ((2.0 / w) * (1.0 - t * (1.0 / 3.0 - t * (0.2 - t * (1.0 / 7.0 - t / 9.0)))))
    } else {
        let n = v.norm();
        v * (2.0 * n.atan2(w) / n)
    }
}

/// The unit quaternion of the rotation vector `v` (`exp(v/2)`, as
/// `UnitQuaternion::from_scaled_axis`). Below 0.02 rad (the corrections and Karcher steps of
/// a fix) by the series of `cos(θ/2)` and `sin(θ/2)/θ`, without `sqrt`, `sin`, `cos` or a
/// division; larger angles through nalgebra.
pub fn exp_quat(v: &Vector3<f64>) -> UnitQuaternion<f64> {
    // h = θ²/4 = (θ/2)²; the first omitted terms, h⁵/10! and h⁵/11!, are < 3e-27.
    let h = v.norm_squared() * 0.25;
    if h >= 1e-4 {
        return UnitQuaternion::from_scaled_axis(*v);
    }
    let c = 1.0 - h * (0.5 - h * (1.0 / 24.0 - h * (1.0 / 720.0 - h / 40_320.0)));
    let s = 0.5 * (1.0 - h * (1.0 / 6.0 - h * (1.0 / 120.0 - h * (1.0 / 5_040.0 - h / 362_880.0))));
    UnitQuaternion::new_unchecked(Quaternion::from_parts(c, v * s))
}

/// z-y-x Euler angles `(roll, pitch, yaw)`, radians: the rotation `Rz(yaw) Ry(pitch) Rx(roll)`.
///
/// This is the interface's `[mount]` convention (`C_s^b = Rz(yaw) Ry(pitch) Rx(roll)`) and the
/// paper's `C_b^n = Rz(ψb) Ry(θb) Rx(φb)` (equation 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerZyx {
    /// Rotation about x, applied first, radians.
    pub roll: f64,
    /// Rotation about y, radians.
    pub pitch: f64,
    /// Rotation about z, applied last, radians.
    pub yaw: f64,
}

impl EulerZyx {
    /// From degrees.
    pub fn from_degrees(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self {
            roll: roll.to_radians(),
            pitch: pitch.to_radians(),
            yaw: yaw.to_radians(),
        }
    }

    /// The matrix `Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn to_rotation(&self) -> Rotation3<f64> {
        rz(self.yaw) * ry(self.pitch) * rx(self.roll)
    }

    /// The angles of a rotation, `pitch ∈ [−π/2, π/2]`, roll and yaw in `(−π, π]`.
    ///
    /// At `pitch = ±π/2` (gimbal lock) roll and yaw are not separable: roll is set to 0.
    pub fn from_rotation(r: &Rotation3<f64>) -> Self {
        let m = r.matrix();
        let pitch = (-m[(2, 0)]).atan2(m[(2, 1)].hypot(m[(2, 2)]));
        if m[(2, 1)].hypot(m[(2, 2)]) < 1e-12 {
            // C = Rz(yaw) Ry(±π/2): C12 = −sin(yaw), C22 = cos(yaw).
            return Self {
                roll: 0.0,
                pitch,
                yaw: (-m[(0, 1)]).atan2(m[(1, 1)]),
            };
        }
        Self {
            roll: m[(2, 1)].atan2(m[(2, 2)]),
            pitch,
            yaw: m[(1, 0)].atan2(m[(0, 0)]),
        }
    }
}

/// The rotation of a scalar-first Hamilton quaternion `[w, x, y, z]` (for a tracker: `C_s^i`).
///
/// Refuses non-finite components and norms further than [`UNIT_NORM_TOLERANCE`] from 1;
/// normalises the rest.
pub fn from_quaternion(q: [f64; 4]) -> Result<Rotation3<f64>, Error> {
    Ok(unit_quaternion(q)?.to_rotation_matrix())
}

/// The validated, normalised unit quaternion of `[w, x, y, z]` (see [`from_quaternion`]).
pub fn unit_quaternion(q: [f64; 4]) -> Result<UnitQuaternion<f64>, Error> {
    if q.iter().any(|c| !c.is_finite()) {
        return Err(Error::InvalidInput {
            what: "quaternion",
            reason: format!("non-finite component in {q:?}"),
        });
    }
    let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
    let n = quat.norm();
    if (n - 1.0).abs() > UNIT_NORM_TOLERANCE {
        return Err(Error::InvalidInput {
            what: "quaternion",
            reason: format!("norm {n} is not 1 within {UNIT_NORM_TOLERANCE}"),
        });
    }
    Ok(UnitQuaternion::from_quaternion(quat))
}

/// The scalar-first Hamilton quaternion `[w, x, y, z]` of a rotation, with `w ≥ 0`.
pub fn to_quaternion(r: &Rotation3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(r);
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [s * q.w, s * q.i, s * q.j, s * q.k]
}

/// Checks that a matrix from outside is a proper rotation: finite, `CᵀC = I` within
/// [`ORTHONORMAL_TOLERANCE`], determinant +1. `what` names it in the error.
pub fn validate(what: &'static str, m: &Matrix3<f64>) -> Result<(), Error> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(Error::InvalidInput {
            what,
            reason: "non-finite element".into(),
        });
    }
    let e = (m.transpose() * m - Matrix3::identity()).amax();
    if e > ORTHONORMAL_TOLERANCE || m.determinant() < 0.0 {
        return Err(Error::InvalidInput {
            what,
            reason: format!("not a rotation (|RᵀR − I| = {e:.1e})"),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn single_axis_rotations_turn_axes_right_handed() {
        let x = Vector3::x();
        let y = Vector3::y();
        let z = Vector3::z();
        assert!((rz(PI / 2.0) * x - y).norm() < 1e-15);
        assert!((rx(PI / 2.0) * y - z).norm() < 1e-15);
        assert!((ry(PI / 2.0) * z - x).norm() < 1e-15);
    }

    #[test]
    fn exp_log_round_trip_including_near_pi() {
        for v in [
            Vector3::new(1e-12, 0.0, 0.0),
            Vector3::new(0.3, -0.2, 0.1),
            Vector3::new(0.0, 0.0, PI - 1e-9),
            Vector3::new(1.0, 1.0, 1.0).normalize() * 3.0,
        ] {
            let r = exp(&v);
            assert!((log(&r) - v).norm() < 1e-9, "{v:?}");
            assert!((skew(&v) * Vector3::x() - v.cross(&Vector3::x())).norm() < 1e-15);
        }
    }

    /// The series branches of `log_quat` and `exp_quat` are the closed forms (`atan2`,
    /// nalgebra's `sin`/`cos`) to the last bits, on both sides of their 0.02 rad switch and
    /// down to 1e-15 rad, for either sign of the quaternion.
    #[test]
    fn small_angle_series_are_the_closed_forms() {
        let axis = Vector3::new(0.3, -0.4, 0.5).normalize();
        let closed_log = |q: &UnitQuaternion<f64>| {
            let (w, v) = if q.w < 0.0 {
                (-q.w, -q.imag())
            } else {
                (q.w, q.imag())
            };
            let n = v.norm();
            v * (2.0 * n.atan2(w) / n)
        };
        for a in [1e-15, 1e-12, 1e-9, 1e-5, 1e-3, 9e-3, 0.0199, 0.0201, 0.5] {
            let v = axis * a;
            let q = exp_quat(&v);
            let reference = UnitQuaternion::from_scaled_axis(v);
            // A few ulps of the components (≤ 1, and ≥ a/2 for the vector part).
            assert!((q.coords - reference.coords).amax() <= 4e-16, "exp {a}");
            assert!((q.norm() - 1.0).abs() <= 4e-16, "exp norm {a}");
            for q in [
                reference,
                UnitQuaternion::new_unchecked(-reference.into_inner()),
            ] {
                let l = log_quat(&q);
                assert!((l - closed_log(&q)).norm() <= 4e-16 * a, "log {a}");
                assert!((l - v).norm() <= 1e-15 * a.max(1e-15), "log∘exp {a}");
            }
        }
    }
    #[test]
    fn euler_round_trip_and_matrix_order() {
        let e = EulerZyx::from_degrees(180.0, 20.0, -45.0);
        let r = e.to_rotation();
        assert!((r.matrix() - (rz(e.yaw) * ry(e.pitch) * rx(e.roll)).matrix()).amax() < 1e-15);
        let back = EulerZyx::from_rotation(&r).to_rotation();
        assert!((back.matrix() - r.matrix()).amax() < 1e-14);
    }

    #[test]
    fn quaternion_is_hamilton_scalar_first() {
        // 90° about z: q = (cos 45°, 0, 0, sin 45°) maps sensor x to frame y.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let r = from_quaternion([h, 0.0, 0.0, h]).unwrap();
        assert!((r * Vector3::x() - Vector3::y()).norm() < 1e-15);
        let q = to_quaternion(&r);
        assert!((q[0] - h).abs() < 1e-15 && (q[3] - h).abs() < 1e-15);
    }

    #[test]
    fn bad_quaternions_are_typed_errors() {
        assert!(matches!(
            from_quaternion([f64::NAN, 0.0, 0.0, 1.0]),
            Err(Error::InvalidInput { .. })
        ));
        assert!(matches!(
            from_quaternion([0.5, 0.0, 0.0, 0.0]),
            Err(Error::InvalidInput { .. })
        ));
        assert!(from_quaternion([1.0 + 5e-4, 0.0, 0.0, 0.0]).is_ok());
        let reflection = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!(validate("m", &reflection).is_err());
        assert!(validate("m", &(reflection * 2.0)).is_err());
    }
}
