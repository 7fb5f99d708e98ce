//! fusion::gravity against NGA's published EGM96 values and GeographicLib's `Gravity`.
//!
//! The reference file (fusion/tests/data/gravity_reference.txt) is GeographicLib's output on
//! the bundled model, made by scripts/gravity_reference.py; the `live_` tests run `Gravity`
//! itself when it is on PATH (Debian's geographiclib-tools) and say so when it is not.

use fusion::gravity::{to_cof, Coefficients, Deflection, GravityError, GravityModel};
use proptest::prelude::*;
use std::io::Write;
use std::process::{Command, Stdio};

const EGM: &str = include_str!("../../data/gravity/egm96.egm");
const COF: &[u8] = include_bytes!("../../data/gravity/egm96.egm.cof");
const REFERENCE: &str = include_str!("data/gravity_reference.txt");

fn egm96() -> GravityModel {
    GravityModel::parse("egm96", EGM, COF).expect("bundled EGM96")
}

/// (tag, lat, lon, h or NaN, values) of the reference file.
fn reference(tag: &str) -> Vec<(f64, f64, f64, Vec<f64>)> {
    REFERENCE
        .lines()
        .filter(|l| l.split_whitespace().next() == Some(tag))
        .map(|l| {
            let v: Vec<f64> = l
                .split_whitespace()
                .skip(1)
                .map(|x| x.parse().unwrap())
                .collect();
            if tag.starts_with('H') {
                (v[0], v[1], f64::NAN, v[2..].to_vec())
            } else {
                (v[0], v[1], v[2], v[3..].to_vec())
            }
        })
        .collect()
}

/// Max |Δξ|, |Δη| of `model` over the reference lines `tag`.
fn max_deflection_error(model: &GravityModel, tag: &str) -> (f64, f64, usize) {
    let rows = reference(tag);
    let (mut dxi, mut deta) = (0.0f64, 0.0f64);
    for (lat, lon, h, want) in &rows {
        let d = model.deflection(*lat, *lon, *h);
        let (ex, ee) = (
            (d.xi_arcsec - want[0]).abs(),
            (d.eta_arcsec - want[1]).abs(),
        );
        assert!(
            ex <= 1e-3 && ee <= 1e-3,
            "{tag} ({lat}, {lon}, {h}): ours {d:?}, GeographicLib {want:?}"
        );
        dxi = dxi.max(ex);
        deta = deta.max(ee);
    }
    (dxi, deta, rows.len())
}

#[test]
fn nga_f477_geoid_heights() {
    // NGA's EGM96 synthesis program F477, its test output `outintpt.dat` (m).
    let nga = [
        (38.6281550, 269.7791550, -31.628),
        (-14.6212170, 305.0211140, -2.969),
        (46.8743190, 102.4487290, -43.575),
        (-23.6174460, 133.8747120, 15.871),
        (38.6254730, 359.9995000, 50.066),
        (-0.4667440, 0.0023000, 17.329),
    ];
    let model = egm96();
    let mut worst = 0.0f64;
    for (lat, lon, want) in nga {
        let got = model.geoid_height(lat, lon);
        assert!(
            (got - want).abs() < 0.01,
            "({lat}, {lon}): {got} vs NGA {want}"
        );
        worst = worst.max((got - want).abs());
    }
    eprintln!("NGA F477: max |ΔN| = {:.4} m", worst);
}

#[test]
fn deflections_match_geographiclib_at_degree_360() {
    let model = egm96();
    assert_eq!(
        (model.max_degree(), model.name(), model.id()),
        (360, "egm96", "EGM96CR6")
    );
    let (dxi, deta, n) = max_deflection_error(&model, "A");
    assert!(n >= 1000, "{n} points");
    eprintln!("degree 360, {n} points: max |Δξ| = {dxi:.2e}″, max |Δη| = {deta:.2e}″");
}

