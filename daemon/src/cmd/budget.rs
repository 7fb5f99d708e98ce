//! `starfix budget`: the error budget of a rig per source and in all (the paper's Table 2),
//! analytic and by Monte Carlo through the same averaging and solve code, and the Fig. 5
//! curves.
//!
//! Reads only `[mount]`, `[errors]`, `[budget]` and `[site]` of the configuration. The
//! inclinometer is taken to deliver one sample per tracker frame (`[budget] frames` for both).
//! With a `[site]` deflection (a gravity model), also the geodetic σ: the `gravity` row's part
//! replaced by the model's own σ (`pipeline::gravity::geodetic_budget`).

use std::path::PathBuf;
use std::process::ExitCode;

use fusion::budget::{self, Axis, Row};
use fusion::covariance::{Averaging, ErrorSpec, Rig};
use fusion::solver::Mount;
use fusion::tilt::Tilt;
use serde::Serialize;

use crate::plot::{self, Figure, Panel, PanelRow};
use pipeline::config::Config;
use pipeline::gravity::{geodetic_budget, geodetic_sigma_m};
use pipeline::ConfigError;

/// Arguments of `starfix budget`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig configuration (TOML); needs `[mount]`, `[errors]` and `[budget]`.
    #[arg(long)]
    pub config: PathBuf,
    /// Print one JSON object `{"rows":[…]}` instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also run N Monte Carlo windows per row through the solve.
    #[arg(long, value_name = "N")]
    pub monte_carlo: Option<usize>,
    /// Seed of the Monte Carlo generator (the same seed gives the same numbers).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Draw the Fig. 5 curves (σN, σE against roll, pitch and azimuth) to FILE.svg or FILE.png;
    /// with `--two-face`, the two-face session's curves in a second row.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Also what a two-face session buys (one window at the azimuth, one turned 180°, the
    /// body-fixed bias estimated): a `two_face` object beside `rows` in JSON, with Monte Carlo
    /// sessions when `--monte-carlo` is given.
    #[arg(long)]
    pub two_face: bool,
}

/// The two-face figures (docs/error-model.md §6).
#[derive(Debug, Serialize)]
struct TwoFaceDto {
    sigma_n_m: f64,
    sigma_e_m: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    mc_sigma_n_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mc_sigma_e_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mc_nees: Option<f64>,
    /// The session's geodetic σ, with a `[site]` deflection.
    #[serde(skip_serializing_if = "Option::is_none")]
    geodetic_sigma_n_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    geodetic_sigma_e_m: Option<f64>,
}

/// What the `[site]` deflection buys: the `all` row's σ with the `gravity` row's part
/// replaced by the deflection's own σ (docs/deflection.md "What a model buys").
#[derive(Debug, Serialize)]
struct GeodeticDto {
    /// The model's name (`config` for a configured ξ, η).
    model: String,
    /// Its 1σ per component, arcsec.
    sigma_arcsec: f64,
    /// The σg it replaces, µg.
    gravity_ug: f64,
    sigma_n_m: f64,
    sigma_e_m: f64,
}

/// The refraction's own σ at the rig's boresight (a `refraction` line beside the rows, with
/// `[refraction] model = "erfa"` or a meteo source).
#[derive(Debug, Serialize)]
struct RefractionDto {
    /// `erfa` or `bennett`.
    model: &'static str,
    /// Where the air comes from: `meteo` (a sensor's σ) or `config` (the configured air's).
    air: &'static str,
    /// Boresight zenith distance, degrees.
    zenith_distance_deg: f64,
    /// The refraction there, arcsec.
    refraction_arcsec: f64,
    /// Its 1σ, arcsec.
    sigma_arcsec: f64,
    sigma_n_m: f64,
    sigma_e_m: f64,
}

/// A row as printed (docs/interface.md: `source`, `sigma_n_m`, `sigma_e_m`, and the `mc_` pair only
/// with `--monte-carlo`).
#[derive(Debug, Serialize)]
struct RowDto {
    source: &'static str,
    sigma_n_m: f64,
    sigma_e_m: f64,
    sigma_azimuth_arcsec: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    mc_sigma_n_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    mc_sigma_e_m: Option<f64>,
}

#[derive(Debug, Serialize)]
struct Output<'a> {
    rows: Vec<RowDto>,
    #[serde(skip_serializing_if = "Option::is_none")]
    two_face: Option<TwoFaceDto>,
    #[serde(skip_serializing_if = "Option::is_none")]
    geodetic: Option<GeodeticDto>,
    #[serde(skip_serializing_if = "Option::is_none")]
    refraction: Option<&'a RefractionDto>,
}

