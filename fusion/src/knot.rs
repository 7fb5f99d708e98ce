//! A knot's star-field fit state and its analytic Jacobian (the reducer's knots).

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::sky::{Effects, Sky, StarRefraction};
use crate::Error;

/// Rings × stars per ring of the virtual field (48 stars: ample for a rigid fit whose
/// displacement field is smooth).
pub(crate) const RINGS: usize = 6;
pub(crate) const PER_RING: usize = 8;

/// A fit's virtual stars: each one's refraction as the last iteration solved it
/// ([`StarRefraction`]) and that iteration's (direction, apparent direction) pairs.
#[derive(Debug, Clone)]
pub(crate) struct Stars {
    pub(crate) refraction: [StarRefraction; RINGS * PER_RING],
    pub(crate) pairs: Vec<(Vector3<f64>, Vector3<f64>)>,
}

impl Stars {
    /// No refraction known yet.
    pub(crate) fn new() -> Stars {
        Stars {
            refraction: [StarRefraction::default(); RINGS * PER_RING],
            pairs: Vec::with_capacity(RINGS * PER_RING),
        }
    }
}

/// A knot's `jac` from its converged fit `q` and the fit's last `stars`: one
/// fit iteration differentiated in the attitude (what a perturbed fit from `q` gives by
/// differences). An attitude exp(δ) c_raw turns the fit's field by δᵢ = Q C_e^i δ; with
/// B = Σ a uᵀ = R H, the rotation of the polar factor is ω = (tr H · I − H)⁻¹ vee(RᵀdB −
/// dBᵀR) (the skew part of R ᵀdB = [ω×]H + dH), and per star vee(RᵀdB − dBᵀR) =
/// u × Rᵀda + du × Rᵀa with du = δᵢ × u, da its image ([`Sky::derivative`]);
/// q_e moves by C_e^iᵀ ω (to 1e-4 of itself, the size of Q).
pub(crate) fn jacobian(
    sky: &Sky,
    effects: Effects,
    q: &Rotation3<f64>,
    stars: &Stars,
) -> Result<Matrix3<f64>, Error> {
    let ob = sky.observer(effects);
    let rt = q.inverse();
    let (mut b, mut s) = (Matrix3::zeros(), Matrix3::zeros());
    for ((u, a), star) in stars.pairs.iter().zip(&stars.refraction) {
        b += a * u.transpose();
        let d = sky.derivative(u, &ob, effects, star);
        let ra = rt * a;
        for i in 0..3 {
            let du = Vector3::ith(i, 1.0).cross(u);
            let col = u.cross(&(rt * d.apply(&du))) + du.cross(&ra);
            s.set_column(i, &(s.column(i) + col));
        }
    }
    let h = rt.matrix() * b;
    let a = (Matrix3::from_diagonal_element(h.trace()) - h)
        .try_inverse()
        .ok_or(Error::NoConvergence("knot Jacobian"))?;
    let c = sky.c_e_i.matrix();
    Ok(c.transpose() * a * s * q.matrix() * c)
}
