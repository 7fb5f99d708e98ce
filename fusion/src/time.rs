//! Time scales: UTC, TAI, TT, UT1.
//!
//! A [`Utc`] instant is a UTC day (MJD) plus the seconds elapsed in it, so the leap second
//! 23:59:60 is representable. [`LeapTable`] gives TAI−UTC (built in through the 2017-01-01
//! leap second, or parsed from the IERS `Leap_Second.dat`). The ERFA routines take two-part
//! Julian Dates; here they are typed per scale ([`Tai`], [`Tt`], [`Ut1`]), never bare pairs.
//!
//! **POSIX stamps near a leap second.** POSIX time counts 86 400 s in every day, so the leap
//! second 23:59:60 has no POSIX value of its own. Devices (and `protocols::DeviceTime`) send
//! the following second's POSIX value with a `leap` flag set: a stamp flagged `leap` lies
//! inside 23:59:60 of the *previous* UTC day. [`Utc::from_posix_micros`] reads it that way;
//! an unflagged stamp is read as the ordinary second it names, so an unflagged stamp taken
//! during a leap second lands one second late (at 00:00:00.x of the next day).

use crate::Error;

mod posix;

pub use posix::PosixDay;

/// Seconds in a day without a leap second.
pub const DAY_S: f64 = 86_400.0;
/// MJD of the Julian Date zero point offset used by ERFA (`DJM0`).
const DJM0: f64 = 2_400_000.5;
/// MJD of 1970-01-01, the POSIX epoch.
const MJD_POSIX: i64 = 40_587;
/// TT − TAI, seconds (exact by definition).
pub const TT_MINUS_TAI_S: f64 = 32.184;

/// A UTC instant: the MJD of the UTC day and the seconds elapsed in it.
///
/// `0 ≤ sod < 86400`, or `< 86401` on a day that ends in a positive leap second, so an
/// instant inside 23:59:60 is representable (POSIX time is not).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct Utc {
    /// Modified Julian Date of the UTC day (at 0h).
    pub mjd: i64,
    /// Seconds since 0h UTC of that day.
    pub sod: f64,
}

/// A UTC calendar date and time of day, truncated to microseconds (for ISO-8601 output).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Calendar {
    /// Gregorian year.
    pub year: i32,
    /// Month 1–12.
    pub month: u8,
    /// Day of month 1–31.
    pub day: u8,
    /// Hour 0–23.
    pub hour: u8,
    /// Minute 0–59.
    pub minute: u8,
    /// Second 0–59, or 60 inside a leap second.
    pub second: u8,
    /// Microseconds 0–999 999.
    pub micros: u32,
}

impl std::fmt::Display for Calendar {
    /// `YYYY-MM-DDTHH:MM:SS.ffffffZ`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}.{:06}Z",
            self.year, self.month, self.day, self.hour, self.minute, self.second, self.micros
        )
    }
}

/// Days since 1970-01-01 of a Gregorian date (H. Hinnant's `days_from_civil`).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Gregorian date of a day count since 1970-01-01 (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u8, u8) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    // d is 1..=31 and m 1..=12 by construction of the algorithm.
    (y, m as u8, d as u8)
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        _ if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        _ => 28,
    }
}

/// MJD of a Gregorian date. Panics never; the range check is the caller's.
fn mjd_from_civil(y: i64, m: i64, d: i64) -> i64 {
    days_from_civil(y, m, d) + MJD_POSIX
}

impl Utc {
    /// From POSIX microseconds since 1970 and the leap flag of `protocols::DeviceTime`.
    ///
    /// A stamp flagged `leap` repeats the POSIX value of the second after the leap second,
    /// i.e. it lies in 00:00:00–00:00:01 of a day; the instant is 23:59:60 of the previous day
    /// (`sod` = 86400 + fraction). Whether that day really ends in a leap second is checked by
    /// [`LeapTable::check`]. Errors: a `leap` stamp that is not in the first second of a day.
    pub fn from_posix_micros(micros: i64, leap: bool) -> Result<Utc, Error> {
        const DAY_US: i64 = 86_400_000_000;
        let day = micros.div_euclid(DAY_US);
        let us = micros.rem_euclid(DAY_US);
        let mjd = day + MJD_POSIX;
        if !leap {
            return Ok(Utc {
                mjd,
                sod: us as f64 * 1e-6,
            });
        }
        if us >= 1_000_000 {
            return Err(Error::InvalidInput {
                what: "POSIX time stamp",
                reason: format!(
                    "flagged as a leap second but {} µs into the day, not in its first second",
                    us
                ),
            });
        }
        Ok(Utc {
            mjd: mjd - 1,
            sod: DAY_S + us as f64 * 1e-6,
        })
    }

