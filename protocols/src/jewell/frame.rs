//! A Jewell reading: X and Y in millidegrees, T in millidegrees Celsius, exactly as the BCD
//! digits give them.

use crate::{Observation, Tilt};

/// Start byte of every frame.
pub const START: u8 = 0x68;
/// Command byte of the angle-and-temperature reply.
pub const READING_CMD: u8 = 0x84;
/// LEN of a reading: LEN, ADDR, CMD, 9 data bytes, SUM.
pub const READING_LEN: u8 = 0x0D;

/// One reading as sent (the BCD is exact in thousandths, so they are kept as integers).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reading {
    /// Device address (byte 2).
    pub address: u8,
    /// X angle, thousandths of a degree (±99 999).
    pub x_mdeg: i32,
    /// Y angle, thousandths of a degree.
    pub y_mdeg: i32,
    /// Temperature, thousandths of °C.
    pub t_mc: i32,
}

/// Reads three packed-BCD bytes: sign nibble then DD.DDD. `None` on a digit above 9.
pub(crate) fn bcd3(b: &[u8]) -> Option<i32> {
    let digits = [b[0] & 0x0F, b[1] >> 4, b[1] & 0x0F, b[2] >> 4, b[2] & 0x0F];
    let mut v: i32 = 0;
    for d in digits {
        if d > 9 {
            return None;
        }
        v = v * 10 + i32::from(d);
    }
    Some(if b[0] >> 4 != 0 { -v } else { v })
}

/// Writes a value of at most five digits as sign nibble + DD.DDD (clamped to ±99 999).
pub(crate) fn to_bcd3(v: i32) -> [u8; 3] {
    let neg = v < 0;
    let m = v.unsigned_abs().min(99_999);
    let d = |k: u32| (m / 10u32.pow(k) % 10) as u8;
    [
        u8::from(neg) << 4 | d(4),
        d(3) << 4 | d(2),
        d(1) << 4 | d(0),
    ]
}

impl Reading {
    /// X and Y in degrees.
    pub fn angles_deg(&self) -> [f64; 2] {
        [f64::from(self.x_mdeg) / 1e3, f64::from(self.y_mdeg) / 1e3]
    }

    /// Temperature in °C.
    pub fn temperature_c(&self) -> f64 {
        f64::from(self.t_mc) / 1e3
    }

    /// The common observation: X first, Y second; no device time (see [`crate::stamped`]).
    pub fn observation(&self) -> Option<Observation> {
        Some(Observation::Tilt(Tilt {
            time: None,
            angles_deg: self.angles_deg(),
            temperature_c: Some(self.temperature_c()),
            degraded: false,
        }))
    }
}

impl crate::Observe for Reading {
    fn observation(&self) -> Option<Observation> {
        Reading::observation(self)
    }
}
