//! The simulated static rig: what it is (position, attitude, sensors' noise, faults) and its
//! true sensor → ITRS attitude.

use fusion::sky::Site;
use fusion::solver::{self, Mount};
use fusion::tilt::{Slopes, Tilt};
use fusion::units::ARCSEC;
use nalgebra::{Rotation3, Vector3};

/// What is simulated.
#[derive(Debug, Clone)]
pub struct Rig {
    /// Astronomical latitude, longitude (degrees) and azimuth of body +x (degrees).
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub azimuth_deg: f64,
    /// Slopes of body x and y (docs/interface.md convention), degrees — keep them on the SSI2 grid.
    pub slopes_deg: [f64; 2],
    /// `[mount]` roll, pitch, yaw, degrees.
    pub mount_deg: [f64; 3],
    /// POSIX µs of the first tracker frame.
    pub start_us: i64,
    /// Tracker frames and their period.
    pub frames: usize,
    pub tracker_period_us: i64,
    /// Inclinometer period.
    pub tilt_period_us: i64,
    /// White noise: tracker cross, roll (arcsec), accelerometer (µg); 0 = noise-free.
    pub sigma_cross_arcsec: f64,
    pub sigma_roll_arcsec: f64,
    pub sigma_accel_ug: f64,
    pub seed: u64,
    /// The rig turning in azimuth (motion), arcsec per second; 0 = static.
    pub azimuth_rate_arcsec_s: f64,
    /// The rig wobbling in azimuth with a 2 s period, amplitude arcsec; 0 = none.
    pub azimuth_wobble_arcsec: f64,
    /// Faults in the tracker stream.
    pub faults: Faults,
    /// Fixed tracker misalignment, arcsec, sensor frame as the simulator draws it
    /// (`C_s^b = M exp([δe×])`, `sim::rig::true_mount`); 0 = the nominal mount exactly.
    pub misalignment_arcsec: [f64; 3],
    /// Fixed zero offset of the inclinometer's two angles as sent (slopes), arcsec.
    pub tilt_offset_arcsec: [f64; 2],
}

/// Faults injected into the Sagitta stream.
#[derive(Debug, Clone, Default)]
pub struct Faults {
    /// Frame indices after which garbage bytes are inserted.
    pub garbage_after: Vec<usize>,
    /// Frame indices sent with a corrupted checksum.
    pub corrupt: Vec<usize>,
    /// Frame indices sent truncated.
    pub truncate: Vec<usize>,
    /// First frame of a dropout and its length.
    pub dropout: Option<(usize, usize)>,
    /// Frame indices whose quaternion is sent negated.
    pub sign_flip: Vec<usize>,
    /// Frame indices whose star field is misidentified: (index, angle degrees).
    pub misidentified: Vec<(usize, f64)>,
}

impl Rig {
    /// A level-ish rig at 35° N 50° E, tracker at the zenith, noise- and fault-free:
    /// tests start from it and change what they exercise.
    pub fn zenith() -> Rig {
        Rig {
            lat_deg: 35.0,
            lon_deg: 50.0,
            azimuth_deg: 30.0,
            slopes_deg: [0.5, -0.25],
            mount_deg: [180.0, 0.0, 0.0],
            // 2024-06-15T20:00:00Z: inside the observed part of the EOP table.
            start_us: 1_718_481_600_000_000,
            frames: 300,
            tracker_period_us: 200_000,
            tilt_period_us: 50_000,
            sigma_cross_arcsec: 0.0,
            sigma_roll_arcsec: 0.0,
            sigma_accel_ug: 0.0,
            seed: 1,
            azimuth_rate_arcsec_s: 0.0,
            azimuth_wobble_arcsec: 0.0,
            faults: Faults::default(),
            misalignment_arcsec: [0.0; 3],
            tilt_offset_arcsec: [0.0; 2],
        }
    }

    /// The body tilt of the slopes.
    pub fn tilt(&self) -> Tilt {
        Slopes::from_degrees(self.slopes_deg[0], self.slopes_deg[1])
            .to_tilt()
            .expect("tilt")
    }

    /// The nominal `[mount]`.
    pub fn mount(&self) -> Mount {
        Mount::from_degrees(self.mount_deg[0], self.mount_deg[1], self.mount_deg[2])
    }

    /// The tracker's true mount: the nominal one times the misalignment, as the simulator
    /// builds it.
    pub fn true_mount(&self) -> Mount {
        let d = Vector3::from(self.misalignment_arcsec) * ARCSEC;
        sim::rig::true_mount(&self.mount(), &d)
    }

    /// The end of the tracker stream, one period after its last frame, POSIX µs.
    pub fn end_us(&self) -> i64 {
        self.start_us + self.frames as i64 * self.tracker_period_us
    }
}

/// The rig's true sensor → ITRS attitude and its site.
pub fn truth(rig: &Rig) -> (Rotation3<f64>, Site) {
    let (lat, lon) = (rig.lat_deg.to_radians(), rig.lon_deg.to_radians());
    let c_s_e = solver::forward(
        lat,
        lon,
        &rig.tilt(),
        rig.azimuth_deg.to_radians(),
        &rig.true_mount(),
    );
    let site = Site {
        lat_rad: lat,
        lon_rad: lon,
        height_m: 0.0,
    };
    (c_s_e, site)
}