    /// Back to POSIX microseconds and the leap flag (the inverse of
    /// [`Utc::from_posix_micros`]; rounded to the nearest microsecond).
    pub fn to_posix_micros(&self) -> (i64, bool) {
        // `as` saturates and the arithmetic saturates: absurd inputs give absurd, not a panic.
        let us = (self.sod * 1e6).round() as i64;
        let day = self
            .mjd
            .saturating_sub(MJD_POSIX)
            .saturating_mul(86_400_000_000);
        // Inside 23:59:60 the POSIX value is the next day's first second, flagged.
        (day.saturating_add(us), us >= 86_400_000_000)
    }

    /// From a Gregorian calendar date and the seconds of the UTC day (`0 ≤ s < 86401`; a
    /// leap second reads 86400.x). Errors: an impossible date or second of day.
    pub fn from_calendar(year: i32, month: u8, day: u8, second_of_day: f64) -> Result<Utc, Error> {
        let (y, m, d) = (i64::from(year), i64::from(month), i64::from(day));
        if !(1..=12).contains(&m) || d < 1 || d > days_in_month(y, m) {
            return Err(Error::InvalidInput {
                what: "calendar date",
                reason: format!("{year:04}-{month:02}-{day:02} does not exist"),
            });
        }
        if !second_of_day.is_finite() || !(0.0..DAY_S + 1.0).contains(&second_of_day) {
            return Err(Error::InvalidInput {
                what: "second of day",
                reason: format!("{second_of_day} is not in [0, 86401)"),
            });
        }
        Ok(Utc {
            mjd: mjd_from_civil(y, m, d),
            sod: second_of_day,
        })
    }

    /// The calendar date and time of day, truncated to whole microseconds (so it never rounds
    /// up into the next day). A leap second shows as second 60.
    pub fn to_calendar(&self) -> Calendar {
        // Clamped to ±1e9 days (±2.7 million years) so the calendar arithmetic cannot overflow.
        let (y, month, day) =
            civil_from_days(self.mjd.clamp(-1_000_000_000, 1_000_000_000) - MJD_POSIX);
        // Truncation; the +0.05 µs guards against 12.000001 stored as 12.00000099999.
        let us_total = ((self.sod.max(0.0) * 1e6) + 0.05).floor() as i64;
        let us_total = us_total.min(86_400_999_999);
        let (secs, micros) = (us_total / 1_000_000, (us_total % 1_000_000) as u32);
        let (hour, minute, second) = if secs >= 86_400 {
            (23u8, 59u8, 60u8)
        } else {
            // secs < 86400, so each fits in u8.
            (
                (secs / 3600) as u8,
                ((secs / 60) % 60) as u8,
                (secs % 60) as u8,
            )
        };
        Calendar {
            year: y as i32,
            month,
            day,
            hour,
            minute,
            second,
            micros,
        }
    }

    /// The ERFA-style quasi Julian Date of UTC (`jd1 + jd2`, where on a day with a leap
    /// second the fraction is `sod / 86401`), as `iauDtf2d` builds it.
    pub fn quasi_jd(&self, leaps: &LeapTable) -> Result<TwoPartJd, Error> {
        let len = leaps.day_length(self.mjd)?;
        Ok(TwoPartJd {
            hi: DJM0 + self.mjd as f64,
            lo: self.sod / len,
        })
    }

    /// Fractional MJD on the quasi-UTC scale (`mjd + sod/day_length`), monotonic and
    /// continuous across a leap second: the argument for interpolating daily EOP rows.
    pub fn mjd_f64(&self, leaps: &LeapTable) -> Result<f64, Error> {
        Ok(self.mjd as f64 + self.sod / leaps.day_length(self.mjd)?)
    }
}

/// A two-part Julian Date (ERFA style: the date is `hi + lo`; `hi` carries the day, `lo`
/// the fraction, so no precision is lost). Only inside the typed scales below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoPartJd {
    /// Large part (days).
    pub hi: f64,
    /// Small part (days).
    pub lo: f64,
}

