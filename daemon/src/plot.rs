//! The paper's Fig. 5: total 1σ north and east error against roll, pitch and azimuth.
//!
//! SVG or PNG by the file's extension. Text needs a font either way (plotters measures
//! labels through it): DejaVu Sans is bundled (`daemon/assets/`, Bitstream Vera licence
//! beside it) so nothing depends on the fonts of the machine.
//!
//! Layout: a title and a subtitle (what was evaluated: the window, the error configuration),
//! one legend for the whole figure under them — outside every plotting area, so it never
//! covers a curve — then rows of panels. A row is one kind of solution (single-face windows;
//! a two-face session as a second row beside it), each with its own y axis: over a long
//! window the bias terms leave a curve at ~1.15 km that moves by a few per cent with attitude,
//! so every panel's axis is fitted to its data (and says so) instead of starting at 0, and
//! its caption gives the spread in per cent.

use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

use anyhow::{anyhow, bail, Context};
use fusion::budget::SweepPoint;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the bundled font as plotters' `sans-serif` (once per process).
fn register_font() -> anyhow::Result<()> {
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

/// One panel of the figure: one sweep.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Caption above the panel (what is swept, and what is held).
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// The sweep.
    pub points: Vec<SweepPoint>,
}

/// A row of panels: one kind of solution (e.g. "single face", "two faces").
#[derive(Debug, Clone)]
pub struct PanelRow {
    /// Put before every panel caption of the row.
    pub label: String,
    /// The panels, left to right.
    pub panels: Vec<Panel>,
}

/// The whole figure.
#[derive(Debug, Clone)]
pub struct Figure {
    /// First line: what the figure shows (and the window length).
    pub title: String,
    /// Second line: the error configuration and the position.
    pub subtitle: String,
    /// The rows, top to bottom.
    pub rows: Vec<PanelRow>,
}

const PANEL_W: u32 = 440;
const PANEL_H: u32 = 340;
const HEAD_H: u32 = 92;
const CURVES: [(&str, RGBColor); 2] = [("σN (north)", BLUE), ("σE (east)", RED)];

/// Black text of `size` px anchored at its `h` side and `v` edge.
fn text(size: u32, h: HPos, v: VPos) -> TextStyle<'static> {
    ("sans-serif", size)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(h, v))
}

fn north(q: &SweepPoint) -> f64 {
    q.sigma_n_m
}

fn east(q: &SweepPoint) -> f64 {
    q.sigma_e_m
}

/// Draws `fig` into `path` (`.svg` or `.png`).
pub fn fig5(path: &Path, fig: &Figure) -> anyhow::Result<()> {
    register_font()?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let cols = fig.rows.iter().map(|r| r.panels.len()).max().unwrap_or(0);
    if cols == 0 {
        bail!("the figure has no panels");
    }
    let size = (
        PANEL_W * cols as u32,
        HEAD_H + PANEL_H * fig.rows.len() as u32,
    );
    match ext.as_deref() {
        Some("svg") => draw(SVGBackend::new(path, size).into_drawing_area(), fig, cols),
        Some("png") => draw(
            BitMapBackend::new(path, size).into_drawing_area(),
            fig,
            cols,
        ),
        _ => bail!("{}: the plot must be .svg or .png", path.display()),
    }
    .with_context(|| format!("drawing {}", path.display()))
}

/// The y axis of a panel: the data's range with a margin (8 % of the spread, and at least
/// 0.2 % of the largest value so a flat curve is not blown up into noise), never below 0.
pub fn y_range(values: impl IntoIterator<Item = f64>) -> Option<Range<f64>> {
    let (lo, hi) = values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let pad = ((hi - lo) * 0.08).max(hi.abs() * 0.002).max(1e-3);
    Some((lo - pad).max(0.0)..hi + pad)
}

