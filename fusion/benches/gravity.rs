//! One deflection-of-the-vertical evaluation (`GravityModel::deflection`) at degree 360 (the
//! bundled EGM96) and at degree 2190 (EGM2008's size: a synthetic set, random coefficients of
//! RMS 10⁻⁵/n² — Kaula's rule, EGM96's own decay within a factor of about two — from a fixed
//! 64-bit LCG), a geoid height at degree 360, and parsing the bundled EGM96 (2.1 MB), the cost
//! of loading a model when the pipeline starts.

use criterion::{criterion_group, Criterion};
use fusion::gravity::{to_cof, Coefficients, GravityModel};
use std::hint::black_box;

const EGM: &str = include_str!("../../data/gravity/egm96.egm");
const COF: &[u8] = include_bytes!("../../data/gravity/egm96.egm.cof");

fn synthetic(n: usize) -> Coefficients {
    let mut k = 3u64;
    let mut next = || {
        k = k
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (k >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    };
    let rms = |d: usize| {
        if d < 2 {
            0.0
        } else {
            1e-5 / (d * d) as f64 * 3f64.sqrt()
        }
    };
    let (mut c, mut s) = (Vec::new(), Vec::new());
    for m in 0..=n {
        for d in m..=n {
            c.push(next() * rms(d));
            if m > 0 {
                s.push(next() * rms(d));
            }
        }
    }
    c[2] = -4.841653717e-4;
    Coefficients::new(n, n, c, s).expect("consistent sizes")
}

fn bench(c: &mut Criterion) {
    let egm96 = GravityModel::parse("egm96", EGM, COF).expect("bundled EGM96");
    let text = EGM.replace("EGM96CR6", "SYN02190");
    let big = GravityModel::parse(
        "synth2190",
        &text,
        &to_cof(b"SYN02190", &synthetic(2190), None),
    )
    .expect("synthetic model");
    let mut g = c.benchmark_group("gravity");
    g.bench_function("parse_egm96", |b| {
        b.iter(|| GravityModel::parse("egm96", black_box(EGM), black_box(COF)))
    });
    g.bench_function("deflection_degree_360", |b| {
        b.iter(|| egm96.deflection(black_box(46.55), black_box(7.98), black_box(2000.0)))
    });
    g.bench_function("geoid_height_degree_360", |b| {
        b.iter(|| egm96.geoid_height(black_box(46.55), black_box(7.98)))
    });
    g.sample_size(20);
    g.bench_function("deflection_degree_2190", |b| {
        b.iter(|| big.deflection(black_box(46.55), black_box(7.98), black_box(2000.0)))
    });
    g.finish();
}

criterion_group!(benches, bench);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
}
