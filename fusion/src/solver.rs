//! The astronomical solve (paper §2, equations 10–12) at any attitude, with a mount rotation.
//!
//! Closing the loop `C_e^i C_n^e C_b^n = C_s^i C_b^s` (eq. 11) with the Earth-fixed tracker
//! attitude `C_s^e = (C_e^i)ᵀ C_s^i` (eq. 23) gives (eq. 12)
//!
//! ```text
//! C* = C_s^e C_b^s Rx(φb)ᵀ Ry(θb)ᵀ = Rz(λ) Ry(−φ − π/2) Rz(ψb)
//! ```
//!
//! whose z-y-z angles are the astronomical longitude λ, latitude φ and the azimuth ψb of the
//! body +x axis. The mount is `C_s^b = Rz(yaw) Ry(pitch) Rx(roll)` (docs/interface.md `[mount]`).

use std::f64::consts::{FRAC_PI_2, TAU};

use nalgebra::Rotation3;

use crate::rotation::{self, EulerZyx};
use crate::tilt::Tilt;
use crate::units::ARCSEC;
use crate::Error;

/// The nominal tracker mount: `C_s^b`, from the interface's z-y-x Euler angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// `C_s^b`: tracker frame to body frame.
    pub c_s_b: Rotation3<f64>,
}

impl Mount {
    /// From the `[mount]` angles, degrees: `C_s^b = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_degrees(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self {
            c_s_b: EulerZyx::from_degrees(roll, pitch, yaw).to_rotation(),
        }
    }

    /// 180° roll: the tracker boresight at the zenith on a level rig.
    pub fn zenith() -> Self {
        Self::from_degrees(180.0, 0.0, 0.0)
    }
}

/// Astronomical position and azimuth of a solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    /// Astronomical latitude φ, radians.
    pub lat: f64,
    /// Astronomical longitude λ, radians, east positive, in (−π, π].
    pub lon: f64,
    /// Azimuth ψb of body +x, radians clockwise from north, in [0, 2π).
    pub azimuth: f64,
}

/// `C_n^e = Rz(λ) Ry(−φ − π/2)` (eq. 10): local NED to Earth-fixed.
pub fn c_n_e(lat: f64, lon: f64) -> Rotation3<f64> {
    rotation::rz(lon) * rotation::ry(-lat - FRAC_PI_2)
}

/// `C_b^n = Rz(ψb) Ry(θb) Rx(φb)` (eq. 4): body to local NED.
pub fn c_b_n(tilt: &Tilt, azimuth: f64) -> Rotation3<f64> {
    rotation::rz(azimuth) * rotation::ry(tilt.pitch) * rotation::rx(tilt.roll)
}

/// Wraps an angle into [0, 2π).
pub fn wrap_2pi(a: f64) -> f64 {
    let w = a.rem_euclid(TAU);
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// Wraps an angle into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = wrap_2pi(a);
    if w > std::f64::consts::PI {
        w - TAU
    } else {
        w
    }
}

/// Solves equation 12 for latitude, longitude and azimuth from the Earth-fixed tracker
/// attitude `C_s^e`, the body tilt and the mount.
///
/// Latitude is taken as `atan2(−C*₃₃, √(C*₃₁² + C*₃₂²))` (the same as `asin(−C*₃₃)`, without
/// its loss of precision near the poles). At a pole longitude and azimuth are not separable:
/// an error.
pub fn solve(c_s_e: &Rotation3<f64>, tilt: &Tilt, mount: &Mount) -> Result<Solution, Error> {
    let tilt = tilt.validated()?;
    if c_s_e.matrix().iter().any(|v| !v.is_finite()) {
        return Err(Error::InvalidInput {
            what: "attitude",
            reason: "non-finite C_s^e".into(),
        });
    }
    let c_b_s = mount.c_s_b.inverse();
    let c = c_s_e * c_b_s * rotation::rx(tilt.roll).inverse() * rotation::ry(tilt.pitch).inverse();
    let m = c.matrix();
    // 1-based C*ij is m[(i-1, j-1)].
    let horiz = m[(2, 0)].hypot(m[(2, 1)]);
    if horiz < 1e-12 {
        return Err(Error::InvalidInput {
            what: "attitude",
            reason: "the plumb line is along the Earth's axis (a pole): longitude undefined".into(),
        });
    }
    Ok(Solution {
        lat: (-m[(2, 2)]).atan2(horiz),
        lon: wrap_pi((-m[(1, 2)]).atan2(-m[(0, 2)])),
        azimuth: wrap_2pi((-m[(2, 1)]).atan2(m[(2, 0)])),
    })
}

