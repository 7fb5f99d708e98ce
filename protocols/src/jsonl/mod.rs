//! JSON lines from software trackers (a plate-solver pipeline): one object per line with the
//! fields of the native frame, decoded into [`crate::native::Solution`].
//!
//! ```text
//! {"time_us":1718459130250000,"scale":"UTC","leap":false,"q":[0.5,0.5,-0.5,0.5],
//!  "sigma_arcsec":[2.0,2.0,15.0],"stars":23,"valid":true,"counter":7}
//! ```
//!
//! Required: `time_us` (integer µs since 1970 in `scale`), `q` (w, x, y, z, scalar first,
//! Hamilton, matrix = C_s^i), `valid`. Optional: `scale` (`"UTC"` default, `"TAI"`, `"GPS"`),
//! `leap` (false), `sigma_arcsec` (x, y, roll; absent or null = not sent), `stars` (0),
//! `counter` (0), `class` (if present it must be `"ATTITUDE"`). Other keys are ignored.
//!
//! Parsed with `serde_json` (its `Value`, no derive): a hand-written JSON parser would be a
//! second, less tested implementation of a grammar with many corner cases (escapes, number
//! forms, nesting), while serde_json is the de-facto parser of the ecosystem and the one the
//! daemon already links. Feature `float_roundtrip` makes f64 text round-trip exactly.

mod decode;
mod encode;

pub use decode::{JsonlDecoder, MAX_LINE};
pub use encode::encode;