impl TwoPartJd {
    /// The date as one number (loses precision: for display and tests).
    pub fn jd(&self) -> f64 {
        self.hi + self.lo
    }
    fn plus_seconds(self, s: f64) -> TwoPartJd {
        TwoPartJd {
            hi: self.hi,
            lo: self.lo + s / DAY_S,
        }
    }
}

/// International Atomic Time, as a two-part JD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tai(pub TwoPartJd);

/// Terrestrial Time, as a two-part JD (also used as TDB for `epv00`: they differ by < 2 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tt(pub TwoPartJd);

/// Universal Time UT1 (the Earth rotation angle's argument), as a two-part JD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ut1(pub TwoPartJd);

impl Tai {
    /// TT = TAI + 32.184 s (`iauTaitt`).
    pub fn tt(&self) -> Tt {
        Tt(self.0.plus_seconds(TT_MINUS_TAI_S))
    }
    /// UT1 = TAI + (UT1 − TAI) (`iauTaiut1`); `ut1_minus_tai_s` from the EOP table.
    pub fn ut1(&self, ut1_minus_tai_s: f64) -> Ut1 {
        Ut1(self.0.plus_seconds(ut1_minus_tai_s))
    }
}

/// One row of the leap-second table: from UTC day `mjd` on, TAI − UTC = `tai_minus_utc` s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeapEntry {
    /// First UTC day (MJD) of the offset.
    pub mjd: i64,
    /// TAI − UTC in seconds.
    pub tai_minus_utc: f64,
}

/// TAI − UTC since 1972 (integer-second UTC). Before 1972 UTC had fractional steps and rate
/// offsets: those dates are rejected, not guessed.
#[derive(Debug, Clone, PartialEq)]
pub struct LeapTable {
    entries: Vec<LeapEntry>,
    expires_mjd: Option<i64>,
}

/// IERS Bulletin C: every leap second from 1972-01-01 through 2017-01-01 (TAI−UTC = 37 s).
const BUILTIN: [(i64, f64); 28] = [
    (41317, 10.0),
    (41499, 11.0),
    (41683, 12.0),
    (42048, 13.0),
    (42413, 14.0),
    (42778, 15.0),
    (43144, 16.0),
    (43509, 17.0),
    (43874, 18.0),
    (44239, 19.0),
    (44786, 20.0),
    (45151, 21.0),
    (45516, 22.0),
    (46247, 23.0),
    (47161, 24.0),
    (47892, 25.0),
    (48257, 26.0),
    (48804, 27.0),
    (49169, 28.0),
    (49534, 29.0),
    (50083, 30.0),
    (50630, 31.0),
    (51179, 32.0),
    (53736, 33.0),
    (54832, 34.0),
    (56109, 35.0),
    (57204, 36.0),
    (57754, 37.0),
];

impl Default for LeapTable {
    fn default() -> Self {
        Self::builtin()
    }
}

impl LeapTable {
    /// The built-in table, through the 2017-01-01 leap second.
    pub fn builtin() -> LeapTable {
        LeapTable {
            entries: BUILTIN
                .iter()
                .map(|&(mjd, tai_minus_utc)| LeapEntry { mjd, tai_minus_utc })
                .collect(),
            expires_mjd: None,
        }
    }

