//! J1939 decoders: SSI2, SSI and Time/Date.

use embedded_can::Id;

use super::frame::{
    Compensation, FigureOfMerit, J1939Id, Ssi, Ssi2, TimeDate, PGN_SSI, PGN_SSI2, PGN_TIME_DATE,
};
use crate::canopen_time::days_in_month;
use crate::{CanDecoder, DecodeStats};

/// Why a payload was not turned into a frame (each maps onto one [`DecodeStats`] counter).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Reject {
    Length,
    NotAvailable,
    Invalid,
}

impl Reject {
    pub(crate) fn count(self, stats: &mut DecodeStats) {
        match self {
            Reject::Length => stats.bad_length += 1,
            Reject::NotAvailable => stats.not_available += 1,
            Reject::Invalid => stats.invalid += 1,
        }
    }
}

/// A J1939 parameter value after the J1939-71 range check.
enum Param {
    Value(u32),
    /// 0xFE… (error) or 0xFF… (not available).
    Missing,
    /// 0xFB…–0xFD…: reserved.
    Reserved,
}

/// `bytes`-wide parameter: the high byte tells valid (≤ 0xFA), reserved, error, n/a.
fn param(raw: u32, bytes: u32) -> Param {
    let high = raw >> (8 * (bytes - 1));
    match high {
        0..=0xFA => Param::Value(raw),
        0xFB..=0xFD => Param::Reserved,
        _ => Param::Missing,
    }
}

fn value(p: Param) -> Result<u32, Reject> {
    match p {
        Param::Value(v) => Ok(v),
        Param::Missing => Err(Reject::NotAvailable),
        Param::Reserved => Err(Reject::Invalid),
    }
}

fn latency(raw: u8) -> Option<f64> {
    match param(u32::from(raw), 1) {
        Param::Value(v) => Some(f64::from(v) * 0.5),
        Param::Missing | Param::Reserved => None,
    }
}

fn u24(b: &[u8]) -> u32 {
    u32::from(b[0]) | u32::from(b[1]) << 8 | u32::from(b[2]) << 16
}

fn u16le(b: &[u8]) -> u32 {
    u32::from(b[0]) | u32::from(b[1]) << 8
}

/// SSI2 scaling (docs/interface.md): 1/32768 °/bit, offset −250°.
pub(crate) fn ssi2_deg(raw: u32) -> f64 {
    f64::from(raw) / 32768.0 - 250.0
}

/// SSI scaling: 0.002 °/bit (or °/s per bit), offset −64.
pub(crate) fn ssi_deg(raw: u32) -> f64 {
    f64::from(raw) * 0.002 - 64.0
}

fn merit_ok(m: FigureOfMerit) -> Result<(), Reject> {
    // A figure of merit "error" means the sender disowns the angle: drop it, as not available.
    if m == FigureOfMerit::Error {
        Err(Reject::NotAvailable)
    } else {
        Ok(())
    }
}

impl Ssi2 {
    pub(crate) fn from_payload(d: &[u8]) -> Result<Self, Reject> {
        let d: &[u8; 8] = d.try_into().map_err(|_| Reject::Length)?;
        let pitch = value(param(u24(&d[0..3]), 3))?;
        let roll = value(param(u24(&d[3..6]), 3))?;
        let f = Ssi2 {
            pitch_deg: ssi2_deg(pitch),
            roll_deg: ssi2_deg(roll),
            pitch_compensation: Compensation::from_bits(d[6]),
            pitch_merit: FigureOfMerit::from_bits(d[6] >> 2),
            roll_compensation: Compensation::from_bits(d[6] >> 4),
            roll_merit: FigureOfMerit::from_bits(d[6] >> 6),
            latency_ms: latency(d[7]),
        };
        merit_ok(f.pitch_merit)?;
        merit_ok(f.roll_merit)?;
        Ok(f)
    }
}

impl Ssi {
    pub(crate) fn from_payload(d: &[u8]) -> Result<Self, Reject> {
        let d: &[u8; 8] = d.try_into().map_err(|_| Reject::Length)?;
        let pitch = value(param(u16le(&d[0..2]), 2))?;
        let roll = value(param(u16le(&d[2..4]), 2))?;
        let rate = match param(u16le(&d[4..6]), 2) {
            Param::Value(v) => Some(ssi_deg(v)),
            Param::Missing | Param::Reserved => None,
        };
        let f = Ssi {
            pitch_deg: ssi_deg(pitch),
            roll_deg: ssi_deg(roll),
            pitch_rate_dps: rate,
            pitch_merit: FigureOfMerit::from_bits(d[6]),
            roll_merit: FigureOfMerit::from_bits(d[6] >> 2),
            pitch_rate_merit: FigureOfMerit::from_bits(d[6] >> 4),
            compensation: Compensation::from_bits(d[6] >> 6),
            latency_ms: latency(d[7]),
        };
        merit_ok(f.pitch_merit)?;
        merit_ok(f.roll_merit)?;
        Ok(f)
    }
}

/// One byte of Time/Date: `Ok(v)` in `min..=max`; not available for 0xFE/0xFF and for the
/// null value 0 of a field starting at 1 (month, day); invalid otherwise.
fn field(raw: u8, min: u8, max: u8) -> Result<u8, Reject> {
    if (min..=max).contains(&raw) {
        Ok(raw)
    } else if raw >= 0xFE || (raw == 0 && min == 1) {
        Err(Reject::NotAvailable)
    } else {
        Err(Reject::Invalid)
    }
}

fn offset(raw: u8, limit: i16) -> Option<i8> {
    let v = i16::from(raw) - 125;
    (-limit..=limit).contains(&v).then_some(v as i8)
}

