//! The native starfix tracker frame, for trackers without a public interface (via a small
//! adapter on the tracker side). Three forms carry the same 60-byte payload:
//!
//! - serial: `F5 7A | version 1 | length 60 | payload | CRC-32C` ([`NativeDecoder`]);
//! - classic CAN: nine 8-byte frames on the base id with a set counter and frame index
//!   ([`NativeCanDecoder`]);
//! - CAN FD: one 64-byte frame on base id + 1.
//!
//! The payload carries the quaternion as 4×f64, the exposure time as i64 µs with its time
//! scale and leap-second flag, per-axis 1σ in arcsec, stars used and status bits. Layout and a
//! worked frame: docs/protocols/serial.md.

mod can;
mod decode;
mod encode;
mod frame;

pub use can::{
    NativeCanConfig, NativeCanDecoder, CRC16, DEFAULT_BASE_ID, FD_LEN, FD_PAYLOAD_AT, SET_FRAMES,
    SET_LEN,
};
pub use decode::{NativeDecoder, CRC32C, HEADER_LEN, SERIAL_LEN, SYNC};
pub use encode::{encode_can, encode_fd, encode_serial};
pub use frame::{
    scale_code, scale_from_code, Solution, PAYLOAD_LEN, STATUS_LEAP, STATUS_SIGMA, STATUS_VALID,
    VERSION,
};
