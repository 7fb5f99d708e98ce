//! The paper's Fig. 5: total 1σ north and east error against roll, pitch and azimuth.
//!
//! SVG or PNG by the file's extension. Text needs a font either way (plotters measures
//! labels through it): DejaVu Sans is bundled (`daemon/assets/`, Bitstream Vera licence
//! beside it) so nothing depends on the fonts of the machine.

use std::path::Path;
use std::sync::OnceLock;

use anyhow::{anyhow, bail, Context};
use fusion::budget::SweepPoint;
use plotters::coord::Shift;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled font as plotters' `sans-serif` (once per process).
pub(crate) fn register_font() -> anyhow::Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        bail!("the bundled font DejaVuSans.ttf could not be loaded")
    }
}

/// One panel of the figure.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Caption above the panel.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// The sweep.
    pub points: Vec<SweepPoint>,
}

/// Draws `panels` side by side into `path` (`.svg` or `.png`).
pub fn fig5(path: &Path, panels: &[Panel]) -> anyhow::Result<()> {
    register_font()?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let size = (420 * panels.len().max(1) as u32, 380);
    match ext.as_deref() {
        Some("svg") => draw(SVGBackend::new(path, size).into_drawing_area(), panels),
        Some("png") => draw(BitMapBackend::new(path, size).into_drawing_area(), panels),
        _ => bail!("{}: the plot must be .svg or .png", path.display()),
    }
    .with_context(|| format!("drawing {}", path.display()))
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel]) -> anyhow::Result<()> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    root.fill(&WHITE).map_err(e)?;
    let areas = root.split_evenly((1, panels.len().max(1)));
    for (area, p) in areas.iter().zip(panels) {
        let (x0, x1) = p
            .points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
                (a.min(q.angle_deg), b.max(q.angle_deg))
            });
        let ymax = p
            .points
            .iter()
            .fold(0.0f64, |m, q| m.max(q.sigma_n_m).max(q.sigma_e_m));
        if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) || !ymax.is_finite() {
            bail!("panel {:?} has nothing to draw", p.title);
        }
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 17))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, 0.0..ymax * 1.15)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(p.x_label.as_str())
            .y_desc("1σ error, m")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        for (label, color, f) in [
            (
                "σN (north)",
                BLUE,
                (|q: &SweepPoint| q.sigma_n_m) as fn(&SweepPoint) -> f64,
            ),
            ("σE (east)", RED, |q: &SweepPoint| q.sigma_e_m),
        ] {
            chart
                .draw_series(LineSeries::new(
                    p.points.iter().map(|q| (q.angle_deg, f(q))),
                    color.stroke_width(2),
                ))
                .map_err(e)?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperMiddle)
            .label_font(("sans-serif", 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}
