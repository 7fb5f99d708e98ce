//! Sans-I/O decoders and encoders for what a starfix rig's sensors send.
//!
//! ```text
//!   bytes (serial chunk, or one CAN id + payload)
//!        │
//!        ▼
//!   Decoder::feed / CanDecoder::handle   ──► typed frames  ──► Observation
//!        │                                      (per protocol)   (common vocabulary)
//!        └──► DecodeStats (what was dropped, and why)
//! ```
//!
//! # Architecture Invariant
//!
//! This crate does no I/O, reads no clock and never panics on any input: a bad frame is
//! counted in [`DecodeStats`] and skipped, and stream decoders resynchronise within one frame.
//! Time is whatever the frame itself carries; receive times belong to the caller. It knows
//! nothing of what the observations are used for (no fusion, no pipeline).
//!
//! # Modules
//!
//! One module per wire format (`candump`, `canopen_time`, `cia410`, `j1939`, `jewell`,
//! `jsonl`, `native`, `nivel`, `nmea`, `sagitta`), each with its frame, decoder and encoder,
//! and one per container (`slip` framing, `stamped` receive-time recordings, `candump` logs).
//! They depend downward on the shared vocabulary ([`observation`], [`stats`], [`error`], the
//! [`Decoder`]/[`CanDecoder`] traits here) and the private line and hex helpers; a few reuse
//! another's part (`sagitta` rides on `slip`, `jsonl` carries `native`'s solution, `j1939`
//! takes `canopen_time`'s calendar). A frame type maps itself to an [`Observation`]
//! ([`Observe`]), so no container names a protocol.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod candump;
pub mod canopen_time;
pub mod cia410;
pub mod error;
mod hex;
pub mod j1939;
pub mod jewell;
pub mod jsonl;
mod lines;
pub mod native;
pub mod nivel;
pub mod nmea;
pub mod observation;
pub mod sagitta;
pub mod slip;
pub mod stamped;
pub mod stats;

pub use error::Error;
pub use observation::{
    Air, Attitude, DeviceTime, Observation, Observe, Position, Quantity, Reading, Tilt, TimeMark,
    TimeScale, TransducerId, AIR_READINGS,
};
pub use stats::DecodeStats;

/// A decoder of a byte stream (serial port, raw capture).
///
/// Any chunking of the same input yields the same frames; the internal buffer is bounded.
pub trait Decoder {
    /// The typed frame this protocol yields.
    type Frame;
    /// Buffers `bytes` and returns every frame now complete, in order. Never fails: bad input
    /// is counted in [`Decoder::stats`].
    fn feed(&mut self, bytes: &[u8]) -> Vec<Self::Frame>;
    /// What was decoded and dropped so far.
    fn stats(&self) -> &DecodeStats;
}

/// A decoder of CAN frames (SocketCAN, candump log): one identifier and payload at a time.
pub trait CanDecoder {
    /// The typed frame this protocol yields.
    type Frame;
    /// Decodes one CAN frame. `None` when the frame is not for this decoder (counted as
    /// `ignored`) or is bad (counted by kind).
    fn handle(&mut self, id: embedded_can::Id, data: &[u8]) -> Option<Self::Frame>;
    /// What was decoded and dropped so far.
    fn stats(&self) -> &DecodeStats;
}
