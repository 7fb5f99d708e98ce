//! ISO-8601 UTC text of device times and time marks: `2024-06-15T13:45:30.250000Z`, always
//! microseconds and `Z` (docs/interface.md), a positive leap second as `23:59:60.xxxxxx`.

use protocols::{DeviceTime, TimeMark, TimeScale};

fn format(year: i64, month: u32, day: u32, micros_of_day: i64) -> String {
    // micros_of_day < 86_401_000_000: at or past 86 400 s only inside a leap second.
    let secs = micros_of_day / 1_000_000;
    let (h, m, s) = if secs >= 86_400 {
        (23, 59, 60 + (secs - 86_400))
    } else {
        (secs / 3600, secs / 60 % 60, secs % 60)
    };
    format!(
        "{year:04}-{month:02}-{day:02}T{h:02}:{m:02}:{s:02}.{:06}Z",
        micros_of_day % 1_000_000
    )
}

/// POSIX microseconds as ISO-8601 UTC. With `leap`, the instant is inside the positive leap
/// second before `micros`'s second (DeviceTime's convention: POSIX time repeats the
/// following second), written `23:59:60.ffffff` of the previous day.
pub fn iso_posix_micros(micros: i64, leap: bool) -> String {
    let micros = if leap { micros - 1_000_000 } else { micros };
    let days = micros.div_euclid(86_400_000_000);
    let mut of_day = micros.rem_euclid(86_400_000_000);
    if leap {
        of_day += 1_000_000;
    }
    let (y, m, d) = protocols::canopen_time::civil_from_days(days);
    format(i64::from(y), u32::from(m), u32::from(d), of_day)
}

/// A UTC instant (fusion's day and second of day) as ISO-8601, truncated to the microsecond
/// as [`fusion::Utc::to_calendar`] truncates; 23:59:60 inside a leap second.
pub fn iso_utc(u: fusion::Utc) -> String {
    let c = u.to_calendar();
    let secs = i64::from(c.hour) * 3600 + i64::from(c.minute) * 60 + i64::from(c.second);
    format(
        i64::from(c.year),
        u32::from(c.month),
        u32::from(c.day),
        secs * 1_000_000 + i64::from(c.micros),
    )
}

/// Parses `YYYY-MM-DDThh:mm:ss[.ffffff]Z` (what [`iso_posix_micros`] writes without a leap
/// second; 23:59:60 is refused) to POSIX microseconds.
pub fn parse_iso_posix_micros(s: &str) -> Option<i64> {
    let s = s.strip_suffix('Z')?;
    let (date, time) = s.split_once('T')?;
    let mut d = date.split('-');
    let y: i64 = d.next()?.parse().ok()?;
    let m: u32 = d.next()?.parse().ok()?;
    let day: u32 = d.next()?.parse().ok()?;
    if d.next().is_some() || !(1..=12).contains(&m) || !(1..=31).contains(&day) {
        return None;
    }
    let mut t = time.split(':');
    let hh: i64 = t.next()?.parse().ok()?;
    let mm: i64 = t.next()?.parse().ok()?;
    let ss: f64 = t.next()?.parse().ok()?;
    if t.next().is_some() || hh > 23 || mm > 59 || !(0.0..60.0).contains(&ss) {
        return None;
    }
    let days = protocols::canopen_time::days_from_civil(i32::try_from(y).ok()?, m as u8, day as u8);
    Some((days * 86400 + hh * 3600 + mm * 60) * 1_000_000 + (ss * 1e6).round() as i64)
}

/// POSIX microseconds of a UTC time mark; a leap second's 23:59:60.x reads as the next day's
/// first second, as POSIX time does. `None` for a non-finite second.
pub fn mark_posix_micros(m: &TimeMark) -> Option<i64> {
    if !m.second_of_day.is_finite() {
        return None;
    }
    let days = protocols::canopen_time::days_from_civil(m.year, m.month, m.day);
    Some(days * 86_400_000_000 + (m.second_of_day * 1e6).round() as i64)
}

/// TAI − UTC (s) at a POSIX instant, from fusion's built-in leap-second table (10 s before
/// 1972, where that table stops).
fn tai_minus_utc_s(posix_micros: i64) -> i64 {
    // MJD 40587 = 1970-01-01.
    let mjd = posix_micros.div_euclid(86_400_000_000) + 40_587;
    static LEAPS: std::sync::OnceLock<fusion::time::LeapTable> = std::sync::OnceLock::new();
    LEAPS
        .get_or_init(fusion::time::LeapTable::builtin)
        .tai_minus_utc(mjd)
        .map_or(10, |s| s as i64)
}

