//! Reading candump log lines.

use embedded_can::{ExtendedId, Id, StandardId};

use super::fast;
use super::frame::{
    CanFrame, ErrorFrame, Iface, Payload, Precision, Record, Timestamp, CAN_ERR_FLAG, CAN_ERR_MASK,
};
use crate::hex::digit as hex;
use crate::{DecodeStats, Decoder};

/// The longest line accepted, in bytes. The longest real line — 9-decimal time, a 15-byte
/// interface and a 64-byte FD frame with `.` separators — is about 240 bytes.
pub const MAX_LINE: usize = 512;

/// Why a line is not a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum LineError {
    /// The line does not start with `(` (a header, a comment, a blank line): not a record.
    #[error("not a record")]
    NotRecord,
    /// The line is longer than [`MAX_LINE`].
    #[error("line longer than {MAX_LINE} bytes")]
    TooLong,
    /// The `(seconds.fraction)` stamp is malformed (the fraction must have 6 or 9 digits).
    #[error("bad time stamp")]
    BadTimestamp,
    /// The interface name is missing or longer than 15 bytes.
    #[error("bad interface name")]
    BadIface,
    /// The identifier is not 3 or 8 hex digits, or out of range.
    #[error("bad CAN identifier")]
    BadId,
    /// The data is not pairs of hex digits.
    #[error("bad data bytes")]
    BadData,
    /// Too many data bytes (classic > 8, FD > 64) or a remote DLC > 8.
    #[error("bad data length")]
    BadLength,
}

impl LineError {
    /// Counts this error in `stats`: not-a-record lines as `skipped_bytes` (one per line),
    /// over-long ones as `overflow`, too many bytes as `bad_length`, the rest as `invalid`.
    pub fn count(self, stats: &mut DecodeStats) {
        match self {
            LineError::NotRecord => stats.skipped_bytes += 1,
            LineError::TooLong => stats.overflow += 1,
            LineError::BadLength => stats.bad_length += 1,
            LineError::BadTimestamp
            | LineError::BadIface
            | LineError::BadId
            | LineError::BadData => stats.invalid += 1,
        }
    }
}

/// Parses one log line (without or with its line ending).
pub fn parse_line(line: &str) -> Result<Record, LineError> {
    parse_line_bytes(line.as_bytes())
}

fn is_space(b: u8) -> bool {
    b == b' ' || b == b'\t'
}

/// Parses one log line given as bytes (it need not be UTF-8 to be rejected cleanly).
pub fn parse_line_bytes(line: &[u8]) -> Result<Record, LineError> {
    // The general parser's first check (before it trims the line end).
    if line.len() > MAX_LINE {
        return Err(LineError::TooLong);
    }
    if let Some((r, end)) = fast::canonical(line, &mut fast::Memo::default()) {
        // Only what the general parser trims off may follow.
        if line
            .get(end..)
            .is_some_and(|t| t.iter().all(|&b| matches!(b, b'\n' | b'\r' | b' ' | b'\t')))
        {
            return Ok(r);
        }
    }
    parse_line_general(line)
}

/// The general parser: every layout and every error; the reference for [`fast::canonical`].
fn parse_line_general(line: &[u8]) -> Result<Record, LineError> {
    if line.len() > MAX_LINE {
        return Err(LineError::TooLong);
    }
    let mut line = line;
    while let [rest @ .., b'\n' | b'\r' | b' ' | b'\t'] = line {
        line = rest;
    }
    let Some((&b'(', rest)) = line.split_first() else {
        return Err(LineError::NotRecord);
    };
    let (time, rest) = parse_time(rest)?;
    let rest = skip_space(rest);
    let (iface, rest) = token(rest);
    let iface = Iface::from_bytes(iface).ok_or(LineError::BadIface)?;
    let rest = skip_space(rest);
    let (frame, _trailing) = token(rest);
    if frame.is_empty() {
        return Err(LineError::BadId);
    }
    let frame = parse_frame(frame)?;
    Ok(Record { time, iface, frame })
}

fn skip_space(s: &[u8]) -> &[u8] {
    let n = s.iter().position(|&b| !is_space(b)).unwrap_or(s.len());
    &s[n..]
}

