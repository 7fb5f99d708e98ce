//! Counters every decoder keeps.

/// What a decoder has seen: frames decoded, frames that were fine but not for it, and input
/// dropped as broken, by reason.
///
/// Two kinds of "not decoded" are kept apart, because only one of them means something is
/// wrong: [`ignored`](Self::ignored) counts well-formed frames this decoder has no use for (a
/// GNSS receiver's `$GNGGA` and `$GLGSV` beside the ZDA it sends, other PGNs and CAN ids on a
/// shared bus), [`errors`](Self::errors) sums the broken ones (checksum, length, unreadable
/// fields, overflow) and those the sender marked unusable.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub struct DecodeStats {
    /// Frames decoded and returned.
    pub frames: u64,
    /// Frames dropped because their checksum or CRC did not match.
    pub bad_checksum: u64,
    /// Frames dropped because their length was wrong (too short, too long, truncated).
    pub bad_length: u64,
    /// Valid but not for us: well-formed frames (checksum good where there is one) of an id,
    /// PGN, sender, type or sentence this decoder does not handle. Not an error. (Called
    /// `unknown` before 0.2; the JSON reports keep that name as a deprecated alias.)
    pub ignored: u64,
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
            ("ignored", self.ignored),
            ("not_available", self.not_available),
            ("invalid", self.invalid),
            ("resyncs", self.resyncs),
            ("overflow", self.overflow),
            ("skipped_bytes", self.skipped_bytes),
        ]
    }

    /// Frames dropped because something is wrong with them or with their sender (not
    /// counting [`ignored`](Self::ignored) frames, skipped bytes or resyncs).
    pub fn errors(&self) -> u64 {
        self.bad_checksum + self.bad_length + self.not_available + self.invalid + self.overflow
    }

    /// Frames not returned, for any reason: [`errors`](Self::errors) plus
    /// [`ignored`](Self::ignored). `frames + dropped()` is every frame seen.
    pub fn dropped(&self) -> u64 {
        self.errors() + self.ignored
    }

    /// Adds another decoder's counts to these.
    pub fn merge(&mut self, other: &DecodeStats) {
        self.frames += other.frames;
        self.bad_checksum += other.bad_checksum;
        self.bad_length += other.bad_length;
        self.ignored += other.ignored;
        self.not_available += other.not_available;
        self.invalid += other.invalid;
        self.resyncs += other.resyncs;
        self.overflow += other.overflow;
        self.skipped_bytes += other.skipped_bytes;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ignored_frames_are_not_errors() {
        let s = DecodeStats {
            frames: 2,
            bad_checksum: 1,
            bad_length: 1,
            ignored: 5,
            not_available: 1,
            invalid: 1,
            overflow: 1,
            resyncs: 3,
            skipped_bytes: 40,
        };
        // The five broken or unusable frames, not the five ignored ones.
        assert_eq!(s.errors(), 5);
        assert_eq!(s.dropped(), 10);
        let named: u64 = s
            .counts()
            .iter()
            .filter(|(k, _)| *k == "ignored")
            .map(|c| c.1)
            .sum();
        assert_eq!(named, 5);
    }
}
