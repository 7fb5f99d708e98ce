//! Encoder (simulator, tests).

use super::frame::{checksum, SentenceKind, TimeSentence};
use crate::Error;

/// Appends `s` as a sentence with `decimals` (0–6) digits of seconds and CR LF. RMC is written
/// with empty position fields and needs a year in 1980–2079.
pub fn encode(s: &TimeSentence, decimals: u8, out: &mut Vec<u8>) -> Result<(), Error> {
    let m = &s.mark;
    if decimals > 6 {
        return Err(Error::Unencodable {
            field: "decimals",
            reason: "at most 6".into(),
        });
    }
    if !(0.0..86401.0).contains(&m.second_of_day) {
        return Err(Error::Unencodable {
            field: "second_of_day",
            reason: format!("{} outside [0, 86401)", m.second_of_day),
        });
    }
    let scale = 10u64.pow(u32::from(decimals));
    let units = (m.second_of_day * scale as f64).round() as u64;
    let (whole, frac) = (units / scale, units % scale);
    let (h, mi, sec) = if whole >= 86_400 {
        (23, 59, whole - 86_340)
    } else {
        (whole / 3600, whole / 60 % 60, whole % 60)
    };
    let mut time = format!("{h:02}{mi:02}{sec:02}");
    if decimals > 0 {
        time.push_str(&format!(".{frac:0w$}", w = usize::from(decimals)));
    }
    let talker = String::from_utf8_lossy(&s.talker);
    let body = match s.kind {
        SentenceKind::Zda => {
            let off = s.local_offset_min.unwrap_or(0);
            let sign = if off < 0 { "-" } else { "" };
            format!(
                "{talker}ZDA,{time},{:02},{:02},{:04},{sign}{:02},{:02}",
                m.day,
                m.month,
                m.year,
                off.unsigned_abs() / 60,
                off.unsigned_abs() % 60
            )
        }
        SentenceKind::Rmc => {
            if !(1980..=2079).contains(&m.year) {
                return Err(Error::Unencodable {
                    field: "year",
                    reason: "RMC's two-digit year covers 1980–2079".into(),
                });
            }
            let status = if m.valid { 'A' } else { 'V' };
            format!(
                "{talker}RMC,{time},{status},,,,,,,{:02}{:02}{:02},,,",
                m.day,
                m.month,
                m.year % 100
            )
        }
    };
    out.push(b'$');
    out.extend_from_slice(body.as_bytes());
    out.extend_from_slice(format!("*{:02X}\r\n", checksum(body.as_bytes())).as_bytes());
    Ok(())
}