fn token(s: &[u8]) -> (&[u8], &[u8]) {
    // `is_space`'s two bytes, found with memchr (the frame token is most of a line).
    let n = memchr::memchr2(b' ', b'\t', s).unwrap_or(s.len());
    s.split_at(n)
}

/// `SECONDS.FRACTION)`, the opening parenthesis already consumed.
fn parse_time(s: &[u8]) -> Result<(Timestamp, &[u8]), LineError> {
    let mut secs: u64 = 0;
    let mut i = 0;
    while let Some(&b) = s.get(i) {
        if !b.is_ascii_digit() {
            break;
        }
        // Saturating: an overflow is > MAX_SECS, the same BadTimestamp below.
        secs = secs.saturating_mul(10).saturating_add(u64::from(b - b'0'));
        i += 1;
    }
    if i == 0 || s.get(i) != Some(&b'.') || secs > Timestamp::MAX_SECS {
        return Err(LineError::BadTimestamp);
    }
    i += 1;
    let start = i;
    let mut frac: u32 = 0;
    while let Some(&b) = s.get(i) {
        if !b.is_ascii_digit() || i - start >= 9 {
            break;
        }
        frac = frac * 10 + u32::from(b - b'0');
        i += 1;
    }
    let (precision, nanos) = match i - start {
        6 => (Precision::Micros, frac * 1000),
        9 => (Precision::Nanos, frac),
        _ => return Err(LineError::BadTimestamp),
    };
    if s.get(i) != Some(&b')') {
        return Err(LineError::BadTimestamp);
    }
    Ok((
        Timestamp {
            secs,
            nanos,
            precision,
        },
        &s[i + 1..],
    ))
}

/// An identifier field: 3 hex digits (standard) or 8 (extended, or an error frame's class).
enum IdField {
    Can(Id),
    Error(u32),
}

fn parse_id(s: &[u8]) -> Result<IdField, LineError> {
    let mut v: u32 = 0;
    for &b in s {
        v = (v << 4) | u32::from(hex(b).ok_or(LineError::BadId)?);
    }
    match s.len() {
        3 => StandardId::new(v as u16)
            .map(|id| IdField::Can(Id::Standard(id)))
            .ok_or(LineError::BadId),
        8 if v & CAN_ERR_FLAG != 0 => {
            if v & !(CAN_ERR_FLAG | CAN_ERR_MASK) != 0 {
                return Err(LineError::BadId);
            }
            Ok(IdField::Error(v & CAN_ERR_MASK))
        }
        8 => ExtendedId::new(v)
            .map(|id| IdField::Can(Id::Extended(id)))
            .ok_or(LineError::BadId),
        _ => Err(LineError::BadId),
    }
}

/// Hex byte pairs, optionally separated by `.`, up to `max` bytes; returns the rest.
fn parse_data(s: &[u8], max: usize) -> Result<(Payload, &[u8]), LineError> {
    // `max` ≤ Payload::MAX, so `n < max` bounds the array too.
    let max = max.min(Payload::MAX);
    let mut bytes = [0u8; Payload::MAX];
    let mut n = 0;
    let mut i = 0;
    while let Some(&c) = s.get(i) {
        if c == b'.' {
            i += 1;
            continue;
        }
        let Some(hi) = hex(c) else {
            break;
        };
        let lo = s
            .get(i + 1)
            .and_then(|&b| hex(b))
            .ok_or(LineError::BadData)?;
        let Some(slot) = bytes.get_mut(n).filter(|_| n < max) else {
            return Err(LineError::BadLength);
        };
        *slot = hi << 4 | lo;
        n += 1;
        i += 2;
    }
    Ok((Payload::from_array(bytes, n), &s[i..]))
}

