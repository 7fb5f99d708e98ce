//! Geodetic output and the deflection of the vertical (docs/deflection.md): noise-free
//! recordings solved with `[site] gravity_model`, a GGA reference added to a recording's NMEA,
//! the geodetic σ against σg.
//!
//! Reference values are GeographicLib's (`Gravity` 2.x) on the bundled files, the geodetic
//! position found by iterating φ = Φ − ξ(φ, λ), λ = Λ − η(φ, λ) / cos Φ eight times from the
//! astronomical (Φ, Λ), each ξ, η from
//!
//! ```text
//! echo "LAT LON 0" | Gravity -d data/gravity -n egm96 -A -p 6          # degree 360
//! echo "LAT LON 0" | Gravity -d data/gravity -n egm96 -N 180 -A -p 6   # cut at 180
//! ```
//!
//! (`-A` prints Dg01, ξ, η in mGal and arcsec), so the test runs without GeographicLib.

use std::path::Path;

use fusion::sky::Refraction;
use starfix_testkit::{fixes, record, reducer, scratch, solve, solve_session, write, Rig};

const BENNETT: Refraction = Refraction::Bennett {
    pressure_kpa: 101.0,
    temperature_c: 10.0,
};

/// (Φ, Λ astronomical; φ, λ geodetic, degrees; ξ, η at (φ, λ), arcsec): EGM96 to degree 360.
const EGM96: [(f64, f64, f64, f64, f64, f64); 4] = [
    (
        35.0,
        50.0,
        35.0010233086,
        49.9967918739,
        -3.683911,
        9.460595,
    ),
    (
        -33.9,
        151.2,
        -33.8978817664,
        151.1987500366,
        -7.625641,
        3.734946,
    ),
    (47.3, 11.4, 47.2974740789, 11.3991590796, 9.093316, 2.053002),
    (
        19.5,
        -155.5,
        19.5035461239,
        -155.5025108429,
        -12.766046,
        8.520569,
    ),
];

/// The same, EGM96 cut at degree and order 180 (`Gravity -N 180`).
const EGM96_180: [(f64, f64, f64, f64, f64, f64); 4] = [
    (
        35.0,
        50.0,
        35.0001818772,
        49.9964208676,
        -0.654758,
        10.554673,
    ),
    (
        -33.9,
        151.2,
        -33.8970786500,
        151.1967856075,
        -10.516860,
        9.604747,
    ),
    (47.3, 11.4, 47.2972566719, 11.3997229368, 9.875981, 0.676415),
    (
        19.5,
        -155.5,
        19.5032718167,
        -155.5024071296,
        -11.778540,
        8.168617,
    ),
];

fn rig_at(lat: f64, lon: f64) -> Rig {
    let mut rig = Rig::zenith();
    rig.lat_deg = lat;
    rig.lon_deg = lon;
    rig
}

fn num(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("{k} missing in {v:#}"))
}

/// `lat − lat_geodetic` and `(lon − lon_geodetic) cos lat_geodetic`, arcsec.
fn xi_eta(f: &serde_json::Value) -> (f64, f64) {
    let xi = (num(f, "lat") - num(f, "lat_geodetic")) * 3600.0;
    let eta = (num(f, "lon") - num(f, "lon_geodetic"))
        * 3600.0
        * num(f, "lat_geodetic").to_radians().cos();
    (xi, eta)
}

