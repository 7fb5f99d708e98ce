//! The sky as a tracker on the ground sees it: where a star of known catalogue (ICRS)
//! direction appears ([`Sky::apparent`]), displaced by aberration and refraction.
//!
//! Aberration is ERFA's `ab` (relativistic, Earth barycentric velocity from `epv00` plus the
//! site's rotation velocity, [`site_velocity`]); refraction is Bennett's formula, the paper's
//! equation (2), or ERFA's `refco` (`ΔZ = A tan Z + B tan³ Z`) ([`Refraction`]), applied along
//! the vertical circle. The reducer (`correct`)
//! removes what this model adds to a reported attitude; the simulated tracker (`starfield`)
//! adds it.

use nalgebra::{Rotation3, Vector3};
use sofars::astro::{ab, refco};
use sofars::consts::SRS;
use sofars::coords::gd2gc;
use sofars::eph::epv00;

use crate::Error;

/// Speed of light, au/day (ERFA `DC`).
const C_AU_PER_DAY: f64 = 86_400.0 / (149_597_870.7e3 / 299_792_458.0);
/// Earth rotation rate, rad/s: the rate of the Earth rotation angle (ERFA `pvtob`'s `OM`).
const OMEGA_EARTH: f64 = 1.002_737_811_911_354_5 * std::f64::consts::TAU / 86_400.0;

/// Approximate site position for diurnal aberration and refraction. Astronomical latitude and
/// longitude (what the solve yields) stand in for geodetic: 50″ of deflection changes the
/// site velocity by 1e-4 of 0.3″.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Site {
    /// Latitude, radians, north positive.
    pub lat_rad: f64,
    /// Longitude, radians, east positive.
    pub lon_rad: f64,
    /// Height above the ellipsoid, m.
    pub height_m: f64,
}

impl Site {
    fn check(&self) -> Result<(), Error> {
        let ok = self.lat_rad.is_finite()
            && self.lon_rad.is_finite()
            && self.height_m.is_finite()
            && self.lat_rad.abs() <= std::f64::consts::FRAC_PI_2
            && (-1e4..1e5).contains(&self.height_m);
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidInput {
                what: "site",
                reason: format!("{self:?} is not a place on Earth"),
            })
        }
    }

    /// The local vertical (up) in ITRS from the astronomical latitude and longitude.
    fn up_itrs(&self) -> Vector3<f64> {
        let (sl, cl) = self.lat_rad.sin_cos();
        let (so, co) = self.lon_rad.sin_cos();
        Vector3::new(cl * co, cl * so, sl)
    }
}

/// The refraction model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Refraction {
    /// No refraction (a tracker above the atmosphere, or a test).
    None,
    /// Bennett's formula, paper equation (2), for the given pressure and temperature.
    Bennett {
        /// Pressure, kPa.
        pressure_kpa: f64,
        /// Temperature, °C.
        temperature_c: f64,
    },
    /// ERFA `refco` (Green 1987; Hohenkerk & Sinclair 1985): `ΔZ = A tan Z + B tan³ Z` with Z
    /// the observed zenith distance, A and B from the air ([`Refraction::erfa`]).
    Erfa {
        /// The air the constants were computed for.
        air: Air,
        /// ERFA's A, radians.
        a: f64,
        /// ERFA's B, radians.
        b: f64,
    },
}

/// The air refraction is computed for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Air {
    /// Pressure at the observer, hPa.
    pub pressure_hpa: f64,
    /// Air temperature, °C.
    pub temperature_c: f64,
    /// Relative humidity, percent (0–100).
    pub humidity_pct: f64,
    /// Effective wavelength of the tracker's passband, µm.
    pub wavelength_um: f64,
}

impl Air {
    fn check(&self) -> Result<(), Error> {
        let ok = (0.0..=2000.0).contains(&self.pressure_hpa)
            && (-100.0..=100.0).contains(&self.temperature_c)
            && (0.0..=100.0).contains(&self.humidity_pct)
            && (0.3..=100.0).contains(&self.wavelength_um);
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidInput {
                what: "refraction",
                reason: format!("{self:?} out of range"),
            })
        }
    }
}