impl From<&Row> for RowDto {
    fn from(r: &Row) -> Self {
        Self {
            source: r.name(),
            sigma_n_m: r.sigma_n_m,
            sigma_e_m: r.sigma_e_m,
            sigma_azimuth_arcsec: r.sigma_azimuth_rad.to_degrees() * 3600.0,
            mc_sigma_n_m: r.mc.map(|m| m.0),
            mc_sigma_e_m: r.mc.map(|m| m.1),
        }
    }
}

/// The rig, specs and window a configuration describes.
struct Setup {
    rig: Rig,
    spec: ErrorSpec,
    avg: Averaging,
    /// The `[site]` deflection's name and 1σ per component (arcsec), if geodetic output is on.
    deflection: Option<(String, f64)>,
    /// The refraction's own σ, with `[refraction] model = "erfa"` or a meteo source.
    refraction: Option<RefractionDto>,
}

fn setup(config: &Config) -> Result<Setup, ConfigError> {
    config.for_budget()?;
    let file = config.file.display().to_string();
    let m = config.need_mount()?;
    let e = config.need_errors()?;
    let b = config.need_budget()?;
    let bad = |key: &str, reason: String| ConfigError {
        file: file.clone(),
        key: key.into(),
        reason,
    };
    for (key, v) in [
        ("budget.roll_deg", b.roll_deg),
        ("budget.pitch_deg", b.pitch_deg),
    ] {
        if v.is_nan() || v.abs() >= 90.0 {
            return Err(bad(
                key,
                format!("{v}: the rig must be tilted less than 90°"),
            ));
        }
    }
    let spec = ErrorSpec {
        tracker_cross_arcsec: e.tracker_cross_arcsec,
        tracker_roll_arcsec: e.tracker_roll_arcsec,
        accel_ug: e.accel_ug,
        alignment_deg: e.alignment_deg,
        gravity_ug: e.gravity_ug,
        clock_s: e.clock_s,
    }
    .validated()
    .map_err(|err| bad("errors", err.to_string()))?;
    let frames = b.frames as usize;
    let deflection = config.site.as_ref().and_then(|site| {
        let d = site.deflections.as_ref()?;
        Some((d.name().to_string(), site.model_sigma_arcsec(e.gravity_ug)))
    });
    let rig = Rig {
        lat: b.latitude_deg.to_radians(),
        lon: b.longitude_deg.to_radians(),
        azimuth: b.yaw_deg.to_radians(),
        tilt: Tilt::from_degrees(b.roll_deg, b.pitch_deg),
        mount: Mount::from_degrees(m.roll_deg, m.pitch_deg, m.yaw_deg),
    };
    let refraction = refraction_line(config, &rig).map_err(|err| bad("refraction", err))?;
    Ok(Setup {
        rig,
        spec,
        avg: Averaging {
            frames,
            samples: frames,
        },
        deflection,
        refraction,
    })
}

/// The refraction line: the configured air's model at the boresight, its σ from a meteo
/// sensor's σ (when a `meteo` source is configured) or the configured air's
/// (`pipeline::air::WindowAir::sigma_arcsec`), propagated as `fusion::covariance::refraction`.
fn refraction_line(config: &Config, rig: &Rig) -> Result<Option<RefractionDto>, String> {
    use pipeline::config::{RefractionModel, Role};
    let cfg = &config.refraction;
    let meteo = config.sources.iter().any(|s| s.role == Role::Meteo);
    let model = match cfg.model {
        RefractionModel::Erfa => "erfa",
        RefractionModel::Bennett if meteo => "bennett",
        _ => return Ok(None),
    };
    let air = pipeline::air::WindowAir {
        temperature_c: cfg.temperature_c,
        pressure_hpa: cfg.pressure_kpa * 10.0,
        humidity_pct: cfg.humidity_pct,
        measured: [meteo; 3],
        source: None,
        samples: 0,
    };
    let el = fusion::covariance::boresight_elevation(rig);
    let r_arcsec = air.model(cfg).map_err(|e| e.to_string())?.r(el) / fusion::units::ARCSEC;
    let sigma = air.sigma_arcsec(cfg, r_arcsec);
    let cov = fusion::covariance::refraction(rig, sigma * fusion::units::ARCSEC)
        .map_err(|e| e.to_string())?;
    Ok(Some(RefractionDto {
        model,
        air: if meteo { "meteo" } else { "config" },
        zenith_distance_deg: 90.0 - el.to_degrees(),
        refraction_arcsec: r_arcsec,
        sigma_arcsec: sigma,
        sigma_n_m: cov[(0, 0)].max(0.0).sqrt(),
        sigma_e_m: cov[(1, 1)].max(0.0).sqrt(),
    }))
}

