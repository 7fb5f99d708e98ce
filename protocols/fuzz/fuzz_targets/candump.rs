//! Arbitrary bytes into the candump log reader: never panics; a two-chunk split (at the first
//! byte's value) yields the records of one whole feed; every record read writes back to a
//! line that reads as the same record.
#![no_main]
use libfuzzer_sys::fuzz_target;
use protocols::candump::{parse_line_bytes, write_record, CandumpDecoder};
use protocols::Decoder;

fuzz_target!(|data: &[u8]| {
    let split = data.first().map_or(0, |&b| usize::from(b).min(data.len()));
    let (a, b) = data.split_at(split);
    let mut dec = CandumpDecoder::new();
    let mut recs = dec.feed(a);
    recs.extend(dec.feed(b));
    recs.extend(dec.finish());
    assert_eq!(recs.len() as u64, dec.stats().frames);
    let mut whole = CandumpDecoder::new();
    let mut again = whole.feed(data);
    again.extend(whole.finish());
    assert_eq!(recs, again);
    assert_eq!(dec.stats(), whole.stats());
    for r in &recs {
        let mut line = Vec::new();
        write_record(&mut line, r);
        assert_eq!(parse_line_bytes(&line).as_ref(), Ok(r));
    }
});