impl Refraction {
    /// ERFA's model for `air` (`refco`, optical/IR branch below 100 µm). Errors: air out of
    /// range (pressure 0–2000 hPa, −100…100 °C, 0–100 %, 0.3–100 µm).
    pub fn erfa(air: Air) -> Result<Refraction, Error> {
        air.check()?;
        let (a, b) = refco(
            air.pressure_hpa,
            air.temperature_c,
            air.humidity_pct / 100.0,
            air.wavelength_um,
        );
        Ok(Refraction::Erfa { air, a, b })
    }

    pub(crate) fn check(&self) -> Result<(), Error> {
        match *self {
            Refraction::None => Ok(()),
            Refraction::Erfa { air, .. } => air.check(),
            Refraction::Bennett {
                pressure_kpa,
                temperature_c,
            } => {
                if pressure_kpa.is_finite()
                    && (0.0..=200.0).contains(&pressure_kpa)
                    && temperature_c.is_finite()
                    && (-100.0..=100.0).contains(&temperature_c)
                {
                    Ok(())
                } else {
                    Err(Error::InvalidInput {
                        what: "refraction",
                        reason: format!(
                            "pressure {pressure_kpa} kPa / temperature {temperature_c} °C out of range"
                        ),
                    })
                }
            }
        }
    }

    /// Refraction R (radians) at apparent elevation `el_app` (radians): paper eq. (2),
    /// `R = (1/60)(P/101)(283/(273+T)) cot(el′ + 7.31/(el′ + 4.4))` degrees (el′ in degrees),
    /// minus its value at the zenith (−0.08″) so that R is zero there, as the paper states.
    pub fn r(&self, el_app: f64) -> f64 {
        match *self {
            Refraction::None => 0.0,
            Refraction::Bennett {
                pressure_kpa,
                temperature_c,
            } => {
                let k = Self::bennett_k(pressure_kpa, temperature_c);
                (k * (bennett_cot(el_app.to_degrees()) - bennett_cot(90.0))).to_radians()
            }
            Refraction::Erfa { a, b, .. } => erfa_r(a, b, el_app).0,
        }
    }

    /// Eq. (2)'s factor `(1/60)(P/101)(283/(273+T))`, degrees per unit cotangent.
    fn bennett_k(pressure_kpa: f64, temperature_c: f64) -> f64 {
        (pressure_kpa / 101.0) * (283.0 / (273.0 + temperature_c)) / 60.0
    }

    /// The apparent elevation `el′` of a star at true elevation `el` (radians): the root of
    /// `el′ − R(el′) = el`, eq. (2) inverted. Newton's method with the derivative taken from
    /// the same cotangent (`d cot x = −(1 + cot² x) dx`), so each step costs one `tan`:
    /// from `el′ = el` the first step leaves ~R″R²/2 (≲ 1e-9 rad above 5°), the second
    /// reaches rounding. Bennett's formula is the forward model, so no closed-form inverse
    /// (Sæmundsson's is an approximation of it) would be self-consistent.
    pub fn apparent_elevation(&self, el: f64) -> f64 {
        self.solve_elevation(el, el).0
    }

    /// As [`Refraction::apparent_elevation`], Newton started from `guess` (a star's `el′`
    /// for a nearby direction: one step then suffices); also returns dR/del′ at the last
    /// step (for [`StarRefraction`]'s linearisation).
    fn solve_elevation(&self, el: f64, guess: f64) -> (f64, f64) {
        match *self {
            Refraction::None => (el, 0.0),
            Refraction::Bennett {
                pressure_kpa,
                temperature_c,
            } => Self::solve_bennett(Self::bennett_k(pressure_kpa, temperature_c), el, guess),
            // |dR/del′| ≈ A(1 + tan² z) is < 0.03 above 5°: the same iteration and bound.
            Refraction::Erfa { a, b, .. } => newton(el, guess, |e| erfa_r(a, b, e)),
        }
    }

