//! A stamped NMEA recording decoded as the replay pipeline does: 64 KiB reads into the
//! stamped decoder, each recorded read into the NMEA decoder.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use protocols::nmea::{self, NmeaDecoder, SentenceKind, TimeSentence};
use protocols::stamped::{self, StampedDecoder};
use protocols::{Decoder, TimeMark};
use std::hint::black_box;

/// An hour of a GNSS receiver's 1 Hz ZDA, one read per sentence.
const LINES: usize = 3600;

/// The recording, written by the crate's own encoders (as a recorder would).
fn recording() -> Vec<u8> {
    let mut out = format!("{} protocol=nmea device=/dev/ttyS1\n", stamped::HEADER).into_bytes();
    let mut line = Vec::new();
    for i in 0..LINES {
        let s = TimeSentence {
            kind: SentenceKind::Zda,
            talker: *b"GP",
            mark: TimeMark {
                year: 2024,
                month: 6,
                day: 15,
                second_of_day: 72_000.0 + i as f64,
                valid: true,
            },
            local_offset_min: Some(0),
        };
        line.clear();
        nmea::encode(&s, 2, &mut line).expect("in range");
        let time_us = 1_718_481_600_050_000 + i as i64 * 1_000_000;
        stamped::encode(time_us, &line, &mut out).expect("after 1970");
    }
    out
}

fn bench(c: &mut Criterion) {
    let text = recording();
    let mut g = c.benchmark_group("nmea");
    g.throughput(Throughput::Elements(LINES as u64));
    g.bench_function("stamped", |b| {
        b.iter(|| {
            let mut d = StampedDecoder::new();
            let mut n = 0;
            for chunk in text.chunks(64 * 1024) {
                // Into black_box whole: unread chunks could otherwise be optimised away.
                n += black_box(d.feed(black_box(chunk))).len();
            }
            black_box(d.stats());
            black_box(n)
        })
    });
    g.bench_function("stamped+nmea", |b| {
        b.iter(|| {
            let mut d = StampedDecoder::new();
            let mut nm = NmeaDecoder::new();
            let mut n = 0;
            for chunk in text.chunks(64 * 1024) {
                for c in d.feed(black_box(chunk)) {
                    n += black_box(nm.feed(&c.bytes)).len();
                }
            }
            black_box(nm.stats());
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
