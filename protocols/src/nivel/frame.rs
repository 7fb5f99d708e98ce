//! A Nivel reading and the unit its X and Y are read in.

use crate::{Observation, Tilt};

/// Synchronous idle, first byte of a frame.
pub const SYN: u8 = 0x16;
/// Start of text, second byte.
pub const STX: u8 = 0x02;
/// End of text.
pub const ETX: u8 = 0x03;

/// The unit of the X and Y values, which no public Nivel document fixes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum NivelUnit {
    /// Milliradians (the default: Leica states Nivel range and accuracy in mrad).
    #[default]
    Mrad,
    /// Microradians.
    Urad,
    /// Millimetres per metre (a slope ratio; the angle is its arctangent).
    MmPerM,
    /// Degrees.
    Deg,
    /// Arcseconds.
    Arcsec,
}

impl NivelUnit {
    /// Converts a value in this unit to degrees.
    pub fn to_deg(self, v: f64) -> f64 {
        match self {
            NivelUnit::Mrad => (v * 1e-3).to_degrees(),
            NivelUnit::Urad => (v * 1e-6).to_degrees(),
            NivelUnit::MmPerM => (v * 1e-3).atan().to_degrees(),
            NivelUnit::Deg => v,
            NivelUnit::Arcsec => v / 3600.0,
        }
    }

    /// Converts degrees to a value in this unit (the inverse of [`NivelUnit::to_deg`], for
    /// simulators).
    pub fn from_deg(self, deg: f64) -> f64 {
        match self {
            NivelUnit::Mrad => deg.to_radians() * 1e3,
            NivelUnit::Urad => deg.to_radians() * 1e6,
            NivelUnit::MmPerM => deg.to_radians().tan() * 1e3,
            NivelUnit::Deg => deg,
            NivelUnit::Arcsec => deg * 3600.0,
        }
    }

    /// Reads a configuration value: `mrad`, `urad`, `mm/m`, `deg`, `arcsec`.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "mrad" => NivelUnit::Mrad,
            "urad" | "µrad" => NivelUnit::Urad,
            "mm/m" | "mm_per_m" => NivelUnit::MmPerM,
            "deg" => NivelUnit::Deg,
            "arcsec" => NivelUnit::Arcsec,
            _ => return None,
        })
    }
}

/// Decoder configuration (the `[[source]]` key `unit`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NivelConfig {
    /// Unit of X and Y.
    pub unit: NivelUnit,
}

/// One response line, values as sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// The number after `C` (channel).
    pub channel: u16,
    /// The number after `N` (node / instrument address).
    pub node: u16,
    /// X inclination, in `unit`; positive as the instrument sends it.
    pub x: f64,
    /// Y inclination, in `unit`.
    pub y: f64,
    /// Temperature, °C, when the line has `T:`.
    pub temperature_c: Option<f64>,
    /// The configured unit of `x` and `y`.
    pub unit: NivelUnit,
}

impl Reading {
    /// X and Y in degrees.
    pub fn angles_deg(&self) -> [f64; 2] {
        [self.unit.to_deg(self.x), self.unit.to_deg(self.y)]
    }

    /// The common observation: X first, Y second, no device time (the Nivel sends none; see
    /// [`crate::stamped`] for receive times).
    pub fn observation(&self) -> Option<Observation> {
        Some(Observation::Tilt(Tilt {
            time: None,
            angles_deg: self.angles_deg(),
            temperature_c: self.temperature_c,
            degraded: false,
        }))
    }

    /// Parses the text between STX and ETX. `Err(true)` when the text is not a measurement
    /// (no `X:`), `Err(false)` when it is one with an unreadable field.
    pub(crate) fn parse(text: &[u8], unit: NivelUnit) -> Result<Self, bool> {
        let text = std::str::from_utf8(text).map_err(|_| false)?;
        let xi = text.find("X:").ok_or(true)?;
        let id = text[..xi].trim();
        let (channel, node) = parse_id(id).ok_or(false)?;
        let rest = &text[xi + 2..];
        let yi = rest.find("Y:").ok_or(false)?;
        let x = number(&rest[..yi])?;
        let rest = &rest[yi + 2..];
        let (y, t) = match rest.find("T:") {
            Some(ti) => (number(&rest[..ti])?, Some(number(&rest[ti + 2..])?)),
            None => (number(rest)?, None),
        };
        Ok(Self {
            channel,
            node,
            x,
            y,
            temperature_c: t,
            unit,
        })
    }
}

impl crate::Observe for Reading {
    fn observation(&self) -> Option<Observation> {
        Reading::observation(self)
    }
}

fn number(s: &str) -> Result<f64, bool> {
    let s = s.trim();
    // Rust's float parser also takes "inf" and "NaN": only plain decimals are measurements.
    if s.is_empty()
        || !s
            .bytes()
            .all(|b| b.is_ascii_digit() || matches!(b, b'+' | b'-' | b'.' | b'e' | b'E'))
    {
        return Err(false);
    }
    s.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or(false)
}

/// `C<digits>N<digits>` (the order the instrument answers with).
fn parse_id(id: &str) -> Option<(u16, u16)> {
    let rest = id.strip_prefix('C')?;
    let n = rest.find('N')?;
    Some((rest[..n].parse().ok()?, rest[n + 1..].parse().ok()?))
}
