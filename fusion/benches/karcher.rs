//! Karcher mean of a 300-frame window (one minute at 5 Hz) with the paper's tracker noise.

use criterion::{criterion_group, criterion_main, Criterion};
use fusion::karcher::{self, Config};
use fusion::units::ARCSEC;
use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

fn window() -> Vec<UnitQuaternion<f64>> {
    let sigma = Vector3::new(15.0, 15.0, 100.0) * ARCSEC;
    let c = UnitQuaternion::from_scaled_axis(Vector3::new(0.4, -1.1, 2.0));
    let mut rng = StdRng::seed_from_u64(1);
    (0..300)
        .map(|i| {
            let d = Vector3::new(
                rng.sample::<f64, _>(StandardNormal) * sigma.x,
                rng.sample::<f64, _>(StandardNormal) * sigma.y,
                rng.sample::<f64, _>(StandardNormal) * sigma.z,
            );
            let q = c * UnitQuaternion::from_scaled_axis(d);
            // A third of the frames sign-flipped, as trackers do.
            if i % 3 == 0 {
                UnitQuaternion::new_unchecked(-q.into_inner())
            } else {
                q
            }
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let w = window();
    let cfg = Config {
        sigma: Some(Vector3::new(15.0, 15.0, 100.0) * ARCSEC),
        ..Config::default()
    };
    c.bench_function("karcher_300_gated", |b| {
        b.iter(|| karcher::mean(std::hint::black_box(&w), &cfg))
    });
    let ungated = Config { gate: None, ..cfg };
    c.bench_function("karcher_300_ungated", |b| {
        b.iter(|| karcher::mean(std::hint::black_box(&w), &ungated))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
