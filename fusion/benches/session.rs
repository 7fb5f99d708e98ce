//! A station's session re-adjusted after every window, as the service and `starfix solve` do:
//! the cost of one more window at 60 windows in (an hour) and at 720 (twelve hours). Single
//! face, the common case, should cost the same at both (no solve per window already in);
//! two faces re-solve every window per Gauss–Newton step, so grow with the session.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use fusion::session::{Session, Window};
use fusion::solver::{self, Mount};
use fusion::tilt::Tilt;
use fusion::units::ARCSEC;
use nalgebra::{Matrix2, Vector2};

/// A noise-free window of a rig at 48° N 11° E whose tilt reads 30″ too much in roll, at
/// azimuth `az_deg` (the construction of the fusion::session tests).
fn window(az_deg: f64, face: usize) -> Window {
    let mount = Mount::zenith();
    let tilt = Tilt::from_degrees(0.2, -0.1);
    let (lat, lon) = (48f64.to_radians(), 11f64.to_radians());
    let c = solver::forward(lat, lon, &tilt, az_deg.to_radians(), &mount);
    let read = Tilt {
        roll: tilt.roll + 30.0 * ARCSEC,
        pitch: tilt.pitch,
    };
    Window {
        solution: solver::solve(&c, &read, &mount).expect("a window off the poles solves"),
        tilt: read,
        white: Matrix2::identity() * 900.0,
        level: Matrix2::zeros(),
        bias: Matrix2::identity() * 1.2e6,
        face,
    }
}

fn session(n: usize, faces: usize) -> Session {
    let mut s = Session::new(Mount::zenith(), Vector2::zeros());
    for i in 0..n {
        let face = i % faces;
        s.push(window(30.0 + 180.0 * face as f64, face))
            .expect("a regular window enters");
    }
    s
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("session_one_more_window");
    for (faces, sizes) in [(1, [60, 720]), (2, [60, 720])] {
        for n in sizes {
            let base = session(n, faces);
            let next = window(30.0, 0);
            g.bench_with_input(BenchmarkId::new(format!("faces{faces}"), n), &n, |b, _| {
                b.iter_batched(
                    || base.clone(),
                    |mut s| {
                        s.push(next).expect("enters");
                        s.adjust(faces, None).expect("adjusts")
                    },
                    criterion::BatchSize::LargeInput,
                )
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
