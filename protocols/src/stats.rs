//! Counters every decoder keeps.

/// What a decoder has seen: frames decoded and input dropped, by reason.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub struct DecodeStats {
    /// Frames decoded and returned.
    pub frames: u64,
    /// Frames dropped because their checksum or CRC did not match.
    pub bad_checksum: u64,
    /// Frames dropped because their length was wrong (too short, too long, truncated).
    pub bad_length: u64,
    /// Well-formed frames of an id, type or sentence this decoder does not handle.
    pub unknown: u64,
    /// Frames whose values were marked "not available" or "error" by the sender.
    pub not_available: u64,
    /// Frames with a field that cannot be read (bad number, out of range, bad version).
    pub invalid: u64,
    /// Times the decoder dropped bytes to find the next frame start.
    pub resyncs: u64,
    /// Frames dropped because they exceeded the buffer bound.
    pub overflow: u64,
    /// Bytes (or lines) discarded while resynchronising.
    pub skipped_bytes: u64,
}

impl DecodeStats {
    /// Every counter with its name, in a fixed order (for summaries and health reports).
    pub fn counts(&self) -> [(&'static str, u64); 9] {
        [
            ("frames", self.frames),
            ("bad_checksum", self.bad_checksum),
            ("bad_length", self.bad_length),
            ("unknown", self.unknown),
            ("not_available", self.not_available),
            ("invalid", self.invalid),
            ("resyncs", self.resyncs),
            ("overflow", self.overflow),
            ("skipped_bytes", self.skipped_bytes),
        ]
    }

    /// Frames dropped for any reason (not counting skipped bytes or resyncs).
    pub fn errors(&self) -> u64 {
        self.bad_checksum
            + self.bad_length
            + self.unknown
            + self.not_available
            + self.invalid
            + self.overflow
    }

    /// Adds another decoder's counts to these.
    pub fn merge(&mut self, other: &DecodeStats) {
        self.frames += other.frames;
        self.bad_checksum += other.bad_checksum;
        self.bad_length += other.bad_length;
        self.unknown += other.unknown;
        self.not_available += other.not_available;
        self.invalid += other.invalid;
        self.resyncs += other.resyncs;
        self.overflow += other.overflow;
        self.skipped_bytes += other.skipped_bytes;
    }
}