fn parse_frame(s: &[u8]) -> Result<CanFrame, LineError> {
    let hash = s.iter().position(|&b| b == b'#').ok_or(LineError::BadId)?;
    let id = parse_id(&s[..hash])?;
    let body = &s[hash + 1..];
    match (id, body) {
        (IdField::Can(id), [b'#', flags, rest @ ..]) => {
            let flags = hex(*flags).ok_or(LineError::BadData)?;
            let (data, rest) = parse_data(rest, Payload::MAX)?;
            if !rest.is_empty() {
                return Err(LineError::BadData);
            }
            Ok(CanFrame::Fd { id, flags, data })
        }
        (IdField::Can(_), [b'#']) => Err(LineError::BadData),
        (IdField::Can(id), [b'R' | b'r', rest @ ..]) => {
            let len = match rest {
                [] => 0,
                [d] if d.is_ascii_digit() => d - b'0',
                [d] if hex(*d).is_some() => return Err(LineError::BadLength),
                _ => return Err(LineError::BadData),
            };
            if len > 8 {
                return Err(LineError::BadLength);
            }
            Ok(CanFrame::Remote { id, len })
        }
        (id, body) => {
            let (data, rest) = parse_data(body, 8)?;
            // can-utils' `_X` suffix gives a raw DLC 9–15 for an 8-byte frame: accepted, not kept.
            match rest {
                [] => {}
                [b'_', d] if data.as_slice().len() == 8 && hex(*d).is_some_and(|d| d > 8) => {}
                _ => return Err(LineError::BadData),
            }
            Ok(match id {
                IdField::Can(id) => CanFrame::Data { id, data },
                IdField::Error(class) => CanFrame::Error(ErrorFrame { class, data }),
            })
        }
    }
}

/// The incremental candump log reader: bytes in, [`Record`]s out.
///
/// Lines that are not records (headers, comments, blank lines) are skipped and counted in
/// `skipped_bytes` (one per line); malformed records by [`LineError::count`]. A line longer
/// than [`MAX_LINE`] is dropped whole and counted as `overflow`, so memory stays bounded.
/// The last line of a file need not end in a newline: call [`CandumpDecoder::finish`].
#[derive(Debug, Default)]
pub struct CandumpDecoder {
    partial: Vec<u8>,
    overlong: bool,
    error_frames: u64,
    stats: DecodeStats,
    /// The fast path's parts of the previous lines.
    memo: fast::Memo,
}

impl CandumpDecoder {
    /// A reader with empty counters.
    pub fn new() -> Self {
        Self::default()
    }

    /// Error frames read so far (they are also records, counted in `frames`).
    pub fn error_frames(&self) -> u64 {
        self.error_frames
    }

    /// Reads a last line that had no newline (end of file).
    pub fn finish(&mut self) -> Option<Record> {
        self.finish_with::<true>()
    }

    /// [`CandumpDecoder::finish`]; `FAST` false reads with the general parser only.
    fn finish_with<const FAST: bool>(&mut self) -> Option<Record> {
        let overlong = std::mem::take(&mut self.overlong);
        let line = std::mem::take(&mut self.partial);
        if overlong {
            return None;
        }
        if line.is_empty() {
            return None;
        }
        self.line::<FAST>(&line)
    }

    fn line<const FAST: bool>(&mut self, line: &[u8]) -> Option<Record> {
        let parsed = if FAST {
            parse_line_bytes(line)
        } else {
            parse_line_general(line)
        };
        match parsed {
            Ok(r) => {
                self.stats.frames += 1;
                if matches!(r.frame, CanFrame::Error(_)) {
                    self.error_frames += 1;
                }
                Some(r)
            }
            Err(e) => {
                e.count(&mut self.stats);
                None
            }
        }
    }
}

impl CandumpDecoder {
    /// [`Decoder::feed`] without collecting: `on_record` gets each record as its line
    /// completes (a log of an hour is ~100 000 records of ~130 bytes; no Vec per chunk).
    pub fn feed_each(&mut self, bytes: &[u8], on_record: impl FnMut(Record)) {
        self.feed_with::<true>(bytes, on_record);
    }

