//! Sagitta stream decoding throughput (target: ≥ 100 MB/s on one core).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use protocols::sagitta::{encode, SagittaDecoder, Solution};
use protocols::Decoder;
use std::hint::black_box;

/// About 1 MB of solution frames with varied fields (so escapes occur as on a real link),
/// fed in 4 KiB chunks like reads from a serial port.
fn stream() -> Vec<u8> {
    let mut wire = Vec::new();
    let mut i: u32 = 0;
    while wire.len() < 1 << 20 {
        let f = Solution {
            counter: i,
            time_us: 1_700_000_000_000_000 + u64::from(i) * 100_000,
            quaternion: [0.5, -0.5, 0.5, f32::from_bits(0x3F00_00C0 ^ i)],
            stars_matched: (i % 40) as u8,
            stable_count: i.wrapping_mul(0xC0DB),
            ..Solution::default()
        };
        encode(&f, &mut wire);
        i += 1;
    }
    wire
}

fn bench(c: &mut Criterion) {
    let wire = stream();
    let mut g = c.benchmark_group("sagitta");
    g.throughput(Throughput::Bytes(wire.len() as u64));
    g.bench_function("decode_stream_4k_chunks", |b| {
        b.iter(|| {
            let mut dec = SagittaDecoder::new();
            let mut n = 0;
            for chunk in wire.chunks(4096) {
                n += dec.feed(black_box(chunk)).len();
            }
            black_box(n)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
