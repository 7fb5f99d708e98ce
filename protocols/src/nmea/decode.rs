//! Line decoder: `$` … `*hh` CR LF.

use super::frame::{checksum, rmc, zda, Refusal, SentenceKind, TimeSentence};
use crate::{DecodeStats, Decoder};

/// Longest sentence accepted, `$` through the checksum (the standard allows 82 with CR LF;
/// some receivers exceed it).
pub const MAX_LINE: usize = 160;

/// Decodes ZDA and RMC sentences into [`TimeSentence`]s.
///
/// Counts: `bad_checksum` (wrong or missing `*hh`), `ignored` (any other well-formed sentence,
/// talker or proprietary: not an error), `not_available` (empty time or date: no fix yet),
/// `invalid` (an unreadable or out-of-range field), `overflow` (no line end within
/// [`MAX_LINE`]), `resyncs`/`skipped_bytes` (bytes outside sentences; a `$` inside a
/// sentence restarts it).
#[derive(Debug, Clone, Default)]
pub struct NmeaDecoder {
    line: Vec<u8>,
    in_sentence: bool,
    overflowed: bool,
    skipping: bool,
    stats: DecodeStats,
}

impl NmeaDecoder {
    /// A decoder for any talker; it needs no configuration.
    pub fn new() -> Self {
        Self::default()
    }

    fn skip(&mut self, n: u64) {
        if !self.skipping {
            self.stats.resyncs += 1;
        }
        self.skipping = true;
        self.stats.skipped_bytes += n;
    }

    fn sentence(&mut self) -> Option<TimeSentence> {
        let line = std::mem::take(&mut self.line);
        let r = parse(&line, &mut self.stats);
        self.line = line;
        self.line.clear();
        r
    }
}

fn parse(line: &[u8], stats: &mut DecodeStats) -> Option<TimeSentence> {
    // line = body '*' hh (the '$' and CR LF already stripped)
    let star = line.iter().rposition(|&b| b == b'*');
    let ok = star.is_some_and(|s| {
        let hex = &line[s + 1..];
        hex.len() == 2
            && std::str::from_utf8(hex)
                .ok()
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                == Some(checksum(&line[..s]))
    });
    let (Some(star), true) = (star, ok) else {
        stats.bad_checksum += 1;
        return None;
    };
    let body = &line[..star];
    let mut fields = body.split(|&b| b == b',');
    let addr = fields.next().unwrap_or_default();
    // On the stack: `zda` and `rmc` read no field past the ninth, so the fields past
    // `ON_STACK` (a sentence may have up to MAX_LINE commas) change nothing.
    const ON_STACK: usize = 16;
    let mut stack: [&[u8]; ON_STACK] = [&[]; ON_STACK];
    let mut n = 0;
    for (slot, f) in stack.iter_mut().zip(fields) {
        *slot = f;
        n += 1;
    }
    let fields = &stack[..n];
    let (talker, kind) = match addr {
        [a, b, b'Z', b'D', b'A'] if *a != b'P' => ([*a, *b], SentenceKind::Zda),
        [a, b, b'R', b'M', b'C'] if *a != b'P' => ([*a, *b], SentenceKind::Rmc),
        _ => {
            stats.ignored += 1;
            return None;
        }
    };
    let r = match kind {
        SentenceKind::Zda => zda(fields),
        SentenceKind::Rmc => rmc(fields).map(|mark| (mark, None)),
    };
    match r {
        Ok((mark, local_offset_min)) => {
            stats.frames += 1;
            Some(TimeSentence {
                kind,
                talker,
                mark,
                local_offset_min,
            })
        }
        Err(Refusal::NotAvailable) => {
            stats.not_available += 1;
            None
        }
        Err(Refusal::Invalid) => {
            stats.invalid += 1;
            None
        }
    }
}

impl Decoder for NmeaDecoder {
    type Frame = TimeSentence;

    fn feed(&mut self, bytes: &[u8]) -> Vec<TimeSentence> {
        let mut out = Vec::new();
        for &b in bytes {
            match b {
                b'$' => {
                    if self.in_sentence && !self.line.is_empty() {
                        // A sentence cut short by the next one.
                        self.stats.bad_length += 1;
                    }
                    self.in_sentence = true;
                    self.overflowed = false;
                    self.skipping = false;
                    self.line.clear();
                }
                b'\r' | b'\n' => {
                    if self.in_sentence && !self.overflowed {
                        out.extend(self.sentence());
                    }
                    self.in_sentence = false;
                    self.overflowed = false;
                    self.line.clear();
                }
                _ if !self.in_sentence => self.skip(1),
                _ if self.overflowed => {}
                _ => {
                    if self.line.len() >= MAX_LINE {
                        self.stats.overflow += 1;
                        self.overflowed = true;
                        self.line.clear();
                    } else {
                        self.line.push(b);
                    }
                }
            }
        }
        out
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