    /// [`CandumpDecoder::feed_each`]; `FAST` false reads with the general parser only (the
    /// reference the fast path is tested against).
    fn feed_with<const FAST: bool>(&mut self, bytes: &[u8], mut on_record: impl FnMut(Record)) {
        let mut rest = bytes;
        if self.overlong || !self.partial.is_empty() {
            let Some(nl) = memchr::memchr(b'\n', rest) else {
                if !self.overlong {
                    if self.partial.len() + rest.len() > MAX_LINE {
                        self.partial.clear();
                        self.overlong = true;
                        self.stats.overflow += 1;
                    } else {
                        self.partial.extend_from_slice(rest);
                    }
                }
                return;
            };
            let (head, tail) = rest.split_at(nl);
            rest = &tail[1..];
            if std::mem::take(&mut self.overlong) {
                self.partial.clear();
            } else if self.partial.len() + head.len() > MAX_LINE {
                self.partial.clear();
                self.stats.overflow += 1;
            } else {
                let mut line = std::mem::take(&mut self.partial);
                line.extend_from_slice(head);
                if let Some(r) = self.line::<FAST>(&line) {
                    on_record(r);
                }
                line.clear();
                self.partial = line; // keep the allocation
            }
        }
        loop {
            // A canonical line ending in `\n` or `\r\n` is read in one pass, without the
            // newline search: its bytes hold no `\n`, so the search would end the same line.
            if FAST {
                if let Some((r, end)) = fast::canonical(rest, &mut self.memo) {
                    let next = match rest.get(end) {
                        Some(b'\n') => Some(end + 1),
                        Some(b'\r') if rest.get(end + 1) == Some(&b'\n') => Some(end + 2),
                        _ => None,
                    };
                    if let Some(next) = next {
                        rest = rest.get(next..).unwrap_or_default();
                        self.stats.frames += 1;
                        on_record(r);
                        continue;
                    }
                }
            }
            let Some(nl) = memchr::memchr(b'\n', rest) else {
                break;
            };
            let (line, tail) = rest.split_at(nl);
            rest = &tail[1..];
            // Not canonical (just tried): the general parser, as `parse_line_bytes` would.
            if let Some(r) = self.line::<false>(line) {
                on_record(r);
            }
        }
        if rest.len() > MAX_LINE {
            self.overlong = true;
            self.stats.overflow += 1;
        } else {
            self.partial.extend_from_slice(rest);
        }
    }
}

impl Decoder for CandumpDecoder {
    type Frame = Record;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Record> {
        // About one record per 48 bytes (a short classic line): one allocation per feed.
        let mut out = Vec::with_capacity(bytes.len() / 48 + 1);
        self.feed_each(bytes, |r| out.push(r));
        out
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_odd_digits_and_long_classic() {
        assert_eq!(
            parse_line("(1.000000) can0 123#123"),
            Err(LineError::BadData)
        );
        assert_eq!(
            parse_line("(1.000000) can0 123#112233445566778899"),
            Err(LineError::BadLength)
        );
        assert_eq!(
            parse_line("(1.0000000) can0 123#11"),
            Err(LineError::BadTimestamp)
        );
        assert_eq!(parse_line("(1.000000) can0 1234#11"), Err(LineError::BadId));
        assert_eq!(parse_line("(1.000000) can0 800#11"), Err(LineError::BadId));
        assert_eq!(parse_line("# header"), Err(LineError::NotRecord));
    }
}

/// The fast path ([`fast::canonical`], taken by [`parse_line_bytes`] and
/// [`CandumpDecoder::feed_each`]) against the general parser: the same records, errors and
/// counters for arbitrary and mutated lines, whatever the chunking.
#[cfg(test)]
mod fast_tests {
    use super::*;
    use crate::candump::write_record;
    use proptest::prelude::*;

    /// Everything a feed yields: records, counters, error frames, and the tail kept.
    fn run<const FAST: bool>(text: &[u8], cuts: &[usize]) -> (Vec<Record>, DecodeStats, u64) {
        let mut d = CandumpDecoder::new();
        let mut out = Vec::new();
        let mut prev = 0;
        for &c in cuts.iter().chain([&text.len()]) {
            let c = c.clamp(prev, text.len());
            d.feed_with::<FAST>(&text[prev..c], |r| out.push(r));
            prev = c;
        }
        out.extend(d.finish_with::<FAST>());
        (out, d.stats.clone(), d.error_frames)
    }

