//! The host's clock as the interface writes it: POSIX microseconds, and ISO-8601 UTC through
//! the pipeline's one formatter ([`pipeline::timefmt::iso_posix_micros`]).

use std::time::{SystemTime, UNIX_EPOCH};

/// POSIX microseconds of a system time (negative before 1970; saturating).
pub fn posix_us(t: SystemTime) -> i64 {
    match t.duration_since(UNIX_EPOCH) {
        Ok(d) => i64::try_from(d.as_micros()).unwrap_or(i64::MAX),
        Err(e) => -i64::try_from(e.duration().as_micros()).unwrap_or(i64::MAX),
    }
}

/// ISO-8601 UTC with microseconds and `Z` (the interface's time format) of a system time.
pub fn iso(t: SystemTime) -> String {
    pipeline::timefmt::iso_posix_micros(posix_us(t), false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use pipeline::timefmt::iso_posix_micros;
    use std::time::Duration;

    #[test]
    fn iso_matches_known_instants() {
        // 2000-01-01T12:00:00Z is POSIX 946728000 (J2000.0 in UTC, by definition of the epoch).
        assert_eq!(
            iso_posix_micros(946_728_000_000_000, false),
            "2000-01-01T12:00:00.000000Z"
        );
        // 2016-12-31T23:59:59.5Z: POSIX 1483228799 (the day before the last leap second).
        assert_eq!(
            iso_posix_micros(1_483_228_799_500_000, false),
            "2016-12-31T23:59:59.500000Z"
        );
        // 1969-12-31T23:59:59.999999Z, one microsecond before the epoch.
        assert_eq!(iso_posix_micros(-1, false), "1969-12-31T23:59:59.999999Z");
        assert_eq!(
            iso(UNIX_EPOCH - Duration::from_micros(1)),
            "1969-12-31T23:59:59.999999Z"
        );
        // 2024-02-29 (a leap day): POSIX 1709164800.
        assert_eq!(
            iso(UNIX_EPOCH + Duration::from_secs(1_709_164_800)),
            "2024-02-29T00:00:00.000000Z"
        );
    }
}
