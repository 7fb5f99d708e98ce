//! Encoder for the simulator and tests.

use super::frame::Solution;
use crate::slip;

/// Appends `frame` as it travels on the wire: checksummed, SLIP-escaped, between 0xC0s.
pub fn encode(frame: &Solution, out: &mut Vec<u8>) {
    slip::encode(&frame.to_bytes(), out);
}

/// Appends any unescaped body (address, type, id, …, hash) SLIP-framed: for frames of other
/// telemetry ids in tests, or deliberately broken ones.
pub fn encode_raw(body: &[u8], out: &mut Vec<u8>) {
    slip::encode(body, out);
}
