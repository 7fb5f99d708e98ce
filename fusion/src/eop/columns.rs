//! The reader of `finals2000A.all`: its text, whole or in chunks, to an [`EopTable`].
//!
//! Columns per the IERS `ReadMe.finals2000A` (polar motion xp, yp in arcsec, UT1−UTC in s,
//! dX, dY in mas). Each value carries an `I` (IERS, observed) or `P` (prediction) flag. The
//! file ends in rows holding only a date: the usable range ends at the last row with polar
//! motion and UT1. (`Leap_Second.dat` is read by [`LeapTable::parse`].)
//!
//! Lines in IERS's own layout are read by a fast path ([`EopParser`]: fields from fixed
//! columns, eight digits at a time); any other line, and every error, by the general reader
//! it is tested against bit for bit (the bundled file, and proptests over mutated lines).

use super::{EopRow, EopTable};
use crate::time::LeapTable;
use crate::Error;

const FILE: &str = "finals2000A.all";

/// `str::trim`'s whitespace, restricted to ASCII (the lines are checked to be ASCII).
fn is_ws(b: u8) -> bool {
    // ' ', and '\t' '\n' VT FF '\r' (0x09..=0x0D): two compares, not six.
    b == b' ' || b.wrapping_sub(0x09) < 5
}

fn trim(mut s: &[u8]) -> &[u8] {
    while let [b, rest @ ..] = s {
        if !is_ws(*b) {
            break;
        }
        s = rest;
    }
    while let [rest @ .., b] = s {
        if !is_ws(*b) {
            break;
        }
        s = rest;
    }
    s
}

/// Bytes `a..=b` (1-based, as the ReadMe numbers them) of `line`, trimmed; `None` when blank
/// or past the end of the line.
fn field(line: &[u8], a: usize, b: usize) -> Option<&[u8]> {
    let end = b.min(line.len());
    if a > end {
        return None;
    }
    let s = trim(line.get(a - 1..end)?);
    (!s.is_empty()).then_some(s)
}

/// Exact powers of ten (every one up to 1e22 is a double).
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// A plain decimal (`-0.766`, `.143000`, `41684.00`) of at most 15 digits, as `str::parse`
/// reads it: the digits and the power of ten are exact doubles, so one correctly rounded
/// division gives the correctly rounded value (Clinger's fast path). `None` for anything
/// else (exponents, more digits), which goes to `str::parse`.
fn decimal(s: &[u8]) -> Option<f64> {
    let (neg, s) = match s {
        [b'-', r @ ..] => (true, r),
        [b'+', r @ ..] => (false, r),
        _ => (false, s),
    };
    let (mut m, mut digits, mut frac, mut point) = (0u64, 0usize, 0usize, false);
    for &c in s {
        let d = c.wrapping_sub(b'0');
        if d < 10 {
            // Wrapping: past 15 digits the value is discarded below, never used.
            m = m.wrapping_mul(10).wrapping_add(u64::from(d));
            digits += 1;
            frac += usize::from(point);
        } else if c == b'.' && !point {
            point = true;
        } else {
            return None;
        }
    }
    if digits == 0 || digits > 15 {
        return None;
    }
    // ≤ 15 digits: m < 10^15 < 2^53, and frac ≤ 15.
    let v = m as f64 / POW10[frac];
    Some(if neg { -v } else { v })
}

fn number(line: &[u8], a: usize, b: usize, no: usize, what: &str) -> Result<Option<f64>, Error> {
    let Some(s) = field(line, a, b) else {
        return Ok(None);
    };
    let v = decimal(s).or_else(|| std::str::from_utf8(s).ok()?.parse::<f64>().ok());
    match v {
        Some(v) if v.is_finite() => Ok(Some(v)),
        _ => Err(Error::Parse {
            file: FILE,
            line: no,
            reason: format!(
                "{what} {:?} (bytes {a}-{b}) is not a number",
                String::from_utf8_lossy(s)
            ),
        }),
    }
}

/// `<[u8]>::is_ascii`, as the OR of 16-byte blocks, which the compiler makes vector ORs,
/// eight to a loop (`is_ascii` is a loop over bytes here: 1.4 instructions a byte, 0.2 so).
fn is_ascii(b: &[u8]) -> bool {
    fn or(acc: &mut [u8; 16], blocks: &[[u8; 16]]) {
        for c in blocks {
            for (o, x) in acc.iter_mut().zip(c) {
                *o |= x;
            }
        }
    }
    let Some(last) = b.last_chunk::<16>() else {
        return b.is_ascii();
    };
    // The last block (overlapping the others) stands for the bytes past the whole blocks.
    let mut acc = *last;
    let (blocks, _) = b.as_chunks::<16>();
    let (eights, rest) = blocks.as_chunks::<8>();
    for e in eights {
        or(&mut acc, e);
    }
    or(&mut acc, rest);
    u128::from_ne_bytes(acc) & 0x8080_8080_8080_8080_8080_8080_8080_8080 == 0
}

/// The six fields [`EopParser::reference_line`] reads (MJD, PM-x, PM-y, UT1-UTC, dX, dY),
/// when each is in IERS's layout ([`fixed`]) and the MJD is not blank.
type Fields = (
    f64,
    Option<f64>,
    Option<f64>,
    Option<f64>,
    Option<f64>,
    Option<f64>,
);

