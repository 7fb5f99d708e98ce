//! The sensor models: what each simulated sensor measures, sample by sample, with the
//! paper's error model and the sample-level faults (dropouts, misidentified star fields,
//! sign flips). Encoding into bytes is the writers' job, which read these samples.

use fusion::rotation;
use fusion::units::ARCSEC;
use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;

use crate::kinds::Role;
use crate::random::{normal, stream};
use crate::rig::{Epoch, Rig, GAMMA};
use crate::scenario::{Scenario, SensorSpec};
use crate::sky::Sky;

/// The angle convention of an inclinometer (docs/interface.md `angles`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Angles {
    /// First `asin(Ax/|A|)`, second `asin(−Ay/|A|)`.
    Slopes,
    /// First the roll φb = atan2(−Ay, −Az), second the pitch θb = asin(Ax/|A|) (eq. 5).
    Euler,
}

/// The two angles, radians, an inclinometer in `conv` reports for specific force `a`.
pub fn angles_from_force(conv: Angles, a: &Vector3<f64>) -> [f64; 2] {
    let n = a.norm();
    let first = (a.x / n).clamp(-1.0, 1.0).asin();
    match conv {
        Angles::Slopes => [first, (-a.y / n).clamp(-1.0, 1.0).asin()],
        Angles::Euler => [(-a.y).atan2(-a.z), first],
    }
}

/// One sample as the sensor would send it, before encoding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sample {
    /// A tracker attitude.
    Attitude {
        /// The time tag the tracker writes (its own clock), POSIX µs.
        label_us: i64,
        /// Quaternion w, x, y, z of the reported C_s^i.
        q: [f64; 4],
        /// Frame counter.
        counter: u32,
    },
    /// An inclinometer sample.
    Tilt {
        /// Sample time, POSIX µs.
        time_us: i64,
        /// The two angles, degrees, in the sensor's convention.
        angles_deg: [f64; 2],
        /// Sensor temperature, °C.
        temperature_c: f64,
    },
    /// A time mark naming the UTC instant `time_us` (POSIX µs).
    Time {
        /// The instant.
        time_us: i64,
    },
}

/// What happened to a tracker frame (for truth and tests).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SampleFaults {
    /// The star field was misidentified.
    pub misidentified: bool,
    /// The quaternion was sent with the opposite sign.
    pub sign_flipped: bool,
    /// The rig was moving.
    pub moving: bool,
}

/// One sensor's sample stream.
pub struct SensorModel {
    spec: SensorSpec,
    angles: Angles,
    start_us: i64,
    end_us: i64,
    period_us: f64,
    phase_us: i64,
    k: u64,
    noise: rand::rngs::StdRng,
    faults: rand::rngs::StdRng,
    sigma_c: f64,
    sigma_b: f64,
    sigma_a: f64,
    clock_offset_s: f64,
    clock_drift: f64,
    tilt_offset: [f64; 2],
}

impl SensorModel {
    /// The model of sensor number `index` of a checked scenario.
    pub fn new(sc: &Scenario, index: usize, start_us: i64) -> anyhow::Result<SensorModel> {
        let spec = sc
            .sensors
            .get(index)
            .ok_or_else(|| anyhow::anyhow!("no sensor {index}"))?
            .clone();
        let angles = match spec.keys.get("angles").and_then(|v| v.as_str()) {
            None | Some("slopes") => Angles::Slopes,
            Some("euler") => Angles::Euler,
            Some(other) => anyhow::bail!(
                "sensor {}: angles = {other:?}: must be \"slopes\" or \"euler\"",
                spec.name
            ),
        };
        let period_us = 1e6 / spec.rate_hz;
        // Sensors are not synchronised: each starts at its own phase within its period, so
        // that no tilt sample sits exactly on a window boundary.
        // A time source marks whole seconds.
        let phase_us = if spec.role == Role::Time {
            0
        } else {
            (period_us * (0.25 + 0.5 * (index as f64 * 0.618_034).fract())) as i64
        };
        Ok(SensorModel {
            angles,
            start_us,
            end_us: start_us + (sc.duration_s * 1e6) as i64,
            period_us,
            phase_us,
            k: 0,
            noise: stream(sc.seed, 2, index as u64),
            faults: stream(sc.seed, 3, index as u64),
            sigma_c: sc.errors.tracker_cross_arcsec * ARCSEC,
            sigma_b: sc.errors.tracker_roll_arcsec * ARCSEC,
            sigma_a: sc.errors.accel_ug * 1e-6 * GAMMA,
            clock_offset_s: sc.errors.clock_offset_s,
            clock_drift: sc.errors.clock_drift_ppm * 1e-6,
            tilt_offset: sc
                .errors
                .inclinometer_offset_arcsec
                .map_or([0.0; 2], |v| v.map(|x| x * ARCSEC)),
            spec,
        })
    }

    /// The sensor's specification.
    pub fn spec(&self) -> &SensorSpec {
        &self.spec
    }

    /// The angle convention (inclinometers).
    pub fn angles(&self) -> Angles {
        self.angles
    }

    /// The nominal time of the next sample (POSIX µs), or `None` at the end.
    pub fn peek_time(&self) -> Option<i64> {
        let t = self.start_us + self.phase_us + (self.k as f64 * self.period_us).round() as i64;
        (t < self.end_us).then_some(t)
    }

    fn in_dropout(&self, t_us: i64) -> bool {
        self.spec.faults.dropout.iter().any(|d| {
            let a = self.start_us + (d.start_s * 1e6) as i64;
            let b = a + (d.duration_s * 1e6) as i64;
            t_us >= a && t_us < b
        })
    }

