//! Time-stamped serial recordings, for devices that send no time of their own (Nivel, Jewell).
//!
//! A text file, one read per line, in the spirit of `candump -l`:
//!
//! ```text
//! # starfix-stamped v1 protocol=jewell device=/dev/ttyUSB1
//! (1718459130.250000) 680D0184101234000500025000
//! (1718459130.251042) 3F
//! ```
//!
//! `(SECONDS.FRACTION)` is the POSIX (UTC) receive time of the read — when it returned — with
//! 6 or 9 fraction digits; then one space and the bytes of that read as hex (upper or lower
//! case, even count, at most [`MAX_CHUNK`] bytes per line: longer reads are split over lines
//! with the same time). Lines starting with `#` and blank lines are ignored. A frame decoded
//! from the bytes is given the time of the line that completed it ([`Restamp`]).

mod decode;
mod encode;

pub use decode::{looks_stamped, Chunk, Restamp, Stamped, StampedDecoder, MAX_CHUNK, MAX_LINE};
pub use encode::{encode, HEADER};