    /// [`Refraction::solve_elevation`] for Bennett's factor `k`.
    fn solve_bennett(k: f64, el: f64, guess: f64) -> (f64, f64) {
        let c90 = bennett_cot(90.0);
        // |dR/del′| < 0.03 above 1°, so Newton converges from el′ = el.
        newton(el, guess, |e| {
            let h = e.to_degrees();
            let a = h + 4.4;
            let cot = bennett_cot(h);
            // dR/del′ (radians per radian): the degree factors cancel.
            let dr = -k * (1.0 + cot * cot) * (1.0 - 7.31 / (a * a)).to_radians();
            ((k * (cot - c90)).to_radians(), dr)
        })
    }
}

/// Newton's iteration on el′ − R(el′) = el from `guess` (from `el` when not finite), `r`
/// giving R and dR/del′ at el′: the apparent elevation and the slope at it. The remaining
/// error is ~R″·step²/2: |R″| < 1 above 5° (≲ 15 at 1°), so below 5e-13 rad (1e-7″; 7e-12 at
/// 1°) once |step| < 1e-6. The cap of 8 steps only bounds the work near the horizon, where
/// callers refuse anyway.
fn newton(el: f64, guess: f64, r: impl Fn(f64) -> (f64, f64)) -> (f64, f64) {
    let mut e = if guess.is_finite() { guess } else { el };
    let mut dr = 0.0;
    for _ in 0..8 {
        let (rv, slope) = r(e);
        dr = slope;
        let step = (e - rv - el) / (1.0 - dr);
        e -= step;
        if step.abs() < 1e-6 {
            break;
        }
    }
    (e, dr)
}

/// ERFA's refraction `R = A tan z + B tan³ z` (`refco`'s model, z = 90° − el′ the observed
/// zenith distance) at apparent elevation `el_app`, and dR/del′ = −(A + 3B tan² z)(1 + tan² z).
/// Below 3° elevation tan z is held at its 87° value (as ERFA's `atoiq` caps the model).
fn erfa_r(a: f64, b: f64, el_app: f64) -> (f64, f64) {
    let floor = 3f64.to_radians();
    let t = (std::f64::consts::FRAC_PI_2 - el_app.max(floor)).tan();
    let t2 = t * t;
    let slope = if el_app > floor {
        -(a + 3.0 * b * t2) * (1.0 + t2)
    } else {
        0.0
    };
    (t * (a + b * t2), slope)
}

/// The Earth's barycentric velocity / c (GCRS ≈ BCRS axes) and the Sun–Earth distance (au)
/// from `epv00` at the two-part TT date `(hi, lo)`. `epv00` takes TDB; TT differs by < 2 ms,
/// 1e-10 of the velocity change.
pub(crate) fn ephemeris(hi: f64, lo: f64) -> Result<(Vector3<f64>, f64), Error> {
    let (pvh, pvb) = epv00(hi, lo).ok_or_else(|| Error::InvalidInput {
        what: "time",
        reason: "outside the 1900–2100 range of epv00".into(),
    })?;
    Ok((
        Vector3::new(pvb[1][0], pvb[1][1], pvb[1][2]) / C_AU_PER_DAY,
        Vector3::new(pvh[0][0], pvh[0][1], pvh[0][2]).norm(),
    ))
}

/// `(sin x, cos x)`, by their Taylor series for the small angles refraction turns a star
/// (≤ 0.6° = 0.01 rad above 1° elevation): at |x| < 0.02 the first omitted terms,
/// x⁹/9! and x¹⁰/10!, are < 2e-21, below the rounding of either value; `sin_cos` otherwise.
/// Written out because libm's general `sin_cos` was a tenth of a knot's cost.
pub(crate) fn small_sin_cos(x: f64) -> (f64, f64) {
    if x.abs() >= 0.02 {
        return x.sin_cos();
    }
    // Horner in x² with the factorials' reciprocals as constants (multiplications, not
    // divisions: this runs for every virtual star in every fit).
    const S3: f64 = 1.0 / 6.0;
    const S5: f64 = 1.0 / 120.0;
    const S7: f64 = 1.0 / 5040.0;
    const C2: f64 = 0.5;
    const C4: f64 = 1.0 / 24.0;
    const C6: f64 = 1.0 / 720.0;
    const C8: f64 = 1.0 / 40320.0;
    let x2 = x * x;
    let s = x * (1.0 - x2 * (S3 - x2 * (S5 - x2 * S7)));
    let c = 1.0 - x2 * (C2 - x2 * (C4 - x2 * (C6 - x2 * C8)));
    (s, c)
}

