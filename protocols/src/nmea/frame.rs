//! A decoded time sentence and the field parsers.

use crate::{Observation, TimeMark};

/// Which sentence carried the time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SentenceKind {
    /// ZDA: time and date.
    Zda,
    /// RMC: recommended minimum data; its status `A` makes the time valid.
    Rmc,
}

/// A time from ZDA or RMC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeSentence {
    /// Which sentence.
    pub kind: SentenceKind,
    /// Talker id (`GP`, `GN`, …).
    pub talker: [u8; 2],
    /// The UTC time; `valid` is RMC's status `A`, and always true for a complete ZDA.
    pub mark: TimeMark,
    /// ZDA's local zone offset in minutes (zh·60 ± zm), when sent.
    pub local_offset_min: Option<i16>,
}

impl TimeSentence {
    /// The common observation.
    pub fn observation(&self) -> Option<Observation> {
        Some(Observation::Time(self.mark))
    }
}

impl crate::Observe for TimeSentence {
    fn observation(&self) -> Option<Observation> {
        TimeSentence::observation(self)
    }
}

/// XOR of the bytes (those between `$` and `*`).
pub fn checksum(body: &[u8]) -> u8 {
    // XOR is bytewise, so eight bytes at a time in a word, folded at the end, is the same.
    let (words, tail) = body.as_chunks::<8>();
    let w = words.iter().fold(0, |a, w| a ^ u64::from_le_bytes(*w));
    let w = w ^ (w >> 32);
    let w = w ^ (w >> 16);
    let w = w ^ (w >> 8);
    tail.iter().fold(w as u8, |a, b| a ^ b)
}

/// Why a sentence yields no time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Refusal {
    /// Time or date fields empty (receiver without a fix yet).
    NotAvailable,
    /// A field that cannot be read.
    Invalid,
}

#[inline]
fn digits(s: &[u8]) -> Option<u32> {
    if s.is_empty() {
        return None;
    }
    // Up to nine digits (< 10⁹ < 2³²) cannot overflow: one pass, no checks. Longer (padded)
    // fields take the checked path.
    if s.len() <= 9 {
        let mut v = 0;
        for &d in s {
            let d = d.wrapping_sub(b'0');
            if d > 9 {
                return None;
            }
            v = v * 10 + u32::from(d);
        }
        return Some(v);
    }
    if !s.iter().all(u8::is_ascii_digit) {
        return None;
    }
    s.iter().try_fold(0u32, |v, &d| {
        v.checked_mul(10)?.checked_add(u32::from(d - b'0'))
    })
}

/// [`digits`] of two bytes, without its loop.
fn two(a: u8, b: u8) -> Option<u32> {
    let (a, b) = (a.wrapping_sub(b'0'), b.wrapping_sub(b'0'));
    (a <= 9 && b <= 9).then(|| u32::from(a) * 10 + u32::from(b))
}

/// 10^k for the fraction digits: the same values `10f64.powi(k)` gives (every product on the
/// way is an integer below 2⁵³, so exact), without the call.
const POW10: [f64; 10] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// `hhmmss[.f…]` → seconds of the UTC day; 60 ≤ ss < 61 is a leap second (only at 23:59).
pub(crate) fn time_of_day(s: &[u8]) -> Result<f64, Refusal> {
    if s.is_empty() {
        return Err(Refusal::NotAvailable);
    }
    if s.len() < 6 {
        return Err(Refusal::Invalid);
    }
    let h = two(s[0], s[1]).ok_or(Refusal::Invalid)?;
    let m = two(s[2], s[3]).ok_or(Refusal::Invalid)?;
    let whole = two(s[4], s[5]).ok_or(Refusal::Invalid)?;
    let frac = match &s[6..] {
        [] => 0.0,
        [b'.', f @ ..] if !f.is_empty() && f.len() <= 9 => {
            let n = digits(f).ok_or(Refusal::Invalid)?;
            f64::from(n) / POW10[f.len()]
        }
        _ => return Err(Refusal::Invalid),
    };
    let leap_ok = whole == 60 && h == 23 && m == 59;
    if h > 23 || m > 59 || (whole > 59 && !leap_ok) {
        return Err(Refusal::Invalid);
    }
    Ok(f64::from(h * 3600 + m * 60 + whole) + frac)
}

