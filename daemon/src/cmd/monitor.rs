//! `starfix monitor` (like cgps): a live terminal view of a running starfixd.
//!
//! ```text
//!  reader thread: connect ─► ?WATCH ─► lines ──► mpsc ──► UI loop: State::apply ─► render
//!        ▲ (reconnects every second while starfixd is away)     keys: q, d, r
//! ```
//!
//! What it shows comes only from the stream: the latest `FIX`, the latest `SESSION` (or
//! "no session yet"), each with its geodetic position and deflection of the vertical where
//! `[site]` gives them, every source from `DEVICES`/`SOURCE`, the service from `STATUS`, and a
//! plot of the recent fixes' north/east offsets from their mean. [`State`] and [`render`]
//! need no terminal (tested with ratatui's `TestBackend`); [`run`] adds crossterm and the
//! socket.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::process::ExitCode;
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use anyhow::Context;
use crossterm::event::{self, Event as TermEvent, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph, Row, Table};
use ratatui::Frame;
use serde_json::Value;

use super::pipe::{Endpoint, WATCH};

/// The request the `r` key sends.
pub const RESET_SESSION: &str = "?SESSION={\"reset\":true};\n";
/// Fixes kept for the plot.
pub const TRACK_LEN: usize = 120;
/// Delay between connection attempts.
pub const RETRY: Duration = Duration::from_secs(1);
/// How often the source table is refreshed with `?DEVICES;` (SOURCE objects come only on
/// changes, so rates would otherwise stand still).
pub const DEVICES_EVERY: Duration = Duration::from_secs(2);
/// Lines the reader thread may queue for the screen, which takes them all every 200 ms at
/// most; a stalled terminal makes the reader wait (and the service drop it), not grow.
const LINES_QUEUED: usize = 1024;

/// Arguments of `starfix monitor`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub endpoint: Endpoint,
}

/// What the view shows, built from the stream's objects.
#[derive(Debug, Default)]
pub struct State {
    /// Where it connects (for the title).
    pub endpoint: String,
    /// Connected now.
    pub connected: bool,
    /// The latest FIX.
    pub fix: Option<Value>,
    /// The latest SESSION.
    pub session: Option<Value>,
    /// Every source's latest SOURCE object, by name, in the order first seen.
    pub sources: Vec<Value>,
    /// The latest STATUS.
    pub status: Option<Value>,
    /// Recent fixes (lat, lon), oldest first.
    pub track: VecDeque<(f64, f64)>,
    /// Show degrees-minutes-seconds instead of decimal degrees.
    pub dms: bool,
    /// A note for the footer (e.g. the session reset was sent).
    pub note: Option<String>,
}

impl State {
    /// A view of `endpoint`, not connected yet.
    pub fn new(endpoint: String) -> Self {
        State {
            endpoint,
            ..State::default()
        }
    }

    /// Takes one line of the stream; lines that are not JSON objects are ignored.
    pub fn apply(&mut self, line: &str) {
        let Ok(v) = serde_json::from_str::<Value>(line) else {
            return;
        };
        match v["class"].as_str() {
            Some("FIX") => {
                if let (Some(lat), Some(lon)) = (v["lat"].as_f64(), v["lon"].as_f64()) {
                    self.track.push_back((lat, lon));
                    while self.track.len() > TRACK_LEN {
                        self.track.pop_front();
                    }
                }
                self.fix = Some(v);
            }
            Some("SESSION") => self.session = Some(v),
            Some("STATUS") => self.status = Some(v),
            Some("SOURCE") => self.source(v),
            Some("DEVICES") => {
                if let Some(list) = v["devices"].as_array() {
                    for s in list {
                        self.source(s.clone());
                    }
                }
            }
            _ => {}
        }
    }

    fn source(&mut self, v: Value) {
        let name = v["name"].clone();
        match self.sources.iter_mut().find(|s| s["name"] == name) {
            Some(s) => *s = v,
            None => self.sources.push(v),
        }
    }

