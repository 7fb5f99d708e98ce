//! Framing shared by the stream decoders: a bounded line buffer (the line protocols).

use crate::DecodeStats;

/// Collects newline-terminated lines of at most `MAX` bytes across `feed` calls.
///
/// A line longer than `MAX` counts one `overflow` and is dropped up to its newline. A final
/// line without a newline is held until its newline arrives.
#[derive(Debug, Clone, Default)]
pub(crate) struct LineBuffer<const MAX: usize> {
    line: Vec<u8>,
    overflowed: bool,
}

impl<const MAX: usize> LineBuffer<MAX> {
    /// Feeds `bytes`; calls `on_line` with each complete line (without its `\n`, untrimmed)
    /// that did not overflow.
    pub(crate) fn feed(
        &mut self,
        bytes: &[u8],
        stats: &mut DecodeStats,
        mut on_line: impl FnMut(&[u8], &mut DecodeStats),
    ) {
        let mut rest = bytes;
        while !rest.is_empty() {
            let nl = rest.iter().position(|&b| b == b'\n');
            let (part, done) = match nl {
                Some(i) => (&rest[..i], true),
                None => (rest, false),
            };
            rest = nl.map_or(&[][..], |i| &rest[i + 1..]);
            if !self.overflowed {
                if self.line.len() + part.len() > MAX {
                    stats.overflow += 1;
                    self.overflowed = true;
                    self.line.clear();
                } else {
                    self.line.extend_from_slice(part);
                }
            }
            if !done {
                break;
            }
            if !self.overflowed {
                on_line(&self.line, stats);
            }
            self.line.clear();
            self.overflowed = false;
        }
    }
}
