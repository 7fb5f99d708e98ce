//! Wahba's problem — the rotation that best maps one set of directions onto another — and
//! the uniform virtual star field ([`ring_field`]) that the reducer (`correct`) and the
//! simulated tracker (`starfield`) fit with it.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::Error;

/// The rotation `R` minimising `Σ |to_k − R from_k|²` over the pairs `(from_k, to_k)` (unit
/// vectors, equal weights): Wahba's problem, the rotation of the polar decomposition of
/// `B = Σ to fromᵀ` (by Newton's iteration, see `polar`) or by SVD (Markley 1988).
/// Errors: fewer than two pairs, non-finite vectors, or a degenerate (collinear) set.
pub fn wahba(pairs: &[(Vector3<f64>, Vector3<f64>)]) -> Result<Rotation3<f64>, Error> {
    if pairs.len() < 2 {
        return Err(Error::InvalidInput {
            what: "vector pairs",
            reason: format!("{} pairs; Wahba needs at least two", pairs.len()),
        });
    }
    // B's entries summed over the pairs, row-major (the order of `b += to fromᵀ`).
    let mut s = [0.0f64; 9];
    for (from, to) in pairs {
        for i in 0..3 {
            for j in 0..3 {
                s[3 * i + j] += to[i] * from[j];
            }
        }
    }
    // A non-finite component makes its row or column of B non-finite (∞ · 0 is NaN), so
    // the pairs need looking at only then.
    if !s.iter().all(|v| v.is_finite()) {
        let finite = |v: &Vector3<f64>| v.iter().all(|c| c.is_finite());
        if !pairs.iter().all(|(f, t)| finite(f) && finite(t)) {
            return Err(Error::InvalidInput {
                what: "vector pairs",
                reason: "non-finite component".into(),
            });
        }
    }
    let b = Matrix3::from_row_slice(&s);
    if let Some(r) = polar(&b) {
        return Ok(Rotation3::from_matrix_unchecked(r));
    }
    wahba_svd(&b)
}

/// The least conditioning [`polar`] takes: `det B ≥ this · ‖B‖³` (Frobenius). A fit's star
/// field (48 stars over 20°, singular values about 47, 0.4, 0.4) has 6e-5.
const POLAR_MIN_CONDITION: f64 = 1e-9;

/// The rotation of the polar decomposition `B = R H` (`H` symmetric positive definite),
/// which is Wahba's solution when `det B > 0`, by Newton's iteration with Higham's scaling
/// (Higham 1986: `X ← (ζX + (ζX)⁻ᵀ)/2`, `ζ = (‖X⁻¹‖/‖X‖)^½`), for a `B` far from singular;
/// `None` otherwise, for the SVD. The same rotation as the SVD's to rounding (tested), in a
/// seventh of its instructions (a 3×3 SVD is a general iterative one; a fit takes a Wahba
/// solution per iteration, 2 000 an hour).
fn polar(b: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let norm = b.norm();
    let det = b.determinant();
    let conditioned =
        det.is_finite() && norm.is_finite() && det >= POLAR_MIN_CONDITION * norm.powi(3);
    if !conditioned {
        return None;
    }
    let mut x = *b;
    // Scaled Newton converges quadratically once ζ ≈ 1; the conditioning above needs at
    // most nine iterations, the star field five to six.
    for _ in 0..16 {
        let inv = x.try_inverse()?;
        let zeta = (inv.norm() / x.norm()).sqrt();
        let next = (x * zeta + inv.transpose() / zeta) * 0.5;
        let step = (next - x).norm();
        x = next;
        if step <= 1e-15 {
            return Some(x);
        }
    }
    None
}

/// Wahba's problem from `B` by SVD (Markley 1988), for what [`polar`] does not take.
fn wahba_svd(b: &Matrix3<f64>) -> Result<Rotation3<f64>, Error> {
    let svd = b.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(Error::NoConvergence("Wahba SVD"));
    };
    let mut s = svd.singular_values;
    // Sort is not guaranteed by nalgebra: the degeneracy test needs the two largest.
    s.as_mut_slice().sort_by(|a, b| b.total_cmp(a));
    // Written so that NaN singular values also fail the test.
    if s[1].partial_cmp(&(1e-12 * s[0].max(f64::MIN_POSITIVE))) != Some(std::cmp::Ordering::Greater)
    {
        return Err(Error::InvalidInput {
            what: "vector pairs",
            reason: "collinear: the rotation is not determined".into(),
        });
    }
    let d = (u * v_t).determinant().signum();
    let r = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * v_t;
    Ok(Rotation3::from_matrix_unchecked(r))
}

