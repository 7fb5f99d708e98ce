//! J1939 identifiers and the frames starfix reads.

use embedded_can::{ExtendedId, Id};

use crate::{Observation, Tilt, TimeMark};

/// Slope Sensor Information 2 (0xF029).
pub const PGN_SSI2: u32 = 61481;
/// Slope Sensor Information (0xF013).
pub const PGN_SSI: u32 = 61459;
/// Time/Date (0xFEE6).
pub const PGN_TIME_DATE: u32 = 65254;
/// Request (0xEA00), used to ask a time source for PGN 65254.
pub const PGN_REQUEST: u32 = 59904;

/// A J1939 29-bit identifier: `priority << 26 | PGN << 8 | source address`, where in PDU1
/// form (PDU format < 240) the PGN's low byte is replaced by the destination address.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct J1939Id {
    /// Priority 0 (highest) – 7.
    pub priority: u8,
    /// Parameter group number (18 bits; in PDU1 form its low byte is 0).
    pub pgn: u32,
    /// Destination address, PDU1 form only (`None` for PDU2 broadcast PGNs).
    pub destination: Option<u8>,
    /// Source address.
    pub source: u8,
}

impl J1939Id {
    /// Splits a 29-bit identifier (higher bits are ignored).
    pub fn from_raw(raw: u32) -> Self {
        let raw = raw & 0x1FFF_FFFF;
        let priority = (raw >> 26) as u8;
        let pf = (raw >> 16) & 0xFF;
        let ps = ((raw >> 8) & 0xFF) as u8;
        let dp_edp = (raw >> 24) & 0x3;
        let (pgn, destination) = if pf < 240 {
            (dp_edp << 16 | pf << 8, Some(ps))
        } else {
            (dp_edp << 16 | pf << 8 | u32::from(ps), None)
        };
        J1939Id {
            priority,
            pgn,
            destination,
            source: raw as u8,
        }
    }

    /// The identifier of an extended CAN frame; `None` for a standard (11-bit) one.
    pub fn from_can(id: Id) -> Option<Self> {
        match id {
            Id::Extended(e) => Some(Self::from_raw(e.as_raw())),
            Id::Standard(_) => None,
        }
    }

    /// A broadcast (PDU2) or, for PDU1 PGNs, global (destination 0xFF) identifier.
    pub fn new(priority: u8, pgn: u32, source: u8) -> Self {
        let pdu1 = (pgn >> 8) & 0xFF < 240;
        J1939Id {
            priority: priority & 7,
            pgn: if pdu1 { pgn & 0x3FF00 } else { pgn & 0x3FFFF },
            destination: pdu1.then_some(0xFF),
            source,
        }
    }

    /// Whether the PGN is in PDU1 (destination-specific) form.
    pub fn is_pdu1(&self) -> bool {
        (self.pgn >> 8) & 0xFF < 240
    }

    /// The 29-bit identifier.
    pub fn raw(&self) -> u32 {
        let low = if self.is_pdu1() {
            u32::from(self.destination.unwrap_or(0xFF))
        } else {
            self.pgn & 0xFF
        };
        u32::from(self.priority & 7) << 26
            | (self.pgn & 0x3FF00) << 8
            | low << 8
            | u32::from(self.source)
    }

    /// As a CAN identifier.
    pub fn to_can(&self) -> Id {
        // Invariant: `raw` is masked to 29 bits, so `ExtendedId::new` cannot fail.
        Id::Extended(ExtendedId::new(self.raw()).unwrap_or(ExtendedId::ZERO))
    }
}

/// A J1939 figure of merit (2 bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FigureOfMerit {
    /// 00: fully functional.
    Normal,
    /// 01: degraded.
    Degraded,
    /// 10: error.
    Error,
    /// 11: not available (the sensor does not report one).
    NotAvailable,
}

impl FigureOfMerit {
    pub(crate) fn from_bits(b: u8) -> Self {
        match b & 3 {
            0 => FigureOfMerit::Normal,
            1 => FigureOfMerit::Degraded,
            2 => FigureOfMerit::Error,
            _ => FigureOfMerit::NotAvailable,
        }
    }

    pub(crate) fn bits(self) -> u8 {
        match self {
            FigureOfMerit::Normal => 0,
            FigureOfMerit::Degraded => 1,
            FigureOfMerit::Error => 2,
            FigureOfMerit::NotAvailable => 3,
        }
    }
}

/// A J1939 compensation state (2 bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compensation {
    /// 00: compensation off.
    Off,
    /// 01: compensation on.
    On,
    /// 10: error (reserved in some DBC files).
    Error,
    /// 11: not available.
    NotAvailable,
}

impl Compensation {
    pub(crate) fn from_bits(b: u8) -> Self {
        match b & 3 {
            0 => Compensation::Off,
            1 => Compensation::On,
            2 => Compensation::Error,
            _ => Compensation::NotAvailable,
        }
    }

