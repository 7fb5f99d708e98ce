//! The rig model: the true frames of a static rig (paper eqs. 4, 9, 10) and the per-epoch
//! draws of the bias terms of the error model.

use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

use crate::scenario::Scenario;

/// Arcseconds per radian.
pub const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);
/// Standard gravity, m/s²: the γ of eq. 3 (only ratios σ/γ enter, so its value cancels).
pub const GAMMA: f64 = 9.806_65;

/// Rotation about x by `a` radians (active, right-handed).
pub fn rx(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::x_axis(), a).matrix()
}
/// Rotation about y by `a` radians.
pub fn ry(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::y_axis(), a).matrix()
}
/// Rotation about z by `a` radians.
pub fn rz(a: f64) -> Matrix3<f64> {
    *Rotation3::from_axis_angle(&Vector3::z_axis(), a).matrix()
}
/// exp([v×]): the rotation by |v| about v.
pub fn exp_so3(v: &Vector3<f64>) -> Matrix3<f64> {
    *Rotation3::from_scaled_axis(*v).matrix()
}

/// C_n^e = Rz(λ) Ry(−φ − π/2) (paper eq. 10), radians.
pub fn c_n_e(lat: f64, lon: f64) -> Matrix3<f64> {
    rz(lon) * ry(-lat - std::f64::consts::FRAC_PI_2)
}

/// Rz(ψ) Ry(θ) Rx(φ), radians (paper eq. 4; docs/interface.md `[mount]`).
pub fn zyx(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    rz(yaw) * ry(pitch) * rx(roll)
}

/// The bias terms of one epoch, drawn from the error model.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Biases {
    /// Misalignment δe (radians, sensor frame): C_s^b = M exp([δe×]).
    pub misalignment_rad: [f64; 3],
    /// Deflection of the vertical ξ (north), η (east), radians.
    pub deflection_rad: [f64; 2],
    /// Accelerometer bias per body axis, m/s².
    pub accel_bias: [f64; 3],
    /// Unknown clock error δT of the tracker's time tags (eq. 8), seconds.
    pub clock_error_s: f64,
}

/// The rig's true geometry in one bias epoch.
#[derive(Debug, Clone, Copy)]
pub struct Epoch {
    /// The draws.
    pub biases: Biases,
    /// Astronomical latitude Φ, radians.
    pub lat_astro: f64,
    /// Astronomical longitude Λ, radians.
    pub lon_astro: f64,
    /// C_n^e of the plumb-line frame.
    pub c_n_e: Matrix3<f64>,
    /// The true C_s^b (nominal mount times misalignment).
    pub c_s_b: Matrix3<f64>,
}

/// Independent random streams: one per purpose, so that adding a fault does not change the
/// noise of another sensor.
pub fn stream(seed: u64, a: u64, b: u64) -> rand::rngs::StdRng {
    // splitmix64 of the three words, so nearby seeds give unrelated streams.
    let mut z =
        seed ^ a.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ b.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    rand::rngs::StdRng::seed_from_u64(z ^ (z >> 31))
}

/// Draws N(0, σ²); σ = 0 gives 0 without consuming the generator's sequence differently.
pub fn normal<R: Rng>(rng: &mut R, sigma: f64) -> f64 {
    // Normal::new fails only for a non-finite σ, which Scenario::check rejects.
    let z: f64 = Normal::new(0.0, 1.0).map(|n| n.sample(rng)).unwrap_or(0.0);
    z * sigma
}

/// The rig model of a scenario.
#[derive(Debug, Clone)]
pub struct Rig {
    seed: u64,
    start_us: i64,
    epoch_us: i64,
    lat: f64,
    lon: f64,
    fixed_deflection: Option<[f64; 2]>,
    mount: Matrix3<f64>,
    c_b_n: Matrix3<f64>,
    sigma_e: f64,
    fixed_misalignment: Option<[f64; 3]>,
    sigma_g: f64,
    sigma_bias_a: f64,
    sigma_t: f64,
    motion: Option<(i64, i64, f64, f64)>,
}