/// "σN 1152–1166 m (1.2 %)": the range of one curve, and its spread (max − min) relative to
/// the middle of that range.
fn spread(name: &str, values: impl Iterator<Item = f64> + Clone) -> String {
    let (lo, hi) = values
        .clone()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let mid = 0.5 * (lo + hi);
    let pct = if mid > 0.0 {
        100.0 * (hi - lo) / mid
    } else {
        0.0
    };
    format!("{name} {lo:.0}–{hi:.0} m ({pct:.1} %)")
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &Figure,
    cols: usize,
) -> anyhow::Result<()> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    root.fill(&WHITE).map_err(e)?;
    let (head, body) = root.split_vertically(HEAD_H);
    let (w, _) = head.dim_in_pixel();
    let centred = |size| text(size, HPos::Center, VPos::Top);
    let mid = (w / 2) as i32;
    head.draw_text(&fig.title, &centred(19), (mid, 8))
        .map_err(e)?;
    head.draw_text(&fig.subtitle, &centred(14), (mid, 34))
        .map_err(e)?;
    // The legend, once for every panel, on its own line under the titles.
    let legend_y = 72;
    let mut x = mid - 130;
    for (label, color) in CURVES {
        head.draw(&PathElement::new(
            vec![(x, legend_y), (x + 28, legend_y)],
            color.stroke_width(3),
        ))
        .map_err(e)?;
        head.draw_text(
            label,
            &text(14, HPos::Left, VPos::Center),
            (x + 36, legend_y),
        )
        .map_err(e)?;
        x += 150;
    }

    let areas = body.split_evenly((fig.rows.len(), cols));
    for (r, row) in fig.rows.iter().enumerate() {
        for (c, p) in row.panels.iter().enumerate() {
            panel(&areas[r * cols + c], &row.label, p)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    row: &str,
    p: &Panel,
) -> anyhow::Result<()> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("{e}");
    let (x0, x1) = p
        .points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
            (a.min(q.angle_deg), b.max(q.angle_deg))
        });
    let y = y_range(p.points.iter().flat_map(|q| [north(q), east(q)]));
    let (true, Some(y)) = (x0 < x1, y) else {
        bail!("panel {:?} has nothing to draw", p.title);
    };
    let caption = if row.is_empty() {
        p.title.clone()
    } else {
        format!("{row}: {}", p.title)
    };
    let (caption_area, plot_area) = area.split_vertically(44);
    let (cw, _) = caption_area.dim_in_pixel();
    let at = |size| text(size, HPos::Center, VPos::Top);
    caption_area
        .draw_text(&caption, &at(15), ((cw / 2) as i32, 4))
        .map_err(e)?;
    let spreads = format!(
        "{}, {}",
        spread("σN", p.points.iter().map(north)),
        spread("σE", p.points.iter().map(east))
    );
    caption_area
        .draw_text(&spreads, &at(12), ((cw / 2) as i32, 24))
        .map_err(e)?;
    let mut chart = ChartBuilder::on(&plot_area)
        .margin(10)
        .margin_top(2)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(p.x_label.as_str())
        .y_desc("1σ error, m (axis fitted to the data)")
        .y_label_formatter(&|v| format!("{v:.0}"))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(e)?;
    for ((_, color), f) in CURVES.iter().zip([north, east]) {
        chart
            .draw_series(LineSeries::new(
                p.points.iter().map(|q| (q.angle_deg, f(q))),
                color.stroke_width(2),
            ))
            .map_err(e)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_axis_is_fitted_to_the_data() {
        // A 300-frame window's σ: 1152 to 1175 m (the rows of `starfix budget` at
        // frames = 300). The curves must fill most of the axis, not sit at its top.
        let r = y_range([1152.0, 1160.0, 1175.0]).unwrap();
        assert!(r.start <= 1152.0 && r.end >= 1175.0, "{r:?}");
        let filled = (1175.0 - 1152.0) / (r.end - r.start);
        assert!(filled > 0.8, "{filled}");
        // A flat curve gets a margin of 0.2 % of its value, not a zero-height axis.
        let r = y_range([1000.0, 1000.0]).unwrap();
        assert!((r.end - r.start - 4.0).abs() < 1e-9, "{r:?}");
        // Never below zero.
        assert_eq!(y_range([0.0, 100.0]).unwrap().start, 0.0);
        assert!(y_range([f64::NAN]).is_none());
        assert!(y_range([]).is_none());
    }

    #[test]
    fn spread_is_relative_to_the_middle_of_the_range() {
        // 1100 to 1122 m: 22 m over 1111 m = 1.98 %.
        let s = spread("σN", [1100.0, 1122.0].into_iter());
        assert_eq!(s, "σN 1100–1122 m (2.0 %)");
    }
}