/// The bundled EGM96 cut at degree and order `n`, written as `NAME.egm` + `.egm.cof` into
/// `dir` (GeographicLib's format, the same ID): the `.egm` path.
fn write_cut_model(dir: &Path, n: usize) -> std::path::PathBuf {
    use fusion::gravity::{to_cof, Coefficients};
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/gravity");
    let egm = std::fs::read_to_string(data.join("egm96.egm")).expect("egm96.egm");
    let cof = std::fs::read(data.join("egm96.egm.cof")).expect("egm96.egm.cof");
    let mut rest = &cof[..];
    let mut take = |k: usize| {
        let (a, b) = rest.split_at(k);
        rest = b;
        a.to_vec()
    };
    let id: [u8; 8] = take(8).try_into().expect("id");
    let mut set = || {
        let i32_at = |b: Vec<u8>| i32::from_le_bytes(b.try_into().expect("i32"));
        let (nn, mm) = (i32_at(take(4)), i32_at(take(4)));
        if mm < 0 {
            return None;
        }
        let (nn, mm) = (nn as usize, mm as usize);
        let len = (mm + 1) * (2 * nn + 2 - mm) / 2;
        let f64s = |b: Vec<u8>| -> Vec<f64> {
            b.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("f64")))
                .collect()
        };
        let c = f64s(take(8 * len));
        let s = f64s(take(8 * (len - nn - 1)));
        Some(Coefficients::new(nn, mm, c, s).expect("set").truncate(n, n))
    };
    let main = set().expect("potential");
    let correction = set();
    let name = format!("egm96-{n}");
    std::fs::write(
        dir.join(format!("{name}.egm.cof")),
        to_cof(&id, &main, correction.as_ref()),
    )
    .expect("write cof");
    let path = dir.join(format!("{name}.egm"));
    std::fs::write(&path, egm).expect("write egm");
    path
}

#[test]
fn egm96_geodetic_position_is_the_models_deflection_at_it() {
    let red = reducer(BENNETT);
    for (i, &(lat, lon, ..)) in EGM96.iter().enumerate() {
        let rig = rig_at(lat, lon);
        let rec = record(&rig, &red);
        let dir = scratch(&format!("geodetic-egm96-{i}"));
        let cut = write_cut_model(&dir, 180);
        for (table, model, name) in [
            (&EGM96, "egm96".to_string(), "egm96"),
            (&EGM96_180, cut.display().to_string(), "egm96-180"),
        ] {
            let (_, _, glat, glon, xi, eta) = table[i];
            let site = format!("[window]\nframes = 300\n\n[site]\ngravity_model = {model:?}\n");
            let sub = dir.join(name);
            let cfg = write(&sub, &rig, &rec, &site);
            let (out, session) = solve_session(&cfg);
            let f = fixes(&out);
            assert_eq!(f.len(), 1, "{out:#?}");
            let (x, e) = xi_eta(f[0]);
            let what = format!("{name} at ({lat}, {lon}): {:#}", f[0]);
            assert!((x - xi).abs() < 0.01, "ξ {x} against {xi}: {what}");
            assert!((e - eta).abs() < 0.01, "η {e} against {eta}: {what}");
            let m = &f[0]["deflection_model"];
            assert_eq!(m["model"], name, "{what}");
            assert!((num(m, "xi_arcsec") - xi).abs() < 0.01, "{what}");
            assert!((num(m, "eta_arcsec") - eta).abs() < 0.01, "{what}");
            // The noise-free solve is within 0.05″ of the truth: so is the geodetic position.
            assert!(
                (num(f[0], "lat_geodetic") - glat).abs() * 3600.0 < 0.05,
                "{what}"
            );
            assert!(
                (num(f[0], "lon_geodetic") - glon).abs() * 3600.0 < 0.05,
                "{what}"
            );
            let want_sigma =
                pipeline::gravity::default_sigma_arcsec(if name == "egm96" { 360 } else { 180 });
            assert!(
                (num(m, "sigma_arcsec") - want_sigma).abs() < 1e-12,
                "{what}"
            );
            assert!(f[0].get("deflection").is_none(), "no reference: {what}");
            // The session (rebuilt from the FIX objects, as `starfix session` does) carries
            // the same.
            let s = session.expect("session");
            let (sx, se) = xi_eta(&s);
            assert!((sx - xi).abs() < 0.01 && (se - eta).abs() < 0.01, "{s:#}");
            assert!(s["geodetic_sigma_n_m"].as_f64().is_some(), "{s:#}");
        }
    }
}

