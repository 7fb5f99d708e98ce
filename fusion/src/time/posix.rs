//! [`LeapTable::posix_seconds_since_on`]: continuous seconds of POSIX µs time stamps (a
//! clock's receive times and UTC device stamps), one UTC day kept.

use super::{LeapTable, TaiOrigin, Utc, DAY_S, MJD_POSIX};
use crate::Error;

/// Microseconds in a POSIX day.
const POSIX_DAY_US: i64 = 86_400_000_000;

/// One UTC day's first POSIX microsecond with what [`LeapTable::seconds_since`] computes per
/// day against an origin: `(mjd − origin day) · 86400`, TAI − UTC and the day's length. Kept
/// by [`LeapTable::posix_seconds_since_on`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosixDay {
    start_us: i64,
    base: f64,
    tai_minus_utc: f64,
    length: f64,
}

impl LeapTable {
    /// [`LeapTable::seconds_since_on`] of `Utc::from_posix_micros(micros, false)` (a host
    /// receive time, a device's UTC stamp): `day` keeps that UTC day's first microsecond and
    /// what [`LeapTable::seconds_since`] computes once per day, so an instant of it is one
    /// subtraction, a product and three sums, the same operations on the same values, so the
    /// same bits. Anything else takes the full path. `day` must be reset when the table or
    /// the origin changes.
    #[inline]
    pub fn posix_seconds_since_on(
        &self,
        a: &TaiOrigin,
        micros: i64,
        day: &mut Option<PosixDay>,
    ) -> Result<f64, Error> {
        if let Some(d) = day {
            // `start_us` is within ±1e7 days of the epoch: the sum cannot overflow.
            if micros >= d.start_us && micros < d.start_us + POSIX_DAY_US {
                // `from_posix_micros`'s `rem_euclid`, for an instant of this day.
                let sod = (micros - d.start_us) as f64 * 1e-6;
                if sod < d.length {
                    return Ok(d.base + ((sod + d.tai_minus_utc) - a.tai_s));
                }
            }
        }
        self.posix_seconds_since_slow(a, micros, day)
    }

    #[cold]
    fn posix_seconds_since_slow(
        &self,
        a: &TaiOrigin,
        micros: i64,
        day: &mut Option<PosixDay>,
    ) -> Result<f64, Error> {
        let b = Utc::from_posix_micros(micros, false)?;
        let s = self.seconds_since(a, b)?;
        // `seconds_since` checked the day: within the table and ±1e7 days.
        *day = Some(PosixDay {
            start_us: (b.mjd - MJD_POSIX) * POSIX_DAY_US,
            base: (b.mjd - a.day) as f64 * DAY_S,
            tai_minus_utc: self.tai_minus_utc(b.mjd)?,
            length: self.day_length(b.mjd)?,
        });
        Ok(s)
    }
}