    /// The rig clock's error at rig-clock time `t_us`, seconds: the per-epoch δT (eq. 8)
    /// plus the fixed offset and drift. Every time the rig records — tracker tags and host
    /// receive stamps — is on this clock; only a time source tells true UTC.
    fn clock_error_s(&self, ep: &Epoch, t_us: i64) -> f64 {
        ep.biases.clock_error_s
            + self.clock_offset_s
            + self.clock_drift * (t_us - self.start_us) as f64 * 1e-6
    }

    /// The next sample: `(host receive time µs on the rig clock, sample, faults)`,
    /// `Ok(None)` at the end. Samples in a dropout are skipped (their noise draws still
    /// happen, so a dropout does not change the other samples).
    pub fn next_sample(
        &mut self,
        rig: &Rig,
        epochs: &mut EpochCache,
        sky: &dyn Sky,
    ) -> anyhow::Result<Option<(i64, Sample, SampleFaults)>> {
        let latency = (self.spec.latency_s * 1e6).round() as i64;
        loop {
            let Some(t) = self.peek_time() else {
                return Ok(None);
            };
            let counter = self.k as u32;
            self.k += 1;
            let ep = epochs.at(rig, t);
            let e_us = (self.clock_error_s(&ep, t) * 1e6).round() as i64;
            let out = match self.spec.role {
                // Tracker and inclinometer sample on the rig clock: grid time t, true t − e.
                Role::Tracker => {
                    let (s, f) = self.tracker(rig, &ep, t, t - e_us, counter, sky)?;
                    (t + latency, s, f)
                }
                Role::Inclinometer => {
                    let (s, f) = self.inclinometer(rig, &ep, t, t - e_us);
                    (t + latency, s, f)
                }
                // A time source marks true UTC instants; the host stamps them on its clock.
                Role::Time => (
                    t + e_us + latency,
                    Sample::Time { time_us: t },
                    SampleFaults::default(),
                ),
            };
            if !self.in_dropout(t) {
                return Ok(Some(out));
            }
        }
    }

    /// A tracker frame tagged `label` (rig clock) and exposed at true time `t_true`: the
    /// solve sees the sky rotated by ωe δT (eq. 8).
    fn tracker(
        &mut self,
        rig: &Rig,
        ep: &Epoch,
        label: i64,
        t_true: i64,
        counter: u32,
        sky: &dyn Sky,
    ) -> anyhow::Result<(Sample, SampleFaults)> {
        let c_s_e = rig.c_s_e(ep, t_true);
        let c_s_i = sky.tracker_report(t_true, &c_s_e)?;
        // Eq. 1: Ĉ_s^i = C_s^i (I + [δθ×]), applied exactly as exp([δθ×]).
        let dtheta = Vector3::new(
            normal(&mut self.noise, self.sigma_c),
            normal(&mut self.noise, self.sigma_c),
            normal(&mut self.noise, self.sigma_b),
        );
        let mut c = c_s_i * rotation::exp(&dtheta);
        let f = &self.spec.faults;
        let mut faults = SampleFaults {
            moving: rig.moving(t_true),
            ..SampleFaults::default()
        };
        // Fault draws always consume the same numbers, whatever the fractions.
        let (u_mis, u_flip): (f64, f64) = (self.faults.random(), self.faults.random());
        let axis = Vector3::new(
            normal(&mut self.faults, 1.0),
            normal(&mut self.faults, 1.0),
            normal(&mut self.faults, 1.0),
        );
        let angle = (1.0 + 2.0 * self.faults.random::<f64>()).to_radians();
        if u_mis < f.misidentified_fraction && axis.norm() > 0.0 {
            c *= rotation::exp(&(axis.normalize() * angle));
            faults.misidentified = true;
        }
        let q = UnitQuaternion::from_matrix(c.matrix());
        let mut q = [q.w, q.i, q.j, q.k];
        if q[0] < 0.0 {
            q = q.map(|x| -x);
        }
        if u_flip < f.sign_flip_fraction {
            q = q.map(|x| -x);
            faults.sign_flipped = true;
        }
        Ok((
            Sample::Attitude {
                label_us: label,
                q,
                counter,
            },
            faults,
        ))
    }

    /// An inclinometer sample: the true specific force plus bias and white noise per axis
    /// (eq. 6), converted to the sensor's angle convention.
    fn inclinometer(
        &mut self,
        rig: &Rig,
        ep: &Epoch,
        t: i64,
        t_true: i64,
    ) -> (Sample, SampleFaults) {
        let b = ep.biases.accel_bias;
        let a = rig.specific_force(t_true)
            + Vector3::new(b[0], b[1], b[2])
            + Vector3::new(
                normal(&mut self.noise, self.sigma_a),
                normal(&mut self.noise, self.sigma_a),
                normal(&mut self.noise, self.sigma_a),
            );
        let mut ang = angles_from_force(self.angles, &a);
        ang[0] += self.tilt_offset[0];
        ang[1] += self.tilt_offset[1];
        let faults = SampleFaults {
            moving: rig.moving(t_true),
            ..SampleFaults::default()
        };
        (
            Sample::Tilt {
                time_us: t,
                angles_deg: [ang[0].to_degrees(), ang[1].to_degrees()],
                temperature_c: 20.0,
            },
            faults,
        )
    }
}

/// The geometry of the current bias epoch, kept so a frame costs no new draws.
#[derive(Debug, Default)]
pub struct EpochCache {
    cached: Option<(u64, Epoch)>,
}

impl EpochCache {
    /// The epoch of time `t_us`.
    pub fn at(&mut self, rig: &Rig, t_us: i64) -> Epoch {
        let k = rig.epoch_index(t_us);
        match self.cached {
            Some((j, e)) if j == k => e,
            _ => {
                let e = rig.epoch(k);
                self.cached = Some((k, e));
                e
            }
        }
    }
}
