//! The errors of the fusion crate.

/// Why a computation could not produce a number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A time outside the Earth-orientation table: never extrapolated.
    #[error("time MJD {mjd:.5} is outside the EOP table (MJD {first:.1} to {last:.1})")]
    OutsideEop {
        /// The requested UTC MJD.
        mjd: f64,
        /// First tabulated MJD.
        first: f64,
        /// Last tabulated MJD.
        last: f64,
    },
    /// An input value is not usable (NaN, non-unit quaternion, tilt beyond 90°, …).
    #[error("invalid {what}: {reason}")]
    InvalidInput {
        /// Which input.
        what: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A window without enough frames or samples to solve.
    #[error("empty window: {0}")]
    EmptyWindow(&'static str),
    /// A parse error in an IERS file (line number from 1).
    #[error("{file} line {line}: {reason}")]
    Parse {
        /// Which kind of file.
        file: &'static str,
        /// Line number, from 1.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// An iteration did not converge.
    #[error("{0} did not converge")]
    NoConvergence(&'static str),
}