fn fast_fields(line: &[u8]) -> Option<Fields> {
    let l = line.first_chunk::<125>()?;
    Some((
        fast_field::<8, 8, 5, 5>(l)??,
        fast_field::<19, 9, 2, 1>(l)?,
        fast_field::<38, 9, 2, 1>(l)?,
        fast_field::<59, 10, 2, 1>(l)?,
        fast_field::<98, 9, 5, 1>(l)?,
        fast_field::<117, 9, 5, 1>(l)?,
    ))
}

/// The field of bytes `A..A+W` (1-based `A`) of a line, its point at byte `D` of it, as
/// [`fixed`] reads it; first tried as IERS writes it ([`template`], `N` digits before the
/// point).
#[inline(always)]
fn fast_field<const A: usize, const W: usize, const D: usize, const N: usize>(
    l: &[u8; 125],
) -> Option<Option<f64>> {
    if let Some(v) = template::<A, W, D, N>(l) {
        return Some(Some(v));
    }
    fixed::<W, D>(l[A - 1..].first_chunk::<W>()?)
}

/// Eight bytes of `l` from 0-based `i` as a little-endian word: lane `j` is byte `i + j`.
#[inline(always)]
fn word(l: &[u8; 125], i: usize) -> u64 {
    // Invariant: `i + 8 <= 125` at every (constant) call; `unwrap_or` folds away.
    u64::from_le_bytes(*l[i..].first_chunk::<8>().unwrap_or(&[0; 8]))
}

/// Lanes of `w` that are not ASCII digits: nonzero there, zero in the digits' lanes. A digit
/// is `0x3_` before and after adding 6. No carry crosses lanes unless a byte is `0xFA` or
/// more; such a carry turns the next lane's `0x39` into a non-digit and no non-digit into a
/// digit, so it only declines.
#[inline(always)]
fn non_digits(w: u64) -> u64 {
    const HI: u64 = 0xF0F0_F0F0_F0F0_F0F0;
    const THREES: u64 = 0x3030_3030_3030_3030;
    ((w & HI) ^ THREES) | ((w.wrapping_add(0x0606_0606_0606_0606) & HI) ^ THREES)
}

/// The number of eight ASCII digits, lane 0 the most significant (the low nibble of each
/// lane is its digit; lanes of zero are leading zeros): three multiplications pair the
/// digits, then the pairs, then the quadruples (as simdjson's `parse_eight_digits_unrolled`).
#[inline(always)]
fn eight_digits(w: u64) -> u64 {
    let v = ((w & 0x0F0F_0F0F_0F0F_0F0F).wrapping_mul(2561)) >> 8;
    let v = ((v & 0x00FF_00FF_00FF_00FF).wrapping_mul(6_553_601)) >> 16;
    ((v & 0x0000_FFFF_0000_FFFF).wrapping_mul(42_949_672_960_001)) >> 32
}

/// The field of bytes `A..A+W` (1-based `A`) in the one shape IERS writes it: `D - N - 1`
/// blanks, a blank or `-`, `N` digits, the point (byte `D` of the field), then `W - D - 1`
/// digits to its end (or, when `N == D`, just the digits and the point). `None` for any
/// other text, which [`fixed`] then reads.
///
/// The value is `number`'s bit for bit: it trims the blanks and [`decimal`] reads the
/// `N + W - D - 1 <= 8` digits as one integer `m < 10^8 < 2^53` over `10^(W - D - 1)`,
/// negated after a `-`; this takes the same `m` from one word and the same one division.
#[inline(always)]
fn template<const A: usize, const W: usize, const D: usize, const N: usize>(
    l: &[u8; 125],
) -> Option<f64> {
    const { assert!(N >= 1 && N <= D && D + 1 < W && N + W - D - 1 <= 8 && A - 1 + W >= 9) };
    let (i, k) = (A - 1, W - D - 1); // field start (0-based), digits after the point
    if l[i + D] != b'.' {
        return None;
    }
    // The word of the field's last 8 bytes, with the lanes below the point moved up one
    // lane (dropping the point, taking in the byte before the word): the N + k digits in
    // the top lanes, in order.
    let e = i + W;
    let w = word(l, e - 8);
    let point = 7 - k; // the point's lane in `w`
    let low = u64::MAX >> (8 * (7 - point)); // lanes 0..=point
    let w = (((w << 8) | u64::from(l[e - 9])) & low) | (w & !low);
    let digits = u64::MAX << (8 * (8 - N - k)); // the top N + k lanes
    if non_digits(w) & digits != 0 {
        return None;
    }
    let neg = if N < D {
        let sign = l[i + D - N - 1];
        if (sign != b' ' && sign != b'-') || l[i..i + D - N - 1].iter().any(|&c| c != b' ') {
            return None;
        }
        sign == b'-'
    } else {
        false
    };
    let v = eight_digits(w & digits) as f64 / POW10[k];
    Some(if neg { -v } else { v })
}

