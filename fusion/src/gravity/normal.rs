//! The normal gravity field of a level ellipsoid (Heiskanen & Moritz 1967, "Physical
//! Geodesy", §2-7 to 2-9; as GeographicLib's `NormalGravity`, C. Karney): the even zonals of its
//! potential, Somigliana's surface gravity, and the magnitude of normal gravity (gravitation
//! plus centrifugal) at any point outside the focal disc, in closed form in ellipsoidal
//! coordinates (u, β).

use super::sincosd;

/// A level ellipsoid: semi-major axis, GM, angular velocity and flattening (oblate, 0 < f < 1).
#[derive(Debug, Clone, PartialEq)]
pub struct NormalGravity {
    a: f64,
    b: f64,
    gm: f64,
    omega: f64,
    f: f64,
    e2: f64,
    /// Linear eccentricity E = √(a² − b²).
    lin_e: f64,
    /// q₀ = q(u = b), H&M 2-58.
    q0: f64,
    j2: f64,
    gamma_e: f64,
    gamma_p: f64,
}

/// H&M's q at x = E/u: ((1 + 3/x²) atan x − 3/x)/2. For small x the closed form cancels to
/// x³-size from terms of size 1/x, so the series Σₖ (−1)ᵏ⁺¹ 2k x²ᵏ⁺¹/((2k+1)(2k+3)) is used.
fn q_of(x: f64) -> f64 {
    if x < 0.5 {
        let x2 = x * x;
        let mut term = x * x2; // x^(2k+1), k = 1
        let mut sum = 0.0;
        for k in 1..40 {
            let kf = k as f64;
            let d = 2.0 * kf * term / ((2.0 * kf + 1.0) * (2.0 * kf + 3.0));
            sum += if k % 2 == 1 { d } else { -d };
            if d < 1e-18 * sum.abs() {
                break;
            }
            term *= x2;
        }
        sum
    } else {
        ((1.0 + 3.0 / (x * x)) * x.atan() - 3.0 / x) / 2.0
    }
}

/// H&M's q' = 3(1 + u²/E²)(1 − (u/E) atan(E/u)) − 1 at x = E/u (2-129), likewise by its
/// series Σⱼ (−1)ʲ⁺¹ 6 x²ʲ/((2j+1)(2j+3)) for small x.
fn qp_of(x: f64) -> f64 {
    if x < 0.5 {
        let x2 = x * x;
        let mut term = x2;
        let mut sum = 0.0;
        for j in 1..40 {
            let jf = j as f64;
            let d = 6.0 * term / ((2.0 * jf + 1.0) * (2.0 * jf + 3.0));
            sum += if j % 2 == 1 { d } else { -d };
            if d < 1e-18 * sum.abs() {
                break;
            }
            term *= x2;
        }
        sum
    } else {
        3.0 * (1.0 + 1.0 / (x * x)) * (1.0 - x.atan() / x) - 1.0
    }
}

/// J₂ of the level ellipsoid (a, GM, ω, f): H&M 2-90, J₂ = (e²/3)(1 − (2/15) m e'/q₀) with
/// m = ω²a²b/GM.
fn j2_of(a: f64, gm: f64, omega: f64, f: f64) -> f64 {
    let b = a * (1.0 - f);
    let e2 = f * (2.0 - f);
    let ep = (a * a - b * b).sqrt() / b;
    let m = omega * omega * a * a * b / gm;
    e2 / 3.0 * (1.0 - 2.0 / 15.0 * m * ep / q_of(ep))
}

