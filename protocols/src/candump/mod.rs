//! can-utils `candump -l` / `-L` log lines: read and write.
//!
//! A line is `(SECONDS.FRACTION) IFACE FRAME`, the fraction 6 digits (µs) or 9 (ns, `candump -N`),
//! the seconds POSIX time. `FRAME` is one of (can-utils `lib.c`, `parse_canframe`):
//!
//! ```text
//! 123#11223344            classic data, 3 hex digits = standard id
//! 12345678#11.22          classic data, 8 hex digits = extended id ('.' separators allowed)
//! 123#R   123#R7          remote request, optional DLC digit
//! 123##1AABB              CAN FD: one flags nibble (1 BRS, 2 ESI), then up to 64 bytes
//! 20000040#0000000000000000   error frame: CAN_ERR_FLAG 0x20000000 | class bits in the id
//! ```
//!
//! [`parse_line`] reads one line; [`CandumpDecoder`] is the incremental [`crate::Decoder`] over a
//! byte stream (lines longer than [`MAX_LINE`] are dropped, lines that are not records skipped
//! and counted); [`write_record`] writes the line back, as `candump -l` would.

mod decode;
mod encode;
mod fast;
mod frame;

pub use decode::{parse_line, parse_line_bytes, CandumpDecoder, LineError, MAX_LINE};
pub use encode::write_record;
pub use frame::{
    CanFrame, ErrorFrame, Iface, Payload, Precision, Record, Timestamp, CAN_ERR_FLAG, CAN_ERR_MASK,
};