/// The rig's NMEA recording with a GGA of `quality` at geodetic (`lat`, `lon`) after every
/// ZDA, received 100 ms after it.
fn with_gga(nmea: &str, lat: f64, lon: f64, quality: u8) -> String {
    let mut out = String::new();
    for line in nmea.lines() {
        out.push_str(line);
        out.push('\n');
        let Some(stamp) = line
            .strip_prefix('(')
            .and_then(|l| l.split_once(')'))
            .map(|(t, _)| t)
        else {
            continue;
        };
        let t: f64 = stamp.parse().expect("stamp");
        let r_us = (t * 1e6).round() as i64 + 100_000;
        let g = protocols::nmea::Gga {
            talker: *b"GN",
            position: protocols::Position {
                second_of_day: Some(((r_us / 1_000_000) % 86_400) as f64),
                lat_deg: lat,
                lon_deg: lon,
                quality,
                satellites: Some(12),
                hdop: Some(0.8),
                altitude_m: Some(120.0),
                geoid_separation_m: Some(-20.0),
            },
        };
        let mut sentence = Vec::new();
        protocols::nmea::encode_gga(&g, 7, &mut sentence).expect("gga");
        let mut rec = Vec::new();
        protocols::stamped::encode(r_us, &sentence, &mut rec).expect("stamped");
        out.push_str(std::str::from_utf8(&rec).expect("ascii"));
    }
    out
}

#[test]
fn gga_at_the_geodetic_truth_measures_the_true_deflection() {
    // A rig whose plumb line is deflected by ξ = 12.3″, η = −7.8″: the astronomical position
    // (what the tracker sees) is the rig's, the geodetic one (what the receiver reports) is
    // φ = Φ − ξ, λ = Λ − η / cos φ.
    let (xi, eta) = (12.3, -7.8);
    let rig = Rig::zenith();
    let glat = rig.lat_deg - xi / 3600.0;
    let glon = rig.lon_deg - eta / 3600.0 / glat.to_radians().cos();
    let red = reducer(BENNETT);
    let mut rec = record(&rig, &red);
    rec.nmea = with_gga(&rec.nmea, glat, glon, 4);
    let dir = scratch("geodetic-gga");
    let cfg = write(&dir, &rig, &rec, "[window]\nframes = 100\n");
    let (out, session) = solve_session(&cfg);
    let f = fixes(&out);
    assert_eq!(f.len(), 3, "{out:#?}");
    for fix in &f {
        let d = &fix["deflection"];
        assert_eq!(d["reference"], "gga", "{fix:#}");
        assert!((num(d, "xi_arcsec") - xi).abs() < 0.02, "{d:#}");
        assert!((num(d, "eta_arcsec") - eta).abs() < 0.02, "{d:#}");
        // RTK fixed at HDOP 0.8: 0.8 × 0.02 m / √2 per axis.
        assert!((num(d, "reference_sigma_m") - 0.8 * 0.02 / 2f64.sqrt()).abs() < 1e-12);
        // Its σ: the astronomical σ without σg (which is most of it with Table 1 specs).
        assert!(
            num(d, "sigma_xi_arcsec") < num(fix, "sigma_n_m") / 30.0,
            "{d:#}"
        );
        assert!(num(d, "sigma_xi_arcsec") > 0.0);
        // A reference only: no geodetic position from a model.
        assert!(fix.get("lat_geodetic").is_none(), "{fix:#}");
        assert!(fix.get("deflection_model").is_none(), "{fix:#}");
    }
    let s = session.expect("session");
    assert_eq!(s["deflection"]["reference"], "gga", "{s:#}");
    assert!(
        (num(&s["deflection"], "xi_arcsec") - xi).abs() < 0.02,
        "{s:#}"
    );
    assert_eq!(s["station"], 1);
}

