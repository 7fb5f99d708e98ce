//! `starfix budget` end to end: the real binary on the paper's Table 1 rig must print the
//! rows of Table 2 (docs/interface.md JSON shape), and configuration errors must exit 78.

use std::process::Command;

use serde_json::Value;

use crate::support::TABLE1_RIG as RIG;

/// Table 2 of the paper, analytical σN, σE (m).
const TABLE2: [(&str, f64, f64); 7] = [
    ("accelerometer", 637.0, 637.0),
    ("alignment", 1112.0, 1112.0),
    ("tracker_cross", 463.0, 463.0),
    ("tracker_roll", 0.0, 0.0),
    ("gravity", 319.0, 319.0),
    ("clock", 0.0, 190.0),
    ("all", 1399.0, 1412.0),
];

fn write(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("starfix-budget-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn budget(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_starfix"))
        .arg("budget")
        .args(args)
        .output()
        .unwrap()
}

/// `starfix budget --json --plot PLOT` on `cfg`: must succeed; the JSON it printed.
fn json_and_plot(cfg: &std::path::Path, plot: &std::path::Path) -> Value {
    let out = budget(&[
        "--config",
        cfg.to_str().unwrap(),
        "--json",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn check(got: f64, want: f64, rel: f64, what: &str) {
    if want == 0.0 {
        assert!(got.abs() < 1e-3, "{what}: {got}");
    } else {
        assert!((got - want).abs() <= rel * want, "{what}: {got} vs {want}");
    }
}

#[test]
fn json_rows_are_table_2() {
    // Other sections may be present: budget needs only [mount], [errors], [budget].
    let cfg = write(
        "rig.toml",
        &format!(
            "{RIG}\n[refraction]\nmodel = \"none\"\npressure_kpa = 101.0\ntemperature_c = 10.0\n"
        ),
    );
    let out = budget(&[
        "--config",
        cfg.to_str().unwrap(),
        "--json",
        "--monte-carlo",
        "10000",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 1, "one JSON object: {text}");
    let v: Value = serde_json::from_str(&text).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 7);
    for (row, (name, n, e)) in rows.iter().zip(TABLE2) {
        assert_eq!(row["source"], name);
        let f = |k: &str| row[k].as_f64().unwrap_or_else(|| panic!("{name}: no {k}"));
        check(f("sigma_n_m"), n, 0.01, &format!("{name} N"));
        check(f("sigma_e_m"), e, 0.01, &format!("{name} E"));
        check(
            f("mc_sigma_n_m"),
            f("sigma_n_m"),
            0.03,
            &format!("{name} MC N"),
        );
        check(
            f("mc_sigma_e_m"),
            f("sigma_e_m"),
            0.03,
            &format!("{name} MC E"),
        );
    }
}

#[test]
fn without_monte_carlo_there_are_no_mc_fields_and_plots_are_written() {
    let cfg = write("rig2.toml", RIG);
    let svg = cfg.with_file_name("fig5.svg");
    let png = cfg.with_file_name("fig5.png");
    for plot in [&svg, &png] {
        let v = json_and_plot(&cfg, plot);
        for row in v["rows"].as_array().unwrap() {
            assert!(row.get("mc_sigma_n_m").is_none() && row.get("mc_sigma_e_m").is_none());
        }
        assert!(std::fs::metadata(plot).unwrap().len() > 1000);
    }
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
    // The readable table names every row.
    let out = budget(&["--config", cfg.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    for (name, _, _) in TABLE2 {
        assert!(text.contains(name), "{text}");
    }
}

/// `(attributes, text)` of every `<text>` element of an SVG written by plotters.
fn svg_texts(svg: &str) -> Vec<(&str, &str)> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let (attrs, rest) = t.split_once('>')?;
            Some((attrs, rest.split_once("</text>")?.0.trim()))
        })
        .collect()
}

/// The points of every polyline drawn with `stroke-width="w"`.
fn svg_polylines(svg: &str, w: u32) -> Vec<Vec<(f64, f64)>> {
    let mark = format!("stroke-width=\"{w}\" points=\"");
    svg.split("<polyline")
        .filter_map(|p| {
            let pts = p.split_once(mark.as_str())?.1.split_once('"')?.0;
            Some(
                pts.split_whitespace()
                    .filter_map(|xy| {
                        let (x, y) = xy.split_once(',')?;
                        Some((x.parse().ok()?, y.parse().ok()?))
                    })
                    .collect(),
            )
        })
        .collect()
}

#[test]
fn the_plot_of_a_long_window_shows_the_attitude_dependence() {
    // Issue 15: over 300 frames the curves sit at ~1.16 km with a few per cent of attitude
    // dependence; on an axis from 0 they were flat lines under the legend.
    let cfg = write("rig300.toml", &RIG.replace("frames = 1", "frames = 300"));
    let svg_path = cfg.with_file_name("fig5-300.svg");
    let v = json_and_plot(&cfg, &svg_path);
    let all = v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["source"] == "all")
        .unwrap();
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    let texts = svg_texts(&svg);
    // The title says what was evaluated: the window and every [errors] value of RIG.
    let head = format!("{} {}", texts[0].1, texts[1].1);
    for want in [
        "300 frames",
        "15″ cross",
        "100″ roll",
        "accelerometer 100 µg",
        "alignment 0.01°",
        "gravity 50 µg",
        "clock 0.5 s",
    ] {
        assert!(head.contains(want), "{want:?} not in {head:?}");
    }
    // The y axes are fitted: the roll and pitch panels pass through the configured level
    // attitude, where σ is the `all` row (≈ 1159 m N, 1174 m E), and an axis from 0 would
    // have a 0 tick. The y ticks (right-aligned labels) lie above 95 % of that σ and span
    // less than a tenth of it (the curves move by ~25 m).
    let lowest = all["sigma_n_m"]
        .as_f64()
        .unwrap()
        .min(all["sigma_e_m"].as_f64().unwrap());
    let y_ticks: Vec<f64> = texts
        .iter()
        .filter(|(a, _)| a.contains("text-anchor=\"end\""))
        .filter_map(|(_, t)| t.parse().ok())
        .collect();
    assert!(!y_ticks.is_empty());
    let (lo, hi) = y_ticks
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), t| (a.min(*t), b.max(*t)));
    assert!(
        lo > 0.95 * lowest && hi - lo < 0.1 * lowest,
        "y ticks {y_ticks:?}"
    );
    // The legend (the 3 px samples) is above every curve (2 px: σN, σE in three panels).
    let curves = svg_polylines(&svg, 2);
    assert_eq!(curves.len(), 6);
    let legend = svg_polylines(&svg, 3);
    assert_eq!(legend.len(), 2);
    let legend_low = legend
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(f64::MIN, f64::max);
    let curve_top = curves
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(f64::MAX, f64::min);
    assert!(
        legend_low + 10.0 < curve_top,
        "legend at y {legend_low}, a curve at {curve_top}"
    );
}

