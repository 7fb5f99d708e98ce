//! Angle units: the one place their radian values are written down.

use std::f64::consts::PI;

/// One arcsecond in radians (π / 648 000).
pub const ARCSEC: f64 = PI / 648_000.0;

/// One milliarcsecond in radians.
pub const MAS: f64 = ARCSEC / 1000.0;

/// One microarcsecond in radians.
pub const UAS: f64 = ARCSEC / 1.0e6;

/// One degree in radians.
pub const DEG: f64 = PI / 180.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    // ERFA's DAS2R is compared as ERFA writes it, digits past a double's included.
    #[allow(clippy::excessive_precision)]
    fn units_agree_with_their_definitions() {
        assert!((ARCSEC * 3600.0 - DEG).abs() < 1e-18);
        assert!((DEG * 180.0 - PI).abs() < 1e-15);
        // ERFA's DAS2R.
        assert!((ARCSEC - 4.848_136_811_095_359_935_899_141e-6).abs() < 1e-21);
    }
}
