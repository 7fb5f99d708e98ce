//! The simulator checked from its own bytes: every recording decodes with the protocol
//! decoders, a noise-free rig solves to its truth through fusion's reduction and solve, the
//! error model has the σ it was given, and injected faults are what the decoders count.

use fusion::sky::{Refraction, Site};
use fusion::solver::{self, Mount};
use fusion::tilt::{self, Convention};
use fusion::units::ARCSEC;
use fusion::Utc;
use nalgebra::{Rotation3, UnitQuaternion};
use protocols::{candump, cia410, j1939, native, sagitta, CanDecoder, Decoder};
use sim::{Recordings, Scenario};
use starfix_testkit::reducer;

fn run(text: &str) -> Recordings {
    let sc = Scenario::from_toml(text, "test.toml").expect("scenario");
    sim::simulate(&sc).expect("simulate")
}

fn file<'a>(rec: &'a Recordings, name: &str) -> &'a [u8] {
    &rec.files
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no file {name}"))
        .1
}

/// (label µs, q) of every decoded tracker frame.
fn tracker_frames(rec: &Recordings, name: &str, protocol: &str) -> Vec<(i64, [f64; 4])> {
    let bytes = file(rec, name);
    match protocol {
        "sagitta" => sagitta::SagittaDecoder::new()
            .feed(bytes)
            .iter()
            .map(|s| (s.time_us as i64, s.quaternion.map(f64::from)))
            .collect(),
        "native" => native::NativeDecoder::new()
            .feed(bytes)
            .iter()
            .map(|s| (s.time.micros, s.q))
            .collect(),
        p => panic!("{p}"),
    }
}

fn can_records(rec: &Recordings, name: &str) -> Vec<candump::Record> {
    std::str::from_utf8(file(rec, name))
        .expect("text")
        .lines()
        .map(|l| candump::parse_line(l).expect("a candump line"))
        .collect()
}

/// Solves every frame against the mean tilt and returns the worst |error| in latitude,
/// longitude·cos φ and azimuth, arcseconds, against the truth.
fn worst_error(
    rec: &Recordings,
    frames: &[(i64, [f64; 4])],
    tilt: fusion::tilt::Tilt,
    mount: &Mount,
) -> [f64; 3] {
    let t = &rec.truth;
    let red = reducer(Refraction::Bennett {
        pressure_kpa: 101.0,
        temperature_c: 10.0,
    });
    let site = Site {
        lat_rad: t.lat.to_radians(),
        lon_rad: t.lon.to_radians(),
        height_m: t.height_m,
    };
    let mut worst = [0.0f64; 3];
    assert!(!frames.is_empty());
    for (us, q) in frames {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        let c_s_i: Rotation3<f64> = q.to_rotation_matrix();
        let utc = Utc::from_posix_micros(*us, false).expect("time");
        let c_s_e = red.reduce(utc, &c_s_i, Some(&site)).expect("reduce");
        let s = solver::solve(&c_s_e, &tilt, mount).expect("solve");
        let d_lat = (s.lat.to_degrees() - t.lat) * 3600.0;
        let d_lon = ((s.lon.to_degrees() - t.lon + 180.0).rem_euclid(360.0) - 180.0)
            * 3600.0
            * t.lat.to_radians().cos();
        let d_az =
            ((s.azimuth.to_degrees() - t.azimuth + 180.0).rem_euclid(360.0) - 180.0) * 3600.0;
        for (w, d) in worst.iter_mut().zip([d_lat, d_lon, d_az]) {
            *w = w.max(d.abs());
        }
    }
    eprintln!("worst |error| lat, lon·cosφ, azimuth: {worst:?}″");
    worst
}

fn mean_tilt(angles: &[[f64; 2]], conv: Convention) -> fusion::tilt::Tilt {
    let samples: Vec<_> = angles
        .iter()
        .map(|a| tilt::to_tilt(conv, a[0].to_radians(), a[1].to_radians()).expect("tilt"))
        .collect();
    tilt::average(&samples).expect("average").tilt
}

const HEAD: &str = r#"
seed = 7
start = "2025-06-21T20:00:00Z"
duration_s = 6.0
[site]
latitude_deg = 35.0
longitude_deg = 50.0
height_m = 1200.0
"#;

