//! The native starfix tracker solution and its 60-byte payload, shared by the serial, classic
//! CAN and CAN FD forms (layout in docs/protocols/serial.md).

use crate::{Attitude, DeviceTime, Observation, TimeScale};

/// Format version every form carries.
pub const VERSION: u8 = 1;
/// Length of the version-1 payload.
pub const PAYLOAD_LEN: usize = 60;

/// Status bit 0: the tracker declares the attitude valid.
pub const STATUS_VALID: u8 = 0x01;
/// Status bit 1: UTC only, the exposure lies inside a positive leap second.
pub const STATUS_LEAP: u8 = 0x02;
/// Status bit 2: the per-axis 1σ fields are filled in.
pub const STATUS_SIGMA: u8 = 0x04;

/// One attitude solution of a tracker speaking the native starfix frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    /// Solution counter (wraps).
    pub counter: u32,
    /// Exposure time: microseconds since 1970-01-01 in the named scale, with the leap flag.
    pub time: DeviceTime,
    /// Quaternion w, x, y, z: scalar first, Hamilton, its matrix maps sensor into ICRS (C_s^i).
    pub q: [f64; 4],
    /// 1σ about sensor x, sensor y (cross-boresight) and z (roll about the boresight), arcsec.
    pub sigma_arcsec: Option<[f32; 3]>,
    /// Stars used in the solution.
    pub stars: u16,
    /// The tracker's validity flag.
    pub valid: bool,
}

impl Default for Solution {
    /// Identity attitude at the epoch (UTC), valid, no 1σ: a starting point for tests.
    fn default() -> Self {
        Self {
            counter: 0,
            time: DeviceTime {
                scale: TimeScale::Utc,
                micros: 0,
                leap: false,
            },
            q: [1.0, 0.0, 0.0, 0.0],
            sigma_arcsec: None,
            stars: 0,
            valid: true,
        }
    }
}

/// Why a payload was refused (counted as `invalid`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct InvalidPayload;

/// Wire code of a time scale.
pub fn scale_code(scale: TimeScale) -> u8 {
    match scale {
        TimeScale::Utc => 0,
        TimeScale::Tai => 1,
        TimeScale::Gps => 2,
    }
}

/// Time scale of a wire code.
pub fn scale_from_code(code: u8) -> Option<TimeScale> {
    match code {
        0 => Some(TimeScale::Utc),
        1 => Some(TimeScale::Tai),
        2 => Some(TimeScale::Gps),
        _ => None,
    }
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    f64::from_le_bytes(a)
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[at..at + 4]);
    f32::from_le_bytes(a)
}

impl Solution {
    /// Checks what the frame cannot express or the pipeline cannot use: a finite quaternion,
    /// finite non-negative 1σ, the leap flag only on UTC.
    pub(crate) fn check(&self) -> Result<(), InvalidPayload> {
        let q_ok = self.q.iter().all(|v| v.is_finite());
        let s_ok = self
            .sigma_arcsec
            .is_none_or(|s| s.iter().all(|v| v.is_finite() && *v >= 0.0));
        let leap_ok = !self.time.leap || self.time.scale == TimeScale::Utc;
        if q_ok && s_ok && leap_ok {
            Ok(())
        } else {
            Err(InvalidPayload)
        }
    }

    /// The 60-byte payload (little-endian).
    pub fn payload(&self) -> [u8; PAYLOAD_LEN] {
        let mut b = [0u8; PAYLOAD_LEN];
        b[0] = scale_code(self.time.scale);
        let mut status = 0;
        if self.valid {
            status |= STATUS_VALID;
        }
        if self.time.leap {
            status |= STATUS_LEAP;
        }
        if self.sigma_arcsec.is_some() {
            status |= STATUS_SIGMA;
        }
        b[1] = status;
        b[2..4].copy_from_slice(&self.stars.to_le_bytes());
        b[4..8].copy_from_slice(&self.counter.to_le_bytes());
        b[8..16].copy_from_slice(&self.time.micros.to_le_bytes());
        for (i, v) in self.q.iter().enumerate() {
            b[16 + 8 * i..24 + 8 * i].copy_from_slice(&v.to_le_bytes());
        }
        if let Some(s) = self.sigma_arcsec {
            for (i, v) in s.iter().enumerate() {
                b[48 + 4 * i..52 + 4 * i].copy_from_slice(&v.to_le_bytes());
            }
        }
        b
    }

    /// Reads a payload. Reserved status bits (3–7) are ignored, for forward compatibility.
    pub(crate) fn from_payload(b: &[u8; PAYLOAD_LEN]) -> Result<Self, InvalidPayload> {
        let scale = scale_from_code(b[0]).ok_or(InvalidPayload)?;
        let status = b[1];
        let mut time_b = [0u8; 8];
        time_b.copy_from_slice(&b[8..16]);
        let sigma =
            (status & STATUS_SIGMA != 0).then(|| [f32_at(b, 48), f32_at(b, 52), f32_at(b, 56)]);
        let s = Self {
            counter: u32::from_le_bytes([b[4], b[5], b[6], b[7]]),
            time: DeviceTime {
                scale,
                micros: i64::from_le_bytes(time_b),
                leap: status & STATUS_LEAP != 0,
            },
            q: [f64_at(b, 16), f64_at(b, 24), f64_at(b, 32), f64_at(b, 40)],
            sigma_arcsec: sigma,
            stars: u16::from_le_bytes([b[2], b[3]]),
            valid: status & STATUS_VALID != 0,
        };
        s.check()?;
        Ok(s)
    }

    /// The common observation.
    pub fn observation(&self) -> Option<Observation> {
        Some(Observation::Attitude(Attitude {
            time: Some(self.time),
            q: self.q,
            valid: self.valid,
            sigma_arcsec: self.sigma_arcsec.map(|s| s.map(f64::from)),
            stars: Some(self.stars),
        }))
    }
}

impl crate::Observe for Solution {
    fn observation(&self) -> Option<Observation> {
        Solution::observation(self)
    }
}
