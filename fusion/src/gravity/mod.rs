//! Earth gravity models: the deflection of the vertical (ξ, η) and the geoid height, from a
//! spherical-harmonic model in GeographicLib's format (C. Karney, `GravityModel`).
//!
//! starfix measures the *astronomical* latitude and longitude, the direction of the plumb line;
//! the geodetic position differs by the deflection of the vertical, ξ north–south and η
//! east–west (Φ − φ = ξ, (Λ − λ) cos φ = η), typically ~10″. A model such as EGM96 (degree
//! 360, bundled in `data/gravity/`) or EGM2008 (degree 2190) gives them to a few arcseconds.
//!
//! The model's potential less the reference ellipsoid's normal potential ([`normal`]) is the
//! disturbing potential T, summed by [`harmonic`]. As GeographicLib's `SphericalAnomaly` and
//! NGA's synthesis programs, ξ = −(∂T/∂north)/γ and η = −(∂T/∂east)/γ, the gradient taken in
//! the local *spherical* frame (geocentric latitude) at the point, γ the magnitude of normal
//! gravity there. The geoid height is GeographicLib's `GeoidHeight`: T/γ₀ on the ellipsoid
//! plus the model's correction set (height anomaly to geoid) and its height offset.
//!
//! No I/O: a model is parsed from its two files' contents, [`GravityModel::parse`] (name,
//! `.egm` text, `.egm.cof` bytes), so a caller may bundle them (`include_bytes!`) or read them
//! from GeographicLib's directories alike; parsing EGM96 is one pass over its 2 MB.
//!
//! Geodetic from astronomical: φ = Φ − ξ, λ = Λ − η / cos φ, ξ and η evaluated at the
//! astronomical position (their change over 10″ of position is far below a microarcsecond).
//!
//! One deviation from GeographicLib: for a Schmidt-normalised model the normal potential's
//! zonals are removed in Schmidt normalisation; GeographicLib removes them as fully
//! normalised whatever the file says. Published gravity models are fully normalised.

pub mod harmonic;
mod model;
pub mod normal;

pub use harmonic::{Coefficients, Normalization};
use model::{parse_coefficients, parse_metadata, Shape};
pub use model::{to_cof, GravityError};
pub use normal::NormalGravity;

use crate::units::{ARCSEC, DEG};

/// The deflection of the vertical at a point (arcseconds): ξ north–south, positive when the
/// plumb line points south of the ellipsoid normal's zenith (astronomical latitude larger);
/// η east–west, positive when the astronomical longitude is larger.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deflection {
    /// ξ, the north–south component (″).
    pub xi_arcsec: f64,
    /// η, the east–west component (″), already × cos φ.
    pub eta_arcsec: f64,
}

/// A gravity model ready for evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct GravityModel {
    name: String,
    id: String,
    description: Option<String>,
    /// The model's scaling radius a and mass constant GM.
    a: f64,
    gm: f64,
    norm: Normalization,
    /// The model's C, S less the normal potential's (C(0,0) and the even zonals removed).
    disturbing: Coefficients,
    /// The geoid correction set, already × CorrectionMultiplier.
    correction: Option<Coefficients>,
    height_offset: f64,
    earth: NormalGravity,
    /// √k for the largest degree of either set.
    roots: Vec<f64>,
}

impl GravityModel {
    /// A model from `NAME.egm` (`egm_text`) and `NAME.egm.cof` (`cof`); errors name those
    /// files and the reason. Cost: one pass over the coefficients.
    pub fn parse(name: &str, egm_text: &str, cof: &[u8]) -> Result<Self, GravityError> {
        let egm_file = format!("{name}.egm");
        let meta = parse_metadata(&egm_file, egm_text)?;
        let bad = |reason: String| GravityError::Metadata {
            file: egm_file.clone(),
            reason,
        };
        let earth = match meta.shape {
            Shape::Flattening(f) => NormalGravity::new(
                meta.reference_radius,
                meta.reference_mass,
                meta.angular_velocity,
                f,
            ),
            Shape::J2(j2) => NormalGravity::from_j2(
                meta.reference_radius,
                meta.reference_mass,
                meta.angular_velocity,
                j2,
            ),
        }
        .map_err(bad)?;
        let (mut disturbing, correction) =
            parse_coefficients(&format!("{name}.egm.cof"), &meta.id, cof)?;
        // The normal potential in the model's scaling: C(n,0) = −(GM_ref/GM)(a_ref/a)ⁿ Jₙ/√(2n+1)
        // (no √(2n+1) for Schmidt), and C(0,0) = 1 (the model's GM/r; its GM difference is
        // left out, as GeographicLib does for ξ, η and the geoid height).
        let mult = meta.reference_mass / meta.model_mass;
        let amult = meta.reference_radius / meta.model_radius;
        let mut scale = mult;
        for n in (2..=disturbing.max_degree()).step_by(2) {
            scale *= amult * amult;
            let norm = match meta.normalization {
                Normalization::Full => ((2 * n + 1) as f64).sqrt(),
                Normalization::Schmidt => 1.0,
            };
            let zonal = -scale * earth.jn(n) / norm;
            if zonal == 0.0 {
                break;
            }
            disturbing.add_zonal(n, -zonal);
        }
        let correction = correction.map(|c| c.scaled(meta.correction_multiplier));
        let nmax = disturbing
            .max_degree()
            .max(correction.as_ref().map_or(0, Coefficients::max_degree));
        Ok(Self {
            name: name.to_string(),
            id: String::from_utf8_lossy(&meta.id).into_owned(),
            description: meta.description,
            a: meta.model_radius,
            gm: meta.model_mass,
            norm: meta.normalization,
            disturbing,
            correction,
            height_offset: meta.height_offset,
            earth,
            roots: Coefficients::roots(nmax),
        })
    }

