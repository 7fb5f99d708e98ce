//! Hex digits of text formats (candump data, stamped reads), by table.

/// What [`VALUE`] holds for a byte that is no hex digit.
pub(crate) const INVALID: u8 = 0xFF;

/// The bits no digit's value sets and [`INVALID`] does: the OR of several lookups shows any
/// miss (`& HIGH != 0`).
pub(crate) const HIGH: u8 = 0xF0;

/// Hex digit values (either case), [`INVALID`] for any other byte: one load per digit, no
/// branches.
pub(crate) const VALUE: [u8; 256] = {
    let mut t = [INVALID; 256];
    let mut i = 0;
    while i < 10 {
        t[b'0' as usize + i] = i as u8;
        i += 1;
    }
    let mut i = 0;
    while i < 6 {
        t[b'a' as usize + i] = 10 + i as u8;
        t[b'A' as usize + i] = 10 + i as u8;
        i += 1;
    }
    t
};

/// The value of hex digit `b`.
pub(crate) fn digit(b: u8) -> Option<u8> {
    let v = VALUE[usize::from(b)];
    (v != INVALID).then_some(v)
}
