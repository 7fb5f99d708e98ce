//! The fast path for the canonical line, `(1718481599.901000) can0 0CF029E2#A13E7D5BE07C1102`:
//! each field read eight bytes at a time (SWAR lane tests for digits, hex digits and name
//! bytes), no token searches, and the seconds, name and identifier of earlier lines reused
//! (`Memo`). It accepts only lines it fully checks and gives `None` for everything else (other
//! layouts, FD, remote and error frames, every malformed line), which the general parser in
//! `decode` then reads: the general parser stays the reference, and the fast one is tested
//! equal to it (`decode`'s tests). About a quarter of the general parser's instructions per
//! line (callgrind).

use embedded_can::{ExtendedId, Id, StandardId};

use super::frame::{CanFrame, Iface, Payload, Precision, Record, Timestamp};

/// The parts the previous canonical lines had, by the exact bytes they were read from: the
/// seconds (the same for a second's lines), the interface name, the identifier. A part is
/// reused only where the word(s) it was read from, masked to the bytes its reading looked at,
/// are equal, so the result is the one reading them again would give. The byte after each part
/// that the reading checked in the input itself (the `.`, the space) is in the key, and is
/// never the zero [`word`] pads with past the end of the input; the `#` after an identifier
/// is checked each time.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Memo {
    secs: Option<SecsMemo>,
    name: Option<NameMemo>,
    /// A bus carries a few identifiers in turn: the last four, replaced in turn.
    ids: [Option<IdMemo>; 4],
    next_id: usize,
}

/// Ten to thirteen second digits: the first eight (`a`), the rest and the `.` (`b`, masked).
#[derive(Debug, Clone, Copy)]
struct SecsMemo {
    a: u64,
    b: u64,
    mask: u64,
    secs: u64,
    /// Where the `.` is.
    dot: usize,
}

/// A name of up to 7 bytes and the space after it (masked).
#[derive(Debug, Clone, Copy)]
struct NameMemo {
    x: u64,
    mask: u64,
    iface: Iface,
    len: usize,
}

/// The identifier's digits (masked); its `#` is checked each time (past the word for 8).
#[derive(Debug, Clone, Copy)]
struct IdMemo {
    w: u64,
    mask: u64,
    id: Id,
    len: usize,
}

/// A canonical record at the start of `s` and the index just past its last data digit, or
/// `None`. The caller checks what follows (a line end) — anything else goes to the general
/// parser. Canonical: `(`, 1–13 second digits (≤ [`Timestamp::MAX_SECS`]), `.`, 6 or 9
/// fraction digits, `) `, a 1–15 byte printable interface name, one space, a 3- or 8-digit
/// data-frame identifier in range, `#`, up to 8 hex byte pairs without separators.
#[inline]
pub(super) fn canonical(s: &[u8], memo: &mut Memo) -> Option<(Record, usize)> {
    if *s.first()? != b'(' {
        return None;
    }
    let (a, b) = (word(s, 1), word(s, 9));
    let (secs, i) = match memo.secs {
        Some(m) if m.a == a && b & m.mask == m.b => (m.secs, m.dot),
        _ => seconds(s, a, b, &mut memo.secs)?,
    };
    // The fraction: 6 or 9 digits and `)`.
    let f = word(s, i + 1);
    let (nanos, precision, j) = match leading(digit_lanes(f)) {
        6 if s.get(i + 7) == Some(&b')') => (decimal(f, 6) as u32 * 1000, Precision::Micros, i + 8),
        8 => match s.get(i + 9..i + 11) {
            Some(&[d, b')']) if d.is_ascii_digit() => (
                decimal(f, 8) as u32 * 10 + u32::from(d - b'0'),
                Precision::Nanos,
                i + 11,
            ),
            _ => return None,
        },
        _ => return None,
    };
    if s.get(j) != Some(&b' ') {
        return None;
    }
    let x = word(s, j + 1);
    let (iface, k) = match memo.name {
        Some(m) if x & m.mask == m.x => (m.iface, m.len),
        _ => name(s, j + 1, x, &mut memo.name)?,
    };
    let p = j + 2 + k;
    let w = word(s, p);
    let known = memo.ids.iter().flatten().find(|m| w & m.mask == m.w);
    let (id, len) = match known {
        Some(m) => (m.id, m.len),
        None => {
            let slot = memo.next_id % memo.ids.len();
            memo.next_id = slot + 1;
            ident(w, &mut memo.ids[slot])?
        }
    };
    if s.get(p + len) != Some(&b'#') {
        return None;
    }
    let q = p + len + 1;
    // The data: the hex digits up to the first other byte, an even number, at most 16 (the
    // caller sees a 17th as the wrong line end).
    let (lo, hi) = (word(s, q), word(s, q + 8));
    let (vlo, vhi) = (hex_lanes(lo), hex_lanes(hi));
    let digits = if vlo == LANES {
        8 + leading(vhi)
    } else {
        leading(vlo)
    };
    if digits % 2 != 0 {
        return None;
    }
    let bytes = u64::from(pack(nibbles(lo))) | u64::from(pack(nibbles(hi))) << 32;
    // Only the first `digits / 2` bytes: the rest of the payload stays zero.
    let bytes = bytes & u64::MAX.checked_shr(4 * (16 - digits) as u32).unwrap_or(0);
    let time = Timestamp {
        secs,
        nanos,
        precision,
    };
    let data = Payload::from_u64(bytes, digits / 2);
    Some((
        Record {
            time,
            iface,
            frame: CanFrame::Data { id, data },
        },
        q + digits,
    ))
}