/// A field as IERS writes it, its `.` at byte `D`: `Some(None)` all blank; `Some(Some(v))`
/// for `[ ]*-?d+.d+` filling it; `None` for anything else. The value is `number`'s bit for
/// bit: `number` trims the blanks and [`decimal`] reads `-?d+.d+` as the integer `m` of its
/// digits (at most 14 as `W < 16`, so `m < 10^15 < 2^53`) over `10^frac` (`frac = W - D - 1`
/// digits after the point), negated after a `-`. This computes the same `m` and `frac` and
/// the same one division. (A byte that is no digit adds at most 255 a place before `bad`
/// rejects it: no overflow.)
#[inline(always)]
fn fixed<const W: usize, const D: usize>(f: &[u8; W]) -> Option<Option<f64>> {
    const { assert!(D >= 1 && D + 1 < W && W < 16) };
    if *f == [b' '; W] {
        return Some(None);
    }
    if f[D] != b'.' {
        return None;
    }
    // Branch-free over the fixed columns (unrolled): `bad` collects every violation.
    // The integer part: blanks, maybe a `-` just before the digits, digits up to the point.
    let (mut m, mut bad, mut neg, mut digit, mut minus) = (0u64, false, false, false, false);
    for &c in &f[..D] {
        let d = c.wrapping_sub(b'0');
        let is_digit = d <= 9;
        bad |= (digit || minus) && !is_digit; // only digits after a digit or the `-`
        bad |= !is_digit && c != b' ' && c != b'-';
        minus = c == b'-';
        neg |= minus;
        digit = is_digit;
        m = m * 10 + if is_digit { u64::from(d) } else { 0 };
    }
    // The last byte before the point: a digit.
    bad |= !digit;
    for &c in &f[D + 1..] {
        let d = c.wrapping_sub(b'0');
        bad |= d > 9;
        m = m * 10 + u64::from(d);
    }
    if bad {
        return None;
    }
    let v = m as f64 / POW10[W - D - 1];
    Some(Some(if neg { -v } else { v }))
}

/// The MJD of a row of `finals2000A.all` (bytes 8–15, a whole day, as [`EopParser`] reads
/// it), or `None`: what a reader that seeks to the row of a day needs of the file's first
/// line.
pub fn row_mjd(line: &[u8]) -> Option<i64> {
    let mjd = number(line, 8, 15, 0, "MJD").ok()??;
    (mjd.fract() == 0.0 && (0.0..1e6).contains(&mjd)).then_some(mjd as i64)
}

/// The incremental reader behind [`EopTable::parse`]: the file in chunks of any size
/// ([`EopParser::push`]), then [`EopParser::finish`]. Lets a caller read the 3.8 MB file
/// through a small buffer instead of holding it.
#[derive(Debug, Clone)]
pub struct EopParser {
    leaps: LeapTable,
    rows: Vec<EopRow>,
    /// An unfinished line carried over from the previous chunk.
    partial: Vec<u8>,
    /// Lines seen so far (for error messages).
    line_no: usize,
    /// A date-only row was seen: the rest of the file is not read.
    ended: bool,
    /// Lines in IERS's own layout take [`EopParser::fast_line`] (off: every line through
    /// [`EopParser::reference_line`], the general reader the fast one is tested against).
    fast: bool,
    /// TAI−UTC for the UTC days `lo..hi` (the last lookup's leap-second interval).
    leap_span: LeapSpan,
}

/// A leap-second interval: TAI−UTC is `dat` on the UTC days `lo..hi`.
#[derive(Debug, Clone, Copy)]
struct LeapSpan {
    lo: i64,
    hi: i64,
    dat: f64,
}

impl EopParser {
    /// A reader using `leaps` for UT1−TAI.
    pub fn new(leaps: LeapTable) -> Self {
        EopParser {
            leaps,
            rows: Vec::new(),
            partial: Vec::new(),
            line_no: 0,
            ended: false,
            fast: true,
            leap_span: LeapSpan {
                lo: 0,
                hi: 0,
                dat: 0.0,
            },
        }
    }

    /// Room for `rows` more rows (the lines a file's size implies): a table grown by doubling
    /// is copied as it grows, into fresh memory (1 700 rows: ~80 page faults).
    pub fn reserve(&mut self, rows: usize) {
        self.rows.reserve(rows);
    }

    /// A reader taking every line through the general [`EopParser::reference_line`]: what
    /// the fast path is tested and benchmarked against.
    #[doc(hidden)]
    pub fn reference(leaps: LeapTable) -> Self {
        EopParser {
            fast: false,
            ..Self::new(leaps)
        }
    }

    /// Reads the complete lines of `bytes` (after what earlier calls left unfinished).
    /// Errors as [`EopTable::parse`]; after an error the reader is not to be used further.
    pub fn push(&mut self, mut bytes: &[u8]) -> Result<(), Error> {
        // Checked once for all its lines (the fast path needs it; the reference checks each).
        let ascii = self.fast && !self.ended && is_ascii(bytes);
        while !self.ended {
            let Some(i) = memchr::memchr(b'\n', bytes) else {
                self.partial.extend_from_slice(bytes);
                return Ok(());
            };
            let (head, tail) = (&bytes[..i], &bytes[i + 1..]);
            bytes = tail;
            if self.partial.is_empty() {
                self.line(head.strip_suffix(b"\r").unwrap_or(head), ascii)?;
            } else {
                let mut l = std::mem::take(&mut self.partial);
                l.extend_from_slice(head);
                self.line(l.strip_suffix(b"\r").unwrap_or(&l), false)?;
                l.clear();
                self.partial = l;
            }
        }
        Ok(())
    }