impl Rig {
    /// The rig of a checked scenario.
    pub fn new(sc: &Scenario, start_us: i64) -> Rig {
        let d = std::f64::consts::PI / 180.0;
        let fixed_deflection = match (sc.site.deflection_xi_arcsec, sc.site.deflection_eta_arcsec) {
            (None, None) => None,
            (xi, eta) => Some([xi.unwrap_or(0.0) * ARCSEC, eta.unwrap_or(0.0) * ARCSEC]),
        };
        Rig {
            seed: sc.seed,
            start_us,
            epoch_us: (sc.bias_epoch_s * 1e6).round() as i64,
            lat: sc.site.latitude_deg * d,
            lon: sc.site.longitude_deg * d,
            fixed_deflection,
            mount: zyx(
                sc.mount.roll_deg * d,
                sc.mount.pitch_deg * d,
                sc.mount.yaw_deg * d,
            ),
            c_b_n: zyx(
                sc.attitude.roll_deg * d,
                sc.attitude.pitch_deg * d,
                sc.attitude.azimuth_deg * d,
            ),
            sigma_e: sc.errors.alignment_deg * d,
            fixed_misalignment: sc.errors.misalignment_arcsec.map(|v| v.map(|x| x * ARCSEC)),
            sigma_g: sc.errors.gravity_ug * 1e-6,
            sigma_bias_a: sc.errors.accel_bias_ug * 1e-6 * GAMMA,
            sigma_t: sc.errors.clock_s,
            motion: sc.motion.as_ref().map(|m| {
                (
                    start_us + (m.start_s * 1e6) as i64,
                    start_us + ((m.start_s + m.duration_s) * 1e6) as i64,
                    m.amplitude_deg * d,
                    m.period_s,
                )
            }),
        }
    }

    /// The bias epoch index of time `t_us`.
    pub fn epoch_index(&self, t_us: i64) -> u64 {
        if self.epoch_us <= 0 {
            0
        } else {
            (t_us - self.start_us).max(0).div_euclid(self.epoch_us) as u64
        }
    }

    /// The start of bias epoch `k`, POSIX µs.
    pub fn epoch_start(&self, k: u64) -> i64 {
        self.start_us + self.epoch_us.max(0) * k as i64
    }

    /// The geometry of bias epoch `k` (deterministic in the seed and `k`).
    pub fn epoch(&self, k: u64) -> Epoch {
        let mut rng = stream(self.seed, 1, k);
        let mut n = |s: f64| normal(&mut rng, s);
        // Drawn either way, so a fixed misalignment leaves the other draws unchanged.
        let drawn_e = [n(self.sigma_e), n(self.sigma_e), n(self.sigma_e)];
        let misalignment_rad = self.fixed_misalignment.unwrap_or(drawn_e);
        // δg = (δgx, δgy) with σg (eq. 7): the down vector leans by δg/γ, so the zenith —
        // and the astronomical position — moves the other way: ξ = −δgx/γ, η = −δgy/γ.
        let drawn = [-n(self.sigma_g), -n(self.sigma_g)];
        let accel_bias = [
            n(self.sigma_bias_a),
            n(self.sigma_bias_a),
            n(self.sigma_bias_a),
        ];
        let clock_error_s = n(self.sigma_t);
        let deflection_rad = self.fixed_deflection.unwrap_or(drawn);
        let lat_astro = self.lat + deflection_rad[0];
        let lon_astro = self.lon + deflection_rad[1] / self.lat.cos();
        let c_s_b = self.mount * exp_so3(&Vector3::from(misalignment_rad));
        Epoch {
            biases: Biases {
                misalignment_rad,
                deflection_rad,
                accel_bias,
                clock_error_s,
            },
            lat_astro,
            lon_astro,
            c_n_e: c_n_e(lat_astro, lon_astro),
            c_s_b,
        }
    }

