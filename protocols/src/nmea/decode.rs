//! Line decoder: `$` … `*hh` CR LF.

use super::frame::{
    checksum, gga, mda, rmc, xdr, zda, AirKind, AirSentence, Gga, Refusal, Sentence, SentenceKind,
    TimeSentence,
};
use crate::{DecodeStats, Decoder};

/// Longest sentence accepted, `$` through the checksum (the standard allows 82 with CR LF;
/// some receivers exceed it).
pub const MAX_LINE: usize = 160;

/// Decodes ZDA and RMC sentences into times, GGA into positions and XDR and MDA into the air
/// ([`Sentence`]).
///
/// Counts: `bad_checksum` (wrong or missing `*hh`), `ignored` (any other well-formed sentence,
/// talker or proprietary: not an error), `not_available` (empty time or date: no fix yet; a
/// GGA of quality 0 or without coordinates),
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

    fn sentence(&mut self) -> Option<Sentence> {
        let line = std::mem::take(&mut self.line);
        let r = parse(&line, &mut self.stats);
        self.line = line;
        self.line.clear();
        r
    }
}

fn parse(line: &[u8], stats: &mut DecodeStats) -> Option<Sentence> {
    // line = body '*' hh (the '$' and CR LF already stripped)
    let star = line.iter().rposition(|&b| b == b'*');
    let ok = star.is_some_and(|s| checksum_field(&line[s + 1..]) == Some(checksum(&line[..s])));
    let (Some(star), true) = (star, ok) else {
        stats.bad_checksum += 1;
        return None;
    };
    let body = &line[..star];
    let mut stack: [&[u8]; FIELDS] = [&[]; FIELDS];
    let n = split_fields(body, &mut stack);
    let (addr, fields) = (stack[0], &stack[1..n]);
    let (talker, kind) = match addr {
        [a, b, b'Z', b'D', b'A'] if *a != b'P' => ([*a, *b], SentenceKind::Zda),
        [a, b, b'R', b'M', b'C'] if *a != b'P' => ([*a, *b], SentenceKind::Rmc),
        [a, b, b'G', b'G', b'A'] if *a != b'P' => {
            let r = gga(fields).map(|position| {
                Sentence::Gga(Gga {
                    talker: [*a, *b],
                    position,
                })
            });
            return counted(r, stats);
        }
        [a, b, x, y, z]
            if *a != b'P' && matches!([*x, *y, *z], [b'X', b'D', b'R'] | [b'M', b'D', b'A']) =>
        {
            let (kind, r) = if *x == b'X' {
                (AirKind::Xdr, xdr(fields))
            } else {
                (AirKind::Mda, mda(fields))
            };
            let r = r.map(|air| {
                Sentence::Air(AirSentence {
                    kind,
                    talker: [*a, *b],
                    air,
                })
            });
            return counted(r, stats);
        }
        _ => {
            stats.ignored += 1;
            return None;
        }
    };
    let r = match kind {
        SentenceKind::Zda => zda(fields),
        SentenceKind::Rmc => rmc(fields).map(|mark| (mark, None)),
    };
    let r = r.map(|(mark, local_offset_min)| {
        Sentence::Time(TimeSentence {
            kind,
            talker,
            mark,
            local_offset_min,
        })
    });
    counted(r, stats)
}