    /// North and east offsets, metres, of the recent fixes from their mean.
    pub fn offsets(&self) -> Vec<(f64, f64)> {
        let n = self.track.len() as f64;
        if n == 0.0 {
            return Vec::new();
        }
        let lat0 = self.track.iter().map(|p| p.0).sum::<f64>() / n;
        let lon0 = self.track.iter().map(|p| p.1).sum::<f64>() / n;
        let (m, e) = metres_per_degree(lat0);
        self.track
            .iter()
            .map(|&(lat, lon)| ((lat - lat0) * m, (lon - lon0) * e))
            .collect()
    }
}

/// Metres per degree of latitude (meridian radius M) and of longitude (N cos φ) on the WGS84
/// ellipsoid at latitude `lat_deg`: ample for offsets of a few km.
pub fn metres_per_degree(lat_deg: f64) -> (f64, f64) {
    // WGS84: a = 6378137 m, f = 1/298.257223563, e² = f(2 − f).
    let a = 6_378_137.0;
    let f = 1.0 / 298.257_223_563;
    let e2 = f * (2.0 - f);
    let phi = lat_deg.to_radians();
    let w = (1.0 - e2 * phi.sin().powi(2)).sqrt();
    let m = a * (1.0 - e2) / w.powi(3);
    let n = a / w;
    (m.to_radians(), (n * phi.cos()).to_radians())
}

/// Degrees as decimal (8 decimals, about a millimetre) or as D°M′S.ssss″ with a hemisphere.
pub fn angle(deg: f64, dms: bool, pos: char, neg: char) -> String {
    if !dms {
        return format!("{deg:.8}°");
    }
    let hemi = if deg < 0.0 { neg } else { pos };
    // Rounded to 0.0001″ first, so 59.99999″ carries into the minutes.
    let tenk = (deg.abs() * 3600.0 * 1e4).round() as u64;
    let (d, rest) = (tenk / 36_000_000, tenk % 36_000_000);
    let (m, s) = (rest / 600_000, rest % 600_000);
    format!("{d}°{m:02}′{:02}.{:04}″{hemi}", s / 10_000, s % 10_000)
}

fn num(v: &Value, k: &str, digits: usize) -> String {
    v[k].as_f64()
        .map_or_else(|| "—".into(), |x| format!("{x:.digits$}"))
}

fn text(v: &Value, k: &str) -> String {
    match &v[k] {
        Value::String(s) => s.clone(),
        Value::Null => "—".into(),
        other => other.to_string(),
    }
}

/// The geodetic position with its σ and the deflection of the vertical of a FIX or SESSION,
/// where it has them: the measured `deflection` (marked with its reference), else the
/// `deflection_model` (marked with the model's name). None of it without `[site]`.
fn geodetic_lines(v: &Value, dms: bool) -> Vec<Line<'static>> {
    let mut out = Vec::new();
    if let (Some(lat), Some(lon)) = (v["lat_geodetic"].as_f64(), v["lon_geodetic"].as_f64()) {
        out.push(Line::from(format!(
            "geodetic lat {}  lon {}",
            angle(lat, dms, 'N', 'S'),
            angle(lon, dms, 'E', 'W')
        )));
        out.push(Line::from(format!(
            "geodetic σ north {} m   σ east {} m",
            num(v, "geodetic_sigma_n_m", 2),
            num(v, "geodetic_sigma_e_m", 2)
        )));
    }
    let arcsec = |d: &Value, k: &str, digits: usize| {
        d[k].as_f64()
            .map_or_else(|| "—".into(), |x| format!("{x:+.digits$}″"))
    };
    let (m, d) = (&v["deflection"], &v["deflection_model"]);
    if m.is_object() {
        out.push(Line::from(format!(
            "ξ {}  η {}  σ {}″, {}″  measured ({})",
            arcsec(m, "xi_arcsec", 2),
            arcsec(m, "eta_arcsec", 2),
            num(m, "sigma_xi_arcsec", 2),
            num(m, "sigma_eta_arcsec", 2),
            text(m, "reference")
        )));
    } else if d.is_object() {
        out.push(Line::from(format!(
            "ξ {}  η {}  σ {}″  model {}",
            arcsec(d, "xi_arcsec", 2),
            arcsec(d, "eta_arcsec", 2),
            num(d, "sigma_arcsec", 1),
            text(d, "model")
        )));
    }
    out
}

