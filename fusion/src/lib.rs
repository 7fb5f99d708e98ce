//! The mathematics of starfix: time scales, Earth orientation, tracker corrections, averaging
//! on SO(3), the astronomical solve and its covariance.
//!
//! Pure and deterministic: no I/O, no clock (time is always a parameter), no panics on bad
//! input — every failure is an [`Error`].
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod budget;
pub mod correct;
pub mod covariance;
pub mod earth;
pub mod eop;
pub mod error;
pub mod fix;
pub mod gravity;
pub mod karcher;
pub mod rotation;
pub mod session;
pub mod solver;
pub mod starfield;
pub mod tilt;
pub mod time;
pub mod units;

pub use error::Error;
pub use time::Utc;
