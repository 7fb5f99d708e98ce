//! Arbitrary CAN frames into the J1939 SSI2 decoder: the input is cut into records of
//! `[id selector, length, data…]`; half the selectors land on the decoder's own id. Never
//! panics, every frame is counted once, and every decoded frame re-encodes to one that
//! decodes the same (see `check_can`).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    starfix_protocols_fuzz::check_can::<protocols::j1939::Ssi2Decoder, _>(data, 0x0CF0_29E2, |f| {
        protocols::j1939::encode_ssi2(f, 0xE2).expect("a decoded SSI2 frame encodes")
    });
});