fn fix_lines(s: &State) -> Vec<Line<'static>> {
    let Some(f) = &s.fix else {
        return vec![Line::from("no fix yet")];
    };
    let lat = f["lat"]
        .as_f64()
        .map_or("—".into(), |x| angle(x, s.dms, 'N', 'S'));
    let lon = f["lon"]
        .as_f64()
        .map_or("—".into(), |x| angle(x, s.dms, 'E', 'W'));
    // Rounded first, so 359.9999999° reads 0.000000°, not 360.000000°.
    let az = f["azimuth"].as_f64().map_or("—".into(), |x| {
        format!("{:.6}°", ((x * 1e6).round() / 1e6).rem_euclid(360.0))
    });
    let bold = Style::default().add_modifier(Modifier::BOLD);
    let geodetic = geodetic_lines(f, s.dms);
    let flags = f["flags"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        })
        .unwrap_or_default();
    let mut out = vec![
        Line::from(format!("FIX {}  {}", text(f, "seq"), text(f, "time"))),
        Line::from(vec![Span::raw("lat  "), Span::styled(lat, bold)]),
        Line::from(vec![Span::raw("lon  "), Span::styled(lon, bold)]),
        Line::from(format!(
            "σ north {} m   σ east {} m",
            num(f, "sigma_n_m", 2),
            num(f, "sigma_e_m", 2)
        )),
        Line::from(format!(
            "azimuth {az}  σ {}″",
            num(f, "sigma_azimuth_arcsec", 1)
        )),
        Line::from(format!(
            "frames {} (rejected {})  {}",
            text(f, "frames"),
            text(f, "rejected"),
            if flags.is_empty() {
                String::new()
            } else {
                format!("flags: {flags}")
            }
        )),
    ];
    out.extend(geodetic);
    out.extend(air_line(&f["refraction"]));
    out
}

/// The air a FIX's refraction was computed with (`refraction`, or STATUS `air`): model, air,
/// its source and the refraction's σ. Nothing without a meteo source or `model = "erfa"`.
fn air_line(r: &Value) -> Option<Line<'static>> {
    r.is_object().then(|| {
        Line::from(format!(
            "air {} hPa {} °C {} % ({})  σR {}″ {}",
            num(r, "pressure_hpa", 1),
            num(r, "temperature_c", 1),
            num(r, "humidity_pct", 0),
            text(r, "source"),
            num(r, "sigma_arcsec", 3),
            text(r, "model")
        ))
    })
}

fn session_lines(s: &State) -> Vec<Line<'static>> {
    let Some(v) = &s.session else {
        return vec![Line::from("no session yet")];
    };
    let mut out = vec![
        Line::from(format!(
            "SESSION {}  {} windows  {} … {}",
            text(v, "seq"),
            text(v, "windows"),
            text(v, "start"),
            text(v, "end")
        )),
        Line::from(format!(
            "lat {}  lon {}  σ {} m N, {} m E",
            v["lat"]
                .as_f64()
                .map_or("—".into(), |x| angle(x, s.dms, 'N', 'S')),
            v["lon"]
                .as_f64()
                .map_or("—".into(), |x| angle(x, s.dms, 'E', 'W')),
            num(v, "sigma_n_m", 2),
            num(v, "sigma_e_m", 2)
        )),
    ];
    out.extend(geodetic_lines(v, s.dms));
    let faces = v["faces"].as_array().cloned().unwrap_or_default();
    let faces: Vec<String> = faces
        .iter()
        .map(|f| format!("{}° ({} windows)", num(f, "azimuth", 1), text(f, "windows")))
        .collect();
    out.push(Line::from(format!(
        "faces: {}",
        if faces.is_empty() {
            "—".into()
        } else {
            faces.join(", ")
        }
    )));
    let cal = &v["calibration"];
    out.push(Line::from(if cal.is_null() {
        "bias: not separable yet (one face, no known point)".to_string()
    } else {
        format!(
            "bias (roll, pitch): {}″  σ {}″",
            cal["tilt_offset_arcsec"], cal["sigma_arcsec"]
        )
    }));
    out
}