/// The forward model of [`solve`]: the Earth-fixed tracker attitude `C_s^e = C_n^e C_b^n C_s^b`
/// of a rig at `lat`, `lon` with tilt `tilt`, azimuth `azimuth` and mount `mount`.
pub fn forward(lat: f64, lon: f64, tilt: &Tilt, azimuth: f64, mount: &Mount) -> Rotation3<f64> {
    c_n_e(lat, lon) * c_b_n(tilt, azimuth) * mount.c_s_b
}

/// Geodetic position from the astronomical one and the deflection of the vertical.
///
/// The usual geodetic convention (e.g. Hofmann-Wellenhof & Moritz, *Physical Geodesy*, 2nd ed.
/// 2006, chapter 2, "deflection of the vertical"): `ξ = Φ − φ`, `η = (Λ − λ) cos φ`, with
/// Φ, Λ astronomical and φ, λ geodetic, so `φ = Φ − ξ`, `λ = Λ − η / cos Φ`; and the Laplace
/// equation for azimuth, `α = A − η tan Φ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deflection {
    /// North–south component ξ, radians (positive: plumb line's zenith north of the normal's).
    pub xi: f64,
    /// East–west component η, radians (positive: east).
    pub eta: f64,
}

/// Geodetic latitude, longitude and azimuth (radians) from an astronomical solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Geodetic latitude, radians.
    pub lat: f64,
    /// Geodetic longitude, radians, in (−π, π].
    pub lon: f64,
    /// Geodetic azimuth of body +x (Laplace equation), radians, in [0, 2π).
    pub azimuth: f64,
}

impl Deflection {
    /// From arcseconds.
    pub fn from_arcsec(xi: f64, eta: f64) -> Self {
        Self {
            xi: xi * ARCSEC,
            eta: eta * ARCSEC,
        }
    }

    /// Applies the deflection to an astronomical solution (see the type's doc).
    pub fn geodetic(&self, s: &Solution) -> Geodetic {
        Geodetic {
            lat: s.lat - self.xi,
            lon: wrap_pi(s.lon - self.eta / s.lat.cos()),
            azimuth: wrap_2pi(s.azimuth - self.eta * s.lat.tan()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_zenith_rig_reads_its_position() {
        let (lat, lon) = (35f64.to_radians(), 50f64.to_radians());
        let tilt = Tilt::from_degrees(0.0, 0.0);
        let c = forward(lat, lon, &tilt, 0.0, &Mount::zenith());
        // Boresight +z_s is the local up: (cos φ cos λ, cos φ sin λ, sin φ).
        let up = c * nalgebra::Vector3::z();
        let expect =
            nalgebra::Vector3::new(lat.cos() * lon.cos(), lat.cos() * lon.sin(), lat.sin());
        assert!((up - expect).norm() < 1e-15);
        let s = solve(&c, &tilt, &Mount::zenith()).unwrap();
        assert!((s.lat - lat).abs() < 1e-15 && (s.lon - lon).abs() < 1e-15);
        assert!(s.azimuth.abs() < 1e-15 || (s.azimuth - TAU).abs() < 1e-15);
    }

    #[test]
    fn deflection_signs() {
        let s = Solution {
            lat: 0.5,
            lon: 1.0,
            azimuth: 0.2,
        };
        let d = Deflection {
            xi: 1e-4,
            eta: 2e-4,
        };
        let g = d.geodetic(&s);
        assert!((s.lat - g.lat - d.xi).abs() < 1e-16);
        assert!(((s.lon - g.lon) * s.lat.cos() - d.eta).abs() < 1e-16);
    }
}
