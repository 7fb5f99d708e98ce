//! Arbitrary input never panics, and the candump reader is insensitive to chunking.

use embedded_can::{ExtendedId, Id, StandardId};
use proptest::prelude::*;
use protocols::candump::{self, CandumpDecoder};
use protocols::canopen_time::CanopenTimeDecoder;
use protocols::cia410::{Cia410Config, Cia410Decoder};
use protocols::j1939::{SlopeConfig, Ssi2Decoder, SsiDecoder, TimeDateDecoder};
use protocols::{CanDecoder, Decoder};

fn id() -> impl Strategy<Value = Id> {
    prop_oneof![
        (0u16..=0x7FF).prop_map(|v| Id::Standard(StandardId::new(v).unwrap())),
        (0u32..=0x1FFF_FFFF).prop_map(|v| Id::Extended(ExtendedId::new(v).unwrap())),
    ]
}

/// Lines that look like candump lines, with random damage: digits, separators, ids.
fn line() -> impl Strategy<Value = String> {
    prop_oneof![
        "[ -~]{0,80}",
        r"\([0-9]{1,12}\.[0-9]{0,10}\) [a-z0-9]{1,16} [0-9A-Fa-f]{0,9}#{1,2}[0-9A-Fa-fR._]{0,40}",
        r"\([0-9]{10}\.[0-9]{6}\) can0 [0-9A-F]{3,8}#[0-9A-F]{0,20}",
    ]
}

proptest! {
    #[test]
    fn candump_random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..2000)) {
        let mut d = CandumpDecoder::new();
        let _ = d.feed(&bytes);
        let _ = d.finish();
        let _ = candump::parse_line_bytes(&bytes);
    }

    #[test]
    fn candump_random_lines_never_panic_and_chunking_does_not_matter(
        lines in prop::collection::vec(line(), 0..40),
        cuts in prop::collection::vec(any::<prop::sample::Index>(), 0..8),
    ) {
        let text = lines.join("\n");
        for l in &lines {
            let _ = candump::parse_line(l);
        }
        let mut whole = CandumpDecoder::new();
        let mut a = whole.feed(text.as_bytes());
        a.extend(whole.finish());
        let mut at: Vec<usize> = cuts.iter().map(|c| c.index(text.len() + 1)).collect();
        at.sort_unstable();
        let mut parts = CandumpDecoder::new();
        let mut b = Vec::new();
        let mut prev = 0;
        for &c in &at {
            b.extend(parts.feed(&text.as_bytes()[prev..c]));
            prev = c;
        }
        b.extend(parts.feed(&text.as_bytes()[prev..]));
        b.extend(parts.finish());
        prop_assert_eq!(a, b);
        prop_assert_eq!(whole.stats(), parts.stats());
    }

    #[test]
    fn candump_overlong_lines_are_bounded(n in 513usize..5000, chunk in 1usize..700) {
        let mut text = vec![b'('; n];
        text.extend_from_slice(b"\n(1.000000) can0 123#11\n");
        let mut d = CandumpDecoder::new();
        let mut got = Vec::new();
        for c in text.chunks(chunk) {
            got.extend(d.feed(c));
        }
        prop_assert_eq!(got.len(), 1);
        prop_assert_eq!(d.stats().overflow, 1);
    }

    #[test]
    fn can_decoders_never_panic(frames in prop::collection::vec((id(), prop::collection::vec(any::<u8>(), 0..=64)), 0..50),
                                node in 1u8..=127, res in 1e-6f64..10.0) {
        let mut cia = Cia410Decoder::new(Cia410Config::new(node, res).unwrap());
        let mut ssi2 = Ssi2Decoder::new(SlopeConfig::default());
        let mut ssi = SsiDecoder::default();
        let mut td = TimeDateDecoder::default();
        let mut ct = CanopenTimeDecoder::default();
        for (id, data) in &frames {
            let _ = cia.handle(*id, data);
            let _ = ssi2.handle(*id, data);
            let _ = ssi.handle(*id, data);
            let _ = td.handle(*id, data);
            let _ = ct.handle(*id, data);
        }
        // Every frame is accounted for exactly once by each decoder.
        let n = frames.len() as u64;
        for s in [cia.stats(), ssi2.stats(), ssi.stats(), td.stats(), ct.stats()] {
            prop_assert_eq!(s.frames + s.dropped(), n);
        }
    }

    #[test]
    fn matching_ids_with_random_payloads_never_panic(data in prop::collection::vec(any::<u8>(), 0..=64)) {
        let ext = |v| Id::Extended(ExtendedId::new(v).unwrap());
        let mut ssi2 = Ssi2Decoder::default();
        let mut ssi = SsiDecoder::default();
        let mut td = TimeDateDecoder::default();
        let mut ct = CanopenTimeDecoder::default();
        let mut cia = Cia410Decoder::new(Cia410Config::new(0x10, 0.01).unwrap());
        let _ = ssi2.handle(ext(0x0CF0_29E2), &data);
        let _ = ssi.handle(ext(0x0CF0_13FE), &data);
        let _ = td.handle(ext(0x18FE_E600), &data);
        let _ = ct.handle(Id::Standard(StandardId::new(0x100).unwrap()), &data);
        let _ = cia.handle(Id::Standard(StandardId::new(0x190).unwrap()), &data);
        if let Some(f) = td.handle(ext(0x18FE_E600), &data) {
            // A decoded time mark is a real calendar instant.
            let m = f.to_time_mark();
            prop_assert!((1..=12).contains(&m.month) && (1..=31).contains(&m.day));
            prop_assert!(m.second_of_day >= 0.0 && m.second_of_day < 86_401.0);
        }
    }
}
