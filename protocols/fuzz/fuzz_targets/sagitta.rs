//! Arbitrary bytes, fed in two chunks split at the first byte's value, into the Sagitta decoder.
#![no_main]
use libfuzzer_sys::fuzz_target;
use protocols::Decoder;

fuzz_target!(|data: &[u8]| {
    let split = data.first().map_or(0, |&b| usize::from(b).min(data.len()));
    let mut dec = protocols::sagitta::SagittaDecoder::new();
    let (a, b) = data.split_at(split);
    let mut frames = dec.feed(a);
    frames.extend(dec.feed(b));
    let mut whole = protocols::sagitta::SagittaDecoder::new();
    assert_eq!(frames.len(), whole.feed(data).len());
});
