//! White noise at the paper's σc = 15″, σb = 100″, σa = 100 µg (Table 1): the scatter of the
//! fixes matches the reported σ within 15 % and the average NEES in (north, east) lies in
//! [1.5, 2.6] (issue 4). Bias terms (alignment, gravity, clock) are configured zero since
//! none is simulated, so the reported covariance is the white part.
//!
//! **Why 200 windows, not the 40.** Over n windows the RMS/σ ratio of one axis has
//! a sampling sd of 1/√(2n) even when σ is exact: 0.112 at n = 40, so a 15 % band is only
//! 1.34 sd and an honest covariance fails it ~18 % of the time per axis (NEES in
//! [1.5, 2.6]: sd 2/√n = 0.32, ~9 %). Measured (h9, seeds 1–200 of this rig, 40 windows
//! each): 65 of 200 seeds failed some check; over all 8000 windows the variance ratio
//! (RMS/σ)² was 1.006 ± 0.016 north and 1.004 ± 0.016 east, mean NEES 2.010 — the reported
//! σ is honest and the seed-1 failure (east RMS/σ 1.26) was sampling, not an unmodelled
//! error (tracker times are device stamps, so σT does not enter here). At n = 200 the sd
//! is 0.050 (15 % = 3 sd) and the NEES sd 0.14: an honest σ fails with probability ≈ 0.6 %,
//! while a σ understated by 25 % fails with probability > 97 %. The seed is `Rig`'s
//! default (1), fixed before looking at the result.

use fusion::covariance::EARTH_RADIUS_M;
use fusion::sky::Refraction;
use nalgebra::{Matrix2, Vector2};
use starfix_testkit::{fixes, record, reducer, scratch, solve, write, Rig};

const WINDOWS: usize = 200;
const FRAMES: usize = 100;

#[test]
fn scatter_matches_sigma_and_nees_is_consistent() {
    let mut rig = Rig::zenith();
    rig.frames = WINDOWS * FRAMES;
    rig.sigma_cross_arcsec = 15.0;
    rig.sigma_roll_arcsec = 100.0;
    rig.sigma_accel_ug = 100.0;
    // Fixed a priori (the module doc), not chosen after a run.
    rig.seed = 1;
    let red = reducer(Refraction::Bennett {
        pressure_kpa: 101.0,
        temperature_c: 10.0,
    });
    let rec = record(&rig, &red);
    let dir = scratch("noise");
    let extra = format!(
        "[window]\nframes = {FRAMES}\n\n[errors]\ntracker_cross_arcsec = 15.0\ntracker_roll_arcsec = 100.0\naccel_ug = 100.0\nalignment_deg = 0.0\ngravity_ug = 0.0\nclock_s = 0.0\n"
    );
    let cfg = write(&dir, &rig, &rec, &extra);
    let out = solve(&cfg);
    let f = fixes(&out);
    assert_eq!(f.len(), WINDOWS, "{out:#?}");

    let lat0 = rig.lat_deg.to_radians();
    let (mut sn, mut se, mut sig_n, mut sig_e, mut nees) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for fix in &f {
        let lat = fix["lat"].as_f64().expect("lat").to_radians();
        let lon = fix["lon"].as_f64().expect("lon").to_radians();
        let dn = (lat - lat0) * EARTH_RADIUS_M;
        let de = (lon - rig.lon_deg.to_radians()) * EARTH_RADIUS_M * lat0.cos();
        let c: Vec<f64> = fix["cov"]
            .as_array()
            .expect("cov")
            .iter()
            .map(|v| v.as_f64().expect("number"))
            .collect();
        let p = Matrix2::new(c[0], c[1], c[3], c[4]);
        let e = Vector2::new(dn, de);
        nees += (e.transpose() * p.try_inverse().expect("invertible") * e)[(0, 0)];
        sn += dn * dn;
        se += de * de;
        sig_n += fix["sigma_n_m"].as_f64().expect("sigma_n_m");
        sig_e += fix["sigma_e_m"].as_f64().expect("sigma_e_m");
        assert_eq!(fix["rejected"], 0, "{fix:#}");
    }
    let n = f.len() as f64;
    let (rms_n, rms_e) = ((sn / n).sqrt(), (se / n).sqrt());
    let (sig_n, sig_e) = (sig_n / n, sig_e / n);
    let nees = nees / n;
    eprintln!("rms N {rms_n:.2} m vs σ {sig_n:.2} m; rms E {rms_e:.2} m vs σ {sig_e:.2} m; NEES {nees:.3}");
    // The paper's σc = 15″ alone gives 463 m per frame (Table 2); over 100 frames plus tilt
    // noise the reported σ must be tens of metres — guard against a degenerate covariance.
    assert!(sig_n > 10.0 && sig_n < 200.0, "{sig_n}");
    assert!(
        (rms_n / sig_n - 1.0).abs() <= 0.15,
        "north {rms_n} vs {sig_n}"
    );
    assert!(
        (rms_e / sig_e - 1.0).abs() <= 0.15,
        "east {rms_e} vs {sig_e}"
    );
    assert!((1.5..=2.6).contains(&nees), "NEES {nees}");
}