/// `cot(h + 7.31/(h + 4.4))` with `h` in degrees: Bennett's argument (paper eq. 2).
fn bennett_cot(h_deg: f64) -> f64 {
    1.0 / (h_deg + 7.31 / (h_deg + 4.4)).to_radians().tan()
}

/// The site's velocity from Earth rotation, m/s, in the GCRS: `C_e^i (ω × r)` with `r` the
/// WGS84 position (`gd2gc`) and ω the rate of the Earth rotation angle (as ERFA `pvtob`).
/// Errors: a site off the Earth.
pub fn site_velocity(c_e_i: &Rotation3<f64>, site: &Site) -> Result<Vector3<f64>, Error> {
    site.check()?;
    let r =
        gd2gc(1, site.lon_rad, site.lat_rad, site.height_m).map_err(|_| Error::InvalidInput {
            what: "site",
            reason: "gd2gc rejected the position".into(),
        })?;
    let v_itrs = Vector3::new(0.0, 0.0, OMEGA_EARTH).cross(&Vector3::new(r[0], r[1], r[2]));
    Ok(c_e_i * v_itrs)
}

/// Which effects the forward model applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effects {
    /// Annual aberration only (geocentric observer).
    Annual,
    /// Annual and diurnal aberration.
    Aberration,
    /// Aberration and refraction.
    All,
}

/// The sky as seen from one place and instant: everything the forward model needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sky {
    /// ITRS → GCRS at the instant.
    pub c_e_i: Rotation3<f64>,
    /// Earth's barycentric velocity / c, GCRS (≈ BCRS axes).
    pub v_earth: Vector3<f64>,
    /// The site's velocity from Earth rotation / c, GCRS (zero without a site).
    pub v_site: Vector3<f64>,
    /// Sun–Earth distance, au (for `ab`'s gravitational term).
    pub sun_au: f64,
    /// Local vertical in GCRS (without a site: none).
    pub up: Option<Vector3<f64>>,
    /// The refraction model.
    pub refraction: Refraction,
}

impl Sky {
    /// This (geocentric) sky seen from `site`: adds the site's rotation velocity and local
    /// vertical. Errors: a site off the Earth.
    pub(crate) fn at(mut self, site: Option<&Site>) -> Result<Sky, Error> {
        if let Some(s) = site {
            s.check()?;
            self.v_site = site_velocity(&self.c_e_i, s)? / 299_792_458.0;
            self.up = Some(self.c_e_i * s.up_itrs());
        }
        Ok(self)
    }

    /// Apparent direction of a star whose catalogue (ICRS) direction is the unit vector `u`:
    /// aberration (`ab`) for the observer velocity, then refraction lifting it along its
    /// vertical circle. Errors: with refraction, a star below the horizon.
    pub fn apparent(&self, u: &Vector3<f64>, effects: Effects) -> Result<Vector3<f64>, Error> {
        let ob = self.observer(effects);
        self.apparent_from(u, &ob, effects, &mut StarRefraction::default(), false)
    }

    /// The observer's velocity for `effects` and its `sqrt(1 − v²)`: the same for every star
    /// of a fit, so computed once per fit, not per star.
    pub(crate) fn observer(&self, effects: Effects) -> Observer {
        let v = match effects {
            Effects::Annual => self.v_earth,
            _ => self.v_earth + self.v_site,
        };
        Observer {
            v: [v.x, v.y, v.z],
            bm1: (1.0 - v.norm_squared()).sqrt(),
        }
    }