#[test]
fn truncated_at_180_matches_geographiclib_nmax_180() {
    let model = egm96().truncate(180);
    assert_eq!(model.max_degree(), 180);
    let (dxi, deta, n) = max_deflection_error(&model, "N180");
    eprintln!("degree 180, {n} points: max |Δξ| = {dxi:.2e}″, max |Δη| = {deta:.2e}″");
    let worst = max_height_error(&model, "H180");
    eprintln!("degree 180 geoid heights: max |ΔN| = {worst:.2e} m");
}

fn max_height_error(model: &GravityModel, tag: &str) -> f64 {
    let mut worst = 0.0f64;
    for (lat, lon, _, want) in reference(tag) {
        let got = model.geoid_height(lat, lon);
        assert!(
            (got - want[0]).abs() < 1e-4,
            "{tag} ({lat}, {lon}): {got} vs {}",
            want[0]
        );
        worst = worst.max((got - want[0]).abs());
    }
    worst
}

#[test]
fn geoid_heights_match_geographiclib() {
    let worst = max_height_error(&egm96(), "H");
    eprintln!("degree 360 geoid heights: max |ΔN| = {worst:.2e} m");
}

#[test]
fn poles_and_antimeridian_are_consistent() {
    let model = egm96();
    // ±180 is one meridian.
    for lat in [-60.0, 0.0, 45.0] {
        let (a, b) = (
            model.deflection(lat, 180.0, 0.0),
            model.deflection(lat, -180.0, 0.0),
        );
        assert!(
            (a.xi_arcsec - b.xi_arcsec).abs() < 1e-9 && (a.eta_arcsec - b.eta_arcsec).abs() < 1e-9
        );
    }
    // At a pole the frame turns with the longitude: (ξ, η) at λ + 180° is −(ξ, η) at λ.
    let (a, b) = (
        model.deflection(90.0, 30.0, 0.0),
        model.deflection(90.0, -150.0, 0.0),
    );
    assert!((a.xi_arcsec + b.xi_arcsec).abs() < 1e-9 && (a.eta_arcsec + b.eta_arcsec).abs() < 1e-9);
    // Bad input is NaN, not a panic.
    for (lat, lon, h) in [
        (90.5, 0.0, 0.0),
        (f64::NAN, 0.0, 0.0),
        (0.0, f64::INFINITY, 0.0),
        (0.0, 0.0, f64::NAN),
    ] {
        let d = model.deflection(lat, lon, h);
        assert!(d.xi_arcsec.is_nan() && d.eta_arcsec.is_nan());
    }
    assert!(model.geoid_height(-91.0, 0.0).is_nan());
}

// ---------------------------------------------------------------------------------------------
// A model of one's own: deterministic coefficients, in either normalisation.

/// Deterministic pseudo-random numbers in [−1, 1) (a 64-bit LCG; no dependency on rand's
/// algorithm choices).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// A fully normalised set of degree `n`: C(2,0) and C(2,2), S(2,2) near the Earth's, the rest
/// random with Kaula's rule of thumb, RMS 10⁻⁵/n² per coefficient (EGM96's own decay to
/// within a factor of about two up to degree 360). C(0,0) = C(1,·) = 0.
fn synthetic(n: usize, seed: u64) -> Coefficients {
    let mut rng = Lcg(seed);
    let rms = |d: usize| {
        if d < 2 {
            0.0
        } else {
            1e-5 / (d * d) as f64 * 3f64.sqrt()
        }
    };
    let mut c = Vec::new();
    let mut s = Vec::new();
    for m in 0..=n {
        for d in m..=n {
            c.push(rng.next() * rms(d));
            if m > 0 {
                s.push(rng.next() * rms(d));
            }
        }
    }
    c[2] = -4.841653717e-4;
    Coefficients::new(n, n, c, s).unwrap()
}

/// The same set in Schmidt normalisation: C̃ = C̄ √(2n+1).
fn to_schmidt(full: &Coefficients) -> Coefficients {
    let n = full.max_degree();
    let (mut c, mut s) = (Vec::new(), Vec::new());
    for m in 0..=full.max_order() {
        for d in m..=n {
            let k = ((2 * d + 1) as f64).sqrt();
            c.push(full.c(d, m) * k);
            if m > 0 {
                s.push(full.s(d, m) * k);
            }
        }
    }
    Coefficients::new(n, full.max_order(), c, s).unwrap()
}