/// Draws the whole view.
pub fn render(f: &mut Frame, s: &State) {
    let [title, top, sources, footer] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(8),
        Constraint::Length((s.sources.len() as u16 + 3).min(12)),
        Constraint::Length(1),
    ])
    .areas(f.area());
    let (word, colour) = if s.connected {
        ("connected", Color::Green)
    } else {
        ("disconnected", Color::Red)
    };
    f.render_widget(
        Paragraph::new(Line::from(vec![
            Span::raw(format!("starfix monitor — {} — ", s.endpoint)),
            Span::styled(
                word,
                Style::default().fg(colour).add_modifier(Modifier::BOLD),
            ),
        ])),
        title,
    );
    let [left, plot] =
        Layout::horizontal([Constraint::Percentage(55), Constraint::Percentage(45)]).areas(top);
    // The fix pane grows by the geodetic lines, when there are any.
    let fix_text = fix_lines(s);
    let [fix, session] = Layout::vertical([
        Constraint::Length((fix_text.len() as u16).max(6) + 2),
        Constraint::Min(4),
    ])
    .areas(left);
    f.render_widget(
        Paragraph::new(fix_text).block(Block::bordered().title(" fix ")),
        fix,
    );
    f.render_widget(
        Paragraph::new(session_lines(s)).block(Block::bordered().title(" session ")),
        session,
    );
    render_plot(f, s, plot);
    let rows: Vec<Row> = s
        .sources
        .iter()
        .map(|v| {
            Row::new(vec![
                text(v, "name"),
                text(v, "role"),
                text(v, "state"),
                format!("{} Hz", num(v, "fps", 1)),
                text(v, "errors"),
                text(v, "last_seen"),
            ])
        })
        .collect();
    let status = s.status.as_ref().map_or(String::new(), |st| {
        let mqtt = &st["mqtt"];
        let mqtt = if mqtt.is_object() {
            format!(
                ", mqtt {} ({} spooled)",
                text(mqtt, "state"),
                text(mqtt, "spooled")
            )
        } else {
            String::new()
        };
        let air = &st["air"];
        let mqtt = if air.is_object() {
            format!(
                "{mqtt}, air {} hPa {} °C ({})",
                num(air, "pressure_hpa", 1),
                num(air, "temperature_c", 1),
                text(air, "source")
            )
        } else {
            mqtt
        };
        format!(
            " — {} fixes, {} clients{mqtt}",
            text(st, "fixes"),
            text(st, "clients")
        )
    });
    f.render_widget(
        Table::new(
            rows,
            [
                Constraint::Length(14),
                Constraint::Length(13),
                Constraint::Length(9),
                Constraint::Length(10),
                Constraint::Length(7),
                Constraint::Min(20),
            ],
        )
        .header(
            Row::new(["source", "role", "state", "rate", "errors", "last seen"])
                .style(Style::default().add_modifier(Modifier::BOLD)),
        )
        .block(Block::bordered().title(format!(" sources{status} "))),
        sources,
    );
    let keys = format!(
        "q quit   d {}   r reset session{}",
        if s.dms { "decimal degrees" } else { "DMS" },
        s.note
            .as_ref()
            .map_or(String::new(), |n| format!("   — {n}"))
    );
    f.render_widget(Paragraph::new(keys), footer);
}

fn render_plot(f: &mut Frame, s: &State, area: Rect) {
    let pts: Vec<(f64, f64)> = s.offsets().into_iter().map(|(n, e)| (e, n)).collect();
    // Symmetric bounds, at least ±1 m, 10% margin.
    let r = pts
        .iter()
        .fold(1.0f64, |m, &(x, y)| m.max(x.abs()).max(y.abs()))
        * 1.1;
    let latest: Vec<(f64, f64)> = pts.last().copied().into_iter().collect();
    let data = vec![
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Scatter)
            .style(Style::default().fg(Color::Cyan))
            .data(&pts),
        Dataset::default()
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(Style::default().fg(Color::Yellow))
            .data(&latest),
    ];
    let label = |v: f64| Span::raw(format!("{v:.0}"));
    f.render_widget(
        Chart::new(data)
            .block(Block::bordered().title(format!(" last {} fixes: N/E from mean, m ", pts.len())))
            .x_axis(Axis::default().title("E").bounds([-r, r]).labels([
                label(-r),
                label(0.0),
                label(r),
            ]))
            .y_axis(Axis::default().title("N").bounds([-r, r]).labels([
                label(-r),
                label(0.0),
                label(r),
            ])),
        area,
    );
}