impl NormalGravity {
    /// The level ellipsoid of flattening `f`; Err names what is out of range.
    pub fn new(a: f64, gm: f64, omega: f64, f: f64) -> Result<Self, String> {
        if !(a.is_finite() && a > 0.0) {
            return Err(format!("reference radius {a} is not positive"));
        }
        if !(gm.is_finite() && gm > 0.0) {
            return Err(format!("reference mass constant {gm} is not positive"));
        }
        if !omega.is_finite() {
            return Err(format!("angular velocity {omega} is not finite"));
        }
        // Oblate only: a prolate or spherical reference has no real linear eccentricity.
        if !(f > 0.0 && f < 1.0) {
            return Err(format!("flattening {f} is not in (0, 1)"));
        }
        let b = a * (1.0 - f);
        let e2 = f * (2.0 - f);
        let lin_e = (a * a - b * b).sqrt();
        let ep = lin_e / b;
        let q0 = q_of(ep);
        let m = omega * omega * a * a * b / gm;
        // H&M 2-141: equatorial and polar gravity.
        let r = m * ep * qp_of(ep) / q0;
        let gamma_e = gm / (a * b) * (1.0 - m - r / 6.0);
        let gamma_p = gm / (a * a) * (1.0 + r / 3.0);
        if !(gamma_e > 0.0 && gamma_p > 0.0) {
            return Err("the rotation is too fast for a level ellipsoid".into());
        }
        Ok(Self {
            a,
            b,
            gm,
            omega,
            f,
            e2,
            lin_e,
            q0,
            j2: j2_of(a, gm, omega, f),
            gamma_e,
            gamma_p,
        })
    }

    /// The level ellipsoid of dynamical form factor `j2`: its flattening by bisection on
    /// H&M 2-90 (J₂ grows with f).
    pub fn from_j2(a: f64, gm: f64, omega: f64, j2: f64) -> Result<Self, String> {
        if !(j2.is_finite() && a.is_finite() && a > 0.0 && gm.is_finite() && gm > 0.0) {
            return Err(format!(
                "dynamical form factor {j2} (or a, GM) is not usable"
            ));
        }
        let (mut lo, mut hi) = (1e-9, 0.5);
        let (jlo, jhi) = (j2_of(a, gm, omega, lo), j2_of(a, gm, omega, hi));
        if !(jlo <= j2 && j2 <= jhi) {
            return Err(format!(
                "dynamical form factor {j2} fits no flattening in (0, 1/2)"
            ));
        }
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if j2_of(a, gm, omega, mid) < j2 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Self::new(a, gm, omega, 0.5 * (lo + hi))
    }

    /// Semi-major axis (m).
    pub fn a(&self) -> f64 {
        self.a
    }

    /// Flattening.
    pub fn flattening(&self) -> f64 {
        self.f
    }

    /// GM (m³/s²).
    pub fn gm(&self) -> f64 {
        self.gm
    }

    /// The unnormalised even zonal Jₙ of the normal potential (H&M 2-92); 0 for odd n.
    /// Jₙ₌₂ₖ = (−1)ᵏ⁺¹ 3 e²ᵏ (1 − k + 5k J₂/e²)/((2k+1)(2k+3)).
    pub fn jn(&self, n: usize) -> f64 {
        if n % 2 == 1 || n == 0 {
            return if n == 0 { -1.0 } else { 0.0 };
        }
        let k = n / 2;
        let mut e2k = 1.0;
        for _ in 0..k {
            e2k *= -self.e2;
        }
        let kf = k as f64;
        -3.0 * e2k * ((1.0 - kf) + 5.0 * kf * self.j2 / self.e2)
            / ((2.0 * kf + 1.0) * (2.0 * kf + 3.0))
    }

    /// Somigliana's normal gravity on the ellipsoid at geodetic latitude `lat_deg` (m/s²).
    pub fn surface_gravity(&self, lat_deg: f64) -> f64 {
        let (s, c) = sincosd(lat_deg);
        let (s2, c2) = (s * s, c * c);
        (self.a * self.gamma_e * c2 + self.b * self.gamma_p * s2)
            / (self.a * self.a * c2 + self.b * self.b * s2).sqrt()
    }

    /// Geocentric Cartesian coordinates (m) of geodetic (lat, lon, h), with sin λ and cos λ.
    pub fn to_cartesian(&self, lat_deg: f64, lon_deg: f64, h: f64) -> ([f64; 3], f64, f64) {
        let (sphi, cphi) = sincosd(lat_deg);
        let (slam, clam) = sincosd(lon_deg);
        let n = self.a / (1.0 - self.e2 * sphi * sphi).sqrt();
        let p = (n + h) * cphi;
        (
            [p * clam, p * slam, (n * (1.0 - self.e2) + h) * sphi],
            slam,
            clam,
        )
    }

