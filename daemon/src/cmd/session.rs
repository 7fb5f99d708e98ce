//! `starfix session`: a session rebuilt from logged fixes (the file log of starfixd, or the
//! output of `starfix solve`), exactly as the service adjusts it live
//! (`pipeline::session`); optionally a plot of every window against the session.
//!
//! The geodetic position comes from the configuration's `[site]` deflection, as live; without
//! one, from the deflection the log's FIXes used (`deflection_model`). A measured deflection
//! comes from the FIXes' own references.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{anyhow, bail, Context};
use nalgebra::{Matrix2, SymmetricEigen};
use pipeline::config::{Config, Site};
use pipeline::fixout::{DeflectionModel, Session};
use pipeline::gravity::{self, Deflections};
use pipeline::session::{SessionSettings, SessionState, WindowRecord};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Arguments of `starfix session`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig configuration (TOML): `[mount]`, and `[session]`, `[calibration]` if used.
    #[arg(long)]
    pub config: PathBuf,
    /// Logged fixes, one JSON object per line (other classes and bad lines are skipped).
    pub fixes: PathBuf,
    /// Draw every window's north/east offset from the session with its 1σ ellipse, coloured
    /// by face, and the session's own ellipse (`.svg` or `.png`; the last station's session).
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Runs `starfix session`: one SESSION line per station the log holds, in order.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let cfg = Config::load(&args.config)?;
    cfg.need_mount()?;
    let text = std::fs::read_to_string(&args.fixes)
        .with_context(|| format!("cannot read {}", args.fixes.display()))?;
    let mut settings = SessionSettings::from_config(&cfg);
    if settings
        .site
        .as_ref()
        .and_then(|s| s.deflections.as_ref())
        .is_none()
    {
        if let Some(site) = site_from_log(&cfg, &text) {
            settings.site = Some(site);
        }
    }
    let mut state = SessionState::new(settings);
    let (mut used, mut skipped) = (0usize, 0usize);
    let mut last: Option<Session> = None;
    let mut out = Vec::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            skipped += 1;
            continue;
        };
        let Some(w) = WindowRecord::from_json(&v) else {
            // SESSION, WINDOW, STATUS … are not windows; a FIX without the session fields is.
            if v["class"] == "FIX" {
                skipped += 1;
            }
            continue;
        };
        used += 1;
        if let Some(s) = state.handle_fix(w) {
            if let Some(prev) = last.take() {
                if prev.station != s.station {
                    out.push(prev);
                }
            }
            last = Some(s);
        }
    }
    let Some(final_session) = last else {
        bail!(
            "{}: no FIX with the fields a session needs (cov_white, cov_level, tilt_deg): \
             {skipped} unusable lines",
            args.fixes.display()
        );
    };
    out.push(final_session.clone());
    for s in &out {
        println!("{}", s.to_json());
    }
    eprintln!(
        "starfix session: {used} windows, {} station(s), {skipped} lines skipped",
        out.len()
    );
    if let Some(p) = &args.plot {
        let windows: Vec<(WindowRecord, usize)> = state
            .windows()
            .cloned()
            .zip(state.faces_of_windows())
            .collect();
        plot(p, &final_session, &windows)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The configuration's `[site]` with the deflection the log's first FIX with a
/// `deflection_model` used: a configured ξ, η as they were, a model loaded by its name (at
/// height 0: the log does not say `height_m`, which changes the deflection little), and its σ
/// as the FIX gave it. None if no FIX has one or the model is not found (said on stderr).
fn site_from_log(cfg: &Config, text: &str) -> Option<Site> {
    let used: DeflectionModel = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter(|v| v["class"] == "FIX")
        .find_map(|v| serde_json::from_value(v["deflection_model"].clone()).ok())?;
    let configured = used.model == "config";
    let deflections = if configured {
        Deflections::Configured {
            xi_arcsec: used.xi_arcsec,
            eta_arcsec: used.eta_arcsec,
        }
    } else {
        let dirs = gravity::search_dirs(
            std::env::var_os("GEOGRAPHICLIB_GRAVITY_PATH"),
            std::env::var_os("GEOGRAPHICLIB_DATA"),
        );
        let dir = cfg.file.parent().unwrap_or(Path::new("."));
        match gravity::load(&used.model, dir, &dirs) {
            Ok(m) => Deflections::model(m, 0.0),
            Err(e) => {
                eprintln!(
                    "starfix session: the fixes' deflection model: {e}; the sessions have no \
                     geodetic position (set [site] gravity_model)"
                );
                return None;
            }
        }
    };
    eprintln!(
        "starfix session: no [site] deflection in {}: the fixes' ({}, σ {}″)",
        cfg.file.display(),
        used.model,
        used.sigma_arcsec
    );
    let base = cfg.site.as_ref();
    Some(Site {
        deflection_xi_arcsec: if configured { used.xi_arcsec } else { 0.0 },
        deflection_eta_arcsec: if configured { used.eta_arcsec } else { 0.0 },
        gravity_model: (!configured).then(|| used.model.clone()),
        deflections: Some(Arc::new(deflections)),
        height_m: 0.0,
        model_sigma_arcsec: Some(used.sigma_arcsec),
        reference: base.and_then(|s| s.reference),
        gga_reference: base.is_none_or(|s| s.gga_reference),
    })
}

/// Points of the 1σ ellipse of a 2×2 (north, east) covariance around `(e, n)`, as (east,
/// north) for the plot's x, y.
fn ellipse(cov: &Matrix2<f64>, centre: (f64, f64)) -> Vec<(f64, f64)> {
    let eig = SymmetricEigen::new(*cov);
    let v = eig.eigenvectors;
    let l = eig.eigenvalues.map(|x| x.max(0.0).sqrt());
    (0..=72)
        .map(|k| {
            let t = k as f64 * std::f64::consts::TAU / 72.0;
            let (s, c) = t.sin_cos();
            let n = v[(0, 0)] * l[0] * c + v[(0, 1)] * l[1] * s;
            let e = v[(1, 0)] * l[0] * c + v[(1, 1)] * l[1] * s;
            (centre.0 + e, centre.1 + n)
        })
        .collect()
}

fn plot(path: &Path, s: &Session, windows: &[(WindowRecord, usize)]) -> anyhow::Result<()> {
    crate::plot::register_font()?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let size = (640, 600);
    match ext.as_deref() {
        Some("svg") => draw(SVGBackend::new(path, size).into_drawing_area(), s, windows),
        Some("png") => draw(
            BitMapBackend::new(path, size).into_drawing_area(),
            s,
            windows,
        ),
        _ => bail!("{}: the plot must be .svg or .png", path.display()),
    }
    .with_context(|| format!("drawing {}", path.display()))
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    s: &Session,
    windows: &[(WindowRecord, usize)],
) -> anyhow::Result<()> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    const RE: f64 = fusion::covariance::EARTH_RADIUS_M;
    let at = |lat: f64, lon: f64| {
        let n = RE * (lat - s.lat).to_radians();
        let de = ((lon - s.lon + 540.0).rem_euclid(360.0) - 180.0).to_radians();
        (RE * s.lat.to_radians().cos() * de, n)
    };
    let offset = |w: &WindowRecord| at(w.lat, w.lon);
    // The geodetic position with its 1σ, and a measured deflection's reference.
    let geodetic = match (
        s.lat_geodetic,
        s.lon_geodetic,
        s.geodetic_sigma_n_m,
        s.geodetic_sigma_e_m,
    ) {
        (Some(lat), Some(lon), Some(sn), Some(se)) => {
            let c = at(lat, lon);
            Some((c, ellipse(&Matrix2::new(sn * sn, 0.0, 0.0, se * se), c)))
        }
        _ => None,
    };
    let reference = s
        .deflection
        .as_ref()
        .map(|d| (at(d.reference_lat, d.reference_lon), d.reference.clone()));
    let block = |c: &[f64; 9]| Matrix2::new(c[0], c[1], c[3], c[4]);
    let mut shapes: Vec<(Vec<(f64, f64)>, usize)> = windows
        .iter()
        .map(|(w, f)| (ellipse(&block(&w.cov), offset(w)), *f))
        .collect();
    let own = ellipse(
        &Matrix2::new(s.cov[0], s.cov[1], s.cov[2], s.cov[3]),
        (0.0, 0.0),
    );
    let r = shapes
        .iter()
        .flat_map(|(p, _)| p.iter())
        .chain(own.iter())
        .chain(geodetic.iter().flat_map(|(_, p)| p.iter()))
        .chain(reference.iter().map(|(p, _)| p))
        .fold(1.0f64, |m, (x, y)| m.max(x.abs()).max(y.abs()))
        * 1.1;
    if !r.is_finite() {
        bail!("the session has nothing finite to draw");
    }
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "session: {} windows, {} faces, σ {:.1} m N / {:.1} m E",
                s.windows,
                s.faces.len(),
                s.sigma_n_m,
                s.sigma_e_m
            ),
            ("sans-serif", 17),
        )
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(-r..r, -r..r)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("east of the session, m")
        .y_desc("north of the session, m")
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    let colour = |f: usize| Palette99::pick(f).to_rgba();
    for (face, fs) in s.faces.iter().enumerate() {
        let c = colour(face);
        let mine: Vec<(Vec<(f64, f64)>, usize)> =
            shapes.iter().filter(|(_, f)| *f == face).cloned().collect();
        for (k, (pts, _)) in mine.iter().enumerate() {
            let series = chart
                .draw_series(std::iter::once(PathElement::new(
                    pts.clone(),
                    c.stroke_width(1),
                )))
                .map_err(e)?;
            if k == 0 {
                series
                    .label(format!("face {:.1}° ({} windows)", fs.azimuth, fs.windows))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            }
        }
        chart
            .draw_series(
                windows
                    .iter()
                    .filter(|(_, f)| *f == face)
                    .map(|(w, _)| Circle::new(offset(w), 3, c.filled())),
            )
            .map_err(e)?;
    }
    shapes.clear();
    chart
        .draw_series(std::iter::once(PathElement::new(
            own,
            BLACK.stroke_width(2),
        )))
        .map_err(e)?
        .label("session 1σ")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .draw_series(std::iter::once(Cross::new(
            (0.0, 0.0),
            6,
            BLACK.stroke_width(2),
        )))
        .map_err(e)?;
    if let Some((c, pts)) = geodetic {
        let blue = BLUE.to_rgba();
        let model = s.deflection_model.as_ref().map_or("", |d| d.model.as_str());
        chart
            .draw_series(std::iter::once(PathElement::new(pts, blue.stroke_width(2))))
            .map_err(e)?
            .label(format!("geodetic ({model}) 1σ"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue));
        // The deflection: from the geodetic position to the astronomical one.
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![c, (0.0, 0.0)],
                blue.stroke_width(1),
            )))
            .map_err(e)?;
        chart
            .draw_series(std::iter::once(Circle::new(c, 4, blue.stroke_width(2))))
            .map_err(e)?;
    }
    if let Some((p, kind)) = reference {
        chart
            .draw_series(std::iter::once(TriangleMarker::new(p, 6, RED.filled())))
            .map_err(e)?
            .label(format!("reference ({kind})"))
            .legend(|(x, y)| TriangleMarker::new((x + 10, y), 5, RED.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", 13))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(e)?;
    root.present().map_err(e)?;
    Ok(())
}