    /// The true C_b^n at `t_us`: the scenario attitude, plus the motion episode if any.
    pub fn c_b_n(&self, t_us: i64) -> Matrix3<f64> {
        match self.motion {
            Some((a, b, amp, period)) if t_us >= a && t_us < b => {
                let tau = (t_us - a) as f64 * 1e-6;
                let w = 2.0 * std::f64::consts::PI / period;
                // Out of phase per axis, so roll, pitch and azimuth all move.
                let (r, p, y) = (
                    amp * (w * tau).sin(),
                    amp * (1.3 * w * tau).sin(),
                    amp * (0.7 * w * tau).sin(),
                );
                self.c_b_n * zyx(r, p, y)
            }
            _ => self.c_b_n,
        }
    }

    /// The true C_s^e at `t_us` = C_n^e C_b^n C_s^b (paper eq. 11 with eq. 23).
    pub fn c_s_e(&self, ep: &Epoch, t_us: i64) -> Matrix3<f64> {
        ep.c_n_e * self.c_b_n(t_us) * ep.c_s_b
    }

    /// The true specific force in the body frame, A^b = −C_n^b g^n with g^n = (0, 0, γ)
    /// in the plumb-line frame (eq. 3), m/s².
    pub fn specific_force(&self, t_us: i64) -> Vector3<f64> {
        -(self.c_b_n(t_us).transpose() * Vector3::new(0.0, 0.0, GAMMA))
    }

    /// The geodetic latitude and longitude, radians.
    pub fn geodetic(&self) -> (f64, f64) {
        (self.lat, self.lon)
    }

    /// Whether `t_us` lies inside the motion episode.
    pub fn moving(&self, t_us: i64) -> bool {
        matches!(self.motion, Some((a, b, _, _)) if t_us >= a && t_us < b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fixed_misalignment_replaces_the_draw_in_every_epoch() {
        let sc = Scenario::from_toml(
            r#"
start = "2025-06-21T20:00:00Z"
duration_s = 120.0
bias_epoch_s = 60.0
[site]
latitude_deg = 35.0
longitude_deg = 50.0
[errors]
alignment_deg = 0.01
misalignment_arcsec = [20.0, -35.0, 45.0]
inclinometer_offset_arcsec = [25.0, -40.0]
[[sensor]]
name = "t"
role = "tracker"
protocol = "sagitta"
rate_hz = 5.0
"#,
            "t.toml",
        )
        .expect("scenario");
        let rig = Rig::new(&sc, sc.start_us().expect("start"));
        for k in 0..2 {
            let m = rig.epoch(k).biases.misalignment_rad.map(|x| x / ARCSEC);
            for (a, b) in m.iter().zip([20.0, -35.0, 45.0]) {
                assert!((a - b).abs() < 1e-9, "{m:?}");
            }
        }
        let bad = "start = \"2025-06-21T20:00:00Z\"\nduration_s = 1.0\n[site]\nlatitude_deg = 1.0\n\
                   longitude_deg = 1.0\n[errors]\ninclinometer_offset_arcsec = [1.0, nan]\n\
                   [[sensor]]\nname = \"t\"\nrole = \"tracker\"\nprotocol = \"sagitta\"\nrate_hz = 5.0\n";
        let e = Scenario::from_toml(bad, "t.toml").expect_err("nan offset");
        assert!(e.to_string().contains("inclinometer_offset_arcsec"), "{e}");
    }

    #[test]
    fn frames_follow_the_paper() {
        // Eq. 10 at φ = λ = 0: north is ECEF +z, down is −x.
        let c = c_n_e(0.0, 0.0);
        assert!((c * Vector3::x() - Vector3::z()).norm() < 1e-15);
        assert!((c * Vector3::z() + Vector3::x()).norm() < 1e-15);
        // Eq. 5 on a pitched body: θ = asin(Ax/γ), φ = atan(Ay/Az).
        let (roll, pitch) = (0.2, 0.3);
        let a = -(zyx(roll, pitch, 1.0).transpose() * Vector3::new(0.0, 0.0, GAMMA));
        assert!(((a.x / GAMMA).asin() - pitch).abs() < 1e-12);
        assert!(((a.y / a.z).atan() - roll).abs() < 1e-12);
    }
}
