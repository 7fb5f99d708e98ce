//! Windows that hold on real data (docs/robustness.md): a J1939 SSI2 frame has no checksum,
//! so a flipped bit in an angle byte decodes as a valid angle up to ~250° off. A noisy static
//! hour (the paper's Table 1 white noise, 300-frame windows) with one angle byte in 1500
//! flipped must still give at least 59 of its 60 fixes, each within 0.2σ of the clean
//! recording's; a rig that is knocked mid-window must still be discarded as motion.

use starfix_testkit as support;

use fusion::covariance::EARTH_RADIUS_M;
use fusion::sky::Refraction;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::Value;
use support::*;

const BENNETT: Refraction = Refraction::Bennett {
    pressure_kpa: 101.0,
    temperature_c: 10.0,
};

/// Flips one random bit of each SSI2 angle byte (bytes 0–5: pitch and roll, 24 bits each)
/// with probability `1/one_in`; returns the log and how many bytes were flipped.
fn corrupt_ssi2(candump: &str, one_in: u32, seed: u64) -> (String, usize) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut out = String::with_capacity(candump.len());
    let mut flipped = 0;
    for line in candump.lines() {
        let Some((head, hex)) = line.split_once('#') else {
            out.push_str(line);
            out.push('\n');
            continue;
        };
        let mut bytes: Vec<u8> = (0..hex.len() / 2)
            .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).expect("hex"))
            .collect();
        for b in bytes.iter_mut().take(6) {
            if rng.random_range(0..one_in) == 0 {
                *b ^= 1 << rng.random_range(0..8);
                flipped += 1;
            }
        }
        out.push_str(head);
        out.push('#');
        for b in bytes {
            out.push_str(&format!("{b:02X}"));
        }
        out.push('\n');
    }
    (out, flipped)
}

fn noisy_rig(frames: usize) -> Rig {
    Rig {
        frames,
        sigma_cross_arcsec: 15.0,
        sigma_roll_arcsec: 100.0,
        sigma_accel_ug: 100.0,
        seed: 7,
        ..Rig::zenith()
    }
}