/// What the reader thread tells the UI.
#[derive(Debug)]
enum Msg {
    Connected,
    Line(String),
    Disconnected,
}

type Writer = Arc<Mutex<Option<Box<dyn Write + Send>>>>;

/// Connects, watches and forwards lines; reconnects every [`RETRY`] while starfixd is away.
fn reader(endpoint: Endpoint, tx: mpsc::SyncSender<Msg>, writer: Writer) {
    loop {
        if let Ok((rd, mut wr)) = endpoint.open() {
            if wr.write_all(WATCH.as_bytes()).is_ok() {
                *writer.lock().unwrap_or_else(|p| p.into_inner()) = Some(wr);
                if tx.send(Msg::Connected).is_err() {
                    return;
                }
                for line in BufReader::new(rd).lines() {
                    let Ok(line) = line else { break };
                    if tx.send(Msg::Line(line)).is_err() {
                        return;
                    }
                }
                *writer.lock().unwrap_or_else(|p| p.into_inner()) = None;
                if tx.send(Msg::Disconnected).is_err() {
                    return;
                }
            }
        }
        std::thread::sleep(RETRY);
    }
}

/// Runs the monitor until `q` (or Ctrl-C).
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (tx, rx) = mpsc::sync_channel(LINES_QUEUED);
    let writer: Writer = Arc::new(Mutex::new(None));
    let ep = args.endpoint.clone();
    let w = writer.clone();
    std::thread::spawn(move || reader(ep, tx, w));
    let mut state = State::new(args.endpoint.describe());
    let mut term = ratatui::try_init().context("starting the terminal")?;
    let mut last_devices = std::time::Instant::now();
    let result = (|| -> anyhow::Result<()> {
        loop {
            if last_devices.elapsed() >= DEVICES_EVERY {
                last_devices = std::time::Instant::now();
                if let Some(w) = writer.lock().unwrap_or_else(|p| p.into_inner()).as_mut() {
                    let _ = w.write_all(b"?DEVICES;\n");
                }
            }
            while let Ok(m) = rx.try_recv() {
                match m {
                    Msg::Connected => state.connected = true,
                    Msg::Disconnected => state.connected = false,
                    Msg::Line(l) => state.apply(&l),
                }
            }
            term.draw(|f| render(f, &state))?;
            if !event::poll(Duration::from_millis(200))? {
                continue;
            }
            let TermEvent::Key(k) = event::read()? else {
                continue;
            };
            if k.kind != KeyEventKind::Press {
                continue;
            }
            match k.code {
                KeyCode::Char('q') | KeyCode::Esc => return Ok(()),
                KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => return Ok(()),
                KeyCode::Char('d') => state.dms = !state.dms,
                KeyCode::Char('r') => {
                    let mut g = writer.lock().unwrap_or_else(|p| p.into_inner());
                    state.note = Some(
                        match g.as_mut().map(|w| w.write_all(RESET_SESSION.as_bytes())) {
                            Some(Ok(())) => "session reset sent".into(),
                            _ => "not connected: session not reset".into(),
                        },
                    );
                }
                _ => {}
            }
        }
    })();
    ratatui::restore();
    result.map(|()| ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ratatui::backend::TestBackend;
    use ratatui::Terminal;

    fn screen(s: &State) -> String {
        let mut t = Terminal::new(TestBackend::new(110, 34)).expect("terminal");
        t.draw(|f| render(f, s)).expect("draw");
        let buf = t.backend().buffer().clone();
        let mut out = String::new();
        for y in 0..buf.area.height {
            for x in 0..buf.area.width {
                out.push_str(buf[(x, y)].symbol());
            }
            out.push('\n');
        }
        out
    }

    const FIX: &str = r#"{"class":"FIX","seq":7,"time":"2026-03-20T21:00:01.000000Z","lat":52.5000123,"lon":13.4,"azimuth":359.25,"sigma_n_m":12.5,"sigma_e_m":20.25,"sigma_azimuth_arcsec":3.5,"cov":[0,0,0,0,0,0,0,0,0],"frames":20,"rejected":1,"flags":["partial"]}"#;

    #[test]
    fn shows_the_latest_fix_sources_and_connection() {
        let mut s = State::new("127.0.0.1:2949".into());
        assert!(screen(&s).contains("disconnected"));
        assert!(screen(&s).contains("no session yet"));
        s.connected = true;
        s.apply(FIX);
        s.apply(r#"{"class":"DEVICES","devices":[{"class":"SOURCE","name":"tracker","role":"tracker","state":"open","fps":10.0,"errors":0,"last_seen":"2026-03-20T21:00:01.9Z"}]}"#);
        s.apply(r#"{"class":"SOURCE","name":"tracker","role":"tracker","state":"down","fps":0.0,"errors":3,"last_seen":null}"#);
        let out = screen(&s);
        assert!(!out.contains("disconnected"), "{out}");
        // 8 decimals (docs/interface.md asks for at least 6).
        assert!(
            out.contains("52.50001230°") && out.contains("13.40000000°"),
            "{out}"
        );
        assert!(
            out.contains("σ north 12.50 m") && out.contains("σ east 20.25 m"),
            "{out}"
        );
        assert!(out.contains("azimuth 359.250000°"), "{out}");
        s.apply(&FIX.replace("359.25", "359.9999999"));
        assert!(screen(&s).contains("azimuth 0.000000°"));
        // The SOURCE replaced the DEVICES entry of the same name.
        assert!(out.contains("down") && !out.contains("open "), "{out}");
        s.dms = true;
        // 52.5000123° = 52° 30′ 0.04428″ → 0.0443″.
        assert!(screen(&s).contains("52°30′00.0443″N"), "{}", screen(&s));
    }

    #[test]
    fn shows_the_session_faces_and_calibration() {
        let mut s = State::new("x".into());
        s.apply(r#"{"class":"SESSION","seq":2,"time":"t","start":"a","end":"b","lat":52.5,"lon":13.4,"sigma_n_m":1.5,"sigma_e_m":2.0,"cov":[1,0,0,1],"windows":4,"faces":[{"azimuth":0.0,"windows":2,"frames":600,"start":"a","end":"b"},{"azimuth":180.0,"windows":2,"frames":600,"start":"a","end":"b"}],"calibration":{"tilt_offset_arcsec":[12.3,-45.6],"sigma_arcsec":[0.8,0.8]},"flags":[]}"#);
        let out = screen(&s);
        assert!(
            out.contains("0.0° (2 windows), 180.0° (2 windows)"),
            "{out}"
        );
        assert!(out.contains("[12.3,-45.6]"), "{out}");
    }

    #[test]
    fn shows_the_air_of_the_fix_and_of_status() {
        let mut s = State::new("x".into());
        s.apply(FIX);
        assert!(!screen(&s).contains("air "), "{}", screen(&s));
        s.apply(&FIX.replace(
            r#""frames":"#,
            r#""refraction":{"model":"erfa","pressure_hpa":834.5,"temperature_c":5.0,"humidity_pct":48.0,"source":"ptu","samples":6,"sigma_arcsec":0.034},"frames":"#,
        ));
        let out = screen(&s);
        assert!(
            out.contains("air 834.5 hPa 5.0 °C 48 % (ptu)  σR 0.034″ erfa"),
            "{out}"
        );
        s.apply(r#"{"class":"STATUS","fixes":7,"clients":1,"air":{"model":"erfa","pressure_hpa":834.5,"temperature_c":5.0,"humidity_pct":48.0,"source":"ptu","samples":6,"sigma_arcsec":0.034,"flags":[]}}"#);
        let out = screen(&s);
        assert!(out.contains("air 834.5 hPa 5.0 °C (ptu)"), "{out}");
    }

    #[test]
    fn shows_the_geodetic_position_and_the_deflection() {
        let mut s = State::new("x".into());
        s.apply(FIX);
        let plain = screen(&s);
        assert!(
            !plain.contains("geodetic") && !plain.contains('ξ'),
            "{plain}"
        );
        // The model's deflection, with `[site] gravity_model`.
        let model = FIX.replace(
            r#""frames":20"#,
            r#""lat_geodetic":52.4991789,"lon_geodetic":13.4019,"geodetic_sigma_n_m":124.25,"geodetic_sigma_e_m":125.5,"deflection_model":{"model":"egm96","xi_arcsec":3.0,"eta_arcsec":-4.1,"sigma_arcsec":4.0},"frames":20"#,
        );
        s.apply(&model);
        let out = screen(&s);
        assert!(
            out.contains("geodetic lat 52.49917890°  lon 13.40190000°"),
            "{out}"
        );
        assert!(
            out.contains("geodetic σ north 124.25 m   σ east 125.50 m"),
            "{out}"
        );
        assert!(
            out.contains("ξ +3.00″  η -4.10″  σ 4.0″  model egm96"),
            "{out}"
        );
        // The existing lines are all still there.
        assert!(out.contains("frames 20 (rejected 1)"), "{out}");
        // A measured deflection is shown instead, with its reference.
        s.apply(&model.replace(
            r#""frames":20"#,
            r#""deflection":{"xi_arcsec":2.5,"eta_arcsec":-3.75,"sigma_xi_arcsec":0.5,"sigma_eta_arcsec":0.6,"reference":"gga","reference_lat":52.4991,"reference_lon":13.4019,"reference_sigma_m":3.5},"frames":20"#,
        ));
        let out = screen(&s);
        assert!(
            out.contains("ξ +2.50″  η -3.75″  σ 0.50″, 0.60″  measured (gga)"),
            "{out}"
        );
        assert!(!out.contains("model egm96"), "{out}");
        s.dms = true;
        assert!(screen(&s).contains("geodetic lat 52°29′57.0440″N"));
        // The session's, in its own pane.
        s.dms = false;
        s.apply(r#"{"class":"SESSION","seq":2,"time":"t","start":"a","end":"b","lat":52.5,"lon":13.4,"sigma_n_m":1.5,"sigma_e_m":2.0,"cov":[1,0,0,1],"windows":4,"faces":[],"calibration":null,"flags":[],"lat_geodetic":52.4995,"lon_geodetic":13.401,"geodetic_sigma_n_m":123.5,"geodetic_sigma_e_m":123.5,"deflection":{"xi_arcsec":1.25,"eta_arcsec":0.5,"sigma_xi_arcsec":0.25,"sigma_eta_arcsec":0.25,"reference":"site","reference_lat":52.4995,"reference_lon":13.401,"reference_sigma_m":0.05}}"#);
        let out = screen(&s);
        assert!(
            out.contains("geodetic lat 52.49950000°  lon 13.40100000°"),
            "{out}"
        );
        assert!(out.contains("measured (site)"), "{out}");
        assert!(out.contains("bias: not separable yet"), "{out}");
    }

    #[test]
    fn offsets_are_metres_from_the_mean() {
        let mut s = State::new("x".into());
        // Two fixes 1e-5° of latitude apart at 45°: M(45°) = 6 367 381.8 m, so
        // 1e-5° = 1.1113 m; each is half that from the mean.
        s.apply(&FIX.replace("52.5000123", "45.0"));
        s.apply(&FIX.replace("52.5000123", "45.00001"));
        let o = s.offsets();
        assert!((o[1].0 - 0.55566).abs() < 1e-4, "{o:?}");
        assert!((o[0].0 + o[1].0).abs() < 1e-9 && o[0].1.abs() < 1e-9);
    }

    #[test]
    fn dms_carries_rounded_seconds() {
        // 10.9999999999° rounds to 11°00′00.0000″, never 10°59′60.0000″.
        assert_eq!(angle(10.999_999_999_9, true, 'N', 'S'), "11°00′00.0000″N");
        assert_eq!(angle(-0.5, true, 'E', 'W'), "0°30′00.0000″W");
    }
}