#[test]
fn with_two_faces_the_plot_has_the_session_row_on_its_own_axes() {
    // Issue 15 (once sessions exist): the two-face curves beside the single-face ones.
    let cfg = write("rig300-2f.toml", &RIG.replace("frames = 1", "frames = 300"));
    let svg_path = cfg.with_file_name("fig5-300-2f.svg");
    let out = budget(&[
        "--config",
        cfg.to_str().unwrap(),
        "--json",
        "--two-face",
        "--plot",
        svg_path.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("json");
    let single = v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["source"] == "all")
        .unwrap()["sigma_n_m"]
        .as_f64()
        .unwrap();
    let two = v["two_face"]["sigma_n_m"].as_f64().expect("two_face σN");
    // The session removes the body-fixed bias: well under a window's σ (error-model §6).
    assert!(two < 0.5 * single, "{two} vs {single}");
    let svg = std::fs::read_to_string(&svg_path).unwrap();
    let texts = svg_texts(&svg);
    assert!(
        texts.iter().any(|(_, t)| t.contains("two faces")),
        "no two-face row"
    );
    // Six curves a row, and the second row's y axes fitted to the session's σ: some y tick
    // lies below half the single-face σ (on a shared axis the first row would be flat).
    assert_eq!(svg_polylines(&svg, 2).len(), 12);
    let low_ticks = texts
        .iter()
        .filter(|(a, _)| a.contains("text-anchor=\"end\""))
        .filter_map(|(_, t)| t.parse::<f64>().ok())
        .filter(|t| *t < 0.5 * single)
        .count();
    assert!(low_ticks > 0, "no y tick of the two-face row");
}

#[test]
fn configuration_errors_exit_78_naming_file_and_key() {
    let no_budget = write("nobudget.toml", RIG.split("[budget]").next().unwrap());
    let out = budget(&["--config", no_budget.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(78));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("nobudget.toml") && err.contains("budget"),
        "{err}"
    );

    let tilted = write(
        "tilted.toml",
        &RIG.replace("roll_deg = 0.0", "roll_deg = 120.0"),
    );
    let out = budget(&["--config", tilted.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(78));
    assert!(String::from_utf8_lossy(&out.stderr).contains("budget.roll_deg"));

    let typo = write("typo.toml", &RIG.replace("accel_ug", "acel_ug"));
    let out = budget(&["--config", typo.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(78));
}

#[test]
fn a_site_model_adds_the_geodetic_sigma_and_keeps_the_rows() {
    // σg alone: the `gravity` and `all` rows are R·10.3″ = 319 m; EGM96's 4″ leaves
    // R·4″ = 124 m (R the equatorial radius), a configured 1.3″ (EGM2008's) 40 m (docs/deflection.md).
    let only_gravity = RIG
        .replace("tracker_cross_arcsec = 15.0", "tracker_cross_arcsec = 0.0")
        .replace("tracker_roll_arcsec = 100.0", "tracker_roll_arcsec = 0.0")
        .replace("accel_ug = 100.0", "accel_ug = 0.0")
        .replace("alignment_deg = 0.01", "alignment_deg = 0.0")
        .replace("clock_s = 0.5", "clock_s = 0.0");
    let json = |text: &str, name: &str, extra: &[&str]| -> Value {
        let cfg = write(name, text);
        let mut args = vec!["--config", cfg.to_str().unwrap(), "--json"];
        args.extend_from_slice(extra);
        let out = budget(&args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let plain = json(&only_gravity, "geo0.toml", &["--two-face"]);
    assert!(plain.get("geodetic").is_none(), "{plain}");
    assert!(
        plain["two_face"].get("geodetic_sigma_n_m").is_none(),
        "{plain}"
    );

    let egm96 = format!("{only_gravity}\n[site]\ngravity_model = \"egm96\"\n");
    let v = json(&egm96, "geo1.toml", &["--two-face"]);
    // The rows keep their shape and numbers.
    assert_eq!(v["rows"], plain["rows"]);
    for row in v["rows"].as_array().unwrap() {
        let mut keys: Vec<&str> = row
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            ["sigma_azimuth_arcsec", "sigma_e_m", "sigma_n_m", "source"]
        );
    }
    check(
        v["rows"][6]["sigma_n_m"].as_f64().unwrap(),
        319.0,
        0.01,
        "all",
    );
    let g = &v["geodetic"];
    assert_eq!(g["model"], "egm96", "{g}");
    assert_eq!(g["sigma_arcsec"], 4.0, "{g}");
    assert_eq!(g["gravity_ug"], 50.0, "{g}");
    check(
        g["sigma_n_m"].as_f64().unwrap(),
        123.69,
        0.005,
        "geodetic N",
    );
    check(
        g["sigma_e_m"].as_f64().unwrap(),
        123.69,
        0.005,
        "geodetic E",
    );
    // Two faces keep σg whole, so the model replaces it there too.
    let t = &v["two_face"];
    check(t["sigma_n_m"].as_f64().unwrap(), 319.0, 0.01, "two faces");
    check(
        t["geodetic_sigma_n_m"].as_f64().unwrap(),
        123.69,
        0.005,
        "two faces geodetic",
    );

    let sharper = format!("{egm96}model_sigma_arcsec = 1.3\n");
    let v = json(&sharper, "geo2.toml", &[]);
    check(
        v["geodetic"]["sigma_e_m"].as_f64().unwrap(),
        40.20,
        0.005,
        "1.3″",
    );

    // The paper's rig: √(1399² − 319² + 124²) = 1368 m north.
    let v = json(
        &format!("{RIG}\n[site]\ngravity_model = \"egm96\"\n"),
        "geo3.toml",
        &[],
    );
    check(
        v["geodetic"]["sigma_n_m"].as_f64().unwrap(),
        1368.0,
        0.01,
        "Table 1",
    );

    // The table says it in a row of its own.
    let cfg = write("geo4.toml", &egm96);
    let out = budget(&["--config", cfg.to_str().unwrap()]);
    let text = String::from_utf8(out.stdout).unwrap();
    let row = text
        .lines()
        .find(|l| l.starts_with("geodetic"))
        .unwrap_or_else(|| panic!("no geodetic row: {text}"));
    assert!(
        row.contains("123.7") && row.contains("egm96 deflection σ 4.0″") && row.contains("50 µg"),
        "{row}"
    );
    let cfg = write("geo5.toml", &only_gravity);
    let out = budget(&["--config", cfg.to_str().unwrap()]);
    assert!(!String::from_utf8(out.stdout).unwrap().contains("geodetic"));
}

#[test]
fn erfa_refraction_adds_a_refraction_line_and_keeps_the_rows() {
    // The tracker 30° from the zenith. ERFA's refco there: ∂R/∂P ≈ 0.033″/hPa, ∂R/∂T ≈
    // −0.12″/K (docs/air-and-pulse.md), so the configured air's σ (10 hPa, 5 K, 20 %) is
    // √(0.33² + 0.6²) ≈ 0.68″ before humidity and the formula's 8 mas; a meteo sensor's σ
    // (0.3 hPa, 0.3 K, 5 % by default) leaves a few hundredths.
    let tilted = RIG.replace(
        "pitch_deg = 0.0\nyaw_deg = 0.0\n\n[errors]",
        "pitch_deg = 30.0\nyaw_deg = 0.0\n\n[errors]",
    );
    assert_ne!(tilted, RIG);
    let json = |text: &str, name: &str| -> Value {
        let cfg = write(name, text);
        let out = budget(&["--config", cfg.to_str().unwrap(), "--json"]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let plain = json(&tilted, "refr0.toml");
    assert!(plain.get("refraction").is_none(), "{plain}");

    let erfa = format!("{tilted}\n[refraction]\nmodel = \"erfa\"\n");
    let v = json(&erfa, "refr1.toml");
    assert_eq!(v["rows"], plain["rows"], "the rows keep their numbers");
    let r = &v["refraction"];
    assert_eq!(r["model"], "erfa", "{r}");
    assert_eq!(r["air"], "config", "{r}");
    check(r["zenith_distance_deg"].as_f64().unwrap(), 30.0, 1e-6, "z");
    let sigma = r["sigma_arcsec"].as_f64().unwrap();
    assert!((0.6..0.8).contains(&sigma), "configured air σ {sigma}″");
    // A rotation of σ″ about the horizontal axis moves the fix by σ″ on the ground.
    let ground = r["sigma_n_m"]
        .as_f64()
        .unwrap()
        .hypot(r["sigma_e_m"].as_f64().unwrap());
    let per_arcsec = 6_378_137.0 * fusion::units::ARCSEC;
    check(ground, sigma * per_arcsec, 0.1, "refraction on the ground");

    let meteo = format!(
        "{erfa}\n[[source]]\nname = \"ptu\"\nrole = \"meteo\"\nprotocol = \"nmea\"\ndevice = \"/dev/ttyUSB9\"\n"
    );
    let m = json(&meteo, "refr2.toml");
    assert_eq!(m["refraction"]["air"], "meteo", "{m}");
    let s = m["refraction"]["sigma_arcsec"].as_f64().unwrap();
    assert!(s < 0.1 && s < sigma / 5.0, "a sensor's air σ {s}″");

    // The text table has the line.
    let cfg = write("refr3.toml", &erfa);
    let out = budget(&["--config", cfg.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.lines().any(|l| l.starts_with("refraction")), "{text}");
}