/// The seconds after the `(`: 1–13 digits (up to 13 cannot overflow a u64; more, with leading
/// zeros, is left to the general parser) in range, and the index of the `.` after them. `a`,
/// `b`: the words at 1 and 9. Ten or more digits are remembered in `memo`.
#[inline]
fn seconds(s: &[u8], a: u64, b: u64, memo: &mut Option<SecsMemo>) -> Option<(u64, usize)> {
    let ka = leading(digit_lanes(a));
    if ka < 8 {
        let (secs, dot) = (decimal(a, ka), 1 + ka);
        return (ka > 0 && s.get(dot) == Some(&b'.')).then_some((secs, dot));
    }
    let kb = leading(digit_lanes(b));
    let (secs, dot) = (decimal(a, 8) * POW10.get(kb)? + decimal(b, kb), 9 + kb);
    if secs > Timestamp::MAX_SECS || s.get(dot) != Some(&b'.') {
        return None;
    }
    // The digits after the eighth and the `.`.
    let mask = low_bytes(u64::MAX, kb + 1);
    *memo = Some(SecsMemo {
        a,
        b: b & mask,
        mask,
        secs,
        dot,
    });
    Some((secs, dot))
}

/// The interface name at `at` (`x` its first word): 1–15 printable bytes and a space; its
/// length. Names up to 7 bytes are remembered in `memo`.
#[inline]
fn name(s: &[u8], at: usize, x: u64, memo: &mut Option<NameMemo>) -> Option<(Iface, usize)> {
    let kx = leading(graphic_lanes(x));
    let (lo, hi, k) = if kx < 8 {
        (low_bytes(x, kx), 0, kx)
    } else {
        let y = word(s, at + 8);
        let ky = leading(graphic_lanes(y));
        if ky == 8 {
            return None;
        }
        (x, low_bytes(y, ky), 8 + ky)
    };
    if k == 0 || s.get(at + k) != Some(&b' ') {
        return None;
    }
    let mut bytes = [0u8; Iface::MAX];
    bytes[..8].copy_from_slice(&lo.to_le_bytes());
    bytes[8..].copy_from_slice(&hi.to_le_bytes()[..Iface::MAX - 8]);
    let iface = Iface::from_padded(bytes, k as u8);
    if k < 8 {
        let mask = low_bytes(u64::MAX, k + 1);
        *memo = Some(NameMemo {
            x: x & mask,
            mask,
            iface,
            len: k,
        });
    }
    Some((iface, k))
}

/// A data frame's identifier from its word `w`: 3 hex digits (standard, ≤ 0x7FF) or 8
/// (extended, ≤ 0x1FFF_FFFF; error frames, with CAN_ERR_FLAG, go to the general parser), and
/// the digit count; the caller checks the `#` after them. Remembered in `memo`.
#[inline]
fn ident(w: u64, memo: &mut Option<IdMemo>) -> Option<(Id, usize)> {
    let (id, len) = match leading(hex_lanes(w)) {
        3 => {
            let v = pack(nibbles(w) << 40).swap_bytes();
            (Id::Standard(StandardId::new(v as u16)?), 3)
        }
        8 => (
            Id::Extended(ExtendedId::new(pack(nibbles(w)).swap_bytes())?),
            8,
        ),
        _ => return None,
    };
    // The digits and, for 3, the non-digit after them (the `#`, checked by the caller).
    let mask = low_bytes(u64::MAX, (len + 1).min(8));
    *memo = Some(IdMemo {
        w: w & mask,
        mask,
        id,
        len,
    });
    Some((id, len))
}