    /// |γ|, the magnitude of normal gravity (gravitation and centrifugal) at (x, y, z), from
    /// the gradient of H&M 2-126 in ellipsoidal coordinates (2-129): NaN on the focal disc.
    pub fn gravity(&self, [x, y, z]: [f64; 3]) -> f64 {
        let e2l = self.lin_e * self.lin_e;
        let p2 = x * x + y * y;
        let d = p2 + z * z - e2l;
        // u² from x² + y² = (u² + E²) cos²β, z = u sin β (H&M 6-8); the larger root, the
        // subtraction-free form where d < 0.
        let disc = (d * d + 4.0 * e2l * z * z).sqrt();
        let u2 = if d >= 0.0 {
            0.5 * (d + disc)
        } else {
            2.0 * e2l * z * z / (disc - d)
        };
        let u = u2.sqrt();
        let ue = (u2 + e2l).sqrt();
        let (sb, cb) = {
            let (s, c) = (z / u, p2.sqrt() / ue);
            let h = s.hypot(c);
            (s / h, c / h)
        };
        let x_e = self.lin_e / u;
        let w = ((u2 + e2l * sb * sb) / (u2 + e2l)).sqrt();
        let w2 = self.omega * self.omega;
        let a2 = self.a * self.a;
        let gu = self.gm / (u2 + e2l)
            + w2 * a2 * self.lin_e / (u2 + e2l)
                * (qp_of(x_e) / self.q0)
                * (0.5 * sb * sb - 1.0 / 6.0)
            - w2 * u * cb * cb;
        let gb = (-w2 * a2 * q_of(x_e) / (self.q0 * ue) + w2 * ue) * sb * cb;
        gu.hypot(gb) / w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wgs84() -> NormalGravity {
        NormalGravity::new(6378137.0, 3986004.418e8, 7292115e-11, 1.0 / 298.257223563).unwrap()
    }

    #[test]
    fn wgs84_constants_are_those_of_tr8350_2() {
        let g = wgs84();
        // NIMA TR8350.2 (3rd ed.), Table 3.3 and eq. 4-1.
        assert!((g.gamma_e - 9.7803253359).abs() < 1e-10, "{}", g.gamma_e);
        assert!((g.gamma_p - 9.8321849378).abs() < 1e-10, "{}", g.gamma_p);
        let c20 = -g.jn(2) / 5f64.sqrt();
        assert!((c20 - -0.484166774985e-3).abs() < 1e-14, "{c20}");
    }

    #[test]
    fn closed_form_gravity_is_somigliana_on_the_surface() {
        let g = wgs84();
        for lat in [-90.0, -60.0, -12.5, 0.0, 33.3, 75.0, 89.9, 90.0] {
            let (x, _, _) = g.to_cartesian(lat, 17.0, 0.0);
            let got = g.gravity(x);
            let want = g.surface_gravity(lat);
            assert!((got - want).abs() < 1e-12 * want, "{lat}: {got} {want}");
        }
    }

    #[test]
    fn series_and_closed_forms_of_q_meet() {
        for x in [0.45, 0.5, 0.55] {
            let closed = ((1.0 + 3.0 / (x * x)) * f64::atan(x) - 3.0 / x) / 2.0;
            assert!((q_of(x) - closed).abs() < 1e-14, "{x}");
            let closed = 3.0 * (1.0 + 1.0 / (x * x)) * (1.0 - f64::atan(x) / x) - 1.0;
            assert!((qp_of(x) - closed).abs() < 1e-13, "{x}");
        }
    }

    #[test]
    fn j2_round_trips() {
        let g = wgs84();
        let h = NormalGravity::from_j2(g.a, g.gm, g.omega, g.j2).unwrap();
        assert!((h.f - g.f).abs() < 1e-15);
    }
}