    /// The table, after a last line without a newline. Errors: fewer than two usable rows.
    pub fn finish(mut self) -> Result<EopTable, Error> {
        if !self.ended && !self.partial.is_empty() {
            // As `str::lines`: a last line without `\n` keeps a trailing `\r`.
            let l = std::mem::take(&mut self.partial);
            self.line(&l, false)?;
        }
        let rows = self.rows;
        if rows.len() < 2 {
            return Err(Error::Parse {
                file: FILE,
                line: 0,
                reason: "fewer than two usable rows".into(),
            });
        }
        let last_observed_mjd = rows.iter().rev().find(|r| !r.predicted).map(|r| r.mjd);
        Ok(EopTable {
            rows,
            leaps: self.leaps,
            last_observed_mjd,
        })
    }

    /// One line, without its line ending; `ascii`: known to be ASCII.
    fn line(&mut self, line: &[u8], ascii: bool) -> Result<(), Error> {
        self.line_no += 1;
        if self.fast && self.fast_line(line, ascii) {
            return Ok(());
        }
        self.reference_line(line)
    }

    /// [`EopParser::line`] for a line as IERS writes it (each used field blank or
    /// `[ ]*-?d+.d+` filling its columns, ASCII, at least 125 bytes, the days consecutive):
    /// reads it and returns `true`, with the row, the flags and the end exactly as
    /// [`EopParser::reference_line`] has them. Any other line, and any line that is an
    /// error, returns `false` having changed nothing: the reference then reads it (and
    /// words its error).
    fn fast_line(&mut self, line: &[u8], ascii: bool) -> bool {
        // The reference checks the whole line, past byte 125 too.
        if line.len() < 125 || !(ascii || is_ascii(line)) {
            return false;
        }
        let Some((mjd, xp, yp, dut, dx, dy)) = fast_fields(line) else {
            return false;
        };
        let (Some(xp), Some(yp), Some(dut)) = (xp, yp, dut) else {
            self.ended = true;
            return true;
        };
        // From here as the reference, but every error left to it. In 0..1e6 (not NaN), a
        // whole number is one `as i64` keeps (`fract() == 0`, without its libm call).
        if !(0.0..1e6).contains(&mjd) || mjd as i64 as f64 != mjd {
            return false;
        }
        let mjd = mjd as i64;
        if self.rows.last().is_some_and(|prev| mjd != prev.mjd + 1) {
            return false;
        }
        // Invariant: 125 bytes or more (checked above).
        let predicted = line[16] != b'I' || line[57] != b'I' || line[95] != b'I' || dx.is_none();
        let Some(dat) = self.tai_minus_utc(mjd) else {
            return false;
        };
        self.rows
            .push(EopRow::of(mjd, [xp, yp], dut, dat, [dx, dy], predicted));
        true
    }

    /// `LeapTable::tai_minus_utc(mjd)` when it is `Ok`, without its search on consecutive
    /// days. The entries strictly increase (`LeapTable` is built only by `builtin` and
    /// `parse`, which rejects dates not increasing), so its answer is the value of the last
    /// entry at or before `mjd`, the same on every day up to the next entry: that interval
    /// is kept. `None` before the first entry, where it is an error.
    fn tai_minus_utc(&mut self, mjd: i64) -> Option<f64> {
        let s = self.leap_span;
        if s.lo <= mjd && mjd < s.hi {
            return Some(s.dat);
        }
        let e = self.leaps.entries();
        let i = e.partition_point(|e| e.mjd <= mjd);
        let at = e.get(i.checked_sub(1)?)?;
        self.leap_span = LeapSpan {
            lo: at.mjd,
            hi: e.get(i).map_or(i64::MAX, |n| n.mjd),
            dat: at.tai_minus_utc,
        };
        Some(at.tai_minus_utc)
    }

    /// One line, read by the general field reader (`number`): the reference for
    /// [`EopParser::fast_line`], and the reader of every line it declines.
    fn reference_line(&mut self, line: &[u8]) -> Result<(), Error> {
        let no = self.line_no;
        if !line.is_ascii() {
            // Blank as `str::trim` sees it (Unicode spaces) is skipped, like any blank line.
            if std::str::from_utf8(line).is_ok_and(|t| t.trim().is_empty()) {
                return Ok(());
            }
            return Err(Error::Parse {
                file: FILE,
                line: no,
                reason: "not ASCII".into(),
            });
        }
        if trim(line).is_empty() {
            return Ok(());
        }
        let mjd = number(line, 8, 15, no, "MJD")?.ok_or_else(|| Error::Parse {
            file: FILE,
            line: no,
            reason: "no MJD in bytes 8-15".into(),
        })?;
        let xp = number(line, 19, 27, no, "PM-x")?;
        let yp = number(line, 38, 46, no, "PM-y")?;
        let dut = number(line, 59, 68, no, "UT1-UTC")?;
        let dx = number(line, 98, 106, no, "dX")?;
        let dy = number(line, 117, 125, no, "dY")?;
        let (Some(xp), Some(yp), Some(dut)) = (xp, yp, dut) else {
            // A date-only row: the usable range has ended (blank trailing rows).
            self.ended = true;
            return Ok(());
        };
        if mjd.fract() != 0.0 || !(0.0..1e6).contains(&mjd) {
            return Err(Error::Parse {
                file: FILE,
                line: no,
                reason: format!("MJD {mjd} is not a whole day"),
            });
        }
        let mjd = mjd as i64;
        if let Some(prev) = self.rows.last() {
            if mjd != prev.mjd + 1 {
                return Err(Error::Parse {
                    file: FILE,
                    line: no,
                    reason: format!("MJD {mjd} does not follow {}", prev.mjd),
                });
            }
        }
        let flag = |col: usize| line.get(col - 1).copied().unwrap_or(b' ');
        let predicted = flag(17) != b'I' || flag(58) != b'I' || flag(96) != b'I' || dx.is_none();
        let dat = self.leaps.tai_minus_utc(mjd).map_err(|e| Error::Parse {
            file: FILE,
            line: no,
            reason: e.to_string(),
        })?;
        self.rows
            .push(EopRow::of(mjd, [xp, yp], dut, dat, [dx, dy], predicted));
        Ok(())
    }
}

