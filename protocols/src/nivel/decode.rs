//! Stream decoder: SYN STX … ETX, two trailing bytes.

use super::frame::{NivelConfig, Reading, ETX, STX, SYN};
use crate::{DecodeStats, Decoder};

/// Longest text accepted between STX and ETX (a response is about 32 characters; the
/// bound leaves room for longer number forms).
pub const MAX_TEXT: usize = 128;

/// Decodes Nivel responses into [`Reading`]s.
///
/// Counts: `ignored` (a frame with no `X:` — another reply), `invalid` (a measurement with an
/// unreadable id or number), `overflow` (no ETX within [`MAX_TEXT`]), `resyncs`/`skipped_bytes`
/// (bytes outside frames, except the two trailing bytes after each ETX).
#[derive(Debug, Clone)]
pub struct NivelDecoder {
    config: NivelConfig,
    buf: Vec<u8>,
    stats: DecodeStats,
    /// Trailing bytes after an ETX still to be ignored silently.
    trailer: u8,
    skipping: bool,
}

impl NivelDecoder {
    /// A decoder reading X and Y in `config.unit`.
    pub fn new(config: NivelConfig) -> Self {
        Self {
            config,
            buf: Vec::new(),
            stats: DecodeStats::default(),
            trailer: 0,
            skipping: false,
        }
    }
}

impl Decoder for NivelDecoder {
    type Frame = Reading;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Reading> {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut pos = 0;
        loop {
            let b = &self.buf[pos..];
            let Some(&first) = b.first() else { break };
            if first != SYN {
                if self.trailer > 0 {
                    self.trailer -= 1;
                } else {
                    if !self.skipping {
                        self.stats.resyncs += 1;
                    }
                    self.skipping = true;
                    self.stats.skipped_bytes += 1;
                }
                pos += 1;
                continue;
            }
            self.trailer = 0;
            if b.len() < 2 {
                break;
            }
            if b[1] != STX {
                self.skipping = true;
                self.stats.skipped_bytes += 1;
                pos += 1;
                continue;
            }
            let text = &b[2..];
            let Some(end) = text.iter().take(MAX_TEXT + 1).position(|&c| c == ETX) else {
                if text.len() > MAX_TEXT {
                    self.stats.overflow += 1;
                    pos += 2;
                    continue;
                }
                break;
            };
            // A SYN STX inside the text means the previous frame was cut: restart there.
            if let Some(restart) = text[..end].windows(2).position(|w| w == [SYN, STX]) {
                self.stats.bad_length += 1;
                pos += 2 + restart;
                continue;
            }
            self.skipping = false;
            match Reading::parse(&text[..end], self.config.unit) {
                Ok(r) => {
                    self.stats.frames += 1;
                    out.push(r);
                }
                Err(true) => self.stats.ignored += 1,
                Err(false) => self.stats.invalid += 1,
            }
            self.trailer = 2;
            pos += 2 + end + 1;
        }
        self.buf.drain(..pos);
        out
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
