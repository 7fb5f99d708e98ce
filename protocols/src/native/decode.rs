//! Serial form: `F5 7A | version | length | payload | CRC-32C`.

use super::frame::{Solution, PAYLOAD_LEN, VERSION};
use crate::lines::{Step, SyncBuffer};
use crate::{DecodeStats, Decoder};

/// The two sync bytes that open a serial frame.
pub const SYNC: [u8; 2] = [0xF5, 0x7A];
/// Header bytes before the payload: sync, version, length.
pub const HEADER_LEN: usize = 4;
/// A version-1 serial frame: header, 60-byte payload, CRC-32C.
pub const SERIAL_LEN: usize = HEADER_LEN + PAYLOAD_LEN + 4;

/// CRC-32C (Castagnoli, the iSCSI polynomial 0x1EDC6F41, reflected, init and xorout
/// 0xFFFFFFFF; check value 0xE3069283) over version, length and payload.
pub const CRC32C: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// Decodes the native serial form into [`Solution`]s.
///
/// Counts: `invalid` (version other than 1, or a payload field out of range — unknown time
/// scale, non-finite quaternion or 1σ), `bad_length` (a length byte other than 60),
/// `bad_checksum`, `resyncs`/`skipped_bytes` (bytes dropped looking for the sync pair). After
/// any failed header or CRC the search restarts one byte after the false sync, so a real
/// frame hidden inside a corrupt one is still found.
#[derive(Debug, Clone, Default)]
pub struct NativeDecoder {
    buf: SyncBuffer,
    stats: DecodeStats,
}

impl NativeDecoder {
    /// A decoder for the native serial form; it needs no configuration.
    pub fn new() -> Self {
        Self::default()
    }
}

fn step(b: &[u8], stats: &mut DecodeStats) -> Step<Solution> {
    // Look for the sync pair; keep a trailing first sync byte for the next chunk.
    let Some(start) = b.windows(2).position(|w| w == SYNC) else {
        let keep = usize::from(b.last() == Some(&SYNC[0]));
        return if b.len() > keep {
            Step::Skip(b.len() - keep)
        } else {
            Step::NeedMore
        };
    };
    if start > 0 {
        return Step::Skip(start);
    }
    if b.len() < HEADER_LEN {
        return Step::NeedMore;
    }
    if b[2] != VERSION {
        stats.invalid += 1;
        return Step::Skip(1);
    }
    if usize::from(b[3]) != PAYLOAD_LEN {
        stats.bad_length += 1;
        return Step::Skip(1);
    }
    if b.len() < SERIAL_LEN {
        return Step::NeedMore;
    }
    let body = &b[2..HEADER_LEN + PAYLOAD_LEN];
    let sent = &b[HEADER_LEN + PAYLOAD_LEN..SERIAL_LEN];
    if CRC32C.checksum(body).to_le_bytes() != sent {
        stats.bad_checksum += 1;
        return Step::Skip(1);
    }
    let mut payload = [0u8; PAYLOAD_LEN];
    payload.copy_from_slice(&b[HEADER_LEN..HEADER_LEN + PAYLOAD_LEN]);
    match Solution::from_payload(&payload) {
        Ok(s) => {
            stats.frames += 1;
            Step::Frame(SERIAL_LEN, Some(s))
        }
        Err(_) => {
            stats.invalid += 1;
            Step::Frame(SERIAL_LEN, None)
        }
    }
}

impl Decoder for NativeDecoder {
    type Frame = Solution;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Solution> {
        self.buf.feed(bytes, &mut self.stats, step)
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
