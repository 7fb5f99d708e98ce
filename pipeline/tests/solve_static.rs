//! A static rig's recordings (Sagitta raw serial, J1939 SSI2 candump, NMEA stamped), noise
//! free, solve to the simulated position: ≤ 0.05″ with the tracker at the zenith, ≤ 0.3″
//! 30° off the zenith (required). Faults in the tracker stream leave the fix unchanged and
//! the misidentified star fields are reported as rejected.

use fusion::sky::Refraction;
use fusion::units::ARCSEC;
use starfix_testkit::{
    errors_arcsec, fixes, record, reducer, scratch, solve, write, Faults, Recordings, Rig,
};

const BENNETT: Refraction = Refraction::Bennett {
    pressure_kpa: 101.0,
    temperature_c: 10.0,
};

fn run(name: &str, rig: &Rig) -> Vec<serde_json::Value> {
    let red = reducer(BENNETT);
    let rec = record(rig, &red);
    let dir = scratch(name);
    let cfg = write(&dir, rig, &rec, "[window]\nframes = 300\n");
    solve(&cfg)
}

#[test]
fn zenith_noise_free_within_0_05_arcsec() {
    let rig = Rig::zenith();
    let out = run("zenith", &rig);
    let f = fixes(&out);
    assert_eq!(f.len(), 1, "{out:#?}");
    let e = errors_arcsec(f[0], &rig);
    for (v, what) in e.iter().zip(["north", "east", "azimuth"]) {
        assert!(v.abs() <= 0.05, "{what} error {v}\" in {:#}", f[0]);
    }
    assert_eq!(f[0]["frames"], 300);
    assert_eq!(f[0]["rejected"], 0);
    // Frames span 59.8 s; tilt is matched over that span widened by half a frame interval
    // (0.1 s) at each end: 60.0 s of SSI2 samples every 50 ms, 1200 ± 1 by phase.
    let samples = f[0]["samples"].as_u64().expect("samples");
    assert!((1199..=1201).contains(&samples), "{samples}");
    // The FIX time is mid-window: frames at 20:00:00.0 … 20:00:59.8.
    assert_eq!(f[0]["time"], "2024-06-15T20:00:29.900000Z");
    // The corrections were applied: annual aberration is up to 20.5″.
    let annual = f[0]["corrections"]["annual_aberration_arcsec"]
        .as_f64()
        .expect("annual");
    assert!(annual > 1.0 && annual < 21.0, "{annual}");
}

#[test]
fn thirty_degrees_off_zenith_within_0_3_arcsec() {
    let mut rig = Rig::zenith();
    rig.mount_deg = [150.0, 0.0, 0.0];
    // Two windows: the second is reduced at the first fix's position (the prior pass).
    rig.frames = 600;
    let out = run("offzenith", &rig);
    let f = fixes(&out);
    assert_eq!(f.len(), 2, "{out:#?}");
    for fix in &f {
        let e = errors_arcsec(fix, &rig);
        for (v, what) in e.iter().zip(["north", "east", "azimuth"]) {
            assert!(v.abs() <= 0.3, "{what} error {v}\" in {fix:#}");
        }
    }
    // 30° from the zenith Bennett refraction is ~33″ at 101 kPa, 10 °C (paper eq. 2).
    let refr = f[0]["corrections"]["refraction_arcsec"]
        .as_f64()
        .expect("refraction");
    assert!(refr > 20.0 && refr < 45.0, "{refr}");
}

#[test]
fn faults_leave_the_fix_unchanged_and_rejections_are_reported() {
    let clean = Rig::zenith();
    let mut rig = Rig::zenith();
    // 330 frames: 300 reach the pipeline after a 10-frame dropout and three frames lost to
    // corruption and truncation, minus garbage (which costs no frame).
    rig.frames = 313;
    rig.faults = Faults {
        garbage_after: vec![5, 77, 200],
        corrupt: vec![40, 41],
        truncate: vec![150],
        dropout: Some((100, 10)),
        sign_flip: vec![10, 11, 12, 250],
        misidentified: vec![(60, 1.0), (180, 1.5), (270, 2.0)],
    };
    let a = run("clean", &clean);
    let b = run("faults", &rig);
    let (fa, fb) = (fixes(&a), fixes(&b));
    assert_eq!(fa.len(), 1, "{a:#?}");
    assert_eq!(fb.len(), 1, "{b:#?}");
    let (ea, eb) = (errors_arcsec(fa[0], &clean), errors_arcsec(fb[0], &rig));
    for i in 0..3 {
        assert!((ea[i] - eb[i]).abs() <= 0.05, "{ea:?} vs {eb:?}");
        assert!(eb[i].abs() <= 0.05, "{eb:?}");
    }
    assert_eq!(fb[0]["rejected"], 3, "{:#}", fb[0]);
    assert_eq!(fb[0]["rejected_by"]["outlier"], 3);
    assert_eq!(fb[0]["frames"], 297);
}

/// The pipeline's reducer interpolates its corrections between knots 60 s apart: over two
/// minutes 30° off the zenith, with and without a site, it agrees with the knot-free
/// star-field fit (`reduce_direct`) within 0.001″ — fusion's documented knot-reuse error;
/// the interpolation itself adds at most A (ωe h)² / 8 = 5e-5″ (A = 20.5″, h = 60 s).
#[test]
fn pipeline_knots_match_the_direct_fit() {
    let mut rig = Rig::zenith();
    rig.mount_deg = [150.0, 0.0, 0.0];
    let dir = scratch("knots");
    let rec = Recordings {
        sagitta: Vec::new(),
        candump: String::new(),
        nmea: String::new(),
    };
    let cfg = pipeline::config::Config::load(&write(&dir, &rig, &rec, "")).expect("config");
    let red = pipeline::eop::reducer_from_config(&cfg).expect("reducer");
    let (lat, lon) = (rig.lat_deg.to_radians(), rig.lon_deg.to_radians());
    let c_s_e = fusion::solver::forward(lat, lon, &rig.tilt(), 0.5, &rig.mount());
    let site = fusion::sky::Site {
        lat_rad: lat,
        lon_rad: lon,
        height_m: 0.0,
    };
    for k in 0..172 {
        let t = fusion::Utc::from_posix_micros(rig.start_us + k * 700_000, false).expect("utc");
        let c_s_i = red.earth().c_e_i(t).expect("c_e_i") * c_s_e;
        for s in [None, Some(&site)] {
            let a = red.reduce(t, &c_s_i, s).expect("reduce");
            let b = red.reduce_direct(t, &c_s_i, s).expect("direct");
            // |vee of the skew part| = sin(angle): exact for small angles, unlike acos.
            let m = (a.inverse() * b).into_inner();
            let v = nalgebra::Vector3::new(
                m[(2, 1)] - m[(1, 2)],
                m[(0, 2)] - m[(2, 0)],
                m[(1, 0)] - m[(0, 1)],
            );
            let d = 0.5 * v.norm() / ARCSEC;
            assert!(d <= 0.001, "frame {k} site {}: {d}\"", s.is_some());
        }
    }
    // 120 s: three knots per site key, not thirty.
    assert!(red.knots_computed() <= 8, "{}", red.knots_computed());
}