#[test]
fn noise_free_level_rig_sagitta_cia410_solves_to_truth() {
    let rec = run(&format!(
        r#"{HEAD}
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "sagitta"
rate_hz = 5.0
[[sensor]]
name = "tilt"
role = "inclinometer"
protocol = "cia410"
rate_hz = 10.0
node_id = 0x10
resolution_deg = 0.000001
"#
    ));
    let frames = tracker_frames(&rec, "tracker.bin", "sagitta");
    assert_eq!(frames.len(), 30);
    let mut dec = cia410::Cia410Decoder::new(cia410::Cia410Config::new(0x10, 1e-6).unwrap());
    let angles: Vec<[f64; 2]> = can_records(&rec, "tilt.log")
        .iter()
        .filter_map(|r| r.frame.data().and_then(|(id, d)| dec.handle(id, d)))
        .map(|s| s.angles_deg)
        .collect();
    assert_eq!(angles.len(), 60);
    let w = worst_error(
        &rec,
        &frames,
        mean_tilt(&angles, Convention::Slopes),
        &Mount::from_degrees(180.0, 0.0, 0.0),
    );
    // Sagitta sends f32 quaternions: 2^-24 relative ≈ 0.012″ per component; 0.05″ allows
    // their sum, the 1e-6° tilt rounding (0.002″) and the reduction's own 1e-3″ budget.
    assert!(w.iter().all(|&e| e < 0.05), "worst error {w:?}″");
}

#[test]
fn noise_free_tilted_rig_native_ssi2_off_zenith_mount_solves_to_truth() {
    let rec = run(&format!(
        r#"{HEAD}
[attitude]
roll_deg = 10.0
pitch_deg = -12.0
azimuth_deg = 123.0
[mount]
roll_deg = 180.0
pitch_deg = 30.0
yaw_deg = 45.0
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "native"
rate_hz = 4.0
[[sensor]]
name = "tilt"
role = "inclinometer"
protocol = "j1939-ssi2"
rate_hz = 10.0
source_address = 0xE2
"#
    ));
    let frames = tracker_frames(&rec, "tracker.bin", "native");
    assert_eq!(frames.len(), 24);
    let mut dec = j1939::Ssi2Decoder::new(j1939::SlopeConfig {
        source_address: Some(0xE2),
    });
    let angles: Vec<[f64; 2]> = can_records(&rec, "tilt.log")
        .iter()
        .filter_map(|r| r.frame.data().and_then(|(id, d)| dec.handle(id, d)))
        .map(|s| [s.pitch_deg, s.roll_deg])
        .collect();
    assert_eq!(angles.len(), 60);
    let w = worst_error(
        &rec,
        &frames,
        mean_tilt(&angles, Convention::Slopes),
        &Mount::from_degrees(180.0, 30.0, 45.0),
    );
    // SSI2 counts 1/32768° = 0.11″: each angle is rounded by up to 0.055″, which reaches
    // latitude, longitude and azimuth at most about 1:1 per angle at this tilt: 0.15″.
    assert!(w.iter().all(|&e| e < 0.15), "worst error {w:?}″");
}

