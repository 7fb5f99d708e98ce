//! J1939 encoders (simulator, tests).

use embedded_can::Id;

use super::frame::{J1939Id, Ssi, Ssi2, TimeDate, PGN_REQUEST, PGN_SSI, PGN_SSI2, PGN_TIME_DATE};
use crate::canopen_time::days_in_month;
use crate::Error;

fn unencodable(field: &'static str, reason: impl Into<String>) -> Error {
    Error::Unencodable {
        field,
        reason: reason.into(),
    }
}

/// `round((v − offset) / scale)` if it lies in 0..=max.
fn scaled(field: &'static str, v: f64, scale: f64, offset: f64, max: u32) -> Result<u32, Error> {
    let raw = ((v - offset) / scale).round();
    if raw.is_finite() && (0.0..=f64::from(max)).contains(&raw) {
        Ok(raw as u32)
    } else {
        Err(unencodable(field, format!("{v} is out of range")))
    }
}

fn latency(v: Option<f64>) -> Result<u8, Error> {
    match v {
        None => Ok(0xFF),
        Some(ms) => scaled("latency_ms", ms, 0.5, 0.0, 0xFA).map(|r| r as u8),
    }
}

/// SSI2 as priority 3 from `source` (as the worked frame `0x0CF029E2`).
pub fn encode_ssi2(f: &Ssi2, source: u8) -> Result<(Id, Vec<u8>), Error> {
    let pitch = scaled("pitch_deg", f.pitch_deg, 1.0 / 32768.0, -250.0, 0xFA_FFFF)?;
    let roll = scaled("roll_deg", f.roll_deg, 1.0 / 32768.0, -250.0, 0xFA_FFFF)?;
    let mut d = Vec::with_capacity(8);
    d.extend_from_slice(&pitch.to_le_bytes()[..3]);
    d.extend_from_slice(&roll.to_le_bytes()[..3]);
    d.push(
        f.pitch_compensation.bits()
            | f.pitch_merit.bits() << 2
            | f.roll_compensation.bits() << 4
            | f.roll_merit.bits() << 6,
    );
    d.push(latency(f.latency_ms)?);
    Ok((J1939Id::new(3, PGN_SSI2, source).to_can(), d))
}

/// SSI as priority 3 from `source` (as the worked frame `0x0CF013FE`).
pub fn encode_ssi(f: &Ssi, source: u8) -> Result<(Id, Vec<u8>), Error> {
    let pitch = scaled("pitch_deg", f.pitch_deg, 0.002, -64.0, 0xFAFF)?;
    let roll = scaled("roll_deg", f.roll_deg, 0.002, -64.0, 0xFAFF)?;
    let rate = match f.pitch_rate_dps {
        None => 0xFFFF,
        Some(r) => scaled("pitch_rate_dps", r, 0.002, -64.0, 0xFAFF)?,
    };
    let mut d = Vec::with_capacity(8);
    d.extend_from_slice(&pitch.to_le_bytes()[..2]);
    d.extend_from_slice(&roll.to_le_bytes()[..2]);
    d.extend_from_slice(&rate.to_le_bytes()[..2]);
    d.push(
        f.pitch_merit.bits()
            | f.roll_merit.bits() << 2
            | f.pitch_rate_merit.bits() << 4
            | f.compensation.bits() << 6,
    );
    d.push(latency(f.latency_ms)?);
    Ok((J1939Id::new(3, PGN_SSI, source).to_can(), d))
}

/// Time/Date as priority 6 from `source`. The day is written as 4·day (as the worked frame
/// does), which both the SAE quarter reading and a plain ×0.25 reading decode as `day`.
/// Offsets: `None` is written 0xFF (not available), `Some(v)` as v + 125.
pub fn encode_time_date(t: &TimeDate, source: u8) -> Result<(Id, Vec<u8>), Error> {
    let in_range = |field, v: i64, lo: i64, hi: i64| {
        if (lo..=hi).contains(&v) {
            Ok(v as u8)
        } else {
            Err(unencodable(field, format!("{v} is out of {lo}..={hi}")))
        }
    };
    let month = in_range("month", i64::from(t.month), 1, 12)?;
    let year = in_range("year", i64::from(t.year) - 1985, 0, 250)?;
    let dim = days_in_month(t.year, month);
    let day = in_range("day", i64::from(t.day), 1, i64::from(dim))?;
    let hour = in_range("hour", i64::from(t.hour), 0, 23)?;
    let minute = in_range("minute", i64::from(t.minute), 0, 59)?;
    let leap = hour == 23 && minute == 59;
    let quarters = scaled("second", t.second, 0.25, 0.0, if leap { 243 } else { 239 })? as u8;
    let off = |field, v: Option<i8>, lim: i64| match v {
        None => Ok(0xFF),
        Some(v) => in_range(field, i64::from(v), -lim, lim).map(|_| (i16::from(v) + 125) as u8),
    };
    let d = vec![
        quarters,
        minute,
        hour,
        month,
        day * 4,
        year,
        off("local_minute_offset", t.local_minute_offset, 59)?,
        off("local_hour_offset", t.local_hour_offset, 24)?,
    ];
    Ok((J1939Id::new(6, PGN_TIME_DATE, source).to_can(), d))
}

/// A request (PGN 59904, priority 6) from `source` to `destination` (0xFF: all) for `pgn`,
/// e.g. to ask a time source for Time/Date.
pub fn encode_request(pgn: u32, destination: u8, source: u8) -> (Id, Vec<u8>) {
    let id = J1939Id {
        priority: 6,
        pgn: PGN_REQUEST,
        destination: Some(destination),
        source,
    };
    (id.to_can(), pgn.to_le_bytes()[..3].to_vec())
}
