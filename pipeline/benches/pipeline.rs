//! Throughput of the offline solve: a one-hour recording (5 Hz Sagitta tracker, 20 Hz SSI2
//! inclinometer, 1 Hz NMEA time) from bytes to FIX JSON — decoders, time-ordered merge,
//! clock model, windows, reduction, Karcher mean, solve, covariance — as `starfix solve`
//! runs it serially, streamed from the files (in the page cache). The whole process, with
//! the windows solved on a second thread, is `scripts/bench_solve.sh` (docs/performance.md).
//!
//! Measured (2-core VM shared with other builds, release): 273 ms with fusion's 4-s knots,
//! 113 ms with the pipeline's 60-s knots, 42.9 ms after the I/O cuts (lazy k-way merge,
//! leap-table fast path and cached clock epoch, byte-column streamed EOP parse, candump
//! records to a callback) and fusion's (cheaper knots, one Earth rotation per frame).
//! `scripts/numpy_reference.py` (the same reduction from arrays, numpy + pyerfa) takes
//! 2.31 s: 54×. On the quiet machine afterwards, runs taken together: 40–48 ms (best CPU
//! time 40.0 ms; criterion 42–51 ms) against 2.28–3.46 s (best 2.28 s), 57–61×; both sides
//! drift together with the host. Of the 42 ms (perf): the window solves ~16; decoding ~12
//! (`solve/read_recordings`; candump lines ~6); the EOP load 2.9 (`solve/eop_table_load`);
//! the clock model ~3; the merge ~3 (its events are cache-cold by then); the rest of
//! `handle_observation` ~4, mostly `fusion::tilt`'s trigonometry.

use criterion::{criterion_group, criterion_main, Criterion};
use pipeline::config::Config;
use pipeline::recording;
use pipeline::{Pipeline, Settings};
use starfix_testkit::{campaign, scratch};

/// Reads and merges every recording (from the page cache): the number of events.
fn read_all(cfg: &Config) -> usize {
    let leaps = fusion::time::LeapTable::builtin();
    recording::open_sources(cfg, &leaps).expect("open").count()
}

fn solve_all(cfg: &Config) -> usize {
    let reducer = pipeline::eop::reducer_from_config(cfg).expect("reducer");
    let events = recording::open_sources(cfg, reducer.earth().leaps()).expect("open");
    let mut p = Pipeline::new(reducer, Settings::from_config(cfg));
    let mut bytes = 0;
    for e in events {
        let e = e.expect("read");
        p.handle_observation(e.source, e.receive_us, e.obs);
        while let Some(o) = p.poll_output() {
            bytes += o.to_json().len();
        }
    }
    p.finish();
    while let Some(o) = p.poll_output() {
        bytes += o.to_json().len();
    }
    bytes
}

fn bench(c: &mut Criterion) {
    let path = campaign(1, &scratch("bench-hour"));
    let cfg = Config::load(&path).expect("config");
    let mut g = c.benchmark_group("solve");
    g.sample_size(10);
    g.bench_function("one_hour_5hz_tracker_20hz_tilt_1hz_time", |b| {
        b.iter(|| solve_all(&cfg))
    });
    // The fixed cost inside the figure above: reading the EOP table (finals2000A.all).
    g.bench_function("eop_table_load", |b| {
        b.iter(|| pipeline::eop::reducer_from_config(&cfg).expect("reducer"))
    });
    // The stage inside it: reading, decoding and merging the recordings (streamed).
    g.bench_function("read_and_merge", |b| b.iter(|| read_all(&cfg)));
    g.finish();
}

criterion_group! {
    name = benches;
    // No plots: plotters has no font here (criterion's PDF plot panics without one).
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
