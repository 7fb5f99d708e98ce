//! Jewell 0x68 BCD inclinometers (e.g. DMH-2-60-422, 9600 baud): `68 LEN ADDR CMD DATA… SUM`.
//!
//! Source: tim-balloon/TIMflight `mcp/sensors/inclinometer.c`. LEN counts the bytes from
//! itself through the checksum; SUM is the low byte of the sum of LEN through the last data
//! byte. The reading (command 0x84) carries X, Y and T as three packed-BCD bytes each: the
//! high nibble of the first byte is the sign (non-zero = negative), then five digits DD.DDD.

mod decode;
mod encode;
mod frame;

pub use decode::{JewellDecoder, MAX_LEN};
pub use encode::{encode, CONTINUOUS_MODE};
pub use frame::{Reading, READING_CMD, READING_LEN, START};
