//! Merge keys: every time a recording carries, receive time or the frame's own on any time
//! scale, as µs since 1970-01-01T00:00:00 TAI, so that stamps of every scale and 23:59:60
//! compare.

use fusion::time::LeapTable;
use fusion::Utc;
use protocols::{DeviceTime, Observation, TimeScale};

use crate::clock::GPS_MINUS_TAI_US;

/// µs per day.
pub(super) const DAY_US: i64 = 86_400_000_000;
/// MJD of 1970-01-01.
const MJD_1970: i64 = 40_587;

/// The key of a UTC instant: µs since 1970-01-01T00:00:00 TAI, i.e. POSIX µs of the instant
/// (23:59:60.x as 86 400.x s into its day) plus TAI − UTC of its UTC day. Continuous through a
/// leap second, and the count TAI and GPS stamps are on. Before the table (1972) TAI − UTC is
/// taken as 0: the clock model cannot place such times anyway, the key only orders them.
pub(super) fn utc_key_us(u: Utc, dat_us: i64) -> i64 {
    u.mjd
        .saturating_sub(MJD_1970)
        .saturating_mul(DAY_US)
        .saturating_add((u.sod * 1e6).round() as i64)
        .saturating_add(dat_us)
}

/// The day (MJD) of a count of µs since 1970-01-01 on its scale.
pub(super) fn day_of(us: i64) -> i64 {
    us.div_euclid(DAY_US) + MJD_1970
}

/// TAI − UTC of UTC day `day`, µs (0 before the table: see [`utc_key_us`]).
pub(super) fn dat_us(leaps: &LeapTable, day: i64) -> i64 {
    (leaps.tai_minus_utc(day).unwrap_or(0.0) * 1e6).round() as i64
}

/// Places merge keys ([`super::Event::key_us`]) with a leap-second table, keeping the last UTC
/// day's TAI − UTC in µs: a table lookup and a rounding per day, not per event (2.7 M
/// instructions an hour of `starfix solve`).
#[derive(Debug, Clone)]
pub struct Keys {
    leaps: LeapTable,
    /// (UTC day, TAI − UTC µs) of the last key placed.
    day: Option<(i64, i64)>,
    /// The POSIX µs `lo..hi` of the last receive time's day and its TAI − UTC µs: a receive
    /// time inside keys without the division that finds its day.
    span: (i64, i64, i64),
    /// The last key an observation's own time gave: a GGA (a time of day, no date) in a
    /// raw capture is placed there, beside the ZDA or RMC its receiver sent with it.
    last_own: Option<i64>,
}

impl Keys {
    /// Keys placed with `leaps`.
    pub fn new(leaps: &LeapTable) -> Self {
        Keys {
            leaps: leaps.clone(),
            day: None,
            span: (0, 0, 0),
            last_own: None,
        }
    }

    fn dat_us(&mut self, day: i64) -> i64 {
        match self.day {
            Some((d, us)) if d == day => us,
            _ => {
                let us = dat_us(&self.leaps, day);
                self.day = Some((day, us));
                us
            }
        }
    }

    /// The merge key of a receive time (host POSIX µs, which cannot name 23:59:60).
    #[inline]
    pub fn receive(&mut self, posix_us: i64) -> i64 {
        let (lo, hi, dat) = self.span;
        if (lo..hi).contains(&posix_us) {
            return posix_us.saturating_add(dat);
        }
        self.receive_new_day(posix_us)
    }

    /// [`Keys::receive`] of a time outside the last receive time's day.
    #[inline(never)]
    fn receive_new_day(&mut self, posix_us: i64) -> i64 {
        let dat = self.dat_us(day_of(posix_us));
        // The day's first µs (none in range for the count's first day) and its end
        // (saturated: the count's last µs then comes here again).
        if let Some(lo) = posix_us.checked_sub(posix_us.rem_euclid(DAY_US)) {
            self.span = (lo, lo.saturating_add(DAY_US), dat);
        }
        posix_us.saturating_add(dat)
    }

    /// The merge key of an observation's own time, if it carries one: a UTC stamp flagged as
    /// inside 23:59:60 keys between 23:59:59 and 00:00:00, a TAI or GPS stamp where the UTC
    /// instant it names keys.
    pub fn own(&mut self, obs: &Observation) -> Option<i64> {
        let mut device = |t: DeviceTime| match t.scale {
            // Unflagged, a POSIX µs count as a receive time is: the key is what
            // [`utc_key_us`] computes, whose second of the day is the stamp's µs times 1e-6
            // and back, within 2e-5 µs of them, and rounded (tested).
            TimeScale::Utc if !t.leap => Some(self.receive(t.micros)),
            TimeScale::Utc => {
                // A leap flag outside the first second of a day is malformed: key it
                // unflagged (the clock model reports it).
                let u = Utc::from_posix_micros(t.micros, t.leap)
                    .or_else(|_| Utc::from_posix_micros(t.micros, false))
                    .ok()?;
                Some(utc_key_us(u, self.dat_us(u.mjd)))
            }
            TimeScale::Gps => Some(t.micros.saturating_sub(GPS_MINUS_TAI_US)),
            // TAI (and, as in the clock model, any other continuous scale).
            _ => Some(t.micros),
        };
        let key = match obs {
            Observation::Attitude(a) => a.time.and_then(&mut device),
            Observation::Tilt(t) => t.time.and_then(&mut device),
            Observation::Time(m) => {
                let u = Utc::from_calendar(m.year, m.month, m.day, m.second_of_day).ok()?;
                Some(utc_key_us(u, self.dat_us(u.mjd)))
            }
            // Undated (GGA's time of day alone, XDR and MDA none): keyed at the source's last
            // own key, as its receive time would place it.
            Observation::Position(_) | Observation::Air(_) => return self.last_own,
        };
        if key.is_some() {
            self.last_own = key;
        }
        key
    }
}
