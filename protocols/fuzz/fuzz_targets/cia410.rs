//! Arbitrary CAN frames into the CiA 410 decoder: the input is cut into records of
//! `[id selector, length, data…]`; half the selectors land on the decoder's own id. Never
//! panics, every frame is counted once, and every decoded frame re-encodes to one that
//! decodes the same.
#![no_main]
use embedded_can::{ExtendedId, Id, StandardId};
use libfuzzer_sys::fuzz_target;
use protocols::CanDecoder;

fn id_of(sel: u8, next: u8) -> Option<Id> {
    match sel % 4 {
        0 | 1 => Some(Id::Standard(
            StandardId::new(0x190).unwrap_or(StandardId::ZERO),
        )),
        2 => StandardId::new(u16::from(sel) << 3 | u16::from(next & 7)).map(Id::Standard),
        _ => ExtendedId::new(u32::from(sel) << 21 | u32::from(next) << 8 | 0xE2).map(Id::Extended),
    }
}

fuzz_target!(|data: &[u8]| {
    let mut dec = protocols::cia410::Cia410Decoder::new(cfg());
    let mut rest = data;
    let mut n = 0u64;
    while let [sel, len_byte, tail @ ..] = rest {
        let len = usize::from(*len_byte % 65).min(tail.len());
        let Some(id) = id_of(*sel, *len_byte) else {
            return;
        };
        if let Some(f) = dec.handle(id, &tail[..len]) {
            let (id2, data2) = protocols::cia410::encode_slopes(&cfg(), f.width, f.raw)
                .expect("decoded counts encode");
            let mut fresh = protocols::cia410::Cia410Decoder::new(cfg());
            assert_eq!(fresh.handle(id2, &data2), Some(f));
        }
        n += 1;
        rest = &tail[len..];
    }
    let s = dec.stats();
    assert_eq!(s.frames + s.dropped(), n);
});

fn cfg() -> protocols::cia410::Cia410Config {
    // Node 0x10, 0.01°: the worked frame's configuration (valid, so `new` cannot fail).
    protocols::cia410::Cia410Config::new(0x10, 0.01).expect("valid CiA 410 configuration")
}