/// Counts a sentence read (a frame) or refused (why).
fn counted(r: Result<Sentence, Refusal>, stats: &mut DecodeStats) -> Option<Sentence> {
    match r {
        Ok(s) => {
            stats.frames += 1;
            Some(s)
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

/// The address and up to `FIELDS - 1` fields, on the stack: `zda`, `rmc` and `gga` read no
/// field past the twelfth, `mda` none past the ninth, and `xdr` reads eight quadruples (the
/// readings an `Air` keeps), so the fields past them (a sentence may have up to MAX_LINE
/// commas) change nothing.
const FIELDS: usize = 33;

/// Splits `body` at its commas into `out` as `body.split(|&b| b == b',')` would, stopping at
/// `FIELDS` pieces; returns how many were written (at least one).
fn split_fields<'a>(body: &'a [u8], out: &mut [&'a [u8]; FIELDS]) -> usize {
    const ONES: u64 = 0x0101_0101_0101_0101;
    const LOW7: u64 = 0x7F * ONES;
    let (mut n, mut start) = (0, 0);
    // Ends the field at the comma at `i`; false once `out` is full.
    let mut cut = |i: usize| {
        out[n] = &body[start..i];
        n += 1;
        start = i + 1;
        n < FIELDS
    };
    // Eight bytes at a time: in `x` a comma is a zero byte; the low seven bits of a byte plus
    // 0x7F carry into its high bit unless they are all zero (never into the next byte), so
    // `m` has exactly the high bit of each comma's byte set.
    let (words, tail) = body.as_chunks::<8>();
    for (k, w) in words.iter().enumerate() {
        let x = u64::from_le_bytes(*w) ^ (u64::from(b',') * ONES);
        let mut m = !(((x & LOW7) + LOW7) | x | LOW7);
        while m != 0 {
            if !cut(8 * k + m.trailing_zeros() as usize / 8) {
                return FIELDS;
            }
            m &= m - 1;
        }
    }
    for (i, &b) in tail.iter().enumerate() {
        if b == b',' && !cut(8 * words.len() + i) {
            return FIELDS;
        }
    }
    out[n] = &body[start..];
    n + 1
}

/// The checksum field's value as `u8::from_str_radix(hh, 16)` reads it: two hex digits, or a
/// `+` and one (the standard parser accepts a sign; kept so as to refuse nothing it took).
fn checksum_field(hh: &[u8]) -> Option<u8> {
    let hex = |d: u8| char::from(d).to_digit(16).map(|v| v as u8);
    match *hh {
        [b'+', d] => hex(d),
        [h, l] => Some(hex(h)? << 4 | hex(l)?),
        _ => None,
    }
}

/// `out.push(s)`, allocating the first slot exactly: a read mostly carries one sentence, and
/// `with_capacity` is a plain allocation where the first `push` takes the growth path.
fn push(out: &mut Vec<Sentence>, s: Sentence) {
    if out.capacity() == 0 {
        *out = Vec::with_capacity(1);
    }
    out.push(s);
}

impl NmeaDecoder {
    /// [`Decoder::feed`] without collecting: `on_sentence` gets each sentence as it
    /// completes.
    pub fn feed_each(&mut self, bytes: &[u8], mut on_sentence: impl FnMut(Sentence)) {
        let mut rest = bytes;
        // Runs between the bytes that change the state (`$`, CR, LF) are handled whole: a
        // run either is skipped (outside a sentence) or extends the line (inside one), and
        // the line overflows at the first byte past MAX_LINE, i.e. when the run would take
        // it past MAX_LINE.
        while !rest.is_empty() {
            // A delimiter first (a read that starts a sentence, the LF after CR) needs no search.
            let end = match rest[0] {
                b'$' | b'\r' | b'\n' => Some(0),
                _ => memchr::memchr3(b'$', b'\r', b'\n', rest),
            };
            let run = &rest[..end.unwrap_or(rest.len())];
            let delim = end.map(|i| rest[i]);
            rest = end.map_or(&[][..], |i| &rest[i + 1..]);
            if !self.in_sentence {
                if !run.is_empty() {
                    self.skip(run.len() as u64);
                }
            } else if self.overflowed {
                // The rest of an overflowed sentence is dropped.
            } else if self.line.is_empty()
                && matches!(delim, Some(b'\r' | b'\n'))
                && run.len() <= MAX_LINE
            {
                // The whole sentence is in `bytes`: parse it where it is, no copy.
                if let Some(s) = parse(run, &mut self.stats) {
                    on_sentence(s);
                }
                self.in_sentence = false;
                continue;
            } else if self.line.len() + run.len() > MAX_LINE {
                self.stats.overflow += 1;
                self.overflowed = true;
                self.line.clear();
            } else {
                self.line.extend_from_slice(run);
            }
            match delim {
                Some(b'$') => {
                    if self.in_sentence && !self.line.is_empty() {
                        // A sentence cut short by the next one.
                        self.stats.bad_length += 1;
                    }
                    self.in_sentence = true;
                    self.overflowed = false;
                    self.skipping = false;
                    self.line.clear();
                }
                Some(_) => {
                    if self.in_sentence && !self.overflowed {
                        if let Some(s) = self.sentence() {
                            on_sentence(s);
                        }
                    }
                    self.in_sentence = false;
                    self.overflowed = false;
                    self.line.clear();
                }
                None => {}
            }
        }
    }
}

impl Decoder for NmeaDecoder {
    type Frame = Sentence;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Sentence> {
        let mut out = Vec::new();
        self.feed_each(bytes, |s| push(&mut out, s));
        out
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `split_fields` is `split` on commas cut at `FIELDS` pieces, for every byte value in
    /// every place of a sentence body (word-at-a-time and tail), and past the cut.
    #[test]
    fn split_fields_is_split() {
        let check = |body: &[u8]| {
            let mut out = [&[][..]; FIELDS];
            let n = split_fields(body, &mut out);
            let want: Vec<&[u8]> = body.split(|&b| b == b',').take(FIELDS).collect();
            assert_eq!(&out[..n], &want[..], "{body:?}");
        };
        let body = *b"GPZDA,195959.00,15,06,2024,00,";
        for place in 0..body.len() {
            for b in 0..=255u8 {
                let mut s = body;
                s[place] = b;
                check(&s);
            }
        }
        for commas in 0..40 {
            check(&b",".repeat(commas));
            check(format!("GPRMC{}", ",1".repeat(commas)).as_bytes());
        }
    }
}