    /// As [`Sky::apparent`], remembering the star's refraction in `star`: a later call for a
    /// nearby direction starts the inversion of eq. (2) from it (one Newton step), or with
    /// `linear` takes it to first order about it (no inversion: see [`StarRefraction`]).
    pub(crate) fn apparent_from(
        &self,
        u: &Vector3<f64>,
        ob: &Observer,
        effects: Effects,
        star: &mut StarRefraction,
        linear: bool,
    ) -> Result<Vector3<f64>, Error> {
        let p = ab(&[u.x, u.y, u.z], &ob.v, self.sun_au, ob.bm1);
        let a = Vector3::new(p[0], p[1], p[2]);
        if effects != Effects::All {
            return Ok(a);
        }
        let Some(up) = self.up else {
            return Ok(a);
        };
        if self.refraction == Refraction::None {
            return Ok(a);
        }
        let sin_el = a.dot(&up).clamp(-1.0, 1.0);
        let cos_ref = (1.0 - star.sin_el * star.sin_el).sqrt();
        let (el, dr) = if linear && star.known && cos_ref > 1e-3 {
            // First order in the elevation change Δ: el from sin el (error tan el·Δ²/2),
            // then Δr = Δel·R′/(1 − R′) (from el′ − R(el′) = el).
            let el = star.el + (sin_el - star.sin_el) / cos_ref;
            (
                el,
                star.r + (el - star.el) * star.slope / (1.0 - star.slope),
            )
        } else {
            let el = sin_el.asin();
            let guess = el + if star.known { star.r } else { 0.0 };
            let (e, slope) = self.refraction.solve_elevation(el, guess);
            *star = StarRefraction {
                sin_el,
                el,
                r: e - el,
                slope,
                known: true,
            };
            (el, e - el)
        };
        if el < 0.0 {
            return Err(Error::InvalidInput {
                what: "attitude",
                reason: format!(
                    "a star in the field of view is {:.2}° below the horizon: refraction undefined",
                    -el.to_degrees()
                ),
            });
        }
        let toward_zenith = up - a * sin_el;
        let n = toward_zenith.norm();
        if n < 1e-12 {
            return Ok(a); // at the zenith R = 0
        }
        let (s, c) = small_sin_cos(dr);
        Ok(a * c + toward_zenith * (s / n))
    }
}

impl Sky {
    /// The derivative of [`Sky::apparent_from`]'s map at the unit vector `u`, as its linear
    /// branch takes the refraction (what a Jacobian fit evaluates): `ab` differentiated
    /// exactly (p = w/|w|, dp = (I − ppᵀ) dw/|w|), then `a′ = a cos r + t sin r` (t the
    /// unit vector toward the zenith) with `dr = R′/(1 − R′) · d(sin el)/cos el`.
    pub(crate) fn derivative(
        &self,
        u: &Vector3<f64>,
        ob: &Observer,
        effects: Effects,
        star: &StarRefraction,
    ) -> Derivative {
        let v = Vector3::from(ob.v);
        let pdv = u.dot(&v);
        let w2 = SRS / self.sun_au;
        let w = u * ob.bm1 + v * (1.0 + pdv / (1.0 + ob.bm1)) + (v - u * pdv) * w2;
        let n = w.norm();
        let a = w / n;
        let mut d = Derivative {
            a,
            v,
            n,
            diag: ob.bm1 - w2 * pdv,
            along_v: v / (1.0 + ob.bm1) - u * w2,
            refraction: None,
        };
        let up = match self.up {
            Some(up) if effects == Effects::All && self.refraction != Refraction::None => up,
            _ => return d,
        };
        let sin_el = a.dot(&up).clamp(-1.0, 1.0);
        let toward_zenith = up - a * sin_el;
        let nz = toward_zenith.norm();
        if nz < 1e-12 {
            return d;
        }
        // r and the cos el that scales d(sin el), as `apparent_from` takes them.
        let cos_ref = (1.0 - star.sin_el * star.sin_el).sqrt();
        let (r, cos_el) = if star.known && cos_ref > 1e-3 {
            let el = star.el + (sin_el - star.sin_el) / cos_ref;
            (
                star.r + (el - star.el) * star.slope / (1.0 - star.slope),
                cos_ref,
            )
        } else {
            (star.r, nz)
        };
        let (s, c) = small_sin_cos(r);
        let t = toward_zenith / nz;
        d.refraction = Some(RefractionDerivative {
            up,
            sin_el,
            dr: star.slope / (1.0 - star.slope) / cos_el,
            sin_r: s,
            cos_r: c,
            t,
            nz,
            along_dr: t * c - a * s,
        });
        d
    }
}

