//! Loading the bundled `finals2000A.all` (20 109 rows, 3.8 MB) as `starfix solve` does: pushed
//! through a 64 KiB buffer into an `EopParser`; and through the general reader the fast path
//! is tested against (`EopParser::reference`), for comparison.
//!
//! With `EOP_BENCH_ONCE=1` (or `=reference`) the bench binary parses once and exits, for
//! `valgrind --tool=callgrind` (instruction counts; wall time on the shared VM is noise).

use criterion::{criterion_group, Criterion, Throughput};
use fusion::eop::columns::EopParser;
use fusion::eop::EopTable;
use fusion::time::LeapTable;
use std::hint::black_box;

const FINALS: &[u8] = include_bytes!("../../data/eop/finals2000A.all");

/// As `pipeline::eop::load_with` reads the file.
fn load(bytes: &[u8]) -> EopTable {
    load_by(EopParser::new(LeapTable::builtin()), bytes)
}

fn load_by(mut p: EopParser, bytes: &[u8]) -> EopTable {
    for c in bytes.chunks(64 * 1024) {
        p.push(c).expect("bundled EOP file");
    }
    p.finish().expect("bundled EOP file")
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("eop");
    g.throughput(Throughput::Bytes(FINALS.len() as u64));
    g.bench_function("finals2000A_64k_chunks", |b| {
        b.iter(|| load(black_box(FINALS)))
    });
    g.bench_function("finals2000A_64k_chunks_reference", |b| {
        b.iter(|| {
            load_by(
                EopParser::reference(LeapTable::builtin()),
                black_box(FINALS),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    match std::env::var("EOP_BENCH_ONCE").as_deref() {
        Ok("reference") => {
            black_box(load_by(EopParser::reference(LeapTable::builtin()), FINALS));
            return;
        }
        Ok(_) => {
            black_box(load(black_box(FINALS)));
            return;
        }
        Err(_) => {}
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}
