//! SLIP framing (RFC 1055) as Sagitta uses it: 0xC0 delimits a frame, 0xDB 0xDC stands for a
//! data 0xC0 and 0xDB 0xDD for a data 0xDB.
//!
//! [`Deframer`] is the byte-level half shared by the SLIP protocols: it unescapes between
//! delimiters into a bounded buffer and hands out each complete candidate frame. What a
//! candidate means (address, checksum) is the protocol decoder's business.

/// SLIP frame delimiter.
pub const END: u8 = 0xC0;
/// SLIP escape byte.
pub const ESC: u8 = 0xDB;
/// After [`ESC`]: a data [`END`].
pub const ESC_END: u8 = 0xDC;
/// After [`ESC`]: a data [`ESC`].
pub const ESC_ESC: u8 = 0xDD;

/// Appends `payload` SLIP-escaped and framed by [`END`] on both sides (the leading END
/// flushes any line noise on the receiver, as RFC 1055 recommends).
pub fn encode(payload: &[u8], out: &mut Vec<u8>) {
    out.reserve(payload.len() + 8);
    out.push(END);
    for &b in payload {
        match b {
            END => out.extend_from_slice(&[ESC, ESC_END]),
            ESC => out.extend_from_slice(&[ESC, ESC_ESC]),
            _ => out.push(b),
        }
    }
    out.push(END);
}

/// From this piece length on, [`Deframer::push`] builds its search for [`END`] and [`ESC`]
/// once instead of per run (a few Sagitta frames: building costs about what three runs save).
#[cfg(target_arch = "x86_64")]
const LARGE_PIECE: usize = 256;

/// What the deframer made of the bytes between two delimiters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Candidate<'a> {
    /// An unescaped frame body (never empty).
    Frame(&'a [u8]),
    /// The body exceeded the buffer bound; its bytes were discarded.
    Overflow,
    /// The body held an escape byte followed by neither 0xDC nor 0xDD.
    BadEscape,
}

/// Incremental SLIP unescaper with a bounded frame buffer.
///
/// Feed bytes one slice at a time with [`Deframer::push`]; the callback sees each candidate
/// as its closing delimiter arrives, so any chunking yields the same candidates.
#[derive(Debug, Clone)]
pub struct Deframer {
    buf: Vec<u8>,
    max: usize,
    escaped: bool,
    overflow: bool,
    bad_escape: bool,
}

impl Deframer {
    /// A deframer that keeps at most `max` unescaped bytes per frame.
    pub fn new(max: usize) -> Self {
        Self {
            buf: Vec::with_capacity(max),
            max,
            escaped: false,
            overflow: false,
            bad_escape: false,
        }
    }