fn egm_text(id: &str, norm: &str) -> String {
    format!(
        "EGMF-1\nName test\nModelRadius 6378136.3\nModelMass 3986004.415e8\n\
         AngularVelocity 7292115e-11\nReferenceRadius 6378137\nReferenceMass 3986004.418e8\n\
         Flattening 1/298.257223563\nHeightOffset -0.53\nCorrectionMultiplier 0.01\n\
         Normalization {norm}\nByteOrder Little\nID {id}\n"
    )
}

#[test]
fn schmidt_and_full_normalisations_agree() {
    let full = synthetic(40, 7);
    let corr = synthetic(12, 9);
    let id = *b"SYNTH040";
    let a = GravityModel::parse(
        "full",
        &egm_text("SYNTH040", "Full"),
        &to_cof(&id, &full, Some(&corr)),
    )
    .unwrap();
    let b = GravityModel::parse(
        "schmidt",
        &egm_text("SYNTH040", "Schmidt"),
        &to_cof(&id, &to_schmidt(&full), Some(&to_schmidt(&corr))),
    )
    .unwrap();
    for (lat, lon, h) in [
        (0.0, 0.0, 0.0),
        (47.3, 8.5, 2000.0),
        (-89.99, 120.0, -100.0),
        (90.0, 0.0, 0.0),
        (12.0, 180.0, 0.0),
    ] {
        let (da, db) = (a.deflection(lat, lon, h), b.deflection(lat, lon, h));
        assert!((da.xi_arcsec - db.xi_arcsec).abs() < 1e-9, "{da:?} {db:?}");
        assert!(
            (da.eta_arcsec - db.eta_arcsec).abs() < 1e-9,
            "{da:?} {db:?}"
        );
        assert!((a.geoid_height(lat, lon) - b.geoid_height(lat, lon)).abs() < 1e-9);
    }
}

// ---------------------------------------------------------------------------------------------
// Bad files.

fn small() -> (String, Vec<u8>) {
    let id = *b"SYNTH004";
    (
        egm_text("SYNTH004", "Full"),
        to_cof(&id, &synthetic(4, 1), None),
    )
}

fn metadata_err(text: &str) -> String {
    match GravityModel::parse("bad", text, &small().1) {
        Err(e @ GravityError::Metadata { .. }) => e.to_string(),
        other => panic!("expected a metadata error, got {other:?}"),
    }
}

fn cof_err(bytes: &[u8]) -> String {
    match GravityModel::parse("bad", &small().0, bytes) {
        Err(e @ GravityError::Coefficients { .. }) => e.to_string(),
        other => panic!("expected a coefficient error, got {other:?}"),
    }
}

