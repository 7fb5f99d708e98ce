//! Encoders of the three native forms.

use super::can::{CRC16, FD_LEN, FD_PAYLOAD_AT, SET_FRAMES, SET_LEN};
use super::decode::{CRC32C, HEADER_LEN, SERIAL_LEN, SYNC};
use super::frame::{Solution, PAYLOAD_LEN, VERSION};
use crate::Error;

fn checked(s: &Solution) -> Result<(), Error> {
    s.check().map_err(|_| Error::Unencodable {
        field: "solution",
        reason: "non-finite quaternion, negative or non-finite 1σ, or leap flag outside UTC".into(),
    })
}

/// Appends the serial form (68 bytes).
pub fn encode_serial(s: &Solution, out: &mut Vec<u8>) -> Result<(), Error> {
    checked(s)?;
    let mut f = [0u8; SERIAL_LEN];
    f[..2].copy_from_slice(&SYNC);
    f[2] = VERSION;
    f[3] = PAYLOAD_LEN as u8;
    f[HEADER_LEN..HEADER_LEN + PAYLOAD_LEN].copy_from_slice(&s.payload());
    let crc = CRC32C.checksum(&f[2..HEADER_LEN + PAYLOAD_LEN]);
    f[HEADER_LEN + PAYLOAD_LEN..].copy_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(&f);
    Ok(())
}

/// The nine classic CAN payloads of one set, in index order; `seq` (low 4 bits used) is the
/// sender's set counter.
pub fn encode_can(s: &Solution, seq: u8) -> Result<[[u8; 8]; SET_FRAMES], Error> {
    checked(s)?;
    let mut body = [0u8; SET_LEN];
    body[0] = VERSION;
    body[1..1 + PAYLOAD_LEN].copy_from_slice(&s.payload());
    let crc = CRC16.checksum(&body[..SET_LEN - 2]);
    body[SET_LEN - 2..].copy_from_slice(&crc.to_le_bytes());
    let mut frames = [[0u8; 8]; SET_FRAMES];
    for (i, f) in frames.iter_mut().enumerate() {
        f[0] = (seq & 0x0F) << 4 | i as u8;
        f[1..].copy_from_slice(&body[i * 7..i * 7 + 7]);
    }
    Ok(frames)
}

/// The CAN FD frame's 64 data bytes.
pub fn encode_fd(s: &Solution) -> Result<[u8; FD_LEN], Error> {
    checked(s)?;
    let mut f = [0u8; FD_LEN];
    f[0] = VERSION;
    f[FD_PAYLOAD_AT..].copy_from_slice(&s.payload());
    Ok(f)
}
