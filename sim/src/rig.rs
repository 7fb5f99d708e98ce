//! The rig model: the true frames of a static rig (paper eqs. 4, 9, 10) and the per-epoch
//! draws of the bias terms of the error model.

use fusion::rotation::{self, EulerZyx};
use fusion::solver::{self, Mount};
use fusion::units::{ARCSEC, DEG};
use nalgebra::{Rotation3, Vector3};

use crate::random::{normal, stream};
use crate::scenario::Scenario;

/// Standard gravity, m/s²: the γ of eq. 3 (only ratios σ/γ enter, so its value cancels).
pub const GAMMA: f64 = 9.806_65;

/// The tracker's true mount, C_s^b = M exp([δe×]): the nominal mount `M` times the
/// misalignment δe (radians, sensor frame).
pub fn true_mount(nominal: &Mount, misalignment_rad: &Vector3<f64>) -> Mount {
    Mount {
        c_s_b: nominal.c_s_b * rotation::exp(misalignment_rad),
    }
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
    pub c_n_e: Rotation3<f64>,
    /// The true C_s^b (nominal mount times misalignment).
    pub c_s_b: Rotation3<f64>,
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
    mount: Mount,
    c_b_n: Rotation3<f64>,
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
        let fixed_deflection = match (sc.site.deflection_xi_arcsec, sc.site.deflection_eta_arcsec) {
            (None, None) => None,
            (xi, eta) => Some([xi.unwrap_or(0.0) * ARCSEC, eta.unwrap_or(0.0) * ARCSEC]),
        };
        Rig {
            seed: sc.seed,
            start_us,
            epoch_us: (sc.bias_epoch_s * 1e6).round() as i64,
            lat: sc.site.latitude_deg * DEG,
            lon: sc.site.longitude_deg * DEG,
            fixed_deflection,
            mount: Mount::from_degrees(sc.mount.roll_deg, sc.mount.pitch_deg, sc.mount.yaw_deg),
            c_b_n: EulerZyx::from_degrees(
                sc.attitude.roll_deg,
                sc.attitude.pitch_deg,
                sc.attitude.azimuth_deg,
            )
            .to_rotation(),
            sigma_e: sc.errors.alignment_deg * DEG,
            fixed_misalignment: sc.errors.misalignment_arcsec.map(|v| v.map(|x| x * ARCSEC)),
            sigma_g: sc.errors.gravity_ug * 1e-6,
            sigma_bias_a: sc.errors.accel_bias_ug * 1e-6 * GAMMA,
            sigma_t: sc.errors.clock_s,
            motion: sc.motion.as_ref().map(|m| {
                (
                    start_us + (m.start_s * 1e6) as i64,
                    start_us + ((m.start_s + m.duration_s) * 1e6) as i64,
                    m.amplitude_deg * DEG,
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
        let c_s_b = true_mount(&self.mount, &Vector3::from(misalignment_rad)).c_s_b;
        Epoch {
            biases: Biases {
                misalignment_rad,
                deflection_rad,
                accel_bias,
                clock_error_s,
            },
            lat_astro,
            lon_astro,
            c_n_e: solver::c_n_e(lat_astro, lon_astro),
            c_s_b,
        }
    }

    /// The true C_b^n at `t_us`: the scenario attitude, plus the motion episode if any.
    pub fn c_b_n(&self, t_us: i64) -> Rotation3<f64> {
        match self.motion {
            Some((a, b, amp, period)) if t_us >= a && t_us < b => {
                let tau = (t_us - a) as f64 * 1e-6;
                let w = 2.0 * std::f64::consts::PI / period;
                // Out of phase per axis, so roll, pitch and azimuth all move.
                let swing = EulerZyx {
                    roll: amp * (w * tau).sin(),
                    pitch: amp * (1.3 * w * tau).sin(),
                    yaw: amp * (0.7 * w * tau).sin(),
                };
                self.c_b_n * swing.to_rotation()
            }
            _ => self.c_b_n,
        }
    }

    /// The true C_s^e at `t_us` = C_n^e C_b^n C_s^b (paper eq. 11 with eq. 23).
    pub fn c_s_e(&self, ep: &Epoch, t_us: i64) -> Rotation3<f64> {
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
        let c = solver::c_n_e(0.0, 0.0);
        assert!((c * Vector3::x() - Vector3::z()).norm() < 1e-15);
        assert!((c * Vector3::z() + Vector3::x()).norm() < 1e-15);
        // Eq. 5 on a pitched body: θ = asin(Ax/γ), φ = atan(Ay/Az).
        let (roll, pitch) = (0.2, 0.3);
        let c_b_n = EulerZyx {
            roll,
            pitch,
            yaw: 1.0,
        }
        .to_rotation();
        let a = -(c_b_n.transpose() * Vector3::new(0.0, 0.0, GAMMA));
        assert!(((a.x / GAMMA).asin() - pitch).abs() < 1e-12);
        assert!(((a.y / a.z).atan() - roll).abs() < 1e-12);
    }
}
