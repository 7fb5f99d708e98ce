//! Time scales: UTC, TAI, TT, UT1.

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
