//! The IERS tables a configuration names, loaded into the reducer fusion reduces frames with.
//!
//! `[eop] file` (finals2000A.all) and `leap_seconds` (Leap_Second.dat, optional) are read here
//! and nowhere else; an unreadable or malformed file is a configuration error naming its key.

use fusion::correct::Reducer;

use crate::config::{Config, RefractionModel};
use crate::ConfigError;

/// Builds the reducer `[eop]` and `[refraction]` describe (reads the EOP files). An
/// unreadable or malformed EOP file is a configuration error naming `eop.file`.
pub fn reducer_from_config(c: &Config) -> Result<Reducer, ConfigError> {
    let eop = c.need_eop()?;
    let err = |key: &str, reason: String| ConfigError {
        file: c.file.display().to_string(),
        key: key.to_string(),
        reason,
    };
    let cannot = |e: std::io::Error| {
        err(
            "eop.file",
            format!("cannot read {}: {e}", eop.file.display()),
        )
    };
    let bad = |e: fusion::Error| err("eop.file", format!("{}: {e}", eop.file.display()));
    let mut finals = std::fs::File::open(&eop.file).map_err(cannot)?;
    let leap = match &eop.leap_seconds {
        Some(p) => Some(std::fs::read_to_string(p).map_err(|e| {
            err(
                "eop.leap_seconds",
                format!("cannot read {}: {e}", p.display()),
            )
        })?),
        None => None,
    };
    let leaps = match &leap {
        Some(t) => fusion::time::LeapTable::parse(t).map_err(bad)?,
        None => fusion::time::LeapTable::builtin(),
    };
    // Through a small buffer: a fresh 3.8 MB one cost more in page faults than the parse.
    let mut parser = fusion::eop::EopParser::new(leaps);
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match std::io::Read::read(&mut finals, &mut buf) {
            Ok(0) => break,
            Ok(n) => parser.push(&buf[..n]).map_err(bad)?,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(cannot(e)),
        }
    }
    let table = parser.finish().map_err(bad)?;
    let earth = fusion::earth::Earth::new(table);
    let refraction = match c.refraction.model {
        RefractionModel::None => fusion::correct::Refraction::None,
        RefractionModel::Bennett => fusion::correct::Refraction::Bennett {
            pressure_kpa: c.refraction.pressure_kpa,
            temperature_c: c.refraction.temperature_c,
        },
    };
    Reducer::new(earth, refraction)
        .and_then(|r| r.with_knots(KNOT_S, KNOT_REUSE_ARCSEC))
        .map_err(|e| err("refraction", e.to_string()))
}

/// Knot spacing of the reducer, seconds. For a static rig diurnal aberration and refraction
/// are constant in the Earth frame; only annual aberration turns with the Earth (amplitude
/// A ≤ 20.5″ at ωe), so linear interpolation between knots h apart errs by at most
/// A (ωe h)² / 8 = 5e-5″ at h = 60 s. Fusion's default 4 s made the knot fits (a refraction
/// fixed point per virtual star) 80 % of a one-hour solve.
const KNOT_S: f64 = 60.0;

/// Knot reuse tolerance, arcseconds (fusion's default: second order below 0.001″).
const KNOT_REUSE_ARCSEC: f64 = 600.0;
