//! Encoder (simulator, tests).

use super::frame::{checksum, Gga, SentenceKind, TimeSentence};
use crate::Error;
use crate::{Air, Quantity};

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

/// Appends `g` as a GGA sentence with CR LF: the time with two decimals of seconds (empty
/// when `second_of_day` is None), the coordinates with `decimals` (0–9) digits of minutes
/// (7 is 0.2 mm of latitude), HDOP and heights with one and empty fields where absent.
pub fn encode_gga(g: &Gga, decimals: u8, out: &mut Vec<u8>) -> Result<(), Error> {
    let p = &g.position;
    if decimals > 9 {
        return Err(Error::Unencodable {
            field: "decimals",
            reason: "at most 9".into(),
        });
    }
    if !(p.lat_deg.abs() <= 90.0 && p.lon_deg.abs() <= 180.0) {
        return Err(Error::Unencodable {
            field: "position",
            reason: format!("{}, {} outside ±90°, ±180°", p.lat_deg, p.lon_deg),
        });
    }
    if p.quality > 9 {
        return Err(Error::Unencodable {
            field: "quality",
            reason: "one digit".into(),
        });
    }
    let time = match p.second_of_day {
        None => String::new(),
        Some(s) if (0.0..86401.0).contains(&s) => {
            let cs = (s * 100.0).round() as u64;
            let (whole, frac) = (cs / 100, cs % 100);
            let (h, mi, sec) = if whole >= 86_400 {
                (23, 59, whole - 86_340)
            } else {
                (whole / 3600, whole / 60 % 60, whole % 60)
            };
            format!("{h:02}{mi:02}{sec:02}.{frac:02}")
        }
        Some(s) => {
            return Err(Error::Unencodable {
                field: "second_of_day",
                reason: format!("{s} outside [0, 86401)"),
            })
        }
    };
    // Degrees and minutes from the angle rounded to the written unit, so 59.9999… minutes
    // never prints as 60.
    let dm = |v: f64, width: usize| {
        let unit = 10f64.powi(i32::from(decimals));
        let total = (v.abs() * 60.0 * unit).round();
        let per_deg = 60.0 * unit;
        let deg = (total / per_deg).floor();
        let min = (total - deg * per_deg) / unit;
        let w = if decimals > 0 {
            3 + usize::from(decimals)
        } else {
            2
        };
        format!(
            "{:0width$}{:0w$.d$}",
            deg as u64,
            min,
            d = usize::from(decimals)
        )
    };
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.1}")).unwrap_or_default();
    let talker = String::from_utf8_lossy(&g.talker);
    let body = format!(
        "{talker}GGA,{time},{},{},{},{},{},{},{},{},M,{},M,,",
        dm(p.lat_deg, 2),
        if p.lat_deg < 0.0 { 'S' } else { 'N' },
        dm(p.lon_deg, 3),
        if p.lon_deg < 0.0 { 'W' } else { 'E' },
        p.quality,
        p.satellites.map(|n| format!("{n:02}")).unwrap_or_default(),
        opt(p.hdop),
        opt(p.altitude_m),
        opt(p.geoid_separation_m),
    );
    out.push(b'$');
    out.extend_from_slice(body.as_bytes());
    out.extend_from_slice(format!("*{:02X}\r\n", checksum(body.as_bytes())).as_bytes());
    Ok(())
}

/// Pressure units XDR may be written in ([`encode_xdr`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PressureUnit {
    /// `B`, bar (NMEA's own), 5 decimals.
    Bar,
    /// `H`, hPa (Vaisala), 2 decimals.
    Hpa,
    /// `P`, Pa, 0 decimals.
    Pa,
}

fn finish(body: &str, out: &mut Vec<u8>) {
    out.push(b'$');
    out.extend_from_slice(body.as_bytes());
    out.extend_from_slice(format!("*{:02X}\r\n", checksum(body.as_bytes())).as_bytes());
}

/// Appends `air` as an XDR sentence with CR LF: one quadruple per reading, temperature and
/// humidity with 2 decimals, pressure in `unit`. Errors: a non-finite value, no reading, an
/// id with a comma or `*`.
pub fn encode_xdr(
    talker: [u8; 2],
    air: &Air,
    unit: PressureUnit,
    out: &mut Vec<u8>,
) -> Result<(), Error> {
    let mut body = format!("{}XDR", String::from_utf8_lossy(&talker));
    let mut n = 0;
    for r in air.iter() {
        let id = r.id.as_bytes();
        if !r.value.is_finite()
            || id
                .iter()
                .any(|b| matches!(b, b',' | b'*' | b'$' | b'\r' | b'\n'))
        {
            return Err(Error::Unencodable {
                field: "reading",
                reason: format!("{r:?} cannot be written"),
            });
        }
        let id = String::from_utf8_lossy(id);
        let v = r.value;
        let q = match (r.quantity, unit) {
            (Quantity::Temperature, _) => format!("C,{v:.2},C"),
            (Quantity::Humidity, _) => format!("H,{v:.2},P"),
            (Quantity::Pressure, PressureUnit::Bar) => format!("P,{:.5},B", v / 1000.0),
            (Quantity::Pressure, PressureUnit::Hpa) => format!("P,{v:.2},H"),
            (Quantity::Pressure, PressureUnit::Pa) => format!("P,{:.0},P", v * 100.0),
        };
        body.push_str(&format!(",{q},{id}"));
        n += 1;
    }
    if n == 0 {
        return Err(Error::Unencodable {
            field: "air",
            reason: "no reading".into(),
        });
    }
    finish(&body, out);
    Ok(())
}

/// Appends `air`'s first temperature, pressure and humidity as an MDA sentence with CR LF
/// (pressure in inHg to 0.01 and bar to 0.001, as MDA carries it; the wind fields empty).
/// Errors: a non-finite value.
pub fn encode_mda(talker: [u8; 2], air: &Air, out: &mut Vec<u8>) -> Result<(), Error> {
    let get = |q| air.get(q, None);
    let (t, p, h) = (
        get(Quantity::Temperature),
        get(Quantity::Pressure),
        get(Quantity::Humidity),
    );
    if [t, p, h].iter().flatten().any(|v| !v.is_finite()) {
        return Err(Error::Unencodable {
            field: "air",
            reason: "non-finite value".into(),
        });
    }
    let f = |v: Option<f64>, d: usize| v.map(|x| format!("{x:.d$}")).unwrap_or_default();
    let body = format!(
        "{}MDA,{},I,{},B,{},C,,C,{},,,C,,T,,M,,N,,M",
        String::from_utf8_lossy(&talker),
        f(p.map(|p| p / super::frame::HPA_PER_INHG), 2),
        f(p.map(|p| p / 1000.0), 3),
        f(t, 1),
        f(h, 1),
    );
    finish(&body, out);
    Ok(())
}
