//! The mathematics of starfix: time scales, Earth orientation, tracker corrections, averaging
//! on SO(3), the astronomical solve and its covariance.
//!
//! # Architecture Invariant
//!
//! Pure and deterministic: no I/O, no clock (time is always a parameter), no panics on bad
//! input — every failure is an [`Error`]. It knows no wire format and no file: IERS files come
//! in as text, attitudes and tilts as numbers.
//!
//! # Modules
//!
//! From the bottom up (each uses only those above it):
//!
//! - [`units`], [`error`]: angle units; the one error type.
//! - [`time`]: UTC, TAI, TT, UT1 and the leap-second table.
//! - [`eop`]: the IERS Earth orientation table ([`eop::columns`] reads `finals2000A.all`).
//! - [`earth`]: the Earth's orientation `C_e^i` at an instant.
//! - [`rotation`]: SO(3) helpers (exp/log, Euler angles, quaternions, validation).
//! - [`wahba`]: Wahba's problem and the virtual star field it is fitted over.
//! - [`sky`]: the apparent direction of a star (aberration, refraction).
//! - [`correct`]: the [`correct::Reducer`], removing those effects from reported attitudes.
//! - [`starfield`]: the forward model of a tracker (adds them: for simulators and tests).
//! - [`tilt`], [`karcher`], [`solver`], [`covariance`]: tilt samples, the Karcher mean, the
//!   astronomical solve and its covariance.
//! - [`fix`]: one window → one fix (composes the above); [`session`]: many fixes → one
//!   adjustment; [`budget`]: error budgets.
//! - [`gravity`]: Earth gravity models in GeographicLib's format: the deflection of the
//!   vertical and the geoid height (uses only [`units`]).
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
mod knot;
pub mod rotation;
pub mod session;
pub mod sky;
pub mod solver;
pub mod starfield;
pub mod tilt;
pub mod time;
pub mod units;
pub mod wahba;

#[cfg(test)]
mod fixtures;

pub use error::Error;
pub use time::Utc;