#[test]
fn euler_convention_and_fixed_deflection() {
    let rec = run(r#"
seed = 3
start = "2025-06-21T20:00:00Z"
duration_s = 4.0
[site]
latitude_deg = -33.0
longitude_deg = 150.0
deflection_xi_arcsec = 20.0
deflection_eta_arcsec = -30.0
[attitude]
roll_deg = -4.0
pitch_deg = 6.0
azimuth_deg = 300.0
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "native"
rate_hz = 5.0
[[sensor]]
name = "tilt"
role = "inclinometer"
protocol = "cia410"
rate_hz = 5.0
node_id = 0x21
resolution_deg = 0.000001
angles = "euler"
"#);
    let t = &rec.truth;
    // Astronomical = geodetic + deflection (ξ north; η east, scaled by 1/cos φ in longitude).
    assert!(((t.lat - t.lat_geodetic) * 3600.0 - 20.0).abs() < 1e-9);
    let dlon = (t.lon - t.lon_geodetic) * 3600.0 * t.lat_geodetic.to_radians().cos();
    assert!((dlon + 30.0).abs() < 1e-9, "{dlon}");
    let frames = tracker_frames(&rec, "tracker.bin", "native");
    let mut dec = cia410::Cia410Decoder::new(cia410::Cia410Config::new(0x21, 1e-6).unwrap());
    let angles: Vec<[f64; 2]> = can_records(&rec, "tilt.log")
        .iter()
        .filter_map(|r| r.frame.data().and_then(|(id, d)| dec.handle(id, d)))
        .map(|s| s.angles_deg)
        .collect();
    // Euler pair as sent: first the roll, second the pitch (docs/interface.md).
    assert!((angles[0][0] + 4.0).abs() < 1e-5 && (angles[0][1] - 6.0).abs() < 1e-5);
    let w = worst_error(
        &rec,
        &frames,
        mean_tilt(&angles, Convention::Euler),
        &Mount::from_degrees(180.0, 0.0, 0.0),
    );
    assert!(w.iter().all(|&e| e < 0.01), "worst error {w:?}″");
}

fn std(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

#[test]
fn tracker_and_accelerometer_noise_have_the_configured_sigma() {
    // Same seed with and without noise: the draws are the same numbers scaled by σ, so the
    // difference of the two reports is δθ of eq. 1, in the sensor frame.
    let scen = |c: f64, b: f64, a: f64| {
        format!(
            r#"
seed = 11
start = "2025-06-21T20:00:00Z"
duration_s = 80.0
[site]
latitude_deg = 35.0
longitude_deg = 50.0
[errors]
tracker_cross_arcsec = {c:?}
tracker_roll_arcsec = {b:?}
accel_ug = {a:?}
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "native"
rate_hz = 5.0
[[sensor]]
name = "tilt"
role = "inclinometer"
protocol = "j1939-ssi2"
rate_hz = 5.0
"#
        )
    };
    // Table 1: σc = 15″, σb = 100″, σa = 100 µg.
    let noisy = run(&scen(15.0, 100.0, 100.0));
    let clean = run(&scen(0.0, 0.0, 0.0));
    let a = tracker_frames(&noisy, "tracker.bin", "native");
    let b = tracker_frames(&clean, "tracker.bin", "native");
    assert_eq!(a.len(), 400);
    let mut d = [vec![], vec![], vec![]];
    for ((_, qa), (_, qb)) in a.iter().zip(&b) {
        let qa =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qa[0], qa[1], qa[2], qa[3]));
        let qb =
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qb[0], qb[1], qb[2], qb[3]));
        let v = (qb.inverse() * qa).scaled_axis() / ARCSEC;
        for k in 0..3 {
            d[k].push(v[k]);
        }
    }
    // 400 draws: the sample σ is within 3 × 1/√(2·400) = 11% of the true σ (3σ of its
    // sampling spread).
    for (k, want) in [(0, 15.0), (1, 15.0), (2, 100.0)] {
        let s = std(&d[k]);
        assert!(
            (s / want - 1.0).abs() < 0.11,
            "axis {k}: σ {s}″, want {want}″"
        );
    }
    let mut dec = j1939::Ssi2Decoder::new(j1939::SlopeConfig::default());
    let first: Vec<f64> = can_records(&noisy, "tilt.log")
        .iter()
        .filter_map(|r| r.frame.data().and_then(|(id, d)| dec.handle(id, d)))
        .map(|s| s.pitch_deg * 3600.0)
        .collect();
    assert_eq!(first.len(), 400);
    // First slope = asin(Ax/|A|) ≈ δAx/γ at a level rig: σ = 100e-6 rad = 20.6″.
    let want = 100e-6 / ARCSEC;
    let s = std(&first);
    assert!((s / want - 1.0).abs() < 0.11, "slope σ {s}″, want {want}″");
}

#[test]
fn faults_are_injected_and_counted() {
    let rec = run(r#"
seed = 5
start = "2025-06-21T20:00:00Z"
duration_s = 60.0
[site]
latitude_deg = 35.0
longitude_deg = 50.0
[[sensor]]
name = "tracker"
role = "tracker"
protocol = "sagitta"
rate_hz = 5.0
[sensor.faults]
misidentified_fraction = 0.1
sign_flip_fraction = 0.2
corrupt_fraction = 0.05
truncate_fraction = 0.05
garbage_per_s = 0.5
dropout = [{ start_s = 10.0, duration_s = 4.0 }]
[[sensor]]
name = "tilt"
role = "inclinometer"
protocol = "cia410"
rate_hz = 5.0
[sensor.faults]
error_frames = [{ at_s = 30.0, class = "bus-off" }, { at_s = 31.0, class = "controller" }]
"#);
    let t = &rec.truth.sensors[0];
    // 60 s at 5 Hz, less a 4 s dropout.
    assert_eq!(t.frames, 300 - 20);
    assert!(t.misidentified > 10 && t.sign_flipped > 30, "{t:?}");
    let mut dec = sagitta::SagittaDecoder::new();
    let frames = dec.feed(file(&rec, "tracker.bin"));
    let st = dec.stats();
    // Corrupted and truncated frames fail the XXH32 or the length and are counted.
    assert!(frames.len() < 280 && frames.len() > 230, "{}", frames.len());
    assert!(st.bad_checksum + st.bad_length > 10, "{st:?}");
    let flipped = frames.iter().filter(|f| f.quaternion[0] < 0.0).count() as u64;
    assert!(flipped > 20 && flipped <= t.sign_flipped, "{flipped}");
    // Misidentified frames are 1–3° from the others.
    let q0 = |f: &sagitta::Solution| {
        let q = f.quaternion.map(f64::from);
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
    };
    let reference = frames.iter().map(q0).collect::<Vec<_>>();
    let off = reference
        .windows(2)
        .filter(|w| w[0].angle_to(&w[1]).to_degrees() > 0.9)
        .count();
    assert!(off > 10, "{off}");
    let errs: Vec<u32> = can_records(&rec, "tilt.log")
        .iter()
        .filter_map(|r| match r.frame {
            candump::CanFrame::Error(e) => Some(e.class),
            _ => None,
        })
        .collect();
    assert_eq!(errs, vec![0x40, 0x04]);
}
