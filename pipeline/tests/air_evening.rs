//! An evening with the air changing: 30 one-minute windows, the tracker 30° from the zenith,
//! the truth refracted by ERFA's `refco` at 836 hPa with the air cooling 6 K in half an hour,
//! an XDR sensor recorded beside it. With `model = "erfa"` and the sensor as a meteo source
//! every window is within 0.35″ and the errors drift ≤ 0.05″; the configured air alone
//! drifts with the temperature.

use fusion::sky::{Air, Refraction};
use protocols::{Quantity, Reading, TransducerId};
use starfix_testkit::{
    errors_arcsec, fixes, record_with, reducer, scratch, solve, stamped_xdr, write, Rig,
};

const MINUTES: usize = 30;

/// The air at `s` seconds after the start: 836 hPa rising 0.6 hPa, 12 °C cooling 6 K,
/// humidity 40 → 55 %.
fn air_at(s: f64) -> (f64, f64, f64) {
    let f = s / (MINUTES as f64 * 60.0);
    (836.0 + 0.6 * f, 12.0 - 6.0 * f, 40.0 + 15.0 * f)
}

fn erfa(p: f64, t: f64, h: f64) -> Refraction {
    Refraction::erfa(Air {
        pressure_hpa: p,
        temperature_c: t,
        humidity_pct: h,
        wavelength_um: 0.65,
    })
    .unwrap()
}

fn evening(name: &str, meteo: bool) -> (Rig, Vec<serde_json::Value>) {
    let mut rig = Rig::zenith();
    rig.mount_deg = [150.0, 0.0, 0.0];
    rig.tracker_period_us = 1_000_000;
    rig.frames = MINUTES * 60;
    let start = rig.start_us;
    let red = reducer(erfa(836.0, 12.0, 40.0));
    let rec = record_with(&rig, &red, |t_us| {
        let (p, t, h) = air_at((t_us - start) as f64 * 1e-6);
        Some(erfa(p, t, h))
    });
    let dir = scratch(name);
    // The sensor: an XDR every 10 s, received 0.3 s after the reading (ids as a PTU300's).
    let mut samples = Vec::new();
    let mut at = start - 5_000_000;
    while at <= rig.end_us() + 10_000_000 {
        let (p, t, h) = air_at((at - start) as f64 * 1e-6);
        let mut air = protocols::Air::default();
        for (quantity, value, id) in [
            (Quantity::Temperature, t, "T0"),
            (Quantity::Pressure, p, "B0"),
            (Quantity::Humidity, h, "H0"),
        ] {
            air.push(Reading {
                quantity,
                value,
                id: TransducerId::new(id.as_bytes()).unwrap(),
            });
        }
        samples.push((at + 300_000, air));
        at += 10_000_000;
    }
    std::fs::create_dir_all(dir.join("rec")).unwrap();
    std::fs::write(dir.join("rec/air.stamped"), stamped_xdr(&samples)).unwrap();
    let source = if meteo {
        "[[source]]\nname = \"ptu\"\nrole = \"meteo\"\nprotocol = \"nmea\"\n\
         replay = \"rec/air.stamped\"\ntemperature_id = \"T0\"\n"
    } else {
        ""
    };
    let extra = format!(
        "[window]\nframes = 60\n\n[refraction]\nmodel = \"erfa\"\npressure_kpa = 83.6\n\
         temperature_c = 12.0\nhumidity_pct = 40.0\nwavelength_um = 0.65\n\n{source}"
    );
    let cfg = write(&dir, &rig, &rec, &extra);
    (rig, solve(&cfg))
}

fn errors(rig: &Rig, f: &[&serde_json::Value]) -> Vec<[f64; 3]> {
    f.iter().map(|x| errors_arcsec(x, rig)).collect()
}

fn drift(e: &[[f64; 3]], k: usize) -> f64 {
    let v: Vec<f64> = e.iter().map(|x| x[k]).collect();
    v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
}

#[test]
fn an_evening_with_a_meteo_sensor_tracks_the_air() {
    let (rig, out) = evening("air-evening", true);
    let f = fixes(&out);
    assert_eq!(f.len(), MINUTES, "{out:#?}");
    let e = errors(&rig, &f);
    for (x, fix) in e.iter().zip(&f) {
        for (v, what) in x.iter().zip(["north", "east", "azimuth"]) {
            assert!(v.abs() <= 0.35, "{what} error {v}\" in {fix:#}");
        }
    }
    for k in 0..2 {
        let d = drift(&e, k);
        assert!(d <= 0.05, "drift {d}\" on axis {k}: {e:?}");
    }
    // The middle window carries the air it measured: its minute's mean.
    let mid = f[MINUTES / 2];
    let r = &mid["refraction"];
    assert_eq!(r["model"], "erfa", "{mid:#}");
    assert_eq!(r["source"], "ptu");
    let (p, t, h) = air_at((MINUTES / 2) as f64 * 60.0 + 29.5);
    assert!(
        (r["temperature_c"].as_f64().unwrap() - t).abs() < 0.1,
        "{r} vs {t}"
    );
    assert!(
        (r["pressure_hpa"].as_f64().unwrap() - p).abs() < 0.05,
        "{r} vs {p}"
    );
    assert!(
        (r["humidity_pct"].as_f64().unwrap() - h).abs() < 0.3,
        "{r} vs {h}"
    );
    let sigma = r["sigma_arcsec"].as_f64().unwrap();
    assert!(sigma > 0.01 && sigma < 0.1, "{sigma}");
    assert!(!mid["flags"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x == "air-configured"));
    println!(
        "max |error| {:.3}″, drift north {:.3}″ east {:.3}″, σ_R {sigma:.3}″",
        e.iter().flatten().fold(0f64, |a, v| a.max(v.abs())),
        drift(&e, 0),
        drift(&e, 1)
    );
}

#[test]
fn the_configured_air_alone_drifts_with_the_temperature() {
    let (rig, out) = evening("air-evening-config", false);
    let f = fixes(&out);
    assert_eq!(f.len(), MINUTES);
    let e = errors(&rig, &f);
    // 6 K is 0.12″/K × 6 × (836/1013) ≈ 0.6″ of refraction 30° from the zenith.
    let d = drift(&e, 0).hypot(drift(&e, 1));
    assert!(d > 0.3, "drift {d}\": {e:?}");
    assert_eq!(f[0]["refraction"]["source"], "config");
    println!("configured air: drift {d:.3}″");
}
