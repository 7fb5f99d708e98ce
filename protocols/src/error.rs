//! Errors of this crate's fallible constructors and encoders (decoders never fail: they count).

/// An error building a decoder or encoding a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration value is out of its range (names the field).
    #[error("invalid {field}: {reason}")]
    InvalidConfig {
        /// Which field.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A value cannot be represented in the wire format.
    #[error("cannot encode {field}: {reason}")]
    Unencodable {
        /// Which field.
        field: &'static str,
        /// Why.
        reason: String,
    },
}