    /// Bytes of the frame in progress (unescaped so far).
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// Consumes `bytes`, calling `on` for every candidate closed by a delimiter. Empty
    /// bodies (back-to-back delimiters) are not reported.
    pub fn push(&mut self, bytes: &[u8], mut on: impl FnMut(Candidate<'_>)) {
        // `memchr2` dispatches and builds its search vectors on every call, a large share of
        // a call on a frame-sized run: for a large piece, build them once.
        #[cfg(target_arch = "x86_64")]
        if bytes.len() >= LARGE_PIECE {
            if let Some(two) = memchr::arch::x86_64::avx2::memchr::Two::new(END, ESC) {
                return self.push_with(bytes, |h| two.find(h), &mut on);
            }
        }
        self.push_with(bytes, |h| memchr::memchr2(END, ESC, h), &mut on);
    }

    /// [`Deframer::push`], with `special` finding the first [`END`] or [`ESC`] in a slice.
    fn push_with(
        &mut self,
        bytes: &[u8],
        special: impl Fn(&[u8]) -> Option<usize>,
        on: &mut impl FnMut(Candidate<'_>),
    ) {
        let mut rest = bytes;
        loop {
            if !self.is_idle() {
                rest = self.resume(rest, &special, on);
            }
            // Between frames. A delimiter here closes an empty body, which reports nothing
            // and leaves the state as it is: skip it.
            while let Some((&END, tail)) = rest.split_first() {
                rest = tail;
            }
            if rest.is_empty() {
                return;
            }
            match special(rest) {
                Some(run) if rest[run] == END => {
                    // The whole body lies in `bytes` with no escape: hand it out in place
                    // instead of copying it (the outcome of `extend` then `close`).
                    let body = &rest[..run];
                    rest = &rest[run + 1..];
                    if body.len() > self.max {
                        on(Candidate::Overflow);
                    } else {
                        on(Candidate::Frame(body));
                    }
                }
                Some(run) => {
                    self.extend(&rest[..run]);
                    self.escaped = true;
                    rest = &rest[run + 1..];
                }
                None => {
                    self.extend(rest);
                    return;
                }
            }
        }
    }

    /// Continues the frame in progress byte-wise (escapes) and run-wise (plain bytes) until
    /// its delimiter closes it or `bytes` runs out; returns what follows.
    fn resume<'b>(
        &mut self,
        bytes: &'b [u8],
        special: &impl Fn(&[u8]) -> Option<usize>,
        on: &mut impl FnMut(Candidate<'_>),
    ) -> &'b [u8] {
        let mut rest = bytes;
        while let Some((&b, tail)) = rest.split_first() {
            if b == END {
                self.close(on);
                return tail;
            }
            if self.escaped {
                rest = tail;
                self.escaped = false;
                match b {
                    ESC_END => self.extend(&[END]),
                    ESC_ESC => self.extend(&[ESC]),
                    _ => {
                        self.bad_escape = true;
                        self.extend(&[b]);
                    }
                }
            } else if b == ESC {
                rest = tail;
                self.escaped = true;
            } else {
                let run = special(rest).unwrap_or(rest.len());
                self.extend(&rest[..run]);
                rest = &rest[run..];
            }
        }
        rest
    }

    /// Between frames: nothing buffered and no flag set (overflow clears the buffer, hence
    /// its own test).
    fn is_idle(&self) -> bool {
        self.buf.is_empty() && !self.overflow && !self.bad_escape && !self.escaped
    }

    fn extend(&mut self, bytes: &[u8]) {
        if self.overflow {
            return;
        }
        if self.buf.len() + bytes.len() > self.max {
            self.overflow = true;
            self.buf.clear();
        } else {
            self.buf.extend_from_slice(bytes);
        }
    }

    fn close(&mut self, on: &mut impl FnMut(Candidate<'_>)) {
        // An escape right before END is itself a bad escape.
        let bad = self.bad_escape || self.escaped;
        if self.overflow {
            on(Candidate::Overflow);
        } else if bad {
            on(Candidate::BadEscape);
        } else if !self.buf.is_empty() {
            on(Candidate::Frame(&self.buf));
        }
        self.buf.clear();
        self.escaped = false;
        self.overflow = false;
        self.bad_escape = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames(input: &[u8]) -> Vec<Result<Vec<u8>, &'static str>> {
        frames_in(input, input.len().max(1))
    }

    /// As [`frames`], fed `piece` bytes at a time.
    fn frames_in(input: &[u8], piece: usize) -> Vec<Result<Vec<u8>, &'static str>> {
        let mut d = Deframer::new(16);
        let mut out = Vec::new();
        for p in input.chunks(piece) {
            d.push(p, |c| {
                out.push(match c {
                    Candidate::Frame(f) => Ok(f.to_vec()),
                    Candidate::Overflow => Err("overflow"),
                    Candidate::BadEscape => Err("escape"),
                })
            });
        }
        out
    }

    #[test]
    fn rfc1055_escapes() {
        // RFC 1055: END in data is sent as ESC ESC_END, ESC as ESC ESC_ESC.
        let mut enc = Vec::new();
        encode(&[1, 0xC0, 2, 0xDB, 3], &mut enc);
        assert_eq!(enc, [0xC0, 1, 0xDB, 0xDC, 2, 0xDB, 0xDD, 3, 0xC0]);
        assert_eq!(frames(&enc), vec![Ok(vec![1, 0xC0, 2, 0xDB, 3])]);
    }

    #[test]
    fn bad_escape_and_overflow_are_reported_then_recovered() {
        let mut input = vec![0xC0, 1, 0xDB, 0x00, 2, 0xC0];
        input.extend_from_slice(&[7; 17]);
        input.extend_from_slice(&[0xC0, 9, 0xC0]);
        assert_eq!(
            frames(&input),
            vec![Err("escape"), Err("overflow"), Ok(vec![9])]
        );
    }

    #[test]
    fn the_bound_holds_whether_a_body_is_handed_out_in_place_or_buffered() {
        // `frames` keeps 16 unescaped bytes: 16 is a frame, 17 an overflow, an escape
        // counting as the one byte it stands for. Whole, plain bodies go out in place; a
        // byte at a time, or with an escape, they are buffered.
        let mut input = vec![END];
        input.extend_from_slice(&[5; 16]);
        input.push(END);
        input.extend_from_slice(&[6; 17]);
        input.push(END);
        encode(&[[7; 15].as_slice(), &[END]].concat(), &mut input);
        encode(&[[8; 16].as_slice(), &[ESC]].concat(), &mut input);
        let want = vec![
            Ok(vec![5; 16]),
            Err("overflow"),
            Ok([[7; 15].as_slice(), &[END]].concat()),
            Err("overflow"),
        ];
        assert_eq!(frames(&input), want);
        assert_eq!(frames_in(&input, 1), want);
    }
}
