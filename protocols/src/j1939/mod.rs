//! SAE J1939 over 29-bit CAN identifiers: the identifier itself (priority, PGN in PDU1 or
//! PDU2 form, source address), the slope sensors SSI2 (PGN 61481) and SSI (PGN 61459), and
//! Time/Date (PGN 65254).
//!
//! Parameter ranges follow J1939-71's convention for 1-, 2- and 3-byte values: the top of the
//! range (high byte 0xFE) means "error", 0xFF "not available", 0xFB–0xFD are reserved.
//! Decoders drop frames whose angles are not available or in error (counted as
//! `not_available`), and frames whose figure of merit is "error" (also `not_available`);
//! a "degraded" figure of merit or compensation that is off or in error marks the
//! [`crate::Tilt`] as degraded. See `docs/protocols/can.md`.

mod decode;
mod encode;
mod frame;

pub use decode::{SlopeConfig, Ssi2Decoder, SsiDecoder, TimeDateDecoder};
pub use encode::{encode_request, encode_ssi, encode_ssi2, encode_time_date};
pub use frame::{
    Compensation, FigureOfMerit, J1939Id, Ssi, Ssi2, TimeDate, PGN_REQUEST, PGN_SSI, PGN_SSI2,
    PGN_TIME_DATE,
};