#[test]
fn gga_without_a_fix_or_turned_off_gives_no_deflection() {
    let rig = Rig::zenith();
    let red = reducer(BENNETT);
    let mut rec = record(&rig, &red);
    let nmea = rec.nmea.clone();
    for (quality, site) in [
        (0, "[site]\ngga_reference = true\n"),
        (6, "[site]\ngga_reference = true\n"),
        // Turned off, with no other key: no reference, so no measured deflection. (A `[site]`
        // with no model and no reference is the configured deflection 0, 0, as it always was.)
        (1, "[site]\ngga_reference = false\n"),
    ] {
        rec.nmea = with_gga(&nmea, 35.0, 50.0, quality);
        let dir = scratch(&format!("geodetic-gga-q{quality}"));
        let cfg = write(
            &dir,
            &rig,
            &rec,
            &format!("[window]\nframes = 300\n\n{site}"),
        );
        let out = solve(&cfg);
        let f = fixes(&out);
        assert_eq!(f.len(), 1, "{out:#?}");
        let keys: &[&str] = if quality == 1 {
            &["deflection"]
        } else {
            &[
                "deflection",
                "deflection_model",
                "lat_geodetic",
                "geodetic_sigma_n_m",
            ]
        };
        for k in keys {
            assert!(
                f[0].get(k).is_none(),
                "quality {quality}: {k} in {:#}",
                f[0]
            );
        }
    }
}

#[test]
fn site_reference_and_configured_deflection() {
    let rig = Rig::zenith();
    let red = reducer(BENNETT);
    let rec = record(&rig, &red);
    let dir = scratch("geodetic-site");
    let cfg = write(
        &dir,
        &rig,
        &rec,
        "[window]\nframes = 300\n\n[site]\ndeflection_xi_arcsec = 3.0\n\
         deflection_eta_arcsec = -4.0\nmodel_sigma_arcsec = 0.5\n\
         geodetic_lat_deg = 34.999\ngeodetic_lon_deg = 50.001\ngeodetic_sigma_m = 2.0\n",
    );
    let out = solve(&cfg);
    let f = fixes(&out);
    assert_eq!(f.len(), 1, "{out:#?}");
    let m = &f[0]["deflection_model"];
    assert_eq!(m["model"], "config");
    assert_eq!((num(m, "xi_arcsec"), num(m, "sigma_arcsec")), (3.0, 0.5));
    let (x, e) = xi_eta(f[0]);
    assert!((x - 3.0).abs() < 1e-6 && (e + 4.0).abs() < 1e-3, "{x} {e}");
    let d = &f[0]["deflection"];
    assert_eq!(d["reference"], "site");
    assert!((num(d, "xi_arcsec") - 3.6).abs() < 0.05, "{d:#}");
    let eta = -3.6 * 34.999f64.to_radians().cos();
    assert!((num(d, "eta_arcsec") - eta).abs() < 0.05, "{d:#}");
    assert_eq!(num(d, "reference_sigma_m"), 2.0);
}

#[test]
fn egm96_geodetic_sigma_against_gravity_ug() {
    // Only σg = 50 µg (≈ 10.3″, ≈ 319 m): the model's own σ replaces it.
    let rig = Rig::zenith();
    let red = reducer(BENNETT);
    let rec = record(&rig, &red);
    let dir = scratch("geodetic-sigma");
    let cfg = write(
        &dir,
        &rig,
        &rec,
        "[window]\nframes = 300\n\n[errors]\ntracker_cross_arcsec = 0.0\n\
         tracker_roll_arcsec = 0.0\naccel_ug = 0.0\nalignment_deg = 0.0\ngravity_ug = 50.0\n\
         clock_s = 0.0\n\n[site]\ngravity_model = \"egm96\"\n",
    );
    let out = solve(&cfg);
    let f = fixes(&out);
    assert_eq!(f.len(), 1, "{out:#?}");
    let astro = num(f[0], "sigma_n_m");
    assert!((astro - 50e-6 * 6_378_137.0).abs() < 1.0, "{astro}");
    for k in ["geodetic_sigma_n_m", "geodetic_sigma_e_m"] {
        let g = num(f[0], k);
        assert!(g > 15.0 && g < 0.8 * astro, "{k} {g} against σg's {astro}");
        // 4.0″ of EGM96 at R = 6378137 m.
        assert!((g - 4.0 * 6_378_137.0 * fusion::units::ARCSEC).abs() < 0.5);
    }
    // The budget's view of the same (what `starfix budget` can print).
    let g = pipeline::gravity::geodetic_sigma_m([astro, astro], [astro, astro], 4.0);
    assert!(
        (g[0] - num(f[0], "geodetic_sigma_n_m")).abs() < 0.5,
        "{g:?}"
    );
}