/// Eight bytes from `at`, the first in the low byte; past the end of `s`, zeros (which no
/// lane test takes for a digit, hex digit or name byte, so a lane count ends there too).
#[inline]
fn word(s: &[u8], at: usize) -> u64 {
    match s.get(at..at + 8) {
        Some(w) => u64::from_le_bytes(w.try_into().unwrap_or_default()),
        None => word_short(s, at),
    }
}

#[cold]
fn word_short(s: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    let tail = s.get(at..).unwrap_or_default();
    let n = tail.len().min(8);
    w[..n].copy_from_slice(&tail[..n]);
    u64::from_le_bytes(w)
}

/// Every byte's top bit.
const LANES: u64 = 0x8080_8080_8080_8080;
/// Each byte of `v`.
const fn splat(v: u8) -> u64 {
    0x0101_0101_0101_0101 * v as u64
}

/// The top bit of each byte of `x` that is in `lo..=hi` (both < 0x80), clear elsewhere.
/// Seven-bit lanes plus constants below 0x80 cannot carry into the next byte.
#[inline]
fn in_range(x: u64, lo: u8, hi: u8) -> u64 {
    let x7 = x & !LANES;
    let ge_lo = x7 + splat(0x80 - lo);
    let gt_hi = x7 + splat(0x7F - hi);
    ge_lo & !gt_hi & !x & LANES
}

/// The top bit of each byte of `x` that is an ASCII digit.
#[inline]
fn digit_lanes(x: u64) -> u64 {
    in_range(x, b'0', b'9')
}

/// The top bit of each byte of `x` that is printable ASCII other than space (an interface
/// name's bytes, [`u8::is_ascii_graphic`]).
#[inline]
fn graphic_lanes(x: u64) -> u64 {
    in_range(x, 0x21, 0x7E)
}

/// The first `k` bytes of `x` (0–8), the rest zero.
#[inline]
fn low_bytes(x: u64, k: usize) -> u64 {
    x & ((1u128 << (8 * k)) - 1) as u64
}

const POW10: [u64; 6] = [1, 10, 100, 1000, 10_000, 100_000];

/// The value of the first `k` (0–8) bytes of `x`, ASCII digits, the first the most significant.
#[inline]
fn decimal(x: u64, k: usize) -> u64 {
    // The digits moved to the top bytes (leading zeros below), then pairs, quads, eights.
    let v = (x & splat(0x0F))
        .checked_shl(8 * (8 - k) as u32)
        .unwrap_or(0);
    let v = (v * 10 + (v >> 8)) & 0x00FF_00FF_00FF_00FF;
    let v = (v * 100 + (v >> 16)) & 0x0000_FFFF_0000_FFFF;
    (v * 10_000 + (v >> 32)) & 0xFFFF_FFFF
}

/// The top bit of each byte of `x` that is a hex digit (`0-9`, `A-F`, `a-f`).
#[inline]
fn hex_lanes(x: u64) -> u64 {
    // `| 0x20` folds `A-F` onto `a-f` and nothing else onto them.
    in_range(x, b'0', b'9') | in_range(x | splat(0x20), b'a', b'f')
}

/// How many leading (low) bytes have their lane bit set in `lanes`: 0–8.
#[inline]
fn leading(lanes: u64) -> usize {
    ((!lanes & LANES).trailing_zeros() / 8) as usize
}

/// Each hex-digit byte of `x` as its value, 0–15 (other bytes give values ≤ 24, ignored).
#[inline]
fn nibbles(x: u64) -> u64 {
    // Letters have bit 6 set and their low nibble is 1–6: value = low nibble + 9.
    (x & splat(0x0F)) + ((x >> 6) & splat(0x01)) * 9
}

/// Eight nibble bytes (first the high nibble) as four bytes, the first in the low byte.
#[inline]
fn pack(n: u64) -> u32 {
    let t = ((n << 4) | (n >> 8)) & 0x00FF_00FF_00FF_00FF;
    let t = (t | (t >> 8)) & 0x0000_FFFF_0000_FFFF;
    (t | (t >> 16)) as u32
}