    /// The name the model was parsed under.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The 8-character ID of its files.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The `Description` of its metadata, if any.
    pub fn description(&self) -> Option<&str> {
        self.description.as_deref()
    }

    /// Maximum degree of the potential.
    pub fn max_degree(&self) -> usize {
        self.disturbing.max_degree()
    }

    /// Maximum order of the potential.
    pub fn max_order(&self) -> usize {
        self.disturbing.max_order()
    }

    /// The normalisation of its coefficients.
    pub fn normalization(&self) -> Normalization {
        self.norm
    }

    /// The reference ellipsoid and its normal gravity.
    pub fn reference(&self) -> &NormalGravity {
        &self.earth
    }

    /// The model cut at degree and order `n` (both sets), as GeographicLib's `Nmax`.
    pub fn truncate(&self, n: usize) -> Self {
        let disturbing = self.disturbing.truncate(n, n);
        let correction = self.correction.as_ref().map(|c| c.truncate(n, n));
        let nmax = disturbing
            .max_degree()
            .max(correction.as_ref().map_or(0, Coefficients::max_degree));
        Self {
            name: self.name.clone(),
            id: self.id.clone(),
            description: self.description.clone(),
            disturbing,
            correction,
            earth: self.earth.clone(),
            roots: Coefficients::roots(nmax),
            ..*self
        }
    }

    /// The deflection of the vertical at geodetic (lat, lon, h) on the model's reference
    /// ellipsoid (degrees, metres), as GeographicLib's `SphericalAnomaly`. NaN for a latitude
    /// beyond ±90° or a non-finite input.
    pub fn deflection(&self, lat_deg: f64, lon_deg: f64, h_m: f64) -> Deflection {
        let nan = Deflection {
            xi_arcsec: f64::NAN,
            eta_arcsec: f64::NAN,
        };
        if !(lat_deg.abs() <= 90.0 && lon_deg.is_finite() && h_m.is_finite()) {
            return nan;
        }
        let (p, slam, clam) = self.earth.to_cartesian(lat_deg, lon_deg, h_m);
        let (_, g) = self.disturbing.gradient(self.norm, &self.roots, self.a, p);
        let f = self.gm / self.a;
        let [gx, gy, gz] = g.map(|v| v * f);
        // The local spherical frame: geocentric latitude ψ, the given longitude (which also
        // orients the frame at a pole).
        let horiz = p[0].hypot(p[1]);
        let r = horiz.hypot(p[2]);
        let (spsi, cpsi) = if r != 0.0 {
            (p[2] / r, horiz / r)
        } else {
            sincosd(lat_deg)
        };
        let east = -slam * gx + clam * gy;
        let north = -spsi * (clam * gx + slam * gy) + cpsi * gz;
        let gamma = self.earth.gravity(p);
        Deflection {
            xi_arcsec: -north / gamma / ARCSEC,
            eta_arcsec: -east / gamma / ARCSEC,
        }
    }

    /// The geoid height (m) above the reference ellipsoid at geodetic (lat, lon), as
    /// GeographicLib's `GeoidHeight`: T/γ₀ on the ellipsoid, plus the correction set (×
    /// CorrectionMultiplier) at the same direction, plus HeightOffset. NaN for a latitude
    /// beyond ±90° or a non-finite longitude.
    pub fn geoid_height(&self, lat_deg: f64, lon_deg: f64) -> f64 {
        if !(lat_deg.abs() <= 90.0 && lon_deg.is_finite()) {
            return f64::NAN;
        }
        let (p, _, _) = self.earth.to_cartesian(lat_deg, lon_deg, 0.0);
        let t = self.disturbing.value(self.norm, &self.roots, self.a, p) * self.gm / self.a;
        let correction = self.correction.as_ref().map_or(0.0, |c| {
            let r = p[0].hypot(p[1]).hypot(p[2]);
            c.value(self.norm, &self.roots, 1.0, p.map(|v| v / r))
        });
        t / self.earth.surface_gravity(lat_deg) + correction + self.height_offset
    }
}

/// sin and cos of an angle in degrees, exact at multiples of 90° (so a pole or the
/// antimeridian lands exactly on the axis or the meridian plane).
pub(crate) fn sincosd(x: f64) -> (f64, f64) {
    let r = x % 360.0;
    let q = (r / 90.0).round();
    let a = (r - 90.0 * q) * DEG;
    let (s, c) = a.sin_cos();
    let (s, c) = match (q as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    };
    // Keep +0 (not −0) so that results do not depend on the sign of a zero.
    (s + 0.0, c + 0.0)
}