/// [`Sky::apparent_from`]'s derivative at one star ([`Sky::derivative`]).
pub(crate) struct Derivative {
    /// The aberrated direction, `ab`'s w and |w|, and dw = diag du + along_v (v · du).
    a: Vector3<f64>,
    v: Vector3<f64>,
    n: f64,
    diag: f64,
    along_v: Vector3<f64>,
    refraction: Option<RefractionDerivative>,
}

/// The refraction's part of a [`Derivative`].
struct RefractionDerivative {
    up: Vector3<f64>,
    sin_el: f64,
    /// dr / d(sin el).
    dr: f64,
    sin_r: f64,
    cos_r: f64,
    t: Vector3<f64>,
    nz: f64,
    /// t cos r − a sin r.
    along_dr: Vector3<f64>,
}

impl Derivative {
    /// The apparent direction's change for a tangent change `du` of the star's.
    pub(crate) fn apply(&self, du: &Vector3<f64>) -> Vector3<f64> {
        let dw = du * self.diag + self.along_v * self.v.dot(du);
        let da = (dw - self.a * self.a.dot(&dw)) / self.n;
        let Some(r) = &self.refraction else {
            return da;
        };
        // d a′ = c da + (t c − a s) dr + s dt, dt = (I − t tᵀ) d tz / |tz|,
        // d tz = −(sin el da + a d sin el), d sin el = upᵀ da.
        let dsin = r.up.dot(&da);
        let dtz = -(da * r.sin_el + self.a * dsin);
        let dt = (dtz - r.t * r.t.dot(&dtz)) / r.nz;
        da * r.cos_r + r.along_dr * (r.dr * dsin) + dt * r.sin_r
    }
}

/// The observer of a fit's aberration ([`Sky::observer`]).
pub(crate) struct Observer {
    /// Velocity / c.
    v: [f64; 3],
    /// `sqrt(1 − |v|²)`, the reciprocal Lorentz factor `ab` takes.
    bm1: f64,
}