#[test]
fn bad_files_are_errors_naming_the_file_and_the_reason() {
    let (text, cof) = small();
    assert!(GravityModel::parse("ok", &text, &cof).is_ok());

    let e = metadata_err(&text.replace("EGMF-1", "EGMX-1"));
    assert!(
        e.starts_with("bad.egm: line 1:") && e.contains("EGMF-1 signature"),
        "{e}"
    );
    let e = metadata_err(&text.replace("EGMF-1", "EGMF-2"));
    assert!(e.contains("unknown version EGMF-2"), "{e}");
    let e = metadata_err(&text.replace("Normalization Full", "Normalization Partial"));
    assert!(
        e.starts_with("bad.egm: line 11:") && e.contains("Normalization \"Partial\""),
        "{e}"
    );
    let e = metadata_err(&text.replace("ByteOrder Little", "ByteOrder Big"));
    assert!(e.contains("ByteOrder \"Big\""), "{e}");
    let e = metadata_err(&text.replace("ModelRadius 6378136.3", "ModelRadius six"));
    assert!(
        e.contains("line 3: ModelRadius \"six\" is not a finite number"),
        "{e}"
    );
    let e = metadata_err(&text.replace("ModelMass 3986004.415e8\n", ""));
    assert!(e.contains("ModelMass is missing"), "{e}");
    let e = metadata_err(&text.replace("ID SYNTH004", "ID SYNTH"));
    assert!(e.contains("ID \"SYNTH\" is not 8 characters"), "{e}");
    let e = metadata_err(&text.replace("Flattening 1/298.257223563", "Flattening 1/0"));
    assert!(e.contains("Flattening"), "{e}");
    // Unknown keys and comments are skipped; DynamicalFormFactor may replace Flattening.
    let alt = text
        .replace("Name test", "Name test # a comment\nColour blue")
        .replace(
            "Flattening 1/298.257223563",
            "DynamicalFormFactor 0.00108262982131",
        );
    let (m, n) = (
        GravityModel::parse("alt", &alt, &cof).unwrap(),
        GravityModel::parse("ok", &text, &cof).unwrap(),
    );
    let (f1, f2) = (m.reference().flattening(), n.reference().flattening());
    assert!((f1 - f2).abs() < 1e-12, "{f1} {f2}");

    let mut wrong_id = cof.clone();
    wrong_id[..8].copy_from_slice(b"SYNTH005");
    let e = cof_err(&wrong_id);
    assert!(
        e.starts_with("bad.egm.cof:") && e.contains("ID \"SYNTH005\" does not match"),
        "{e}"
    );
    let e = cof_err(&cof[..cof.len() - 3]);
    assert!(e.contains("truncated"), "{e}");
    let e = cof_err(&cof[..20]);
    assert!(e.contains("truncated"), "{e}");
    let e = cof_err(&cof[..4]);
    assert!(e.contains("too short"), "{e}");
    let mut trailing = cof.clone();
    trailing.push(0);
    let e = cof_err(&trailing);
    assert!(e.contains("1 bytes follow the correction set"), "{e}");
    let mut bad_nm = cof.clone();
    bad_nm[12..16].copy_from_slice(&7i32.to_le_bytes()); // M = 7 > N = 4
    let e = cof_err(&bad_nm);
    assert!(e.contains("bad degree and order N = 4, M = 7"), "{e}");
    let mut huge = cof.clone();
    huge[8..12].copy_from_slice(&i32::MAX.to_le_bytes());
    huge[12..16].copy_from_slice(&i32::MAX.to_le_bytes());
    let e = cof_err(&huge);
    assert!(e.contains("truncated") || e.contains("too large"), "{e}");
    let mut c00 = cof.clone();
    c00[16..24].copy_from_slice(&1.0f64.to_le_bytes());
    assert!(cof_err(&c00).contains("C(0,0)"));
    let mut nan = cof.clone();
    nan[24..32].copy_from_slice(&f64::NAN.to_le_bytes());
    assert!(cof_err(&nan).contains("not finite"));
}

proptest! {
    #[test]
    fn arbitrary_cof_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = GravityModel::parse("p", &small().0, &bytes);
    }

    #[test]
    fn mutated_cof_never_panics(pos in 0usize..200, val in any::<u8>(), cut in 0usize..400) {
        let (text, mut cof) = small();
        let p = pos % cof.len();
        cof[p] = val;
        cof.truncate(cut.max(8));
        if let Ok(m) = GravityModel::parse("p", &text, &cof) {
            let _: Deflection = m.deflection(10.0, 20.0, 0.0);
        }
    }

    #[test]
    fn arbitrary_metadata_never_panics(text in "\\PC{0,300}", keep in any::<bool>()) {
        let body = if keep { format!("EGMF-1\n{text}") } else { text };
        let _ = GravityModel::parse("p", &body, &small().1);
    }
}

// ---------------------------------------------------------------------------------------------
// GeographicLib live.