fn days_in_month(year: i32, month: u8) -> u8 {
    match month {
        2 if (year % 4 == 0 && year % 100 != 0) || year % 400 == 0 => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

pub(crate) fn date(year: i32, month: u32, day: u32) -> Result<(i32, u8, u8), Refusal> {
    let (Ok(month), Ok(day)) = (u8::try_from(month), u8::try_from(day)) else {
        return Err(Refusal::Invalid);
    };
    if !(1..=12).contains(&month) || day < 1 || day > days_in_month(year, month) {
        return Err(Refusal::Invalid);
    }
    Ok((year, month, day))
}

fn field(f: &[u8]) -> Result<u32, Refusal> {
    if f.is_empty() {
        Err(Refusal::NotAvailable)
    } else {
        digits(f).ok_or(Refusal::Invalid)
    }
}

/// Reads ZDA's fields (after the address).
pub(crate) fn zda(fields: &[&[u8]]) -> Result<(TimeMark, Option<i16>), Refusal> {
    let [time, day, month, year, rest @ ..] = fields else {
        return Err(Refusal::Invalid);
    };
    let sod = time_of_day(time)?;
    let (year, month, day) = date(
        i32::try_from(field(year)?).map_err(|_| Refusal::Invalid)?,
        field(month)?,
        field(day)?,
    )?;
    let offset = match rest {
        [zh, zm, ..] if !zh.is_empty() => {
            // Unsigned hours (the usual "00") need no `str::parse`: up to four digits it reads
            // them as `digits` does, and they are not negative.
            let (h, negative) = match digits(zh) {
                Some(h) if zh.len() <= 4 => (h as i16, false),
                _ => {
                    let zh_s = std::str::from_utf8(zh).map_err(|_| Refusal::Invalid)?;
                    let h: i16 = zh_s.parse().map_err(|_| Refusal::Invalid)?;
                    (h, zh_s.starts_with('-'))
                }
            };
            let m = if zm.is_empty() {
                0
            } else {
                i16::try_from(digits(zm).ok_or(Refusal::Invalid)?).map_err(|_| Refusal::Invalid)?
            };
            if !(-13..=13).contains(&h) || m > 59 {
                return Err(Refusal::Invalid);
            }
            // The minutes take the sign of the hours ("-00" is not distinguished from "00").
            Some(if negative { h * 60 - m } else { h * 60 + m })
        }
        _ => None,
    };
    let mark = TimeMark {
        year,
        month,
        day,
        second_of_day: sod,
        valid: true,
    };
    Ok((mark, offset))
}

/// Reads RMC's time, status and date.
pub(crate) fn rmc(fields: &[&[u8]]) -> Result<TimeMark, Refusal> {
    if fields.len() < 9 {
        return Err(Refusal::Invalid);
    }
    let sod = time_of_day(fields[0])?;
    let valid = match fields[1] {
        b"A" => true,
        b"V" | b"" => false,
        _ => return Err(Refusal::Invalid),
    };
    let d = fields[8];
    if d.is_empty() {
        return Err(Refusal::NotAvailable);
    }
    if d.len() != 6 {
        return Err(Refusal::Invalid);
    }
    let n = |i: usize| two(d[i], d[i + 1]).ok_or(Refusal::Invalid);
    let yy = n(4)? as i32;
    let year = if yy < 80 { 2000 + yy } else { 1900 + yy };
    let (year, month, day) = date(year, n(2)?, n(0)?)?;
    Ok(TimeMark {
        year,
        month,
        day,
        second_of_day: sod,
        valid,
    })
}
