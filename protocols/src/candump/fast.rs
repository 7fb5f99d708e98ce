//! The fast path for the canonical line, `(1718481599.901000) can0 0CF029E2#A13E7D5BE07C1102`:
//! fixed offsets and table look-ups, no token searches. It accepts only lines it fully checks
//! and gives `None` for everything else (other layouts, FD, remote and error frames, every
//! malformed line), which the general parser in `decode` then reads: the general parser stays
//! the reference, and the fast one is tested equal to it (`decode`'s tests).

use embedded_can::{ExtendedId, Id, StandardId};

use super::frame::{CanFrame, Iface, Payload, Precision, Record, Timestamp};

/// A canonical record at the start of `s` and the index just past its last data digit, or
/// `None`. The caller checks what follows (a line end) — anything else goes to the general
/// parser. Canonical: `(`, 1–13 second digits (≤ [`Timestamp::MAX_SECS`]), `.`, 6 or 9
/// fraction digits, `) `, a 1–15 byte printable interface name, one space, a 3- or 8-digit
/// data-frame identifier in range, `#`, up to 8 hex byte pairs without separators.
#[inline]
pub(super) fn canonical(s: &[u8]) -> Option<(Record, usize)> {
    if *s.first()? != b'(' {
        return None;
    }
    // Seconds: 1–13 digits, read as one or two words (up to 13 cannot overflow a u64; more,
    // with leading zeros, is left to the general parser).
    let a = word(s, 1);
    let ka = leading(digit_lanes(a));
    let (secs, i) = if ka < 8 {
        (decimal(a, ka), 1 + ka)
    } else {
        let b = word(s, 9);
        let kb = leading(digit_lanes(b));
        if kb > 5 {
            return None;
        }
        (decimal(a, 8) * POW10[kb] + decimal(b, kb), 9 + kb)
    };
    if ka == 0 || secs > Timestamp::MAX_SECS || s.get(i) != Some(&b'.') {
        return None;
    }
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
    // One space, the interface name (1–15 printable bytes, in one or two words), one space.
    if s.get(j) != Some(&b' ') {
        return None;
    }
    let x = word(s, j + 1);
    let kx = leading(graphic_lanes(x));
    let (lo, hi, k) = if kx < 8 {
        (low_bytes(x, kx), 0, kx)
    } else {
        let y = word(s, j + 9);
        let ky = leading(graphic_lanes(y));
        if ky == 8 {
            return None;
        }
        (x, low_bytes(y, ky), 8 + ky)
    };
    if k == 0 || s.get(j + 1 + k) != Some(&b' ') {
        return None;
    }
    let mut name = [0u8; Iface::MAX];
    name[..8].copy_from_slice(&lo.to_le_bytes());
    name[8..].copy_from_slice(&hi.to_le_bytes()[..Iface::MAX - 8]);
    let iface = Iface::from_padded(name, k as u8);
    let p = j + 2 + k;
    // The identifier: 3 or 8 hex digits and `#`, read as one word.
    let x = word(s, p);
    let lead = leading(hex_lanes(x));
    let (id, q) = match (lead, s.get(p + lead)) {
        (3, Some(b'#')) => {
            let v = pack(nibbles(x) << 40).swap_bytes();
            (Id::Standard(StandardId::new(v as u16)?), p + 4)
        }
        // Out of range, and error frames (CAN_ERR_FLAG set): the general parser.
        (8, Some(b'#')) => (Id::Extended(ExtendedId::new(pack(nibbles(x)).swap_bytes())?), p + 9),
        _ => return None,
    };
    // The data: the hex digits up to the first other byte, an even number, at most 16 (the
    // caller sees a 17th as the wrong line end).
    let (lo, hi) = (word(s, q), word(s, q + 8));
    let (vlo, vhi) = (hex_lanes(lo), hex_lanes(hi));
    let digits = if vlo == LANES {
        8 + leading(vhi)
    } else {
        leading(vlo)
    };
    let bytes = u64::from(pack(nibbles(lo))) | u64::from(pack(nibbles(hi))) << 32;
    // Only the first `digits / 2` bytes: the rest of the payload stays zero.
    let bytes = bytes & ((1u128 << (4 * digits)) - 1) as u64;
    if digits % 2 != 0 {
        return None;
    }
    let mut data = [0u8; Payload::MAX];
    data[..8].copy_from_slice(&bytes.to_le_bytes());
    let n = digits / 2;
    let q = q + digits;
    let time = Timestamp {
        secs,
        nanos,
        precision,
    };
    let data = Payload::from_array(data, n);
    Some((
        Record {
            time,
            iface,
            frame: CanFrame::Data { id, data },
        },
        q,
    ))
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
    let v = (x & splat(0x0F)).checked_shl(8 * (8 - k) as u32).unwrap_or(0);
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
