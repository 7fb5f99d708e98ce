//! What the CAN fuzz targets share: cutting the input into CAN frames and checking a decoder
//! on them.

use embedded_can::{ExtendedId, Id, StandardId};
use protocols::CanDecoder;

/// The id of a record: half the selectors land on `own` (the decoder's id), the rest on other
/// standard and extended ids.
pub fn id_of(own: u32, sel: u8, next: u8) -> Option<Id> {
    match sel % 4 {
        0 | 1 => Some(Id::Extended(
            ExtendedId::new(own).unwrap_or(ExtendedId::ZERO),
        )),
        2 => StandardId::new(u16::from(sel) << 3 | u16::from(next & 7)).map(Id::Standard),
        _ => ExtendedId::new(u32::from(sel) << 21 | u32::from(next) << 8 | 0xE2).map(Id::Extended),
    }
}

/// Feeds `data`, cut into records of `[id selector, length, data…]`, to a fresh `D`: never
/// panics, every frame is counted once, and every decoded frame re-encodes (with `encode`) to
/// one that decodes the same.
pub fn check_can<D, E>(data: &[u8], own: u32, encode: E)
where
    D: CanDecoder + Default,
    D::Frame: PartialEq + std::fmt::Debug,
    E: Fn(&D::Frame) -> (Id, Vec<u8>),
{
    let mut dec = D::default();
    let mut rest = data;
    let mut n = 0u64;
    while let [sel, len_byte, tail @ ..] = rest {
        let len = usize::from(*len_byte % 65).min(tail.len());
        let Some(id) = id_of(own, *sel, *len_byte) else {
            return;
        };
        if let Some(f) = dec.handle(id, &tail[..len]) {
            let (id2, data2) = encode(&f);
            let mut fresh = D::default();
            assert_eq!(fresh.handle(id2, &data2), Some(f));
        }
        n += 1;
        rest = &tail[len..];
    }
    let s = dec.stats();
    assert_eq!(s.frames + s.dropped(), n);
}
