//! A decoded sentence (a time from ZDA or RMC, a position from GGA, the air from XDR or MDA)
//! and the field parsers.

use crate::{Air, Observation, Position, Quantity, Reading, TimeMark, TransducerId};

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

/// GGA: the receiver's position fix (`$--GGA,hhmmss.ss,llll.ll,a,yyyyy.yy,a,q,nn,h.h,a.a,M,
/// g.g,M,age,station*hh`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gga {
    /// Talker id (`GP`, `GN`, …).
    pub talker: [u8; 2],
    /// The position, quality, HDOP and heights as read.
    pub position: Position,
}

impl Gga {
    /// The common observation.
    pub fn observation(&self) -> Option<Observation> {
        Some(Observation::Position(self.position))
    }
}

/// Which sentence carried the air.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AirKind {
    /// XDR: transducer measurements (type, value, unit, id).
    Xdr,
    /// MDA: meteorological composite (pressure to 0.001 bar).
    Mda,
}

/// The air from XDR or MDA: temperature, pressure and humidity readings with their ids.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirSentence {
    /// Which sentence.
    pub kind: AirKind,
    /// Talker id (`WI`, `YX`, …).
    pub talker: [u8; 2],
    /// The readings, in °C, hPa and percent.
    pub air: Air,
}

/// One decoded sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sentence {
    /// A time from ZDA or RMC.
    Time(TimeSentence),
    /// A position from GGA.
    Gga(Gga),
    /// The air from XDR or MDA.
    Air(AirSentence),
}

impl Sentence {
    /// The common observation.
    pub fn observation(&self) -> Option<Observation> {
        match self {
            Sentence::Time(t) => t.observation(),
            Sentence::Gga(g) => g.observation(),
            Sentence::Air(a) => Some(Observation::Air(Box::new(a.air))),
        }
    }

    /// The time sentence, if this is one.
    pub fn time(&self) -> Option<&TimeSentence> {
        match self {
            Sentence::Time(t) => Some(t),
            _ => None,
        }
    }

    /// The GGA sentence, if this is one.
    pub fn gga(&self) -> Option<&Gga> {
        match self {
            Sentence::Gga(g) => Some(g),
            _ => None,
        }
    }

    /// The air sentence, if this is one.
    pub fn air(&self) -> Option<&AirSentence> {
        match self {
            Sentence::Air(a) => Some(a),
            _ => None,
        }
    }
}

impl crate::Observe for Gga {
    fn observation(&self) -> Option<Observation> {
        Gga::observation(self)
    }
}

