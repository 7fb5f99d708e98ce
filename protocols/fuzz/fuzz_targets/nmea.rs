//! Arbitrary bytes into the nmea decoder: never panics, and a two-chunk split (at the first
//! byte's value) yields exactly the frames of one whole feed.
#![no_main]
use libfuzzer_sys::fuzz_target;
use protocols::Decoder;

fuzz_target!(|data: &[u8]| {
    let split = data.first().map_or(0, |&b| usize::from(b).min(data.len()));
    let (a, b) = data.split_at(split);
    let mut dec = protocols::nmea::NmeaDecoder::new();
    let mut frames = dec.feed(a);
    frames.extend(dec.feed(b));
    assert_eq!(frames.len() as u64, dec.stats().frames);
    let mut whole = protocols::nmea::NmeaDecoder::new();
    assert_eq!(format!("{frames:?}"), format!("{:?}", whole.feed(data)));
});