    pub(crate) fn bits(self) -> u8 {
        match self {
            Compensation::Off => 0,
            Compensation::On => 1,
            Compensation::Error => 2,
            Compensation::NotAvailable => 3,
        }
    }

    /// Off or in error: the reading is not what a compensated sensor would give.
    fn degrades(self) -> bool {
        matches!(self, Compensation::Off | Compensation::Error)
    }
}

/// The tilt observation of either slope message: pitch first, roll second, no device time.
fn slope_tilt(pitch_deg: f64, roll_deg: f64, degraded: bool) -> Observation {
    Observation::Tilt(Tilt {
        time: None,
        angles_deg: [pitch_deg, roll_deg],
        temperature_c: None,
        degraded,
    })
}

/// Slope Sensor Information 2 (PGN 61481): pitch (first angle) and roll (second angle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ssi2 {
    /// Pitch, degrees (u24 × 1/32768 − 250).
    pub pitch_deg: f64,
    /// Roll, degrees (u24 × 1/32768 − 250).
    pub roll_deg: f64,
    /// Byte 6 bits 0–1.
    pub pitch_compensation: Compensation,
    /// Byte 6 bits 2–3.
    pub pitch_merit: FigureOfMerit,
    /// Byte 6 bits 4–5.
    pub roll_compensation: Compensation,
    /// Byte 6 bits 6–7.
    pub roll_merit: FigureOfMerit,
    /// Byte 7, 0.5 ms/bit; `None` when not available (≥ 0xFB).
    pub latency_ms: Option<f64>,
}

impl Ssi2 {
    /// Whether the sender flags the sample as degraded (figure of merit, compensation).
    pub fn degraded(&self) -> bool {
        self.pitch_merit == FigureOfMerit::Degraded
            || self.roll_merit == FigureOfMerit::Degraded
            || self.pitch_compensation.degrades()
            || self.roll_compensation.degrades()
    }

    /// As a tilt observation: pitch first, roll second, no device time.
    pub fn to_observation(&self) -> Observation {
        slope_tilt(self.pitch_deg, self.roll_deg, self.degraded())
    }
}

/// Slope Sensor Information (PGN 61459): pitch (first angle), roll (second), pitch rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ssi {
    /// Pitch, degrees (u16 × 0.002 − 64).
    pub pitch_deg: f64,
    /// Roll, degrees (u16 × 0.002 − 64).
    pub roll_deg: f64,
    /// Pitch rate, °/s (u16 × 0.002 − 64); `None` when not available or in error.
    pub pitch_rate_dps: Option<f64>,
    /// Byte 6 bits 0–1.
    pub pitch_merit: FigureOfMerit,
    /// Byte 6 bits 2–3.
    pub roll_merit: FigureOfMerit,
    /// Byte 6 bits 4–5.
    pub pitch_rate_merit: FigureOfMerit,
    /// Byte 6 bits 6–7: pitch and roll compensated.
    pub compensation: Compensation,
    /// Byte 7, 0.5 ms/bit; `None` when not available (≥ 0xFB).
    pub latency_ms: Option<f64>,
}

impl Ssi {
    /// Whether the sender flags the sample as degraded (figure of merit, compensation).
    pub fn degraded(&self) -> bool {
        self.pitch_merit == FigureOfMerit::Degraded
            || self.roll_merit == FigureOfMerit::Degraded
            || self.compensation.degrades()
    }

    /// As a tilt observation: pitch first, roll second, no device time.
    pub fn to_observation(&self) -> Observation {
        slope_tilt(self.pitch_deg, self.roll_deg, self.degraded())
    }
}

/// Time/Date (PGN 65254), UTC fields and the sender's local-time offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeDate {
    /// Year (byte 5 + 1985).
    pub year: i32,
    /// Month 1–12.
    pub month: u8,
    /// Day of month 1–31 (byte 4 at 0.25 d/bit, read as the day the quarter falls in).
    pub day: u8,
    /// Hours 0–23.
    pub hour: u8,
    /// Minutes 0–59.
    pub minute: u8,
    /// Seconds 0–59.75 in 0.25 s steps (60.x only in a leap second at 23:59).
    pub second: f64,
    /// Local minute offset −59…+59 (byte 6 − 125); `None` when out of range, as can-utils'
    /// j1939 time server sends it (it omits the +125 offset).
    pub local_minute_offset: Option<i8>,
    /// Local hour offset −23…+23 (byte 7 − 125); `None` when out of range.
    pub local_hour_offset: Option<i8>,
}

impl TimeDate {
    /// The UTC time mark (the local offsets are not needed for it).
    pub fn to_time_mark(&self) -> TimeMark {
        TimeMark {
            year: self.year,
            month: self.month,
            day: self.day,
            second_of_day: f64::from(self.hour) * 3600.0
                + f64::from(self.minute) * 60.0
                + self.second,
            valid: true,
        }
    }

    /// As a time observation.
    pub fn to_observation(&self) -> Observation {
        Observation::Time(self.to_time_mark())
    }
}
