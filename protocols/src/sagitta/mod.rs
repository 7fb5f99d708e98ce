//! Arcsec Sagitta star tracker: SLIP-framed telemetry, solution telemetry id 0x18.
//!
//! Layout in docs/interface.md ("Sagitta frame"); sources: ut-issl/c2a-aobc
//! `src/src_user/Drivers/Aocs/sagitta.{c,h}` (flight driver after the vendor's interface
//! control document v1.2). The XXH32 (seed 1425) covers every byte from the address up to the
//! hash itself, i.e. bytes 0..=82 of the solution frame.
//!
//! ```
//! use protocols::{Decoder, sagitta};
//! let frame = sagitta::Solution::default();
//! let mut wire = Vec::new();
//! sagitta::encode(&frame, &mut wire);
//! let mut dec = sagitta::SagittaDecoder::new();
//! assert_eq!(dec.feed(&wire), vec![frame]);
//! ```

mod decode;
mod encode;
mod frame;

pub use decode::{SagittaDecoder, MAX_FRAME};
pub use encode::{encode, encode_raw};
pub use frame::{
    checksum, MessageType, Solution, ADDRESS, CHECKSUM_SEED, SOLUTION_ID, SOLUTION_LEN,
};
