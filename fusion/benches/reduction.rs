//! Per-frame reduction: a reported tracker attitude → corrected `C_s^e` (EOP interpolation,
//! the cached CIO chain, interpolated aberration/refraction knots). Frames at 5 Hz, as a
//! tracker sends them, so knots (every 4 s) and the X, Y, s grid are reused as in service.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use fusion::correct::Reducer;
use fusion::sky::{Refraction, Site};
use fusion::Utc;
use nalgebra::{Rotation3, Vector3};
use std::hint::black_box;

fn setup() -> (Reducer, Site, Rotation3<f64>, Utc) {
    let red = starfix_testkit::reducer(Refraction::Bennett {
        pressure_kpa: 101.0,
        temperature_c: 10.0,
    });
    let site = Site {
        lat_rad: 35f64.to_radians(),
        lon_rad: 50f64.to_radians(),
        height_m: 1200.0,
    };
    // A tracker 30° off the zenith, fixed to the Earth.
    let up = Vector3::new(
        site.lat_rad.cos() * site.lon_rad.cos(),
        site.lat_rad.cos() * site.lon_rad.sin(),
        site.lat_rad.sin(),
    );
    let c_s_e = Rotation3::from_axis_angle(&Vector3::x_axis(), 30f64.to_radians())
        * Rotation3::rotation_between(&Vector3::z(), &up).expect("not antiparallel");
    let t0 = Utc::from_calendar(2024, 6, 15, 43_200.0).expect("valid date");
    (red, site, c_s_e, t0)
}

fn bench(c: &mut Criterion) {
    let (red, site, c_s_e, t0) = setup();
    // A minute of reported frames at 5 Hz (what the tracker would report, uncorrected).
    let frames: Vec<(Utc, Rotation3<f64>)> = (0..300)
        .map(|k| {
            let t = Utc {
                mjd: t0.mjd,
                sod: t0.sod + 0.2 * k as f64,
            };
            (t, red.earth().c_e_i(t).expect("inside EOP") * c_s_e)
        })
        .collect();
    let mut g = c.benchmark_group("reduction");
    g.throughput(Throughput::Elements(frames.len() as u64));
    for (name, site) in [("annual_only", None), ("with_site", Some(&site))] {
        // Warm the caches (X, Y, s grid for the day, knots of the minute).
        for (t, r) in &frames {
            red.reduce(*t, r, site).expect("reduces");
        }
        let before = red.knots_computed();
        for (t, r) in &frames {
            red.reduce(*t, r, site).expect("reduces");
        }
        eprintln!(
            "{name}: knots recomputed in a warm pass: {}",
            red.knots_computed() - before
        );
        g.bench_function(name, |b| {
            b.iter(|| {
                for (t, r) in &frames {
                    black_box(
                        red.reduce(black_box(*t), black_box(r), site)
                            .expect("reduces"),
                    );
                }
            })
        });
    }
    g.bench_function("c_e_i", |b| {
        b.iter(|| {
            for (t, _) in &frames {
                black_box(red.earth().c_e_i(black_box(*t)).expect("inside EOP"));
            }
        })
    });
    g.bench_function("eop_at", |b| {
        b.iter(|| {
            for (t, _) in &frames {
                black_box(red.earth().eop().at(black_box(*t)).expect("inside EOP"));
            }
        })
    });
    g.bench_function("xys_cached", |b| {
        let leaps = red.earth().leaps();
        let tts: Vec<_> = frames
            .iter()
            .map(|(t, _)| leaps.tt(*t).expect("valid"))
            .collect();
        b.iter(|| {
            for tt in &tts {
                black_box(red.earth().xys(black_box(*tt)).expect("valid"));
            }
        })
    });
    g.finish();
    // One knot from scratch (a star-field fit with all effects), for the record.
    let mut g = c.benchmark_group("knot");
    g.sample_size(20);
    g.bench_function("reduce_direct_with_site", |b| {
        b.iter(|| {
            red.reduce_direct(frames[0].0, &frames[0].1, Some(&site))
                .expect("reduces")
        })
    });
    g.finish();
}

/// CPU time of this thread, ns (Linux `/proc/thread-self/schedstat`, first field): the
/// machine may be shared, and wall-clock figures then overstate the cost.
fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Frames per second of CPU time for a warm reducer over 2000 passes of the minute.
fn cpu_rate(_c: &mut Criterion) {
    let (red, site, c_s_e, t0) = setup();
    let frames: Vec<(Utc, Rotation3<f64>)> = (0..300)
        .map(|k| {
            let t = Utc {
                mjd: t0.mjd,
                sod: t0.sod + 0.2 * k as f64,
            };
            (t, red.earth().c_e_i(t).expect("inside EOP") * c_s_e)
        })
        .collect();
    if let Some(c0) = cpu_ns() {
        let passes = 2000;
        for _ in 0..passes {
            for (t, _) in &frames {
                black_box(red.earth().c_e_i(black_box(*t)).expect("inside EOP"));
            }
        }
        if let Some(c1) = cpu_ns() {
            let ns = (c1 - c0) as f64 / (passes * frames.len()) as f64;
            println!("reduction/c_e_i (CPU time): {ns:.0} ns/frame");
        }
    }
    for (name, site) in [("annual_only", None), ("with_site", Some(&site))] {
        for (t, r) in &frames {
            red.reduce(*t, r, site).expect("reduces");
        }
        // A bench times itself; the crate's no-clock rule (fusion/clippy.toml) is for fusion.
        #[allow(clippy::disallowed_methods)]
        let (Some(c0), w0) = (cpu_ns(), std::time::Instant::now()) else {
            return;
        };
        let passes = 2000;
        for _ in 0..passes {
            for (t, r) in &frames {
                black_box(
                    red.reduce(black_box(*t), black_box(r), site)
                        .expect("reduces"),
                );
            }
        }
        let n = (passes * frames.len()) as f64;
        if let Some(c1) = cpu_ns() {
            let cpu = (c1 - c0) as f64 * 1e-9;
            let wall = w0.elapsed().as_secs_f64();
            println!(
                "reduction/{name} (CPU time): {:.3} M frames/s, {:.0} ns/frame (wall clock {:.3} M frames/s)",
                n / cpu / 1e6,
                cpu / n * 1e9,
                n / wall / 1e6
            );
        }
    }
}

criterion_group!(benches, bench, cpu_rate);
criterion_main!(benches);