impl TimeDate {
    pub(crate) fn from_payload(d: &[u8]) -> Result<Self, Reject> {
        let d: &[u8; 8] = d.try_into().map_err(|_| Reject::Length)?;
        let minute = field(d[1], 0, 59)?;
        let hour = field(d[2], 0, 23)?;
        // 0.25 s/bit; 240–243 (60.00–60.75 s) only in a leap second, at 23:59.
        let quarter_secs = field(d[0], 0, 243)?;
        if quarter_secs >= 240 && !(hour == 23 && minute == 59) {
            return Err(Reject::Invalid);
        }
        let month = field(d[3], 1, 12)?;
        // 0.25 d/bit: raw 1–4 is day 1 (SAE's quarters), and raw 4·d (the usual encoder, and
        // the worked frame) is day d too: ceil(raw / 4) reads both.
        let day = field(d[4], 1, 124)?.div_ceil(4);
        let year = 1985 + i32::from(field(d[5], 0, 250)?);
        if day > days_in_month(year, month) {
            return Err(Reject::Invalid);
        }
        Ok(TimeDate {
            year,
            month,
            day,
            hour,
            minute,
            second: f64::from(quarter_secs) * 0.25,
            local_minute_offset: offset(d[6], 59),
            local_hour_offset: offset(d[7], 24),
        })
    }
}

/// Which J1939 sender a decoder listens to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SlopeConfig {
    /// Accept only this source address (`None`: any).
    pub source_address: Option<u8>,
}

/// Whether `id` is an extended id carrying `pgn` from the configured source; counts
/// `ignored` otherwise.
fn accept(config: &SlopeConfig, stats: &mut DecodeStats, id: Id, pgn: u32) -> bool {
    // A PDU2 PGN (PF ≥ 240, every one decoded here) is the identifier's bits 8–25 whole:
    // [`J1939Id::from_raw`] gives exactly that PGN for exactly those identifiers.
    let ok = if (pgn >> 8) & 0xFF >= 240 {
        matches!(id, Id::Extended(e)
            if (e.as_raw() >> 8) & 0x3_FFFF == pgn
                && config.source_address.is_none_or(|sa| sa == e.as_raw() as u8))
    } else {
        J1939Id::from_can(id)
            .is_some_and(|j| j.pgn == pgn && config.source_address.is_none_or(|sa| sa == j.source))
    };
    if !ok {
        stats.ignored += 1;
    }
    ok
}

macro_rules! j1939_decoder {
    ($name:ident, $frame:ty, $pgn:expr, $doc:literal) => {
        #[doc = $doc]
        #[derive(Debug, Clone, Default)]
        pub struct $name {
            config: SlopeConfig,
            stats: DecodeStats,
        }

        impl $name {
            /// A decoder listening to the sender(s) `config` names.
            pub fn new(config: SlopeConfig) -> Self {
                $name {
                    config,
                    stats: DecodeStats::default(),
                }
            }
        }

        impl CanDecoder for $name {
            type Frame = $frame;

            fn handle(&mut self, id: Id, data: &[u8]) -> Option<$frame> {
                if !accept(&self.config, &mut self.stats, id, $pgn) {
                    return None;
                }
                match <$frame>::from_payload(data) {
                    Ok(f) => {
                        self.stats.frames += 1;
                        Some(f)
                    }
                    Err(r) => {
                        r.count(&mut self.stats);
                        None
                    }
                }
            }

            fn stats(&self) -> &DecodeStats {
                &self.stats
            }
        }
    };
}

j1939_decoder!(
    Ssi2Decoder,
    Ssi2,
    PGN_SSI2,
    "Decodes SSI2 (PGN 61481). Not-available or error angles, and a figure of merit \"error\", \
     drop the frame (`not_available`); other PGNs and senders count as `ignored`."
);
j1939_decoder!(
    SsiDecoder,
    Ssi,
    PGN_SSI,
    "Decodes SSI (PGN 61459), with the same rules as [`Ssi2Decoder`]; the pitch rate may be \
     not available without dropping the frame."
);
j1939_decoder!(
    TimeDateDecoder,
    TimeDate,
    PGN_TIME_DATE,
    "Decodes Time/Date (PGN 65254). A not-available (0xFE/0xFF) or null (month or day 0) \
     field drops the frame as `not_available`; an out-of-range one as `invalid`."
);

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::{ExtendedId, StandardId};
    use proptest::prelude::*;

    proptest! {
        /// `accept` is the comparison of the split identifier, for every PGN decoded here,
        /// a PDU1 one, and any identifier and source filter.
        #[test]
        fn accept_is_the_split_identifier(raw in 0u32..0x2000_0000, sa in any::<Option<u8>>()) {
            let config = SlopeConfig { source_address: sa };
            let id = Id::Extended(ExtendedId::new(raw).expect("29 bits"));
            for pgn in [PGN_SSI2, PGN_SSI, PGN_TIME_DATE, 0xEF00, (raw >> 8) & 0x3_FFFF] {
                let want = J1939Id::from_can(id)
                    .is_some_and(|j| j.pgn == pgn && sa.is_none_or(|s| s == j.source));
                let mut stats = DecodeStats::default();
                prop_assert_eq!(accept(&config, &mut stats, id, pgn), want);
                prop_assert_eq!(stats.ignored, u64::from(!want));
            }
            let std = Id::Standard(StandardId::new((raw & 0x7FF) as u16).expect("11 bits"));
            prop_assert!(!accept(&config, &mut DecodeStats::default(), std, PGN_SSI2));
        }
    }
}
