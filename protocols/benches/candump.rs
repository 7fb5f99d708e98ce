//! candump log decoding throughput (target: ≥ 2 M lines/s on one core).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use protocols::candump::CanFrame;
use protocols::candump::{write_record, CandumpDecoder, Iface, Payload, Record, Timestamp};
use protocols::j1939::{encode_ssi2, Compensation, FigureOfMerit, Ssi2, Ssi2Decoder};
use protocols::{CanDecoder, Decoder};
use std::hint::black_box;

const LINES: usize = 100_000;

/// A log like a rig's bus: SSI2 (extended id, 8 bytes), CiA 410 (standard id, 4 bytes) and
/// CANopen TIME (6 bytes), at 1 ms steps, written by the crate's own writer (`candump -l` form).
fn log() -> Vec<u8> {
    let iface = Iface::new("can0").expect("valid name");
    let mut out = Vec::new();
    for i in 0..LINES {
        let (id, data) = match i % 3 {
            0 => {
                let f = Ssi2 {
                    pitch_deg: (i % 1000) as f64 * 0.01,
                    roll_deg: -((i % 700) as f64) * 0.01,
                    pitch_compensation: Compensation::On,
                    pitch_merit: FigureOfMerit::Normal,
                    roll_compensation: Compensation::On,
                    roll_merit: FigureOfMerit::Normal,
                    latency_ms: Some(1.0),
                };
                encode_ssi2(&f, 0xE2).expect("in range")
            }
            1 => (
                embedded_can::Id::Standard(embedded_can::StandardId::new(0x190).expect("11-bit")),
                vec![(i & 0xFF) as u8, 0x04, 0x0C, 0xFE],
            ),
            _ => (
                embedded_can::Id::Standard(embedded_can::StandardId::new(0x100).expect("11-bit")),
                vec![0x00, 0x2E, 0x93, 0x02, 0x12, 0x39],
            ),
        };
        let r = Record {
            time: Timestamp::from_micros(1_700_000_000_000_000 + i as u64 * 1000),
            iface,
            frame: CanFrame::Data {
                id,
                data: Payload::new(&data).expect("≤ 8 bytes"),
            },
        };
        write_record(&mut out, &r);
    }
    out
}

fn bench(c: &mut Criterion) {
    let text = log();
    let mut g = c.benchmark_group("candump");
    g.throughput(Throughput::Elements(LINES as u64));
    // Lines only: 64 KiB reads, as `starfix decode` does.
    g.bench_function("lines", |b| {
        b.iter(|| {
            let mut d = CandumpDecoder::new();
            let mut n = 0;
            for chunk in text.chunks(64 * 1024) {
                n += d.feed(black_box(chunk)).len();
            }
            black_box(n)
        })
    });
    // Lines and the SSI2 decoder on every data frame (the replay path).
    g.bench_function("lines+ssi2", |b| {
        b.iter(|| {
            let mut d = CandumpDecoder::new();
            let mut ssi2 = Ssi2Decoder::default();
            let mut n = 0;
            for chunk in text.chunks(64 * 1024) {
                for r in d.feed(black_box(chunk)) {
                    if let Some((id, data)) = r.frame.data() {
                        n += usize::from(ssi2.handle(id, data).is_some());
                    }
                }
            }
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
