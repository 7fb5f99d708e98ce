//! CANopen TIME (the TIME_OF_DAY object broadcast at COB-ID 0x100, configurable in 0x1012):
//! 6 bytes, a u32 little-endian whose low 28 bits are milliseconds after midnight, then a
//! u16 little-endian count of days since 1984-01-01.
//!
//! Worked frame (canopen-rs `src/time.rs`; docs/protocols/can.md):
//! `0x100 [00 2E 93 02 12 39]` = 2024-01-01 12:00:00.000.

mod decode;
mod encode;
mod frame;

pub use decode::CanopenTimeDecoder;
pub use encode::encode_time;
pub use frame::{civil_from_days, days_from_civil, TimeOfDay, DEFAULT_COB_ID};

pub(crate) use frame::days_in_month;
