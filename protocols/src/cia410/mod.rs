//! CANopen CiA 410 inclinometer TPDO: the two slopes, little-endian signed, at COB-ID
//! 0x180 + node id, either a 16-bit pair (4 bytes; objects 0x6010/0x6020) or a 32-bit pair
//! (8 bytes; 0x6110/0x6120), each times the configured resolution (object 0x6000).
//!
//! Worked frame (docs/protocols/can.md, from vendor manuals): node 0x10,
//! resolution 0.01° → `0x190 [D2 04 0C FE]` = +12.34°, −5.00°.

mod decode;
mod encode;
mod frame;

pub use decode::Cia410Decoder;
pub use encode::{encode_slopes, encode_slopes_deg};
pub use frame::{Cia410Config, SlopeWidth, Slopes, TPDO1_BASE};