    fn check_line(line: &[u8]) -> Result<(), TestCaseError> {
        prop_assert_eq!(parse_line_bytes(line), parse_line_general(line));
        // In a stream: as a whole line, then with more bytes after it (the fast path reads
        // past the line end).
        let mut text = line.to_vec();
        text.extend_from_slice(b"\n(1.000000) can0 123#11\n#");
        prop_assert_eq!(run::<true>(&text, &[]), run::<false>(&text, &[]));
        prop_assert_eq!(run::<true>(line, &[]), run::<false>(line, &[]));
        Ok(())
    }

    /// Bytes that matter to the grammar, and any byte.
    fn byte() -> impl Strategy<Value = u8> {
        prop_oneof![
            prop::sample::select(b"()0123456789.aAfFgGxX#Rr_ \t\r\n\x00\x7F\x80\xFF".to_vec()),
            any::<u8>(),
        ]
    }

    fn digits(n: std::ops::RangeInclusive<usize>) -> impl Strategy<Value = String> {
        prop::collection::vec(prop::sample::select(b"0123456789".to_vec()), n)
            .prop_map(|d| String::from_utf8(d).unwrap())
    }

    fn hex(n: std::ops::RangeInclusive<usize>) -> impl Strategy<Value = String> {
        prop::collection::vec(prop::sample::select(b"0123456789abcdefABCDEF".to_vec()), n)
            .prop_map(|d| String::from_utf8(d).unwrap())
    }

    /// Lines near the canonical one: each part canonical most of the time, else varied.
    fn near_line() -> impl Strategy<Value = Vec<u8>> {
        let secs = prop_oneof![
            8 => digits(10..=10),
            1 => digits(0..=20),
            1 => Just("9223372036853".to_string()),
            1 => Just("9223372036854".to_string()),
            1 => Just("0000000000000001718481599".to_string()),
        ];
        let frac = prop_oneof![4 => digits(6..=6), 2 => digits(9..=9), 1 => digits(0..=11)];
        let space = prop_oneof![8 => Just(" "), 1 => Just(""), 1 => Just("  "), 1 => Just("\t")];
        let iface = prop_oneof![
            8 => Just("can0".to_string()),
            2 => "[!-~]{1,7}",
            2 => "[!-~]{8,17}",
            1 => "[ -~\t]{0,17}",
        ];
        let id = prop_oneof![
            4 => "[0-7][0-9a-fA-F]{2}",
            4 => "[01][0-9a-fA-F]{7}",
            1 => hex(3..=3),
            1 => hex(8..=8),
            1 => "[12][0-9a-fA-F]{7}",
            1 => "[0-9a-fA-F]{0,10}",
            1 => "7[fF][fF]|800|[1][fF]{7}|20000000|[3-9][0-9]{7}",
        ];
        let pairs = (0..=8usize).prop_flat_map(|n| hex(2 * n..=2 * n));
        let body = prop_oneof![
            12 => pairs,
            2 => hex(0..=16),
            1 => hex(17..=20),
            1 => "[0-9a-fA-F.]{0,20}",
            1 => "#[0-9a-fA-F]?[0-9a-fA-F.]{0,20}",
            1 => "[Rr][0-9a-fA-F]?[0-9]?",
            1 => "[0-9a-fA-F]{16}_[0-9a-fA-FgG]",
        ];
        let long = format!(" \r\n\t{}", " ".repeat(MAX_LINE));
        let end = prop::sample::select(vec![
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            String::new(),
            "\r".to_string(),
            " ".to_string(),
            "\t".to_string(),
            " \r".to_string(),
            " x".to_string(),
            "\rx".to_string(),
            // Past MAX_LINE with only what is trimmed: too long, whatever precedes.
            long,
        ]);
        (secs, frac, space.clone(), iface, space, id, body, end).prop_map(
            |(secs, frac, s1, iface, s2, id, body, end)| {
                format!("({secs}.{frac}){s1}{iface}{s2}{id}#{body}{end}").into_bytes()
            },
        )
    }