/// A device time as ISO-8601 UTC. TAI and GPS stamps are converted with the built-in list of
/// leap seconds (to 2017-01-01, TAI − UTC = 37 s); an instant inside a leap second of those
/// scales is shown as the second after it.
pub fn iso_device_time(t: &DeviceTime) -> String {
    let tai = match t.scale {
        TimeScale::Utc => return iso_posix_micros(t.micros, t.leap),
        TimeScale::Tai => t.micros,
        TimeScale::Gps => t.micros.saturating_sub(crate::clock::GPS_MINUS_TAI_US),
        // A future scale: shown as read.
        _ => return iso_posix_micros(t.micros, false),
    };
    // Two passes: the offset at the UTC instant, found from the TAI one.
    let first = tai.saturating_sub(tai_minus_utc_s(tai) * 1_000_000);
    let utc = tai.saturating_sub(tai_minus_utc_s(first) * 1_000_000);
    iso_posix_micros(utc, false)
}

/// A time mark as ISO-8601 UTC (`second_of_day` rounded to the microsecond; 86 400.x is
/// the leap second 23:59:60.x).
pub fn iso_mark(m: &TimeMark) -> String {
    let sod = if m.second_of_day.is_finite() {
        m.second_of_day.clamp(0.0, 86_400.999_999)
    } else {
        0.0
    };
    let mut us = (sod * 1e6).round() as i64;
    if sod < 86_400.0 && us >= 86_400_000_000 {
        us = 86_399_999_999; // rounding must not invent a leap second
    }
    format(i64::from(m.year), u32::from(m.month), u32::from(m.day), us)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_to_posix() {
        let mark = |year, month, day, second_of_day| TimeMark {
            year,
            month,
            day,
            second_of_day,
            valid: true,
        };
        // 2024-02-29T00:00:00Z is POSIX 1 709 164 800 s (date -d 2024-02-29Z +%s).
        assert_eq!(
            mark_posix_micros(&mark(2024, 2, 29, 0.0)),
            Some(1_709_164_800_000_000)
        );
        // 2016-12-31T23:59:60.5 reads as 2017-01-01T00:00:00.5, POSIX 1 483 228 800.5 s.
        assert_eq!(
            mark_posix_micros(&mark(2016, 12, 31, 86_400.5)),
            Some(1_483_228_800_500_000)
        );
        assert_eq!(mark_posix_micros(&mark(2016, 12, 31, f64::NAN)), None);
    }

    #[test]
    fn posix_examples() {
        assert_eq!(iso_posix_micros(0, false), "1970-01-01T00:00:00.000000Z");
        // 1 436 509 052 s = 16 626 days + 22 652 s: 2015-07-10T06:17:32 (16 626 days after
        // 1970-01-01 is 2015-07-10: 45 years = 16 436 days incl. 11 leap days, + 190 days).
        assert_eq!(
            iso_posix_micros(1_436_509_052_249_713, false),
            "2015-07-10T06:17:32.249713Z"
        );
        assert_eq!(iso_posix_micros(-1, false), "1969-12-31T23:59:59.999999Z");
    }

    #[test]
    fn leap_second() {
        // 2016-12-31T23:59:60.5 UTC: POSIX repeats 2017-01-01T00:00:00 = 1 483 228 800 s.
        assert_eq!(
            iso_posix_micros(1_483_228_800_500_000, true),
            "2016-12-31T23:59:60.500000Z"
        );
        let m = TimeMark {
            year: 2016,
            month: 12,
            day: 31,
            second_of_day: 86_400.25,
            valid: true,
        };
        assert_eq!(iso_mark(&m), "2016-12-31T23:59:60.250000Z");
    }

    #[test]
    fn gps_and_tai() {
        // 2017-01-01T00:00:00 UTC = 00:00:37 TAI = 00:00:18 GPS (TAI − GPS = 19 s).
        let utc = 1_483_228_800_000_000;
        let tai = DeviceTime {
            scale: TimeScale::Tai,
            micros: utc + 37_000_000,
            leap: false,
        };
        let gps = DeviceTime {
            scale: TimeScale::Gps,
            micros: utc + 18_000_000,
            leap: false,
        };
        assert_eq!(iso_device_time(&tai), "2017-01-01T00:00:00.000000Z");
        assert_eq!(iso_device_time(&gps), "2017-01-01T00:00:00.000000Z");
    }

    #[test]
    fn utc_instants_as_fusions_calendar_writes_them() {
        let utc = |mjd, sod| fusion::Utc { mjd, sod };
        for u in [
            utc(51_544, 0.0),
            utc(57_753, 86_400.5),
            utc(60_000, 12.000_001),
            utc(60_000, 86_399.999_999_9),
            utc(-700_000, 1.25),
        ] {
            assert_eq!(iso_utc(u), u.to_calendar().to_string(), "{u:?}");
        }
        assert_eq!(
            iso_utc(utc(57_753, 86_400.5)),
            "2016-12-31T23:59:60.500000Z"
        );
    }

    #[test]
    fn mark_rounding() {
        // J1939 worked frame: 2024-06-15 13:45:30 = 49 530 s.
        let m = TimeMark {
            year: 2024,
            month: 6,
            day: 15,
            second_of_day: 49_530.0,
            valid: true,
        };
        assert_eq!(iso_mark(&m), "2024-06-15T13:45:30.000000Z");
        let m = TimeMark {
            second_of_day: 86_399.999_999_9,
            ..m
        };
        assert_eq!(iso_mark(&m), "2024-06-15T23:59:59.999999Z");
    }
}