/// A uniform star field across a circular field of view of half-angle `half_rad` about +z:
/// `rings` equal-area rings (cos ρᵢ = 1 − (1 − cos half)(i − ½)/rings) of `per_ring` stars,
/// each ring turned by the golden angle plus `phase`. Equal counts on equal areas make the
/// rings' first three moments those of the uniform disc, so the fitted rotation does not
/// depend on how the field is turned about the boresight.
pub fn ring_field(half_rad: f64, rings: usize, per_ring: usize, phase: f64) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut v = Vec::with_capacity(rings * per_ring);
    for i in 0..rings {
        let c = 1.0 - (1.0 - half_rad.cos()) * (i as f64 + 0.5) / rings as f64;
        let s = (1.0 - c * c).max(0.0).sqrt();
        for j in 0..per_ring {
            let a = phase + golden * i as f64 + std::f64::consts::TAU * j as f64 / per_ring as f64;
            v.push(Vector3::new(s * a.cos(), s * a.sin(), c));
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation;

    #[test]
    fn wahba_recovers_a_rotation() {
        let r = Rotation3::from_euler_angles(0.3, -1.2, 2.0);
        let pairs: Vec<_> = ring_field(0.2, 3, 5, 0.0)
            .into_iter()
            .map(|v| (v, r * v))
            .collect();
        let f = wahba(&pairs).unwrap();
        assert!(rotation::log(&(f.inverse() * r)).norm() < 1e-14);
    }

    /// The polar path solves Wahba's problem: exactly paired fields give their rotation to
    /// the last bits; displaced ones (a fit's field, rotated, its targets moved by up to 1e-3
    /// rad, and wide random sets) a rotation at which `RᵀB` is symmetric (the optimum's
    /// condition) to rounding, within the SVD's own error of its rotation (~1e-13 here: its
    /// small singular pair is found to `eps · s_max`). At the conditioning limit it still
    /// agrees; past it, improper or singular, it declines, for the SVD.
    #[test]
    fn polar_solves_wahba() {
        // xorshift64: a fixed, reproducible sequence.
        let seed = std::cell::Cell::new(0x2545_f491_4f6c_dd1du64);
        let uniform = || {
            let mut x = seed.get();
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            seed.set(x);
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let unit = || Vector3::new(uniform(), uniform(), uniform()).normalize();
        let b_of = |pairs: &[(Vector3<f64>, Vector3<f64>)]| {
            pairs
                .iter()
                .fold(Matrix3::zeros(), |b, (f, t)| b + t * f.transpose())
        };
        for case in 0..300 {
            let r = Rotation3::new(unit() * (3.0 * uniform()).abs());
            let field = ring_field(10f64.to_radians(), 6, 8, uniform());
            let pairs: Vec<_> = match case % 3 {
                0 => field.into_iter().map(|v| (v, r * v)).collect(),
                1 => field
                    .into_iter()
                    .map(|v| (v, (r * v + unit() * 1e-3 * uniform()).normalize()))
                    .collect(),
                _ => (0..10)
                    .map(|_| {
                        let v = unit();
                        (v, (r * v + unit() * 0.1 * uniform()).normalize())
                    })
                    .collect(),
            };
            let b = b_of(&pairs);
            let fast = polar(&b).expect("well conditioned");
            assert!((fast.transpose() * fast - Matrix3::identity()).amax() <= 2e-15);
            assert!(fast.determinant() > 0.0);
            if case % 3 == 0 {
                assert!((fast - r.matrix()).amax() <= 1e-15, "case {case}");
            }
            let sym = fast.transpose() * b;
            assert!(
                (sym - sym.transpose()).amax() <= 1e-15 * b.norm(),
                "case {case}"
            );
            assert!(
                (fast - wahba_svd(&b).unwrap().matrix()).amax() <= 1e-12,
                "case {case}"
            );
        }
        let scaled = |s: [f64; 3]| {
            Rotation3::new(Vector3::new(0.3, -0.2, 0.5)).matrix()
                * Matrix3::from_diagonal(&Vector3::from(s))
        };
        let edge = scaled([1.0, 4e-5, 4e-5]);
        assert!(edge.determinant() >= POLAR_MIN_CONDITION * edge.norm().powi(3));
        let fast = polar(&edge).expect("at the limit");
        assert!((fast - wahba_svd(&edge).unwrap().matrix()).amax() <= 1e-12);
        for b in [
            scaled([1.0, 2e-5, 2e-5]),
            scaled([1.0, 0.5, -0.5]),
            scaled([1.0, 1.0, 0.0]),
        ] {
            assert!(polar(&b).is_none(), "{b}");
        }
    }

    #[test]
    fn wahba_rejects_degenerate_input() {
        let z = Vector3::z();
        assert!(wahba(&[(z, z)]).is_err());
        assert!(wahba(&[(z, z), (z, z), (-z, -z)]).is_err());
        let n = Vector3::new(f64::NAN, 0.0, 1.0);
        assert!(wahba(&[(n, z), (z, z)]).is_err());
    }

    #[test]
    fn ring_field_is_in_the_fov() {
        let f = ring_field(0.1, 4, 6, 0.0);
        assert_eq!(f.len(), 24);
        for v in f {
            assert!((v.norm() - 1.0).abs() < 1e-15 && v.z >= 0.1f64.cos());
        }
    }
}
