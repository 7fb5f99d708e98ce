//! CiA 410 TPDO decoder.

use embedded_can::Id;

use super::frame::{Cia410Config, SlopeWidth, Slopes};
use crate::{CanDecoder, DecodeStats};

/// Decodes the TPDO of one configured node; every other id counts as `ignored`, a payload
/// that is neither 4 nor 8 bytes (or not the configured width) as `bad_length`.
#[derive(Debug, Clone)]
pub struct Cia410Decoder {
    config: Cia410Config,
    stats: DecodeStats,
}

impl Cia410Decoder {
    /// A decoder for `config`'s node.
    pub fn new(config: Cia410Config) -> Self {
        Cia410Decoder {
            config,
            stats: DecodeStats::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Cia410Config {
        &self.config
    }
}

/// The slopes of a payload of the given width, or `None` when the length does not match.
pub(crate) fn slopes(config: &Cia410Config, data: &[u8]) -> Option<Slopes> {
    let raw = match (config.width(), data.len()) {
        (SlopeWidth::Auto | SlopeWidth::Bits16, 4) => (
            SlopeWidth::Bits16,
            [
                i32::from(i16::from_le_bytes([data[0], data[1]])),
                i32::from(i16::from_le_bytes([data[2], data[3]])),
            ],
        ),
        (SlopeWidth::Auto | SlopeWidth::Bits32, 8) => (
            SlopeWidth::Bits32,
            [
                i32::from_le_bytes([data[0], data[1], data[2], data[3]]),
                i32::from_le_bytes([data[4], data[5], data[6], data[7]]),
            ],
        ),
        _ => return None,
    };
    let (width, raw) = raw;
    let r = config.resolution_deg();
    Some(Slopes {
        width,
        raw,
        angles_deg: [f64::from(raw[0]) * r, f64::from(raw[1]) * r],
    })
}

impl CanDecoder for Cia410Decoder {
    type Frame = Slopes;

    fn handle(&mut self, id: Id, data: &[u8]) -> Option<Slopes> {
        if !matches!(id, Id::Standard(s) if s.as_raw() == self.config.cob_id()) {
            self.stats.ignored += 1;
            return None;
        }
        match slopes(&self.config, data) {
            Some(s) => {
                self.stats.frames += 1;
                Some(s)
            }
            None => {
                self.stats.bad_length += 1;
                None
            }
        }
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
