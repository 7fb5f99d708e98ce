//! CAN forms: a set of nine classic frames on the base id, or one CAN FD frame on base + 1.

use super::frame::{Solution, PAYLOAD_LEN, VERSION};
use crate::{CanDecoder, DecodeStats, Error};
use embedded_can::{ExtendedId, Id, StandardId};

/// Default base identifier (11-bit): clear of the CANopen predefined set's PDOs (0x180–0x57F)
/// and SDOs (0x580–0x67F) and of NMT error control (0x700+).
pub const DEFAULT_BASE_ID: u16 = 0x6A0;
/// Classic frames per set.
pub const SET_FRAMES: usize = 9;
/// Bytes of the set stream: version, payload, CRC-16 — seven per frame.
pub const SET_LEN: usize = 1 + PAYLOAD_LEN + 2;
/// CAN FD frame length.
pub const FD_LEN: usize = 64;
/// Offset of the payload in the CAN FD frame (bytes 1–3 are reserved, zero).
pub const FD_PAYLOAD_AT: usize = 4;

/// CRC-16/IBM-3740 (a.k.a. CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection; check value
/// 0x29B1) over the set's version and payload: a frame swapped in from another set with the
/// same 4-bit counter is caught.
pub const CRC16: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_IBM_3740);

/// Where the native CAN forms live on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NativeCanConfig {
    /// Id of the classic frames; the CAN FD frame uses the next id of the same kind.
    pub base: Id,
}

impl Default for NativeCanConfig {
    fn default() -> Self {
        Self {
            // Invariant: 0x6A0 < 0x800 is a valid 11-bit id.
            base: Id::Standard(StandardId::new(DEFAULT_BASE_ID).unwrap_or(StandardId::ZERO)),
        }
    }
}

fn next_id(id: Id) -> Option<Id> {
    match id {
        Id::Standard(s) => StandardId::new(s.as_raw().checked_add(1)?).map(Id::Standard),
        Id::Extended(e) => ExtendedId::new(e.as_raw().checked_add(1)?).map(Id::Extended),
    }
}

impl NativeCanConfig {
    /// The CAN FD frame's id (base + 1).
    pub fn fd_id(&self) -> Option<Id> {
        next_id(self.base)
    }
}

#[derive(Debug, Clone)]
struct Set {
    seq: u8,
    mask: u16,
    data: [u8; SET_LEN],
}

/// Decodes the native CAN forms into [`Solution`]s.
///
/// Classic frame (8 bytes): byte 0 = sequence counter (high nibble, 0–15, one per set) and
/// frame index (low nibble, 0–8); bytes 1–7 = the next seven bytes of the set stream
/// `version | payload (60) | CRC-16 little-endian`. Frames of a set may arrive in any order; a
/// frame of another counter value abandons the set in progress.
///
/// Counts: `ignored` (another id), `bad_length` (a classic frame not 8 bytes, an FD frame not
/// 64, or an incomplete set abandoned), `invalid` (index > 8, version other than 1, a payload
/// field out of range), `bad_checksum` (set CRC-16).
#[derive(Debug, Clone)]
pub struct NativeCanDecoder {
    base: Id,
    fd: Id,
    set: Option<Set>,
    stats: DecodeStats,
}

impl NativeCanDecoder {
    /// A decoder on `config.base` (classic) and `config.base + 1` (FD). Fails when the base is
    /// the highest id of its kind.
    pub fn new(config: NativeCanConfig) -> Result<Self, Error> {
        let fd = config.fd_id().ok_or_else(|| Error::InvalidConfig {
            field: "base_id",
            reason: "base + 1 must also be a valid id (the CAN FD frame)".into(),
        })?;
        Ok(Self {
            base: config.base,
            fd,
            set: None,
            stats: DecodeStats::default(),
        })
    }

    fn finish(&mut self, body: &[u8; SET_LEN]) -> Option<Solution> {
        let (data, crc) = body.split_at(SET_LEN - 2);
        if CRC16.checksum(data).to_le_bytes() != crc {
            self.stats.bad_checksum += 1;
            return None;
        }
        self.payload(data[0], &data[1..])
    }

    fn payload(&mut self, version: u8, p: &[u8]) -> Option<Solution> {
        let mut payload = [0u8; PAYLOAD_LEN];
        if version != VERSION || p.len() != PAYLOAD_LEN {
            self.stats.invalid += 1;
            return None;
        }
        payload.copy_from_slice(p);
        match Solution::from_payload(&payload) {
            Ok(s) => {
                self.stats.frames += 1;
                Some(s)
            }
            Err(_) => {
                self.stats.invalid += 1;
                None
            }
        }
    }

    fn classic(&mut self, data: &[u8]) -> Option<Solution> {
        if data.len() != 8 {
            self.stats.bad_length += 1;
            return None;
        }
        let (seq, index) = (data[0] >> 4, usize::from(data[0] & 0x0F));
        if index >= SET_FRAMES {
            self.stats.invalid += 1;
            return None;
        }
        if self.set.as_ref().is_some_and(|s| s.seq != seq) {
            self.stats.bad_length += 1; // the set in progress will never complete
            self.set = None;
        }
        let set = self.set.get_or_insert(Set {
            seq,
            mask: 0,
            data: [0; SET_LEN],
        });
        set.data[index * 7..index * 7 + 7].copy_from_slice(&data[1..8]);
        set.mask |= 1 << index;
        if set.mask != (1 << SET_FRAMES) - 1 {
            return None;
        }
        let body = set.data;
        self.set = None;
        self.finish(&body)
    }
}

impl CanDecoder for NativeCanDecoder {
    type Frame = Solution;

    fn handle(&mut self, id: Id, data: &[u8]) -> Option<Solution> {
        if id == self.base {
            self.classic(data)
        } else if id == self.fd {
            if data.len() != FD_LEN {
                self.stats.bad_length += 1;
                return None;
            }
            self.payload(data[0], &data[FD_PAYLOAD_AT..])
        } else {
            self.stats.ignored += 1;
            None
        }
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
