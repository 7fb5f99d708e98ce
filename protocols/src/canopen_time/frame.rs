//! The TIME_OF_DAY value and the civil-calendar arithmetic it needs.

use crate::{Error, Observation, TimeMark};

/// The default COB-ID of the TIME object.
pub const DEFAULT_COB_ID: u16 = 0x100;

const MS_PER_DAY: u32 = 86_400_000;
/// Days from 1970-01-01 to 1984-01-01 (14 years, 3 of them leap: 1972, 1976, 1980).
const EPOCH_1984: i64 = 14 * 365 + 3;

/// A CANopen TIME_OF_DAY.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimeOfDay {
    /// Milliseconds after midnight, 0 ≤ ms < 86 401 000 (the last second only in a leap second).
    pub ms: u32,
    /// Days since 1984-01-01.
    pub days: u16,
}

impl TimeOfDay {
    /// From a calendar date and milliseconds after its midnight.
    pub fn from_civil(year: i32, month: u8, day: u8, ms: u32) -> Result<Self, Error> {
        let bad = |field, reason: String| Error::Unencodable { field, reason };
        if !(1..=12).contains(&month) || day == 0 || day > days_in_month(year, month) {
            return Err(bad("date", format!("{year}-{month}-{day} is not a date")));
        }
        if ms >= MS_PER_DAY + 1000 {
            return Err(bad("ms", format!("{ms} ms is past the end of the day")));
        }
        let days = days_from_civil(year, month, day) - EPOCH_1984;
        let days = u16::try_from(days)
            .map_err(|_| bad("date", format!("{year}-{month}-{day} is outside 1984–2163")))?;
        Ok(TimeOfDay { ms, days })
    }

    /// The UTC time mark (CANopen TIME carries no validity flag: always valid).
    pub fn to_time_mark(&self) -> TimeMark {
        let (year, month, day) = civil_from_days(EPOCH_1984 + i64::from(self.days));
        TimeMark {
            year,
            month,
            day,
            second_of_day: f64::from(self.ms) / 1000.0,
            valid: true,
        }
    }

    /// As a time observation.
    pub fn to_observation(&self) -> Observation {
        Observation::Time(self.to_time_mark())
    }
}

fn is_leap(year: i32) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

/// Days in `month` (1–12) of `year`; 0 for a month out of range.
pub(crate) fn days_in_month(year: i32, month: u8) -> u8 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if is_leap(year) => 29,
        2 => 28,
        _ => 0,
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant, "chrono-compatible
/// low-level date algorithms", `days_from_civil`).
pub fn days_from_civil(year: i32, month: u8, day: u8) -> i64 {
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(month);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The inverse of [`days_from_civil`] (Hinnant's `civil_from_days`): (year, month, day). The
/// year fits `i32` for any `|days|` under 7.8e11 (every day count of an `i64` of POSIX µs).
pub fn civil_from_days(days: i64) -> (i32, u8, u8) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u8;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u8;
    let year = (yoe + era * 400 + i64::from(month <= 2)) as i32;
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_days_known_dates() {
        // 2000-03-01 is day 11017 of the POSIX epoch (30·365 + 7 leap days + 31 + 29).
        assert_eq!(days_from_civil(2000, 3, 1), 30 * 365 + 7 + 31 + 29);
        assert_eq!(days_from_civil(1984, 1, 1), EPOCH_1984);
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        for d in -800_000..800_000i64 {
            if d % 97 == 0 {
                let (y, m, dd) = civil_from_days(d);
                assert_eq!(days_from_civil(y, m, dd), d);
            }
        }
    }
}