    /// Lines of a log: the seconds, names and identifiers from small pools (the fast path
    /// remembers them from line to line), or any near-canonical line.
    fn log_line() -> impl Strategy<Value = Vec<u8>> {
        let secs = prop::sample::select(vec![
            "1718481599",
            "1718481600",
            "1718481609",
            "171848159",
            "17184815999",
            "9223372036853",
            "9223372036854",
        ]);
        let frac = prop_oneof![4 => digits(6..=6), 1 => digits(9..=9)];
        let iface = prop::sample::select(vec![
            "can0", "can1", "can00", "vcan0", "c", "abcdefg", "abcdefgh", "x#y",
        ]);
        let id = prop::sample::select(vec![
            "0CF029E2", "0cf029e2", "0CF029E3", "190", "191", "7FF", "800", "1FFFFFFF", "20000000",
            "19", "0190",
        ]);
        let data = (0..=8usize).prop_flat_map(|n| hex(2 * n..=2 * n));
        prop_oneof![
            4 => (secs, frac, iface, id, data).prop_map(|(secs, frac, iface, id, data)| {
                format!("({secs}.{frac}) {iface} {id}#{data}").into_bytes()
            }),
            1 => near_line(),
        ]
    }

    /// One edit of a line: flip a byte, insert one, delete one.
    #[derive(Debug, Clone)]
    enum Edit {
        Set(prop::sample::Index, u8),
        Insert(prop::sample::Index, u8),
        Delete(prop::sample::Index),
    }

    fn edit() -> impl Strategy<Value = Edit> {
        prop_oneof![
            (any::<prop::sample::Index>(), byte()).prop_map(|(i, b)| Edit::Set(i, b)),
            (any::<prop::sample::Index>(), byte()).prop_map(|(i, b)| Edit::Insert(i, b)),
            any::<prop::sample::Index>().prop_map(Edit::Delete),
        ]
    }

    fn apply(line: &mut Vec<u8>, e: &Edit) {
        match e {
            Edit::Set(i, b) if !line.is_empty() => {
                let i = i.index(line.len());
                line[i] = *b;
            }
            Edit::Insert(i, b) => line.insert(i.index(line.len() + 1), *b),
            Edit::Delete(i) if !line.is_empty() => {
                line.remove(i.index(line.len()));
            }
            _ => {}
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(3000))]

        #[test]
        fn arbitrary_bytes(line in prop::collection::vec(byte(), 0..90), paren in any::<bool>()) {
            let mut line = line;
            if paren {
                line.insert(0, b'(');
            }
            check_line(&line)?;
        }

        #[test]
        fn near_canonical_lines(line in near_line()) {
            check_line(&line)?;
        }

        #[test]
        fn mutated_lines(line in near_line(), edits in prop::collection::vec(edit(), 1..4)) {
            let mut line = line;
            for e in &edits {
                apply(&mut line, e);
            }
            check_line(&line)?;
        }

        #[test]
        fn streams_in_chunks(
            lines in prop::collection::vec(
                (log_line(), prop::collection::vec(edit(), 0..2), prop_oneof![4 => Just("\n"), 1 => Just("\r\n")]),
                0..30,
            ),
            cuts in prop::collection::vec(any::<prop::sample::Index>(), 0..6),
        ) {
            let mut text = Vec::new();
            for (line, edits, nl) in &lines {
                let mut line = line.clone();
                for e in edits {
                    apply(&mut line, e);
                }
                text.extend_from_slice(&line);
                text.extend_from_slice(nl.as_bytes());
            }
            let mut cuts: Vec<usize> = cuts.iter().map(|c| c.index(text.len() + 1)).collect();
            cuts.sort_unstable();
            // Chunked fast against whole and chunked general (the general one is itself
            // chunking-independent: tests/can_robust.rs).
            let fast = run::<true>(&text, &cuts);
            prop_assert_eq!(&fast, &run::<false>(&text, &[]));
            prop_assert_eq!(&fast, &run::<false>(&text, &cuts));
        }