impl crate::Observe for Sentence {
    fn observation(&self) -> Option<Observation> {
        Sentence::observation(self)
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
    // Two digits (a ZDA's zone and the usual hundredths) need no loop.
    match *s {
        [] => return None,
        [a, b] => return two(a, b),
        _ => {}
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

/// A decimal number as NMEA writes it (`-12.5`, `0.9`): optional sign, digits, optional
/// fraction; `None` for an empty field. No exponents, no `inf`/`nan` (`str::parse` takes them).
fn decimal(f: &[u8]) -> Result<Option<f64>, Refusal> {
    if f.is_empty() {
        return Ok(None);
    }
    let body = match f {
        [b'-' | b'+', rest @ ..] => rest,
        _ => f,
    };
    let ok = !body.is_empty()
        && body.len() <= 24
        && body.iter().filter(|&&b| b == b'.').count() <= 1
        && body.iter().all(|&b| b.is_ascii_digit() || b == b'.')
        && body.iter().any(u8::is_ascii_digit);
    if !ok {
        return Err(Refusal::Invalid);
    }
    let s = std::str::from_utf8(f).map_err(|_| Refusal::Invalid)?;
    s.parse::<f64>().map(Some).map_err(|_| Refusal::Invalid)
}

/// `ddmm.mmm` (latitude, `degree_digits` 2) or `dddmm.mmm` (longitude, 3) and its hemisphere
/// → degrees; minutes must be below 60.
fn angle(f: &[u8], hemi: &[u8], degree_digits: usize, max: f64) -> Result<f64, Refusal> {
    if f.is_empty() || hemi.is_empty() {
        return Err(Refusal::NotAvailable);
    }
    let point = f.iter().position(|&b| b == b'.').unwrap_or(f.len());
    if point != degree_digits + 2 {
        return Err(Refusal::Invalid);
    }
    let deg = digits(&f[..degree_digits]).ok_or(Refusal::Invalid)?;
    let min = decimal(&f[degree_digits..])?.ok_or(Refusal::Invalid)?;
    if !(0.0..60.0).contains(&min) {
        return Err(Refusal::Invalid);
    }
    let v = f64::from(deg) + min / 60.0;
    if v > max {
        return Err(Refusal::Invalid);
    }
    match (hemi, degree_digits) {
        (b"N", 2) | (b"E", 3) => Ok(v),
        (b"S", 2) | (b"W", 3) => Ok(-v),
        _ => Err(Refusal::Invalid),
    }
}

/// Reads GGA's fields (after the address). Quality 0 (no fix) and empty coordinates are
/// `NotAvailable`: a receiver without a fix is no position.
pub(crate) fn gga(fields: &[&[u8]]) -> Result<Position, Refusal> {
    if fields.len() < 11 {
        return Err(Refusal::Invalid);
    }
    let second_of_day = match time_of_day(fields[0]) {
        Ok(s) => Some(s),
        Err(Refusal::NotAvailable) => None,
        Err(e) => return Err(e),
    };
    let quality = match fields[5] {
        [d] if d.is_ascii_digit() => d - b'0',
        [] => return Err(Refusal::NotAvailable),
        _ => return Err(Refusal::Invalid),
    };
    let lat_deg = angle(fields[1], fields[2], 2, 90.0);
    let lon_deg = angle(fields[3], fields[4], 3, 180.0);
    if quality == 0 {
        return Err(Refusal::NotAvailable);
    }
    let (lat_deg, lon_deg) = (lat_deg?, lon_deg?);
    let satellites = match fields[6] {
        [] => None,
        f => Some(
            digits(f)
                .and_then(|n| u8::try_from(n).ok())
                .ok_or(Refusal::Invalid)?,
        ),
    };
    let hdop = decimal(fields[7])?;
    if hdop.is_some_and(|h| h < 0.0) {
        return Err(Refusal::Invalid);
    }
    let metres = |v: &[u8], unit: &[u8]| -> Result<Option<f64>, Refusal> {
        match (decimal(v)?, unit) {
            (None, _) => Ok(None),
            (Some(x), b"M" | b"") => Ok(Some(x)),
            _ => Err(Refusal::Invalid),
        }
    };
    let altitude_m = metres(fields[8], fields[9])?;
    let geoid_separation_m = metres(fields[10], fields.get(11).copied().unwrap_or(b""))?;
    Ok(Position {
        second_of_day,
        lat_deg,
        lon_deg,
        quality,
        satellites,
        hdop,
        altitude_m,
        geoid_separation_m,
    })
}

/// hPa per inch of mercury (at 0 °C; NMEA's `I`).
pub(crate) const HPA_PER_INHG: f64 = 33.863_886_666_7;
/// hPa per millimetre of mercury (`M`).
pub(crate) const HPA_PER_MMHG: f64 = 1.333_223_684;

/// Reads XDR's quadruples `type,value,unit,id` (after the address): C (temperature, unit C),
/// P (pressure: B bar, H hPa, P Pa, I inHg, M mmHg) and H (humidity, unit P percent) are kept;
/// other transducer types are skipped, an empty value is not sent. A sentence with none of
/// the three is `NotAvailable`; an unknown unit, an unreadable value or an id over 8 bytes is
/// `Invalid`. The last quadruple may lack its id.
pub(crate) fn xdr(fields: &[&[u8]]) -> Result<Air, Refusal> {
    if fields.is_empty() || fields.len() % 4 == 1 || fields.len() % 4 == 2 {
        return Err(Refusal::Invalid);
    }
    let mut air = Air::default();
    for q in fields.chunks(4) {
        let (ty, value, unit) = (q[0], q[1], q[2]);
        let id = TransducerId::new(q.get(3).copied().unwrap_or(b"")).ok_or(Refusal::Invalid)?;
        let quantity = match ty {
            b"C" => Quantity::Temperature,
            b"P" => Quantity::Pressure,
            b"H" => Quantity::Humidity,
            _ => continue,
        };
        let Some(v) = decimal(value)? else {
            continue;
        };
        let value = match (quantity, unit) {
            (Quantity::Temperature, b"C") => v,
            (Quantity::Pressure, b"B") => v * 1000.0,
            (Quantity::Pressure, b"H") => v,
            (Quantity::Pressure, b"P") => v / 100.0,
            (Quantity::Pressure, b"I") => v * HPA_PER_INHG,
            (Quantity::Pressure, b"M") => v * HPA_PER_MMHG,
            (Quantity::Humidity, b"P") => v,
            _ => return Err(Refusal::Invalid),
        };
        // Past `AIR_READINGS` the rest are dropped (no sensor sends that many).
        air.push(Reading {
            quantity,
            value,
            id,
        });
    }
    with_readings(air)
}

/// `air` when it holds a reading; a sentence that gave none is `NotAvailable`.
fn with_readings(air: Air) -> Result<Air, Refusal> {
    if air.iter().next().is_none() {
        return Err(Refusal::NotAvailable);
    }
    Ok(air)
}

/// Reads MDA's pressure (bar, else inches of mercury), air temperature and relative humidity
/// (`inHg,I,bar,B,Tair,C,Twater,C,RH,…`). None of them: `NotAvailable`.
pub(crate) fn mda(fields: &[&[u8]]) -> Result<Air, Refusal> {
    if fields.len() < 9 {
        return Err(Refusal::Invalid);
    }
    let unit = |i: usize, u: &[u8]| fields[i] == u || fields[i].is_empty();
    if !(unit(1, b"I") && unit(3, b"B") && unit(5, b"C")) {
        return Err(Refusal::Invalid);
    }
    let mut air = Air::default();
    let id = TransducerId::default();
    let pressure = match (decimal(fields[2])?, decimal(fields[0])?) {
        (Some(bar), _) => Some(bar * 1000.0),
        (None, Some(inhg)) => Some(inhg * HPA_PER_INHG),
        (None, None) => None,
    };
    let t = decimal(fields[4])?;
    let rh = decimal(fields[8])?;
    for (quantity, v) in [
        (Quantity::Temperature, t),
        (Quantity::Pressure, pressure),
        (Quantity::Humidity, rh),
    ] {
        if let Some(value) = v {
            air.push(Reading {
                quantity,
                value,
                id,
            });
        }
    }
    with_readings(air)
}
