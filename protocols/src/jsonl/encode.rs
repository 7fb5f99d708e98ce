//! Encoder (simulator, tests).

use crate::native::Solution;
use crate::{Error, TimeScale};
use serde_json::json;

/// Appends `s` as one JSON line (every key written, `sigma_arcsec` null when not sent).
pub fn encode(s: &Solution, out: &mut Vec<u8>) -> Result<(), Error> {
    s.check().map_err(|_| Error::Unencodable {
        field: "solution",
        reason: "non-finite quaternion, negative or non-finite 1σ, or leap flag outside UTC".into(),
    })?;
    let scale = match s.time.scale {
        TimeScale::Utc => "UTC",
        TimeScale::Tai => "TAI",
        TimeScale::Gps => "GPS",
    };
    let v = json!({
        "time_us": s.time.micros,
        "scale": scale,
        "leap": s.time.leap,
        "q": s.q,
        "sigma_arcsec": s.sigma_arcsec,
        "stars": s.stars,
        "valid": s.valid,
        "counter": s.counter,
    });
    out.extend_from_slice(v.to_string().as_bytes());
    out.push(b'\n');
    Ok(())
}
