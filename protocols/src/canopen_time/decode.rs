//! CANopen TIME decoder.

use embedded_can::{Id, StandardId};

use super::frame::{TimeOfDay, DEFAULT_COB_ID};
use crate::{CanDecoder, DecodeStats};

/// Why a payload is not a TIME_OF_DAY.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Reject {
    /// Not 6 bytes.
    Length,
    /// Milliseconds at or past the end of the day (and its leap second).
    PastMidnight,
}

impl TimeOfDay {
    /// Reads the 6-byte payload. The top 4 bits of the first u32 are reserved and ignored.
    pub(crate) fn from_payload(d: &[u8]) -> Result<Self, Reject> {
        let d: &[u8; 6] = d.try_into().map_err(|_| Reject::Length)?;
        let ms = u32::from_le_bytes([d[0], d[1], d[2], d[3]]) & 0x0FFF_FFFF;
        if ms >= 86_401_000 {
            return Err(Reject::PastMidnight);
        }
        Ok(TimeOfDay {
            ms,
            days: u16::from_le_bytes([d[4], d[5]]),
        })
    }
}

/// Decodes TIME frames at one COB-ID (0x100 by default). Other ids count as `ignored`, a
/// payload other than 6 bytes as `bad_length`, milliseconds ≥ 86 401 000 as `invalid`.
#[derive(Debug, Clone)]
pub struct CanopenTimeDecoder {
    cob_id: StandardId,
    stats: DecodeStats,
}

impl Default for CanopenTimeDecoder {
    fn default() -> Self {
        // Invariant: 0x100 < 0x7FF.
        Self::new(StandardId::new(DEFAULT_COB_ID).unwrap_or(StandardId::ZERO))
    }
}

impl CanopenTimeDecoder {
    /// A decoder for TIME at `cob_id`.
    pub fn new(cob_id: StandardId) -> Self {
        CanopenTimeDecoder {
            cob_id,
            stats: DecodeStats::default(),
        }
    }
}

impl CanDecoder for CanopenTimeDecoder {
    type Frame = TimeOfDay;

    fn handle(&mut self, id: Id, data: &[u8]) -> Option<TimeOfDay> {
        if id != Id::Standard(self.cob_id) {
            self.stats.ignored += 1;
            return None;
        }
        match TimeOfDay::from_payload(data) {
            Ok(t) => {
                self.stats.frames += 1;
                Some(t)
            }
            Err(Reject::Length) => {
                self.stats.bad_length += 1;
                None
            }
            Err(Reject::PastMidnight) => {
                self.stats.invalid += 1;
                None
            }
        }
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