impl EopTable {
    /// Parses `finals2000A.all` text. `leaps` gives TAI−UTC for UT1−TAI. Errors: a malformed
    /// number, non-ASCII text, rows that are not consecutive days, or no usable row.
    pub fn parse(finals_text: &str, leaps: LeapTable) -> Result<EopTable, Error> {
        Self::parse_bytes(finals_text.as_bytes(), leaps)
    }

    /// [`EopTable::parse`] of the file's bytes (no UTF-8 check: the lines must be ASCII).
    pub fn parse_bytes(finals: &[u8], leaps: LeapTable) -> Result<EopTable, Error> {
        let mut p = EopParser::new(leaps);
        p.rows.reserve(finals.len() / 180 + 1); // 188-byte rows: one allocation
        p.push(finals)?;
        p.finish()
    }

    /// Builds the table from the text of `finals2000A.all` and, when present, of
    /// `Leap_Second.dat` (which then overrides the built-in leap-second table).
    pub fn from_files(finals_text: &str, leap_text: Option<&str>) -> Result<EopTable, Error> {
        let leaps = match leap_text {
            Some(t) => LeapTable::parse(t)?,
            None => LeapTable::builtin(),
        };
        Self::parse(finals_text, leaps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::{FINALS, LEAP_SECONDS};

    #[test]
    fn reads_rows_by_column() {
        let t = EopTable::from_files(FINALS, None).unwrap();
        // First line of the file:
        // "73 1 2 41684.00 I  0.120733 ... I 0.8084178 ... P -0.766 ... -0.720".
        let r = t.rows()[0];
        assert_eq!(r.mjd, 41684);
        assert_eq!(r.xp_arcsec, 0.120733);
        assert_eq!(r.yp_arcsec, 0.136966);
        assert_eq!(r.ut1_minus_utc_s, 0.8084178);
        assert_eq!(r.dx_mas, Some(-0.766));
        assert_eq!(r.dy_mas, Some(-0.720));
        assert!(r.predicted, "nutation flag is P on the first row");
        // TAI-UTC was 12 s in 1973: UT1-TAI = 0.8084178 - 12.
        assert!((r.ut1_minus_tai_s - (0.8084178 - 12.0)).abs() < 1e-12);
    }

    /// What a reader of the file's tail relies on (`starfix solve`: `pipeline::eop`): the
    /// first line's MJD, and a table of the rows from any line on that gives the whole
    /// table's samples bit for bit from its second day on (the stencil and the weights are
    /// the same rows and differences; the age counts from the same observed row).
    #[test]
    fn a_tail_of_the_file_interpolates_as_the_whole_file() {
        let first_line = FINALS.lines().next().unwrap();
        assert_eq!(row_mjd(first_line.as_bytes()), Some(41684));
        assert_eq!(row_mjd(b"73 1 2 41684.50 I"), None, "not a whole day");
        let whole = EopTable::from_files(FINALS, None).unwrap();
        let line = first_line.len() + 1;
        for skip in [1usize, 16_000, 19_000] {
            let tail =
                EopTable::parse_bytes(&FINALS.as_bytes()[skip * line..], LeapTable::builtin())
                    .unwrap();
            let from = tail.range().0;
            assert_eq!(from, 41684 + skip as i64);
            assert_eq!(tail.range().1, whole.range().1);
            assert_eq!(tail.last_observed_mjd(), whole.last_observed_mjd());
            let last = whole.range().1 as f64;
            let mut x = from as f64 + 1.0;
            while x <= last {
                assert_eq!(tail.at_mjd(x), whole.at_mjd(x), "skip {skip}, MJD {x}");
                x += 0.37;
            }
            assert!(tail.at_mjd(from as f64 - 0.5).is_err());
        }
    }

    #[test]
    fn malformed_text_is_a_parse_error() {
        let l = LeapTable::builtin();
        assert!(matches!(
            EopTable::parse("", l.clone()),
            Err(Error::Parse { .. })
        ));
        let bad = "73 1 2 41684.00 I  0.12x733 0.009786  0.136966 0.015902  I 0.8084178";
        assert!(matches!(
            EopTable::parse(bad, l.clone()),
            Err(Error::Parse { line: 1, .. })
        ));
        // A gap in the days.
        let rows: Vec<&str> = FINALS.lines().take(3).collect();
        let gap = format!("{}\n{}\n", rows[0], rows[2]);
        assert!(matches!(
            EopTable::parse(&gap, l.clone()),
            Err(Error::Parse { line: 2, .. })
        ));
        assert!(EopTable::parse("\u{e9}\u{e9}\u{e9}", l).is_err());
    }

    #[test]
    fn every_row_reads_as_str_parse_reads_it() {
        let t = EopTable::from_files(FINALS, None).unwrap();
        let col = |l: &str, a: usize, b: usize| l[a - 1..b].trim().parse::<f64>().unwrap();
        for (r, l) in t.rows().iter().zip(FINALS.lines()) {
            assert_eq!(r.mjd as f64, col(l, 8, 15));
            assert_eq!(r.xp_arcsec.to_bits(), col(l, 19, 27).to_bits(), "{l}");
            assert_eq!(r.yp_arcsec.to_bits(), col(l, 38, 46).to_bits(), "{l}");
            assert_eq!(r.ut1_minus_utc_s.to_bits(), col(l, 59, 68).to_bits(), "{l}");
            if let Some(dx) = r.dx_mas {
                assert_eq!(dx.to_bits(), col(l, 98, 106).to_bits(), "{l}");
            }
        }
    }

    #[test]
    fn any_chunking_reads_the_same_table() {
        let whole = EopTable::from_files(FINALS, None).unwrap();
        for n in [1, 187, 189, 4096, 65_536] {
            let mut p = EopParser::new(LeapTable::builtin());
            for c in FINALS.as_bytes().chunks(n) {
                p.push(c).unwrap();
            }
            assert_eq!(p.finish().unwrap(), whole, "chunks of {n}");
        }
        // Line endings as `str::lines` reads them: `\r\n`, and a last line without one.
        let rows: Vec<&str> = FINALS.lines().take(3).collect();
        let crlf = format!("{}\r\n{}\r\n{}", rows[0], rows[1], rows[2]);
        let t = EopTable::parse(&crlf, LeapTable::builtin()).unwrap();
        assert_eq!(t.rows(), &whole.rows()[..3]);
    }

    /// A table's every value as bits (`EopRow`'s `==` takes -0.0 for 0.0).
    type Bits = (
        Vec<(i64, [u64; 4], Option<u64>, Option<u64>, bool)>,
        Option<i64>,
    );

    fn bits(t: &EopTable) -> Bits {
        let rows = t.rows().iter().map(|r| {
            let v = [
                r.xp_arcsec,
                r.yp_arcsec,
                r.ut1_minus_utc_s,
                r.ut1_minus_tai_s,
            ];
            let o = |x: Option<f64>| x.map(f64::to_bits);
            (
                r.mjd,
                v.map(f64::to_bits),
                o(r.dx_mas),
                o(r.dy_mas),
                r.predicted,
            )
        });
        (rows.collect(), t.last_observed_mjd())
    }

    /// `text` through the fast reader (in chunks of `chunk` bytes) or the reference.
    fn read(text: &[u8], leaps: &LeapTable, fast: bool, chunk: usize) -> Result<EopTable, Error> {
        let mut p = if fast {
            EopParser::new(leaps.clone())
        } else {
            EopParser::reference(leaps.clone())
        };
        for c in text.chunks(chunk.max(1)) {
            p.push(c)?;
        }
        p.finish()
    }

    /// The same table bit for bit, or the same error.
    fn same(a: &Result<EopTable, Error>, b: &Result<EopTable, Error>) -> Result<(), String> {
        match (a, b) {
            (Ok(a), Ok(b)) if bits(a) == bits(b) && a.leaps() == b.leaps() => Ok(()),
            (Err(a), Err(b)) if a == b => Ok(()),
            (a, b) => Err(format!(
                "fast {:?}\nreference {:?}",
                a.as_ref().map(|t| t.rows().len()),
                b.as_ref().map(|t| t.rows().len())
            )),
        }
    }

    #[test]
    fn the_fast_reader_reads_the_bundled_file_as_the_reference() {
        let l = LeapTable::builtin();
        let fast = read(FINALS.as_bytes(), &l, true, 64 * 1024).unwrap();
        let reference = read(FINALS.as_bytes(), &l, false, usize::MAX).unwrap();
        assert_eq!(bits(&fast), bits(&reference));
        assert_eq!(fast, reference);
        assert_eq!(fast, EopTable::from_files(FINALS, None).unwrap());
        // With Leap_Second.dat's table, and one starting mid-file (an error at its row).
        for l in [LeapTable::parse(LEAP_SECONDS).unwrap(), late_leaps()] {
            let (f, r) = (
                read(FINALS.as_bytes(), &l, true, 4096),
                read(FINALS.as_bytes(), &l, false, 1),
            );
            same(&f, &r).unwrap();
        }
        assert!(read(FINALS.as_bytes(), &late_leaps(), true, 4096).is_err());
    }

    /// Leap seconds from 1980 only: rows before it are errors.
    fn late_leaps() -> LeapTable {
        LeapTable::parse("44239 1 1 1980 19\n57754 1 1 2017 37\n").unwrap()
    }

    mod differential {
        use super::*;
        use proptest::prelude::*;
        use std::sync::OnceLock;

        fn lines() -> &'static [&'static [u8]] {
            static L: OnceLock<Vec<&'static [u8]>> = OnceLock::new();
            L.get_or_init(|| FINALS.as_bytes().split(|&b| b == b'\n').collect())
        }

        /// What a byte of a line may become: digits, signs, blanks, flags, letters, control
        /// characters, non-ASCII (a Unicode space the reference skips on a blank line, an
        /// accent, a byte that is not UTF-8).
        const BYTES: [&[u8]; 24] = [
            b"0",
            b"1",
            b"5",
            b"9",
            b" ",
            b"  ",
            b"-",
            b"+",
            b".",
            b"I",
            b"P",
            b"e",
            b"x",
            b"\t",
            b"\r",
            b"\x0b",
            b"",
            b"00",
            b"-0",
            b".0",
            "\u{a0}".as_bytes(),
            "\u{e9}".as_bytes(),
            b"\xff",
            b"inf",
        ];
        /// Whole lines to insert.
        const LINES: [&[u8]; 6] = [
            b"",
            b"   ",
            b"\t",
            "\u{a0}\u{2003}".as_bytes(),
            b"\xe9",
            b"x",
        ];
        /// The fields' columns (1-based, inclusive) and the flags', where mutations matter most.
        const COLS: [(usize, usize); 9] = [
            (8, 15),
            (19, 27),
            (38, 46),
            (59, 68),
            (98, 106),
            (117, 125),
            (17, 17),
            (58, 58),
            (96, 96),
        ];

        #[derive(Debug, Clone)]
        enum Edit {
            /// Byte `at` of line `line` replaced by `BYTES[with]`.
            Set {
                line: usize,
                at: usize,
                with: usize,
            },
            /// A byte in the field `COLS[field]` replaced.
            SetIn {
                line: usize,
                field: usize,
                off: usize,
                with: usize,
            },
            /// A field blanked.
            Blank {
                line: usize,
                field: usize,
            },
            /// A field's digits (each bit of `mask` one digit) changed by `by`.
            Digits {
                line: usize,
                field: usize,
                mask: u16,
                by: u8,
            },
            /// The line cut to `len` bytes.
            Cut {
                line: usize,
                len: usize,
            },
            /// Lines swapped (days out of order), removed (a gap), doubled, inserted.
            Swap(usize, usize),
            Remove(usize),
            Double(usize),
            Insert {
                line: usize,
                with: usize,
            },
            /// Bytes appended past the used columns.
            Append {
                line: usize,
                with: usize,
            },
        }

        fn edit() -> impl Strategy<Value = Edit> {
            let n = 0..16usize;
            prop_oneof![
                (n.clone(), 0..200usize, 0..BYTES.len()).prop_map(|(line, at, with)| Edit::Set {
                    line,
                    at,
                    with
                }),
                (n.clone(), 0..COLS.len(), 0..10usize, 0..BYTES.len()).prop_map(
                    |(line, field, off, with)| Edit::SetIn {
                        line,
                        field,
                        off,
                        with
                    }
                ),
                (n.clone(), 0..COLS.len()).prop_map(|(line, field)| Edit::Blank { line, field }),
                (n.clone(), 0..6usize, any::<u16>(), 1..10u8).prop_map(
                    |(line, field, mask, by)| Edit::Digits {
                        line,
                        field,
                        mask,
                        by
                    }
                ),
                (n.clone(), 0..200usize).prop_map(|(line, len)| Edit::Cut { line, len }),
                (n.clone(), n.clone()).prop_map(|(a, b)| Edit::Swap(a, b)),
                n.clone().prop_map(Edit::Remove),
                n.clone().prop_map(Edit::Double),
                (n.clone(), 0..LINES.len()).prop_map(|(line, with)| Edit::Insert { line, with }),
                (n, 0..BYTES.len()).prop_map(|(line, with)| Edit::Append { line, with }),
            ]
        }

        fn apply(ls: &mut Vec<Vec<u8>>, e: &Edit) {
            if ls.is_empty() {
                return;
            }
            let k = ls.len();
            let field = |f: usize| COLS[f % COLS.len()];
            let set = |l: &mut Vec<u8>, at: usize, with: &[u8]| {
                if at < l.len() {
                    l.splice(at..at + 1, with.iter().copied());
                }
            };
            match *e {
                Edit::Set { line, at, with } => set(&mut ls[line % k], at, BYTES[with]),
                Edit::SetIn {
                    line,
                    field: f,
                    off,
                    with,
                } => {
                    let (a, b) = field(f);
                    set(&mut ls[line % k], a - 1 + off % (b - a + 1), BYTES[with]);
                }
                Edit::Blank { line, field: f } => {
                    let (a, b) = field(f);
                    let l = &mut ls[line % k];
                    for c in l.iter_mut().take(b).skip(a - 1) {
                        *c = b' ';
                    }
                }
                Edit::Digits {
                    line,
                    field: f,
                    mask,
                    by,
                } => {
                    let (a, b) = field(f);
                    let l = &mut ls[line % k];
                    for (j, c) in l.iter_mut().take(b).skip(a - 1).enumerate() {
                        if c.is_ascii_digit() && mask >> j & 1 == 1 {
                            *c = b'0' + (*c - b'0' + by) % 10;
                        }
                    }
                }
                Edit::Cut { line, len } => ls[line % k].truncate(len),
                Edit::Swap(a, b) => ls.swap(a % k, b % k),
                Edit::Remove(a) => {
                    ls.remove(a % k);
                }
                Edit::Double(a) => ls.insert(a % k, ls[a % k].clone()),
                Edit::Insert { line, with } => ls.insert(line % (k + 1), LINES[with].to_vec()),
                Edit::Append { line, with } => ls[line % k].extend_from_slice(BYTES[with]),
            }
        }

        /// Where the lines come from: the first rows, the 2016 leap second, the last
        /// observed row, the end of the usable rows (then date-only rows), anywhere.
        fn start() -> impl Strategy<Value = usize> {
            let n = lines().len();
            prop_oneof![
                Just(0usize),
                16_060..16_075usize,
                19_670..19_690usize,
                20_045..20_065usize,
                0..n,
            ]
        }

        /// Bytes of arbitrary lines, and of fields (digits often, bytes that carry).
        const ALPHABET: &[u8] = b" 0123456789.-+IPe\t\xe9";
        const FIELD: &[u8] = b"  000123456789.-+\t\xfa\xff";

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(4096))]