fn flags(o: &Value) -> Vec<String> {
    o["flags"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|f| f.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

/// (north, east) metres between two objects' positions.
fn metres(a: &Value, b: &Value) -> [f64; 2] {
    let (la, lb) = (
        a["lat"].as_f64().expect("lat"),
        b["lat"].as_f64().expect("lat"),
    );
    let (oa, ob) = (
        a["lon"].as_f64().expect("lon"),
        b["lon"].as_f64().expect("lon"),
    );
    [
        (la - lb).to_radians() * EARTH_RADIUS_M,
        (oa - ob).to_radians() * EARTH_RADIUS_M * lb.to_radians().cos(),
    ]
}

#[test]
fn a_flipped_ssi2_byte_in_1500_costs_at_most_one_window_of_an_hour() {
    let rig = noisy_rig(18_000);
    let red = reducer(BENNETT);
    let rec = record(&rig, &red);
    let window = "[window]\nframes = 300\n";
    let clean = solve(&write(&scratch("robust-clean"), &rig, &rec, window));
    let (candump, flipped) = corrupt_ssi2(&rec.candump, 1500, 11);
    let bad_rec = Recordings {
        sagitta: rec.sagitta.clone(),
        candump,
        nmea: rec.nmea.clone(),
    };
    let bad = solve(&write(&scratch("robust-corrupt"), &rig, &bad_rec, window));
    let (fc, fb) = (fixes(&clean), fixes(&bad));
    let discarded: Vec<&Value> = bad.iter().filter(|o| o["class"] == "WINDOW").collect();
    assert_eq!(fc.len(), 60, "{clean:#?}");
    let tilt_rejected: u64 = fb
        .iter()
        .flat_map(|f| f["sources"].as_array().cloned().unwrap_or_default())
        .filter(|s| s["role"] == "inclinometer")
        .map(|s| s["rejected"].as_u64().unwrap_or(0))
        .sum();
    let mut worst: f64 = 0.0;
    let mut worst_white: f64 = 0.0;
    for f in &fb {
        let c = fc
            .iter()
            // The clean window this one lies in (ISO-8601 times of one format sort as text).
            .find(|c| {
                let (s, e, t) = (c["start"].as_str(), c["end"].as_str(), f["start"].as_str());
                s <= t && t <= e
            })
            .unwrap_or_else(|| panic!("no clean fix starts with {:#}", f));
        let [dn, de] = metres(f, c);
        let (sn, se) = (
            c["sigma_n_m"].as_f64().expect("σ"),
            c["sigma_e_m"].as_f64().expect("σ"),
        );
        let (wn, we) = (
            c["scatter"]["model_sigma_n_m"].as_f64().expect("σ"),
            c["scatter"]["model_sigma_e_m"].as_f64().expect("σ"),
        );
        worst = worst.max((dn / sn).abs()).max((de / se).abs());
        worst_white = worst_white.max((dn / wn).abs()).max((de / we).abs());
    }
    let partial = fb
        .iter()
        .filter(|f| flags(f).contains(&"partial".to_string()))
        .count();
    eprintln!(
        "{flipped} angle bytes flipped; {} of 60 FIX, {} WINDOW ({:?}); {tilt_rejected} tilt \
         samples rejected; worst difference from the clean fix {worst:.4}σ \
         ({worst_white:.3}σ of the white noise); {partial} partial",
        fb.len(),
        discarded.len(),
        discarded
            .iter()
            .map(|d| format!("{}: {}", d["reason"], d["detail"]))
            .collect::<Vec<_>>()
    );
    assert!(
        fb.len() >= 59,
        "{} fixes; discarded {discarded:#?}",
        fb.len()
    );
    assert!(worst <= 0.2, "worst {worst}σ");
    assert!(tilt_rejected > 0);
    // No window is split by a corrupt sample taken for a turn.
    assert_eq!(partial, 0);
}

/// `a` then `b` recorded back to back (`b` starts where `a` ends, no gap): the rig changed
/// between them without the tracker losing it.
fn spliced(a: &Rig, b: &Rig, red: &fusion::correct::Reducer) -> Recordings {
    let (ra, rb) = (record(a, red), record(b, red));
    let mut nmea = ra.nmea;
    // `b`'s recording without its header line.
    nmea.push_str(rb.nmea.split_once('\n').map_or("", |(_, rest)| rest));
    Recordings {
        sagitta: [ra.sagitta, rb.sagitta].concat(),
        candump: ra.candump + &rb.candump,
        nmea,
    }
}

#[test]
fn a_rig_knocked_mid_window_is_still_discarded_and_a_swing_that_persists_is_a_turn() {
    let red = reducer(BENNETT);
    let a = noisy_rig(450);
    // Knocked halfway through the second window: tilted by 1638 SSI2 steps (0.05°, 180″,
    // 9σ of one sample's noise) about body y, the tracker tilting with it.
    let knocked = Rig {
        start_us: a.end_us(),
        slopes_deg: [a.slopes_deg[0] + 1638.0 * SSI2_LSB_DEG, a.slopes_deg[1]],
        seed: 8,
        ..a.clone()
    };
    let rec = spliced(&a, &knocked, &red);
    let out = solve(&write(
        &scratch("robust-knock"),
        &a,
        &rec,
        "[window]\nframes = 300\n",
    ));
    let kinds: Vec<(String, String)> = out
        .iter()
        .map(|o| (o["class"].to_string(), o["reason"].to_string()))
        .collect();
    assert_eq!(out.len(), 3, "{kinds:?}");
    assert_eq!(out[0]["class"], "FIX", "{kinds:?}");
    assert_eq!(out[1]["class"], "WINDOW", "{:#}", out[1]);
    assert_eq!(out[1]["reason"], "motion", "{:#}", out[1]);
    assert_eq!(out[2]["class"], "FIX", "{kinds:?}");
    eprintln!("knocked: {}", out[1]["detail"]);

    // Swung by 3° (beyond turn_tilt_deg = 2°) and turned 90°, the tracker never lost: the
    // swing persists, so the window closes there, published `partial`; the next face is a
    // window of its own.
    let turned = Rig {
        start_us: a.end_us(),
        azimuth_deg: a.azimuth_deg + 90.0,
        slopes_deg: [a.slopes_deg[0] + 3.0, a.slopes_deg[1]],
        frames: 300,
        seed: 9,
        ..a.clone()
    };
    let rec = spliced(&a, &turned, &red);
    let out = solve(&write(
        &scratch("robust-swing"),
        &a,
        &rec,
        "[window]\nframes = 300\nmin_frames = 100\n",
    ));
    let f = fixes(&out);
    let kinds: Vec<(String, String, Vec<String>)> = out
        .iter()
        .map(|o| (o["class"].to_string(), o["frames"].to_string(), flags(o)))
        .collect();
    assert_eq!(f.len(), 3, "{kinds:?}");
    assert_eq!(f[1]["frames"], 150, "{kinds:?}");
    assert!(flags(f[1]).contains(&"partial".to_string()), "{kinds:?}");
    assert!((f[2]["azimuth"].as_f64().expect("azimuth") - 120.0).abs() < 0.1);
}