    /// Parses the IERS `Leap_Second.dat` (lines `MJD day month year TAI-UTC`, `#` comments,
    /// optionally `#  File expires on 28 June 2027`). Errors: a malformed line, dates not
    /// increasing, or no entry at all.
    pub fn parse(text: &str) -> Result<LeapTable, Error> {
        const FILE: &str = "Leap_Second.dat";
        let mut entries: Vec<LeapEntry> = Vec::new();
        let mut expires_mjd = None;
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            let t = line.trim();
            if t.is_empty() {
                continue;
            }
            if let Some(c) = t.strip_prefix('#') {
                if let Some(rest) = c.trim().strip_prefix("File expires on") {
                    expires_mjd = parse_expiry(rest.trim());
                }
                continue;
            }
            let f: Vec<&str> = t.split_whitespace().collect();
            let bad = |reason: String| Error::Parse {
                file: FILE,
                line: line_no,
                reason,
            };
            if f.len() < 5 {
                return Err(bad(format!("expected 5 fields, found {}", f.len())));
            }
            let mjd: f64 = f[0]
                .parse()
                .map_err(|_| bad(format!("MJD {:?} is not a number", f[0])))?;
            let dat: f64 = f[4]
                .parse()
                .map_err(|_| bad(format!("TAI-UTC {:?} is not a number", f[4])))?;
            if !mjd.is_finite() || mjd.fract() != 0.0 || !dat.is_finite() {
                return Err(bad("MJD must be a whole day and TAI-UTC finite".into()));
            }
            let mjd = mjd as i64;
            if entries.last().is_some_and(|e| e.mjd >= mjd) {
                return Err(bad("dates are not increasing".into()));
            }
            entries.push(LeapEntry {
                mjd,
                tai_minus_utc: dat,
            });
        }
        if entries.is_empty() {
            return Err(Error::Parse {
                file: FILE,
                line: 0,
                reason: "no leap-second entries".into(),
            });
        }
        Ok(LeapTable {
            entries,
            expires_mjd,
        })
    }

    /// The entries, oldest first.
    pub fn entries(&self) -> &[LeapEntry] {
        &self.entries
    }

    /// MJD from which the parsed file declares itself expired, when it says so.
    pub fn expires_mjd(&self) -> Option<i64> {
        self.expires_mjd
    }

    /// TAI − UTC (s) during UTC day `mjd`. Errors: a day before the table (before 1972).
    pub fn tai_minus_utc(&self, mjd: i64) -> Result<f64, Error> {
        // Every date since the last leap second (all current data): no search. The clock
        // model asks ~15 times per frame.
        if let Some(last) = self.entries.last().filter(|e| mjd >= e.mjd) {
            return Ok(last.tai_minus_utc);
        }
        let idx = self.entries.partition_point(|e| e.mjd <= mjd);
        if idx == 0 {
            return Err(Error::InvalidInput {
                what: "UTC date",
                reason: format!(
                    "MJD {mjd} precedes the leap-second table (integer-second UTC began 1972)"
                ),
            });
        }
        Ok(self.entries[idx - 1].tai_minus_utc)
    }

    /// Length of UTC day `mjd` in SI seconds: 86400, 86401 before a positive leap second.
    pub fn day_length(&self, mjd: i64) -> Result<f64, Error> {
        Ok(DAY_S + self.tai_minus_utc(mjd.saturating_add(1))? - self.tai_minus_utc(mjd)?)
    }

    /// Checks that `t` exists: `0 ≤ sod < day length`, finite.
    pub fn check(&self, t: Utc) -> Result<(), Error> {
        // Years 1858 ± 27 000: beyond any table, and keeps the day arithmetic far from overflow.
        if !(-10_000_000..=10_000_000).contains(&t.mjd) {
            return Err(Error::InvalidInput {
                what: "UTC date",
                reason: format!("MJD {} is out of range", t.mjd),
            });
        }
        let len = self.day_length(t.mjd)?;
        if !t.sod.is_finite() || t.sod < 0.0 || t.sod >= len {
            return Err(Error::InvalidInput {
                what: "UTC time",
                reason: format!(
                    "second of day {} is outside [0, {len}) on MJD {}",
                    t.sod, t.mjd
                ),
            });
        }
        Ok(())
    }

    /// TAI of a UTC instant (`iauUtctai`, exact at the day boundaries the table defines).
    pub fn tai(&self, t: Utc) -> Result<Tai, Error> {
        self.check(t)?;
        let dat = self.tai_minus_utc(t.mjd)?;
        Ok(Tai(TwoPartJd {
            hi: DJM0 + t.mjd as f64,
            lo: (t.sod + dat) / DAY_S,
        }))
    }

    /// TT of a UTC instant.
    pub fn tt(&self, t: Utc) -> Result<Tt, Error> {
        Ok(self.tai(t)?.tt())
    }

    /// UT1 from UTC and UT1 − UTC (`dut1`, s, as the day's table value): `iauUtcut1`.
    pub fn ut1(&self, t: Utc, dut1: f64) -> Result<Ut1, Error> {
        let dat = self.tai_minus_utc(t.mjd)?;
        Ok(self.tai(t)?.ut1(dut1 - dat))
    }

    /// `(day, seconds)` of `t` on a TAI count that starts at MJD 0 TAI.
    fn tai_split(&self, t: Utc) -> Result<(i64, f64), Error> {
        self.check(t)?;
        Ok((t.mjd, t.sod + self.tai_minus_utc(t.mjd)?))
    }

    /// `t` as the origin of repeated [`LeapTable::seconds_since`] and
    /// [`LeapTable::add_to`] (a clock's epoch): its TAI split done once. Errors as
    /// [`LeapTable::check`].
    pub fn origin(&self, t: Utc) -> Result<TaiOrigin, Error> {
        let (day, tai_s) = self.tai_split(t)?;
        Ok(TaiOrigin { day, tai_s })
    }

    /// SI seconds from `a` to `b` (positive when `b` is later), counting leap seconds.
    pub fn seconds_between(&self, a: Utc, b: Utc) -> Result<f64, Error> {
        self.seconds_since(&self.origin(a)?, b)
    }

    /// [`LeapTable::seconds_between`] from an origin.
    pub fn seconds_since(&self, a: &TaiOrigin, b: Utc) -> Result<f64, Error> {
        let (db, sb) = self.tai_split(b)?;
        Ok((db - a.day) as f64 * DAY_S + (sb - a.tai_s))
    }

    /// [`LeapTable::seconds_since`] for a caller that measures many instants of the same
    /// UTC day (a clock's samples, 100 a second): `day` keeps that day's TAI − UTC and
    /// length, so an instant of it skips the table. The same arithmetic, so the same bits;
    /// anything else (another day, a second of day out of range, an error) takes the full
    /// path. `day` must be reset when the table changes.
    pub fn seconds_since_on(
        &self,
        a: &TaiOrigin,
        b: Utc,
        day: &mut Option<UtcDay>,
    ) -> Result<f64, Error> {
        if let Some(d) = day.filter(|d| d.mjd == b.mjd) {
            // `check`'s test, with the length it would compute.
            if b.sod.is_finite() && b.sod >= 0.0 && b.sod < d.length {
                let sb = b.sod + d.tai_minus_utc;
                return Ok((b.mjd - a.day) as f64 * DAY_S + (sb - a.tai_s));
            }
        }
        let s = self.seconds_since(a, b)?;
        *day = Some(self.utc_day(b.mjd)?);
        Ok(s)
    }

    /// The UTC instant `tai_s` SI seconds after MJD 0 on the TAI scale (the count of
    /// `mjd · 86400 + sod + (TAI − UTC)`); whole seconds give an exact instant.
    pub fn utc_of_tai_seconds(&self, tai_s: f64) -> Result<Utc, Error> {
        self.add_to(&TaiOrigin { day: 0, tai_s: 0.0 }, tai_s)
    }

    /// `t` plus `dt` SI seconds (may be negative), across leap seconds.
    pub fn add_seconds(&self, t: Utc, dt: f64) -> Result<Utc, Error> {
        // The offset is checked first, as before origins existed.
        if !dt.is_finite() {
            return Err(not_finite(dt));
        }
        self.add_to(&self.origin(t)?, dt)
    }

    /// [`LeapTable::add_seconds`] to an origin.
    pub fn add_to(&self, t: &TaiOrigin, dt: f64) -> Result<Utc, Error> {
        if !dt.is_finite() {
            return Err(not_finite(dt));
        }
        let (d, s) = (t.day, t.tai_s);
        // TAI instant as (day d, seconds s + dt); find the UTC day m with
        // m·86400 + dat(m) ≤ T < (m+1)·86400 + dat(m+1).
        let s = s + dt;
        let shift = (s / DAY_S).floor();
        if !(-1e7..1e7).contains(&shift) {
            return Err(Error::InvalidInput {
                what: "time offset",
                reason: format!("{dt} s is out of range"),
            });
        }
        let mut m = d + shift as i64;
        let rel = |m: i64| -> Result<f64, Error> {
            // Seconds from the start of UTC day m to the instant.
            Ok((d - m) as f64 * DAY_S + s - self.tai_minus_utc(m)?)
        };
        while rel(m)? < 0.0 {
            m -= 1;
        }
        while rel(m + 1)? >= 0.0 {
            m += 1;
        }
        let sod = rel(m)?;
        let len = self.day_length(m)?;
        Ok(Utc {
            mjd: m,
            sod: sod.min(len - 1e-9),
        })
    }

    /// [`LeapTable::add_to`] for a caller that converts many instants of the same UTC day
    /// back (a clock's tracker frames): `day` keeps that day's TAI − UTC, the next day's and
    /// its length ([`UtcDay`]), so an instant of it skips the search. The result day is the
    /// one `add_to` finds (the day `m` with `rel(m) ≥ 0 > rel(m + 1)`), from the same arithmetic, so the
    /// same bits; anything else takes the full path. `day` must be reset when the table
    /// changes.
    #[inline]
    pub fn add_to_on(
        &self,
        t: &TaiOrigin,
        dt: f64,
        day: &mut Option<UtcDay>,
    ) -> Result<Utc, Error> {
        if let Some(h) = *day {
            let (d, s) = (t.day, t.tai_s + dt);
            // `add_to`'s range test (dt finite, the shift within 1e7 days) holds for any
            // instant inside a day of the table; `⌊x⌋ ∈ [−1e7, 1e7)` exactly when
            // `x ∈ [−1e7, 1e7)` (integer bounds), without the floor's libm call.
            if dt.is_finite() && (-1e7..1e7).contains(&(s / DAY_S)) {
                let rel = (d - h.mjd) as f64 * DAY_S + s - h.tai_minus_utc;
                let next = (d - (h.mjd + 1)) as f64 * DAY_S + s - h.next_tai_minus_utc;
                if rel >= 0.0 && next < 0.0 {
                    return Ok(Utc {
                        mjd: h.mjd,
                        sod: rel.min(h.length - 1e-9),
                    });
                }
            }
        }
        self.add_to_on_slow(t, dt, day)
    }

    #[cold]
    fn add_to_on_slow(
        &self,
        t: &TaiOrigin,
        dt: f64,
        day: &mut Option<UtcDay>,
    ) -> Result<Utc, Error> {
        let u = self.add_to(t, dt)?;
        *day = Some(self.utc_day(u.mjd)?);
        Ok(u)
    }

    /// The [`UtcDay`] of `mjd`, as the `_on` conversions keep it.
    fn utc_day(&self, mjd: i64) -> Result<UtcDay, Error> {
        Ok(UtcDay {
            mjd,
            tai_minus_utc: self.tai_minus_utc(mjd)?,
            next_tai_minus_utc: self.tai_minus_utc(mjd.saturating_add(1))?,
            length: self.day_length(mjd)?,
        })
    }
}