            /// Mutated runs of real lines: the fast reader gives the reference's table bit
            /// for bit, or its error (variant, line, message), in any chunking.
            #[test]
            fn mutated_lines_read_as_the_reference(
                start in start(),
                n in 1..12usize,
                edits in prop::collection::vec(edit(), 0..6),
                crlf in any::<bool>(),
                last_newline in any::<bool>(),
                chunk in prop_oneof![Just(usize::MAX), 1..400usize],
                late in any::<bool>(),
            ) {
                let all = lines();
                let mut ls: Vec<Vec<u8>> =
                    all[start.min(all.len() - 1)..].iter().take(n).map(|l| l.to_vec()).collect();
                for e in &edits {
                    apply(&mut ls, e);
                }
                let mut text = ls.join(if crlf { &b"\r\n"[..] } else { &b"\n"[..] });
                if last_newline {
                    text.push(b'\n');
                }
                let leaps = if late { late_leaps() } else { LeapTable::builtin() };
                let f = read(&text, &leaps, true, chunk);
                let r = read(&text, &leaps, false, usize::MAX);
                let text = String::from_utf8_lossy(&text);
                prop_assert!(same(&f, &r).is_ok(), "{:?}\n{:?}\n{}", f.err(), r.err(), text);
            }

            /// Arbitrary short lines of the file's alphabet.
            #[test]
            fn arbitrary_lines_read_as_the_reference(
                ls in prop::collection::vec(
                    prop::collection::vec(prop::sample::select(ALPHABET), 0..140),
                    0..4,
                ),
            ) {
                let text = ls.join(&b'\n');
                let leaps = LeapTable::builtin();
                let f = read(&text, &leaps, true, 7);
                let r = read(&text, &leaps, false, usize::MAX);
                prop_assert!(same(&f, &r).is_ok(), "{:?} {:?}", f.err(), r.err());
            }