/// One virtual star's refraction as a fit last solved it: the true elevation (and its sine),
/// R, and dR/del′. The next fit of a nearby attitude starts its Newton step from R; a
/// converged fit's later iterations, whose stars move by ≲ 1e-3 of the correction, take R
/// to first order instead (`Reducer::fit`), and a knot's Jacobian differentiates that
/// first-order form ([`Sky::derivative`]).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct StarRefraction {
    sin_el: f64,
    el: f64,
    r: f64,
    slope: f64,
    known: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refraction_lifts_a_star_toward_the_zenith_by_eq_2() {
        let up = Vector3::z();
        let sky = Sky {
            c_e_i: Rotation3::identity(),
            v_earth: Vector3::zeros(),
            v_site: Vector3::zeros(),
            sun_au: 1.0,
            up: Some(up),
            refraction: Refraction::Bennett {
                pressure_kpa: 101.0,
                temperature_c: 10.0,
            },
        };
        let el = 30f64.to_radians();
        let u = Vector3::new(el.cos(), 0.0, el.sin());
        let a = sky.apparent(&u, Effects::All).unwrap();
        let el_app = a.z.asin();
        // Eq. (2) at the apparent elevation, with P/101 = 283/(273+T) = 1, in arcmin, minus
        // its zenith value.
        let cot = |h: f64| 1.0 / (h + 7.31 / (h + 4.4)).to_radians().tan();
        let r = (cot(el_app.to_degrees()) - cot(90.0)) / 60.0;
        assert!(((el_app - el).to_degrees() - r).abs() < 1e-12);
        assert!(
            el_app > el && a.y.abs() < 1e-15,
            "lifted in its vertical plane"
        );
        // By hand: el′ ≈ 30.03°, 30.03 + 7.31/34.43 = 30.24°, cot 30.24° = 1.7157′, plus the
        // zenith term 0.0014′: 1.717′ (Bennett 1982 tabulates 1.7′ at 30°).
        assert!((r * 60.0 - 1.717).abs() < 0.002, "{}", r * 60.0);
        // A star below the horizon is refused.
        assert!(sky
            .apparent(&Vector3::new(1.0, 0.0, -0.01).normalize(), Effects::All)
            .is_err());
    }

    #[test]
    fn erfa_refraction_is_refco_at_the_observed_zenith_distance() {
        let air = |p: f64, t: f64| Air {
            pressure_hpa: p,
            temperature_c: t,
            humidity_pct: 50.0,
            wavelength_um: 0.6,
        };
        let r30 = |air: Air| {
            let refr = Refraction::erfa(air).unwrap();
            let el = 60f64.to_radians();
            (refr.apparent_elevation(el) - el).to_degrees() * 3600.0
        };
        // 1013 hPa, 10 °C, 50 %, 0.6 µm, 30° from the zenith: 33.5″; +1 hPa +0.033″,
        // +1 K −0.120″ (refco's A ≈ 58.1″, B ≈ −0.067″ there).
        let r = r30(air(1013.0, 10.0));
        assert!((r - 33.5).abs() < 0.1, "{r}");
        let dp = r30(air(1014.0, 10.0)) - r;
        let dt = r30(air(1013.0, 11.0)) - r;
        assert!((dp - 0.033).abs() < 0.002, "{dp}");
        assert!((dt + 0.120).abs() < 0.005, "{dt}");
        // The root satisfies el′ − (A tan z′ + B tan³ z′) = el with z′ = 90° − el′.
        let refr = Refraction::erfa(air(836.0, 5.0)).unwrap();
        let Refraction::Erfa { a, b, .. } = refr else {
            unreachable!()
        };
        let el = 0.9;
        let e = refr.apparent_elevation(el);
        let tz = (std::f64::consts::FRAC_PI_2 - e).tan();
        assert!((e - (a * tz + b * tz.powi(3)) - el).abs() < 1e-15);
        assert!((refr.r(e) - (e - el)).abs() < 1e-15);
        // Out-of-range air is refused.
        assert!(Refraction::erfa(air(f64::NAN, 10.0)).is_err());
        assert!(Refraction::erfa(air(1013.0, 150.0)).is_err());
    }

    #[test]
    fn small_sin_cos_is_sin_cos() {
        for i in -2000..=2000 {
            let x = i as f64 * 1.0e-5 + 3.3e-9;
            let (s, c) = small_sin_cos(x);
            // Within an ulp or two of libm's (sin x ≤ 0.02: ulp 3.5e-18; cos ≈ 1: 1.1e-16).
            assert!((s - x.sin()).abs() <= 8e-18, "{x}");
            assert!((c - x.cos()).abs() <= 2.3e-16, "{x}");
        }
        assert_eq!(small_sin_cos(0.5), 0.5f64.sin_cos());
    }

    #[test]
    fn apparent_elevation_inverts_eq_2() {
        let refr = Refraction::Bennett {
            pressure_kpa: 101.0,
            temperature_c: 10.0,
        };
        for el_deg in [
            1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 45.0, 60.0, 75.0, 89.0, 90.0,
        ] {
            let el = f64::to_radians(el_deg);
            let e = refr.apparent_elevation(el);
            // The defining equation el′ − R(el′) = el, to rounding of a 1.6-rad quantity.
            assert!((e - refr.r(e) - el).abs() < 1e-15, "{el_deg}°");
            // From a guess 1e-7 rad off (a neighbouring star's fit) it lands on the same root.
            // Within the stopping rule's bound (`apparent_elevation_from`).
            let warm = refr.solve_elevation(el, e + 1e-7).0;
            let bound = if el_deg >= 5.0 { 5e-13 } else { 7e-12 };
            assert!((warm - e).abs() < bound, "{el_deg}°: warm {warm} vs {e}");
            // And the root a slow fixed point (contraction |dR/del′| < 0.03) reaches.
            let mut fp = el;
            for _ in 0..60 {
                fp = el + refr.r(fp);
            }
            assert!((e - fp).abs() < 1e-15, "{el_deg}°: {e} vs {fp}");
            assert!(e >= el, "refraction lifts");
        }
        assert_eq!(Refraction::None.apparent_elevation(0.5), 0.5);
    }
}
