//! The paper's Table 2 from its Table 1 (NOTES §5): analytic rows within 1 %, Monte Carlo
//! (10 000 runs, through the averaging and solve code) within 3 % of the analytic values.

use fusion::budget::{self, Row};
use fusion::covariance::{Averaging, ErrorSpec, Rig};
use fusion::solver::Mount;
use fusion::tilt::Tilt;
use fusion::units::ARCSEC;

/// Table 1: φ = 35°, λ = 50°, level rig, tracker at the zenith, azimuth 0, one frame.
fn table1_rig() -> Rig {
    Rig {
        lat: 35f64.to_radians(),
        lon: 50f64.to_radians(),
        azimuth: 0.0,
        tilt: Tilt::from_degrees(0.0, 0.0),
        mount: Mount::zenith(),
    }
}

const ONE: Averaging = Averaging {
    frames: 1,
    samples: 1,
};

/// Table 2, analytical columns: (source, σN m, σE m).
const TABLE2: [(&str, f64, f64); 7] = [
    ("accelerometer", 637.0, 637.0),
    ("alignment", 1112.0, 1112.0),
    ("tracker_cross", 463.0, 463.0),
    ("tracker_roll", 0.0, 0.0),
    ("gravity", 319.0, 319.0),
    ("clock", 0.0, 190.0),
    ("all", 1399.0, 1412.0),
];

fn close(got: f64, want: f64, rel: f64, what: &str) {
    if want == 0.0 {
        // A zero of the table: the solve must give (numerically) nothing, not metres.
        assert!(got.abs() < 1e-3, "{what}: {got} m, want 0");
    } else {
        assert!(
            (got - want).abs() <= rel * want,
            "{what}: {got:.2} m, want {want} ± {:.0} %",
            rel * 100.0
        );
    }
}

fn rows() -> Vec<Row> {
    budget::analytic(&table1_rig(), &ErrorSpec::paper_table1(), ONE).unwrap()
}

#[test]
fn analytic_rows_match_table2_within_one_percent() {
    let rows = rows();
    assert_eq!(rows.len(), TABLE2.len());
    for (row, (name, n, e)) in rows.iter().zip(TABLE2) {
        assert_eq!(row.name(), name);
        close(row.sigma_n_m, n, 0.01, &format!("{name} N"));
        close(row.sigma_e_m, e, 0.01, &format!("{name} E"));
    }
}

#[test]
fn analytic_total_is_equations_21_and_22() {
    // σφ² = σe² + σc² + (σa² + σg²)/γ² (21); σN = RE σφ, σE² = σN² + RE² cos²φ ωe² σT² (22).
    let re = 6_378_137.0;
    let var_phi = 0.01f64.to_radians().powi(2)
        + (15.0 * ARCSEC).powi(2)
        + (100e-6f64).powi(2)
        + (50e-6f64).powi(2);
    let sigma_n = re * var_phi.sqrt();
    // ωe: one sidereal rotation per 86164.0905 s (a textbook value, not the code's constant).
    let omega = std::f64::consts::TAU / 86_164.090_5;
    let sigma_e = (sigma_n.powi(2) + (re * 35f64.to_radians().cos() * omega * 0.5).powi(2)).sqrt();
    let all = rows().pop().unwrap();
    assert!(
        (all.sigma_n_m - sigma_n).abs() < 1e-6 * sigma_n,
        "{}",
        all.sigma_n_m
    );
    assert!(
        (all.sigma_e_m - sigma_e).abs() < 1e-6 * sigma_e,
        "{}",
        all.sigma_e_m
    );
}

#[test]
fn monte_carlo_of_10000_runs_within_three_percent() {
    let rows =
        budget::with_monte_carlo(&table1_rig(), &ErrorSpec::paper_table1(), ONE, 10_000, 2026)
            .unwrap();
    for row in &rows {
        let (n, e) = row.mc.unwrap();
        close(n, row.sigma_n_m, 0.03, &format!("{} MC N", row.name()));
        close(e, row.sigma_e_m, 0.03, &format!("{} MC E", row.name()));
    }
    // And the Monte Carlo against the paper's statistical columns (its own 10 000 runs):
    // 3 % covers two independent estimates (each ~0.7 % 1σ) and the paper's rounding.
    let paper_mc = [
        (640.0, 636.0),
        (1110.0, 1123.0),
        (461.0, 466.0),
        (0.0, 0.0),
        (318.0, 319.0),
        (0.0, 192.0),
        (1402.0, 1416.0),
    ];
    for (row, (n, e)) in rows.iter().zip(paper_mc) {
        let (gn, ge) = row.mc.unwrap();
        close(gn, n, 0.03, &format!("{} MC vs paper N", row.name()));
        close(ge, e, 0.03, &format!("{} MC vs paper E", row.name()));
    }
}

#[test]
fn monte_carlo_is_deterministic_for_a_seed() {
    let a =
        budget::with_monte_carlo(&table1_rig(), &ErrorSpec::paper_table1(), ONE, 200, 7).unwrap();
    let b =
        budget::with_monte_carlo(&table1_rig(), &ErrorSpec::paper_table1(), ONE, 200, 7).unwrap();
    assert_eq!(a, b);
}
