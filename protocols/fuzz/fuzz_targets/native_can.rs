//! Arbitrary CAN frames into the native CAN decoder: the input is cut into records of
//! `[id selector, length, data…]`; half the selectors land on the decoder's own two ids.
#![no_main]
use embedded_can::{Id, StandardId};
use libfuzzer_sys::fuzz_target;
use protocols::native::{NativeCanConfig, NativeCanDecoder, DEFAULT_BASE_ID};
use protocols::CanDecoder;

fuzz_target!(|data: &[u8]| {
    let Ok(mut dec) = NativeCanDecoder::new(NativeCanConfig::default()) else {
        return;
    };
    let mut rest = data;
    let mut n = 0u64;
    while let [sel, len, tail @ ..] = rest {
        let len = usize::from(*len % 65).min(tail.len());
        let raw = match sel % 4 {
            0 => DEFAULT_BASE_ID,
            1 => DEFAULT_BASE_ID + 1,
            _ => u16::from(*sel) << 3,
        };
        let Some(id) = StandardId::new(raw) else {
            return;
        };
        n += u64::from(dec.handle(Id::Standard(id), &tail[..len]).is_some());
        rest = &tail[len..];
    }
    assert_eq!(n, dec.stats().frames);
});