/// Runs `starfix budget`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let config = Config::load(&args.config)?;
    let s = setup(&config)?;
    let file = config.file.display().to_string();
    // Every input is from the configuration, so a rig the solve cannot handle (a pole) is a
    // configuration error.
    let as_config = |e: fusion::Error| ConfigError {
        file: file.clone(),
        key: "budget".into(),
        reason: e.to_string(),
    };
    let rows = match args.monte_carlo {
        Some(0) => {
            return Err(ConfigError {
                file: "--monte-carlo".into(),
                key: "monte-carlo".into(),
                reason: "needs at least 1 run".into(),
            }
            .into())
        }
        Some(n) => budget::with_monte_carlo(&s.rig, &s.spec, s.avg, n, args.seed),
        None => budget::analytic(&s.rig, &s.spec, s.avg),
    }
    .map_err(as_config)?;
    let two_face = if args.two_face {
        let a = budget::two_face(&s.rig, &s.spec, s.avg).map_err(as_config)?;
        let mc = match args.monte_carlo {
            Some(n) => Some(
                budget::two_face_monte_carlo(&s.rig, &s.spec, s.avg, n, args.seed)
                    .map_err(as_config)?,
            ),
            None => None,
        };
        // Two faces keep the gravity row's part whole, so the model replaces it alike.
        let geo = s.deflection.as_ref().and_then(|(_, sigma)| {
            let g = gravity_row(&rows)?;
            Some(geodetic_sigma_m([a.sigma_n_m, a.sigma_e_m], g, *sigma))
        });
        Some(TwoFaceDto {
            sigma_n_m: a.sigma_n_m,
            sigma_e_m: a.sigma_e_m,
            mc_sigma_n_m: mc.map(|m| m.rms_n_m),
            mc_sigma_e_m: mc.map(|m| m.rms_e_m),
            mc_nees: mc.map(|m| m.nees),
            geodetic_sigma_n_m: geo.map(|g| g[0]),
            geodetic_sigma_e_m: geo.map(|g| g[1]),
        })
    } else {
        None
    };
    let geodetic = s.deflection.as_ref().and_then(|(model, sigma)| {
        let [n, e] = geodetic_budget(&rows, *sigma)?;
        Some(GeodeticDto {
            model: model.clone(),
            sigma_arcsec: *sigma,
            gravity_ug: s.spec.gravity_ug,
            sigma_n_m: n,
            sigma_e_m: e,
        })
    });

    if args.json {
        let out = Output {
            rows: rows.iter().map(RowDto::from).collect(),
            two_face,
            geodetic,
            refraction: s.refraction.as_ref(),
        };
        println!("{}", serde_json::to_string(&out)?);
    } else {
        print_table(&s, &rows, args.monte_carlo);
        if let Some(t) = &two_face {
            print!(
                "{:<14} {:>10.1} {:>10.1} {:>10}",
                "two faces", t.sigma_n_m, t.sigma_e_m, ""
            );
            if let (Some(n), Some(e), Some(k)) = (t.mc_sigma_n_m, t.mc_sigma_e_m, t.mc_nees) {
                print!(" {n:>10.1} {e:>10.1}   (NEES {k:.2}, 2 expected)");
            }
            println!();
        }
        if let Some(g) = &geodetic {
            println!(
                "{:<14} {:>10.1} {:>10.1} {:>10}   ({} deflection σ {:.1}″ in place of \
                 gravity {} µg)",
                "geodetic", g.sigma_n_m, g.sigma_e_m, "", g.model, g.sigma_arcsec, g.gravity_ug
            );
            if let Some((n, e)) = two_face
                .as_ref()
                .and_then(|t| Some((t.geodetic_sigma_n_m?, t.geodetic_sigma_e_m?)))
            {
                println!(
                    "{:<14} {:>10.1} {:>10.1} {:>10}   (two faces)",
                    "geodetic", n, e, ""
                );
            }
        }
        if let Some(r) = &s.refraction {
            println!(
                "{:<14} {:>10.1} {:>10.1} {:>10}   ({} at {:.1}° from the zenith: R {:.2}″ ± {:.3}″, \
                 {} air)",
                "refraction",
                r.sigma_n_m,
                r.sigma_e_m,
                "",
                r.model,
                r.zenith_distance_deg,
                r.refraction_arcsec,
                r.sigma_arcsec,
                r.air
            );
        }
    }

    if let Some(path) = &args.plot {
        let fig = fig5(&s, args.two_face).map_err(as_config)?;
        plot::fig5(path, &fig)?;
        if !args.json {
            println!("plot: {}", path.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// The `gravity` row's σ (north, east), m.
fn gravity_row(rows: &[Row]) -> Option<[f64; 2]> {
    rows.iter()
        .find(|r| r.name() == "gravity")
        .map(|r| [r.sigma_n_m, r.sigma_e_m])
}

fn print_table(s: &Setup, rows: &[Row], mc: Option<usize>) {
    println!(
        "error budget at φ {:.4}°, λ {:.4}°; roll {:.2}°, pitch {:.2}°, azimuth {:.2}°; {} frame(s)",
        s.rig.lat.to_degrees(),
        s.rig.lon.to_degrees(),
        s.rig.tilt.roll.to_degrees(),
        s.rig.tilt.pitch.to_degrees(),
        s.rig.azimuth.to_degrees(),
        s.avg.frames
    );
    print!(
        "{:<14} {:>10} {:>10} {:>10}",
        "source", "σN m", "σE m", "σaz ″"
    );
    if let Some(n) = mc {
        print!(
            " {:>10} {:>10}   (Monte Carlo, {n} runs)",
            "MC σN m", "MC σE m"
        );
    }
    println!();
    for r in rows {
        print!(
            "{:<14} {:>10.1} {:>10.1} {:>10.2}",
            r.name(),
            r.sigma_n_m,
            r.sigma_e_m,
            r.sigma_azimuth_rad.to_degrees() * 3600.0
        );
        if let Some((n, e)) = r.mc {
            print!(" {n:>10.1} {e:>10.1}");
        }
        println!();
    }
}

/// The figure: its title states the window and the error configuration, so a plot read on
/// its own says what it is; one row of single-face panels.
/// The figure: the single-face row, and with `--two-face` the two-face session's row under it
/// (its own y axes: its σ is a fraction of a window's, which would flatten the first row).
fn fig5(s: &Setup, two_face: bool) -> Result<Figure, fusion::Error> {
    let e = &s.spec;
    let window = match s.avg.frames {
        1 => "one frame".to_string(),
        n => format!("a window of {n} frames"),
    };
    Ok(Figure {
        title: format!("1σ north and east error against attitude (paper Fig. 5), {window}"),
        subtitle: format!(
            "[errors] tracker {}″ cross, {}″ roll · accelerometer {} µg · alignment {}° · \
             gravity {} µg · clock {} s — at φ {:.3}°, λ {:.3}°",
            e.tracker_cross_arcsec,
            e.tracker_roll_arcsec,
            e.accel_ug,
            e.alignment_deg,
            e.gravity_ug,
            e.clock_s,
            s.rig.lat.to_degrees(),
            s.rig.lon.to_degrees(),
        ),
        rows: {
            let mut rows = vec![PanelRow {
                label: "single face".into(),
                panels: fig5_panels(s, budget::sweep)?,
            }];
            if two_face {
                rows.push(PanelRow {
                    label: "two faces (180° apart, bias estimated)".into(),
                    panels: fig5_panels(s, budget::sweep_two_face)?,
                });
            }
            rows
        },
    })
}

/// A sweep of the σ over one angle ([`budget::sweep`] or [`budget::sweep_two_face`]).
type Sweep =
    fn(&Rig, &ErrorSpec, Averaging, Axis, &[f64]) -> Result<Vec<budget::SweepPoint>, fusion::Error>;

/// The paper's three panels: roll at pitch 0 and azimuth 0; pitch at roll 0 and azimuth 0;
/// azimuth at roll 10° and pitch 15° (Fig. 5, lower panel). Position, mount, errors and frames
/// from the configuration.
fn fig5_panels(s: &Setup, sweep: Sweep) -> Result<Vec<Panel>, fusion::Error> {
    let tilt_axis: Vec<f64> = (-60..=60).map(f64::from).collect();
    let az_axis: Vec<f64> = (-90..=90).map(|a| f64::from(a) * 2.0).collect();
    let mut level = s.rig;
    level.tilt = Tilt::from_degrees(0.0, 0.0);
    level.azimuth = 0.0;
    let mut tilted = s.rig;
    tilted.tilt = Tilt::from_degrees(10.0, 15.0);
    let panel = |title: &str, x: &str, rig: &Rig, axis, angles: &[f64]| {
        Ok(Panel {
            title: title.into(),
            x_label: x.into(),
            points: sweep(rig, &s.spec, s.avg, axis, angles)?,
        })
    };
    Ok(vec![
        panel(
            "roll (pitch 0°, azimuth 0°)",
            "roll φb, degrees",
            &level,
            Axis::Roll,
            &tilt_axis,
        )?,
        panel(
            "pitch (roll 0°, azimuth 0°)",
            "pitch θb, degrees",
            &level,
            Axis::Pitch,
            &tilt_axis,
        )?,
        panel(
            "azimuth (roll 10°, pitch 15°)",
            "azimuth ψb, degrees",
            &tilted,
            Axis::Azimuth,
            &az_axis,
        )?,
    ])
}