        /// The writer's lines (every frame kind, both precisions): the fast path takes every
        /// canonical one, and reads all as the general parser does.
        #[test]
        fn written_lines(
            secs in prop_oneof![1_000_000_000u64..10_000_000_000, 0..=Timestamp::MAX_SECS],
            nanos in 0u32..1_000_000_000,
            ns in any::<bool>(),
            iface in "[!-~]{1,15}",
            id in prop_oneof![0u32..=0x7FF, 0u32..=0x1FFF_FFFF],
            std_id in any::<bool>(),
            data in prop::collection::vec(any::<u8>(), 0..=8),
        ) {
            let id = if std_id && id <= 0x7FF {
                Id::Standard(StandardId::new(id as u16).unwrap())
            } else {
                Id::Extended(ExtendedId::new(id).unwrap())
            };
            let r = Record {
                time: Timestamp {
                    secs,
                    nanos: if ns { nanos } else { nanos / 1000 * 1000 },
                    precision: if ns { Precision::Nanos } else { Precision::Micros },
                },
                iface: Iface::new(&iface).unwrap(),
                frame: CanFrame::Data { id, data: Payload::new(&data).unwrap() },
            };
            let mut line = Vec::new();
            write_record(&mut line, &r);
            // Canonical (up to 13 second digits): read by the fast path itself.
            if line.iter().position(|&b| b == b'.') <= Some(14) {
                let mut padded = line.clone();
                padded.extend_from_slice(&[b'x'; 32]);
                prop_assert_eq!(fast::canonical(&padded, &mut fast::Memo::default()).map(|(r, _)| r), Some(r));
                prop_assert_eq!(fast::canonical(&line, &mut fast::Memo::default()).map(|(r, _)| r), Some(r));
            }
            prop_assert_eq!(parse_line_bytes(&line), Ok(r));
            check_line(&line)?;
        }
    }

    /// The campaign's line shape and the bench's, one by one.
    #[test]
    fn canonical_examples() {
        for l in [
            "(1718481599.901000) can0 0CF029E2#A13E7D5BE07C1102\n",
            "(1718481599.901000) can0 190#01040CFE\n",
            "(1718481599.901000123) vcan15 7FF#\n",
            "(1.901000) c 123#aAbBcCdDeEfF0011\n",
            "(9223372036853.000000) abcdefghijklmno 1FFFFFFF#00\r\n",
        ] {
            let b = l.as_bytes();
            let (r, end) = fast::canonical(b, &mut fast::Memo::default()).expect(l);
            assert_eq!(Ok(r), parse_line_general(b), "{l}");
            assert!(matches!(b[end], b'\n' | b'\r'), "{l}");
        }
    }

    /// A generated log of the rig's frame mix, and the project's own worked lines.
    #[test]
    fn logs() {
        let mut text = Vec::new();
        for i in 0..3000u64 {
            let (id, data): (Id, &[u8]) = match i % 4 {
                0 => (
                    Id::Extended(ExtendedId::new(0x0CF0_29E2).unwrap()),
                    &[0xA1, 0x3E, 0x7D, 0x5B, 0xE0, 0x7C, 0x11, 0x02],
                ),
                1 => (
                    Id::Standard(StandardId::new(0x190).unwrap()),
                    &[(i & 0xFF) as u8, 4, 0x0C, 0xFE],
                ),
                2 => (
                    Id::Standard(StandardId::new(0x100).unwrap()),
                    &[0, 0x2E, 0x93, 2, 0x12, 0x39],
                ),
                _ => (Id::Standard(StandardId::new(0x7FF).unwrap()), &[]),
            };
            let r = Record {
                time: Timestamp::from_micros(1_718_481_599_901_000 + i * 50_000),
                iface: Iface::new("can0").unwrap(),
                frame: CanFrame::Data {
                    id,
                    data: Payload::new(data).unwrap(),
                },
            };
            write_record(&mut text, &r);
        }
        text.extend_from_slice(include_bytes!("testdata/lines.log"));
        for chunk in [7, 64, 1000, 65536] {
            let cuts: Vec<usize> = (chunk..text.len()).step_by(chunk).collect();
            let fast = run::<true>(&text, &cuts);
            assert_eq!(fast, run::<false>(&text, &[]), "chunk {chunk}");
            assert!(fast.0.len() > 3000);
        }
    }
}
