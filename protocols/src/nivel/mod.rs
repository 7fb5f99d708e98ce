//! Leica Nivel200/210/220 inclinometers: ASCII `C5N7 X:-12.43 Y:587.54 T: 23.3` between SYN STX
//! and ETX, followed by two bytes the public source does not explain (tolerated, ignored).
//!
//! Source: applied-geodesy/nivel `Nivel.java` (request `16 02 "N0C0 G A" 03 0D 0A`, the
//! response above). No public manual gives the unit of X and Y: it comes from configuration
//! ([`NivelConfig`], default milliradians, the unit of Leica's data sheets).

mod decode;
mod encode;
mod frame;

pub use decode::{NivelDecoder, MAX_TEXT};
pub use encode::{encode, REQUEST};
pub use frame::{NivelConfig, NivelUnit, Reading, ETX, STX, SYN};