fn not_finite(dt: f64) -> Error {
    Error::InvalidInput {
        what: "time offset",
        reason: format!("{dt} is not finite"),
    }
}

/// One UTC day's TAI − UTC, the next day's and its length, kept by
/// [`LeapTable::seconds_since_on`] and [`LeapTable::add_to_on`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtcDay {
    mjd: i64,
    tai_minus_utc: f64,
    next_tai_minus_utc: f64,
    length: f64,
}

/// A UTC instant as a TAI day and seconds, from [`LeapTable::origin`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaiOrigin {
    day: i64,
    tai_s: f64,
}

fn parse_expiry(s: &str) -> Option<i64> {
    const MONTHS: [&str; 12] = [
        "january",
        "february",
        "march",
        "april",
        "may",
        "june",
        "july",
        "august",
        "september",
        "october",
        "november",
        "december",
    ];
    let f: Vec<&str> = s.split_whitespace().collect();
    if f.len() < 3 {
        return None;
    }
    let d: i64 = f[0].parse().ok()?;
    let m = MONTHS.iter().position(|n| n.eq_ignore_ascii_case(f[1]))? as i64 + 1;
    let y: i64 = f[2].parse().ok()?;
    if d < 1 || d > days_in_month(y, m) {
        return None;
    }
    Some(mjd_from_civil(y, m, d))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calendar_round_trip_and_known_mjd() {
        // MJD 51544 is 2000-01-01 (ERFA DJM00 = 51544.5 is its noon).
        let t = Utc::from_calendar(2000, 1, 1, 0.0).unwrap();
        assert_eq!(t.mjd, 51544);
        // MJD 57753 is 2016-12-31 (Leap_Second.dat: 57754 = 1 1 2017).
        let t = Utc::from_calendar(2016, 12, 31, 86400.25).unwrap();
        assert_eq!(t.mjd, 57753);
        let c = t.to_calendar();
        assert_eq!(c.to_string(), "2016-12-31T23:59:60.250000Z");
        assert!(Utc::from_calendar(2017, 2, 29, 0.0).is_err());
        assert!(Utc::from_calendar(2017, 1, 1, 86401.0).is_err());
        assert!(Utc::from_calendar(2017, 1, 1, f64::NAN).is_err());
    }

    #[test]
    fn posix_leap_flag() {
        // 2017-01-01T00:00:00Z is POSIX 1483228800 s.
        let p = 1_483_228_800_000_000i64 + 250_000;
        let t = Utc::from_posix_micros(p, true).unwrap();
        assert_eq!((t.mjd, t.sod), (57753, 86400.25));
        assert_eq!(t.to_posix_micros(), (p, true));
        let u = Utc::from_posix_micros(p, false).unwrap();
        assert_eq!((u.mjd, u.sod), (57754, 0.25));
        assert!(Utc::from_posix_micros(p + 1_000_000, true).is_err());
        let l = LeapTable::builtin();
        assert!(l.check(t).is_ok());
        // A leap flag on a day without a leap second is caught by the table.
        let bad = Utc::from_posix_micros(1_483_315_200_000_000, true).unwrap();
        assert!(l.check(bad).is_err());
    }

    #[test]
    fn seconds_across_leap() {
        let l = LeapTable::builtin();
        let a = Utc::from_calendar(2016, 12, 31, 86399.0).unwrap();
        let b = Utc::from_calendar(2017, 1, 1, 1.0).unwrap();
        // 23:59:59 → 23:59:60 → 00:00:00 → 00:00:01: three SI seconds.
        assert_eq!(l.seconds_between(a, b).unwrap(), 3.0);
        let c = l.add_seconds(a, 1.5).unwrap();
        assert_eq!((c.mjd, c.sod), (57753, 86400.5));
        let d = l.add_seconds(a, 2.5).unwrap();
        assert_eq!((d.mjd, d.sod), (57754, 0.5));
        let e = l.add_seconds(b, -3.0).unwrap();
        assert_eq!((e.mjd, e.sod), (57753, 86399.0));
        // Across many days: 2016-01-01 to 2017-01-01 is 366 days plus one leap second.
        let y0 = Utc::from_calendar(2016, 1, 1, 0.0).unwrap();
        let y1 = Utc::from_calendar(2017, 1, 1, 0.0).unwrap();
        assert_eq!(l.seconds_between(y0, y1).unwrap(), 366.0 * 86400.0 + 1.0);
    }

    #[test]
    fn parse_leap_file() {
        let l = LeapTable::parse(crate::fixtures::LEAP_SECONDS).unwrap();
        assert_eq!(l.entries(), LeapTable::builtin().entries());
        // "File expires on 28 June 2027": MJD 61584 (2027-06-28; 2027-01-01 is MJD 61406).
        assert_eq!(l.expires_mjd(), Some(61406 + 31 + 28 + 31 + 30 + 31 + 27));
        assert!(LeapTable::parse("# nothing\n").is_err());
        assert!(LeapTable::parse("41317.0 1 1 1972 x\n").is_err());
        assert!(l.tai_minus_utc(41316).is_err());
    }

    mod props {
        use super::super::*;
        use proptest::prelude::*;

        proptest! {
            #[test]
            fn posix_round_trip(us in -4_000_000_000_000_000i64..4_000_000_000_000_000) {
                let t = Utc::from_posix_micros(us, false).unwrap();
                prop_assert_eq!(t.to_posix_micros(), (us, false));
                prop_assert!((0.0..DAY_S).contains(&t.sod));
            }

            #[test]
            fn no_panic_on_any_instant(mjd in any::<i64>(), sod in any::<f64>(), dt in any::<f64>()) {
                let l = LeapTable::builtin();
                let t = Utc { mjd, sod };
                let _ = (l.check(t), l.tai(t), l.tt(t), l.ut1(t, dt), t.to_calendar(), t.to_posix_micros());
                let _ = (l.add_seconds(t, dt), l.seconds_between(t, t), t.quasi_jd(&l), t.mjd_f64(&l));
                let _ = Utc::from_posix_micros(mjd, true);
            }

            /// The day memo gives `seconds_since`'s bits and errors for any run of instants:
            /// days around the 2016-12-31 leap second (MJD 57753, 86 401 s long) and before
            /// the table, seconds of day past the end or not finite.
            #[test]
            fn seconds_since_on_is_seconds_since(
                origin in (57740i64..57760, 0.0f64..86400.0),
                run in prop::collection::vec(
                    (prop_oneof![57750i64..57756, Just(41316i64)],
                     prop_oneof![0.0f64..86401.5, Just(86400.0), Just(f64::NAN), Just(-0.5)]),
                    1..40),
            ) {
                let l = LeapTable::builtin();
                let a = l.origin(Utc { mjd: origin.0, sod: origin.1 }).unwrap();
                let mut day = None;
                for (mjd, sod) in run {
                    let b = Utc { mjd, sod };
                    match (l.seconds_since(&a, b), l.seconds_since_on(&a, b, &mut day)) {
                        (Ok(x), Ok(y)) => prop_assert_eq!(x.to_bits(), y.to_bits()),
                        (Err(x), Err(y)) => prop_assert_eq!(x.to_string(), y.to_string()),
                        (x, y) => prop_assert!(false, "{:?} vs {:?} at {:?}", x, y, b),
                    }
                }
            }

            /// The POSIX day memo gives the bits and errors of `seconds_since` of
            /// `from_posix_micros` for any run of µs: days around the 2016-12-31 leap second
            /// (MJD 57753, 86 401 s long), before the table and far out of range.
            #[test]
            fn posix_seconds_since_on_is_seconds_since(
                origin in (57740i64..57760, 0.0f64..86400.0),
                run in prop::collection::vec(
                    prop_oneof![
                        // 2016-12-29 to 2017-01-03, any µs.
                        1_482_969_600_000_000i64..1_483_401_600_000_000,
                        // Day boundaries ± 2 µs.
                        (1_483_142_400i64..1_483_401_600).prop_map(|s| (s / 86_400) * 86_400_000_000 + s % 5 - 2),
                        Just(0i64), Just(i64::MIN), Just(i64::MAX), Just(-1i64),
                    ],
                    1..40),
            ) {
                let l = LeapTable::builtin();
                let a = l.origin(Utc { mjd: origin.0, sod: origin.1 }).unwrap();
                let mut day = None;
                for us in run {
                    let full = Utc::from_posix_micros(us, false).and_then(|b| l.seconds_since(&a, b));
                    match (full, l.posix_seconds_since_on(&a, us, &mut day)) {
                        (Ok(x), Ok(y)) => prop_assert_eq!(x.to_bits(), y.to_bits()),
                        (Err(x), Err(y)) => prop_assert_eq!(x.to_string(), y.to_string()),
                        (x, y) => prop_assert!(false, "{:?} vs {:?} at {}", x, y, us),
                    }
                }
            }

            /// The day memo gives `add_to`'s bits and errors for any run of offsets: instants
            /// through the 2016-12-31 leap second (23:59:60 included) and days around it,
            /// offsets before the table, far out of range or not finite.
            #[test]
            fn add_to_on_is_add_to(
                origin in (57740i64..57760, 0.0f64..86400.0),
                run in prop::collection::vec(
                    prop_oneof![
                        // From the origin to within a few days of the leap second, any µs.
                        -2e6f64..2e6,
                        // The leap second's own neighbourhood, relative to 2016-12-31 23:59:59.
                        (-2.0f64..3.0).prop_map(|x| x + 1e9),
                        Just(-1e12), Just(1e15), Just(f64::NAN), Just(f64::INFINITY),
                    ],
                    1..40),
            ) {
                let l = LeapTable::builtin();
                let a = l.origin(Utc { mjd: origin.0, sod: origin.1 }).unwrap();
                // Offsets marked 1e9 are taken from the origin to 23:59:59 of MJD 57753.
                let to_leap = l.seconds_since(&a, Utc { mjd: 57753, sod: 86_399.0 }).unwrap();
                let mut day = None;
                for dt in run {
                    let dt = if (1e9 - 10.0..1e9 + 10.0).contains(&dt) { dt - 1e9 + to_leap } else { dt };
                    match (l.add_to(&a, dt), l.add_to_on(&a, dt, &mut day)) {
                        (Ok(x), Ok(y)) => {
                            prop_assert_eq!(x.mjd, y.mjd);
                            prop_assert_eq!(x.sod.to_bits(), y.sod.to_bits());
                        }
                        (Err(x), Err(y)) => prop_assert_eq!(x.to_string(), y.to_string()),
                        (x, y) => prop_assert!(false, "{:?} vs {:?} at {}", x, y, dt),
                    }
                }
            }

            #[test]
            fn add_then_measure(day in 43000i64..62000, sod in 0.0f64..86400.0, dt in -1e8f64..1e8) {
                let l = LeapTable::builtin();
                let t = Utc { mjd: day, sod };
                let u = l.add_seconds(t, dt).unwrap();
                prop_assert!(l.check(u).is_ok());
                prop_assert!((l.seconds_between(t, u).unwrap() - dt).abs() < 1e-6);
            }
        }
    }
}