            /// `fixed` agrees with `number` on any field of the file's alphabet.
            #[test]
            fn fixed_is_number(f in prop::collection::vec(prop::sample::select(FIELD), 10)) {
                let f: [u8; 10] = f.try_into().unwrap();
                let want = number(&f, 1, 10, 1, "x").ok().map(|v| v.map(f64::to_bits));
                for got in [fixed::<10, 2>(&f), fixed::<10, 5>(&f), fixed::<10, 8>(&f)]
                    .into_iter()
                    .flatten()
                {
                    prop_assert_eq!(Some(got.map(f64::to_bits)), want);
                }
            }

            /// `template` agrees with `number` on every field, or declines: real lines with
            /// bytes replaced.
            #[test]
            fn template_is_number(
                line in 0..20_000usize,
                subs in prop::collection::vec((0..125usize, prop::sample::select(FIELD)), 0..4),
            ) {
                let mut l: [u8; 125] = *lines()[line].first_chunk().unwrap();
                for (at, b) in subs {
                    l[at] = b;
                }
                let want = |a, b| number(&l, a, b, 1, "x").ok().flatten().map(f64::to_bits);
                let got = [
                    (template::<8, 8, 5, 5>(&l), want(8, 15)),
                    (template::<19, 9, 2, 1>(&l), want(19, 27)),
                    (template::<59, 10, 2, 1>(&l), want(59, 68)),
                    (template::<98, 9, 5, 1>(&l), want(98, 106)),
                ];
                for (got, want) in got {
                    if let Some(got) = got {
                        prop_assert_eq!(Some(got.to_bits()), want);
                    }
                }
            }
        }
    }

    mod props {
        use super::super::*;
        use proptest::prelude::*;

        proptest! {
            /// The fast decimal reader agrees with `str::parse` bit for bit, or declines.
            #[test]
            fn decimal_is_str_parse(s in "[+-]?[0-9]{0,17}(\\.[0-9]{0,17})?") {
                let want = s.parse::<f64>().ok();
                match decimal(s.as_bytes()) {
                    Some(v) => prop_assert_eq!(Some(v.to_bits()), want.map(f64::to_bits)),
                    None => {
                        let digits = s.bytes().filter(u8::is_ascii_digit).count();
                        prop_assert!(want.is_none() || digits > 15, "declined {s:?}");
                    }
                }
            }
        }
    }
}