/// Says that `Gravity` was not run and why, on stderr itself (the harness captures
/// `eprintln!` of passing tests), or fails under `STARFIX_REQUIRE_GRAVITY=1` (`.ci/run`, which
/// installs it).
fn not_run(why: &str) {
    assert!(
        std::env::var_os("STARFIX_REQUIRE_GRAVITY").is_none_or(|v| v != "1"),
        "STARFIX_REQUIRE_GRAVITY=1 but GeographicLib's Gravity cannot run: {why}"
    );
    let _ = writeln!(
        std::io::stderr(),
        "GeographicLib's Gravity was not run ({why}): install geographiclib-tools"
    );
}

/// `Gravity` with `args` on `input`, or None (and why, printed) when it is not installed.
fn gravity(args: &[&str], input: &str) -> Option<Vec<Vec<f64>>> {
    let mut child = match Command::new("Gravity")
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
    {
        Ok(c) => c,
        Err(e) => {
            not_run(&e.to_string());
            return None;
        }
    };
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "Gravity {args:?} failed");
    Some(
        String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
            .collect(),
    )
}

/// Compares ξ (when `xi`) and η with `Gravity -A`.
fn compare_live(model: &GravityModel, dir: &str, name: &str, points: &[(f64, f64, f64)], xi: bool) {
    let input: String = points
        .iter()
        .map(|(a, b, c)| format!("{a} {b} {c}\n"))
        .collect();
    let Some(rows) = gravity(&["-d", dir, "-n", name, "-A", "-p", "9"], &input) else {
        return;
    };
    assert_eq!(rows.len(), points.len());
    let mut worst = 0.0f64;
    for (&(lat, lon, h), row) in points.iter().zip(&rows) {
        let d = model.deflection(lat, lon, h);
        let dxi = if xi {
            (d.xi_arcsec - row[1]).abs()
        } else {
            0.0
        };
        let deta = (d.eta_arcsec - row[2]).abs();
        assert!(
            dxi <= 1e-3 && deta <= 1e-3,
            "{name} ({lat}, {lon}, {h}): ours {d:?}, GeographicLib {row:?}"
        );
        worst = worst.max(dxi).max(deta);
    }
    eprintln!(
        "{name}: {} points agree with GeographicLib's Gravity, max |Δ| = {worst:.1e}″",
        points.len()
    );
}

const LIVE_POINTS: [(f64, f64, f64); 6] = [
    (46.55, 7.98, 2000.0),
    (-33.9, 18.4, 0.0),
    (89.95, -45.0, 0.0),
    (-89.999, 10.0, -100.0),
    (0.5, 179.9999999, 0.0),
    (90.0, 60.0, 0.0),
];

#[test]
fn live_geographiclib_on_the_bundled_model() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/gravity");
    compare_live(&egm96(), dir, "egm96", &LIVE_POINTS, true);
}

#[test]
fn live_geographiclib_on_synthetic_models() {
    if Command::new("Gravity").arg("--version").output().is_err() {
        not_run("not on PATH");
        return;
    }
    let dir = std::env::temp_dir().join(format!("starfix-gravity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let dir_s = dir.to_str().unwrap();
    // Degree 2190 near the poles (where the Legendre functions underflow without scaling), and
    // a Schmidt-normalised model: there only η is compared, because GeographicLib removes the
    // normal zonals as fully normalised whatever the file's Normalization (its ξ is then off by
    // the normal potential's J₂ term, ~100″), while ours are removed in the file's own
    // normalisation (schmidt_and_full_normalisations_agree).
    let sets = [
        ("synth2190", "SYN02190", "Full", synthetic(2190, 3), true),
        (
            "synthschmidt",
            "SYNSCHMI",
            "Schmidt",
            to_schmidt(&synthetic(60, 5)),
            false,
        ),
    ];
    for (name, id, norm, set, xi) in sets {
        let text = egm_text(id, norm);
        let id8: [u8; 8] = id.as_bytes().try_into().unwrap();
        let cof = to_cof(&id8, &set, None);
        std::fs::write(dir.join(format!("{name}.egm")), &text).unwrap();
        std::fs::write(dir.join(format!("{name}.egm.cof")), &cof).unwrap();
        let model = GravityModel::parse(name, &text, &cof).unwrap();
        compare_live(&model, dir_s, name, &LIVE_POINTS, xi);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
