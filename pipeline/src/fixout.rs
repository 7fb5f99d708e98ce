//! What the pipeline publishes: the `FIX` and `WINDOW` (discarded window) JSON objects, and
//! writers for NDJSON, CSV and GeoJSON.
//!
//! The interface fields of a FIX come first and keep their names and meaning; everything
//! after them is added for the surveyor (per-source counts, rejections and why, empirical
//! against model scatter, corrections applied, EOP age, clock, flags). Units are in the
//! field names; every σ is 1σ.

use std::collections::BTreeMap;
use std::io::Write;

use serde::{Deserialize, Serialize};

/// Frames or samples one source contributed to a window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SourceCount {
    /// Source name.
    pub name: String,
    /// `tracker`, `inclinometer` or `time`.
    pub role: &'static str,
    /// Frames (tracker) or samples (inclinometer) in the window.
    pub count: usize,
    /// Of those, left out of the fix.
    pub rejected: usize,
}

/// White-noise scatter: what the window showed against what `[errors]` predicts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scatter {
    /// Tracker residual standard deviation per sensor axis (cross x, cross y, roll), arcsec.
    pub tracker_arcsec: [f64; 3],
    /// Tilt residual standard deviation (body x, y), arcsec.
    pub tilt_arcsec: [f64; 2],
    /// North 1σ of the white-noise part from the configured specs, m.
    pub model_sigma_n_m: f64,
    /// East 1σ of the white-noise part from the configured specs, m.
    pub model_sigma_e_m: f64,
    /// North 1σ the window's own scatter implies, m.
    pub empirical_sigma_n_m: f64,
    /// East 1σ the window's own scatter implies, m.
    pub empirical_sigma_e_m: f64,
    /// χ² of the residuals against the configured white noise.
    pub chi2: Option<f64>,
    /// Its degrees of freedom.
    pub dof: Option<usize>,
    /// Probability of a χ² at least this large if the noise is as configured.
    pub p_upper: Option<f64>,
}

/// The corrections removed from the tracker attitude (magnitudes, mid-window), arcsec.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Corrections {
    /// Annual aberration.
    pub annual_aberration_arcsec: f64,
    /// Diurnal aberration.
    pub diurnal_aberration_arcsec: f64,
    /// Refraction.
    pub refraction_arcsec: f64,
    /// All together.
    pub total_arcsec: f64,
    /// The refraction model.
    pub refraction_model: &'static str,
}

/// The Earth orientation data used.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EopInfo {
    /// Days from the last observed row to the window (negative: inside observed data).
    pub age_days: f64,
    /// Predicted rows were used.
    pub predicted: bool,
}

/// The time of the window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClockInfo {
    /// σT of the tracker frames, s (what entered the covariance).
    pub sigma_s: f64,
    /// How the frames were timed (`device`, `device-fitted`, `receive`, `receive-measured`).
    pub basis: &'static str,
    /// Clock steps the clock model has followed so far (since the start).
    pub steps: u64,
}

/// A tilt calibration: `[calibration]` as a FIX applied it, or the total a SESSION found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Removed from the tilt (roll, pitch), arcseconds.
    pub tilt_offset_arcsec: [f64; 2],
    /// Its 1σ (roll, pitch), arcseconds.
    pub sigma_arcsec: [f64; 2],
}

/// The deflection of the vertical geodetic output used (`deflection_model`): the model's
/// name (`config` for a configured ξ, η), ξ and η at the geodetic position and the model's own
/// 1σ per component, arcsec.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeflectionModel {
    /// The model's name, or `config`.
    pub model: String,
    /// ξ, arcsec.
    pub xi_arcsec: f64,
    /// η, arcsec.
    pub eta_arcsec: f64,
    /// 1σ per component, arcsec.
    pub sigma_arcsec: f64,
}

/// The deflection of the vertical measured against a geodetic reference (`deflection`):
/// ξ = Φ − φ_ref, η = (Λ − λ_ref) cos φ_ref, arcsec, with their 1σ (the astronomical position's
/// without `[errors] gravity_ug`, and the reference's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeasuredDeflection {
    /// ξ, arcsec.
    pub xi_arcsec: f64,
    /// η, arcsec.
    pub eta_arcsec: f64,
    /// 1σ of ξ, arcsec.
    pub sigma_xi_arcsec: f64,
    /// 1σ of η, arcsec.
    pub sigma_eta_arcsec: f64,
    /// `gga` (a time source's GNSS position) or `site` (`[site] geodetic_lat_deg`, …).
    pub reference: String,
    /// The reference's geodetic latitude, degrees.
    pub reference_lat: f64,
    /// The reference's geodetic longitude, degrees.
    pub reference_lon: f64,
    /// The reference's 1σ per horizontal axis, m.
    pub reference_sigma_m: f64,
}

/// A published fix (docs/interface.md fields first).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fix {
    /// `"FIX"`.
    pub class: &'static str,
    /// Fix counter, from 1.
    pub seq: u64,
    /// Mid-time of the window, ISO-8601 UTC with microseconds and `Z`.
    pub time: String,
    /// Astronomical latitude, degrees.
    pub lat: f64,
    /// Astronomical longitude, degrees, east positive.
    pub lon: f64,
    /// Azimuth of body +x, degrees clockwise from north, [0, 360).
    pub azimuth: f64,
    /// 1σ north, m.
    pub sigma_n_m: f64,
    /// 1σ east, m.
    pub sigma_e_m: f64,
    /// 1σ azimuth, arcsec.
    pub sigma_azimuth_arcsec: f64,
    /// Row-major covariance of (north m, east m, azimuth rad).
    pub cov: [f64; 9],
    /// Tracker frames used.
    pub frames: usize,
    /// Tracker frames rejected.
    pub rejected: usize,
    /// Geodetic latitude, degrees (only with `[site]` deflection).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lat_geodetic: Option<f64>,
    /// Geodetic longitude, degrees (only with `[site]` deflection).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lon_geodetic: Option<f64>,
    /// 1σ north of the geodetic position, m: `sigma_n_m` with the model's σ in place of
    /// `[errors] gravity_ug`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geodetic_sigma_n_m: Option<f64>,
    /// 1σ east of the geodetic position, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geodetic_sigma_e_m: Option<f64>,
    /// Inclinometer samples used.
    pub samples: usize,
    /// Inclinometer samples the window's outlier gate left out (per source in `sources`).
    pub tilt_rejected: usize,
    /// First tracker frame of the window, ISO-8601 UTC.
    pub start: String,
    /// Last tracker frame of the window, ISO-8601 UTC.
    pub end: String,
    /// Per source.
    pub sources: Vec<SourceCount>,
    /// Rejected tracker frames by reason (`outlier`, `invalid`, `bad-quaternion`).
    pub rejected_by: BTreeMap<String, usize>,
    /// Mean body roll φb and pitch θb, degrees.
    pub tilt_deg: [f64; 2],
    /// Empirical against model scatter.
    pub scatter: Scatter,
    /// Corrections applied.
    pub corrections: Corrections,
    /// EOP age.
    pub eop: EopInfo,
    /// Clock.
    pub clock: ClockInfo,
    /// `partial` (end of recording or a turn, shorter than configured), `eop-predicted`,
    /// `eop-expiring` (fewer than `[eop] warn_days` left in the table),
    /// `scatter-too-large`, `scatter-too-small`, `tilt-degraded`, `calibrated`,
    /// `air-configured` (a meteo source sent nothing usable during the window).
    pub flags: Vec<&'static str>,
    /// The white-noise part of `cov` (tracker σc, σb, accelerometer σa over the window),
    /// row-major 3×3 like `cov`: what a session weights the window by.
    pub cov_white: [f64; 9],
    /// The level-frame bias part of `cov` (gravity σg, clock σT): what two faces do not cancel.
    pub cov_level: [f64; 9],
    /// The `[calibration]` removed from this window's tilt (`tilt_deg` is after it), or null.
    pub calibration: Option<Calibration>,
    /// The deflection geodetic output used (with `[site]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deflection_model: Option<DeflectionModel>,
    /// The deflection measured against a geodetic reference (GGA or `[site]`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deflection: Option<MeasuredDeflection>,
    /// The air the window's refraction was computed with (a meteo source or
    /// `[refraction] model = "erfa"` configured).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refraction: Option<AirReport>,
}

impl Fix {
    /// The first number of this FIX that is not finite, by name (`None`: all are).
    pub(crate) fn non_finite(&self) -> Option<&'static str> {
        let f = self;
        let bad = |v: &[f64]| v.iter().any(|x| !x.is_finite());
        let sc = &f.scatter;
        let c = &f.corrections;
        let fields: [(&'static str, bool); 14] = [
            ("position", bad(&[f.lat, f.lon, f.azimuth])),
            (
                "sigma",
                bad(&[f.sigma_n_m, f.sigma_e_m, f.sigma_azimuth_arcsec]),
            ),
            ("cov", bad(&f.cov)),
            ("cov_white", bad(&f.cov_white)),
            ("cov_level", bad(&f.cov_level)),
            (
                "geodetic position",
                bad(&[
                    f.lat_geodetic.unwrap_or(0.0),
                    f.lon_geodetic.unwrap_or(0.0),
                    f.geodetic_sigma_n_m.unwrap_or(0.0),
                    f.geodetic_sigma_e_m.unwrap_or(0.0),
                ]),
            ),
            (
                "deflection",
                bad(&f
                    .deflection_model
                    .as_ref()
                    .map_or([0.0; 2], |d| [d.xi_arcsec, d.eta_arcsec]))
                    || bad(&f.deflection.as_ref().map_or([0.0; 4], |d| {
                        [
                            d.xi_arcsec,
                            d.eta_arcsec,
                            d.sigma_xi_arcsec,
                            d.sigma_eta_arcsec,
                        ]
                    })),
            ),
            ("tilt_deg", bad(&f.tilt_deg)),
            ("scatter", bad(&sc.tracker_arcsec) || bad(&sc.tilt_arcsec)),
            (
                "scatter sigma",
                bad(&[
                    sc.model_sigma_n_m,
                    sc.model_sigma_e_m,
                    sc.empirical_sigma_n_m,
                    sc.empirical_sigma_e_m,
                ]),
            ),
            (
                "scatter chi2",
                bad(&[sc.chi2.unwrap_or(0.0), sc.p_upper.unwrap_or(0.0)]),
            ),
            (
                "corrections",
                bad(&[
                    c.annual_aberration_arcsec,
                    c.diurnal_aberration_arcsec,
                    c.refraction_arcsec,
                    c.total_arcsec,
                ]),
            ),
            ("eop age_days", bad(&[f.eop.age_days])),
            ("clock sigma_s", bad(&[f.clock.sigma_s])),
        ];
        fields.iter().find(|(_, b)| *b).map(|(n, _)| *n)
    }
}

/// A window that was not published as a fix, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Discarded {
    /// `"WINDOW"`.
    pub class: &'static str,
    /// Window counter (fixes and discarded windows together), from 1.
    pub window: u64,
    /// Mid-time of the window, when known.
    pub time: Option<String>,
    /// First tracker frame, when known.
    pub start: Option<String>,
    /// Last tracker frame, when known.
    pub end: Option<String>,
    /// Tracker frames in the window.
    pub frames: usize,
    /// Inclinometer samples matched to it.
    pub samples: usize,
    /// `motion`, `too-few-frames`, `too-few-tilt-samples`, `solve-failed`.
    pub reason: &'static str,
    /// A human-readable detail.
    pub detail: String,
    /// As for a fix (`partial`).
    pub flags: Vec<&'static str>,
}

/// One face of a session: the windows measured at one rig azimuth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionFace {
    /// Mean solved azimuth of body +x, degrees, [0, 360).
    pub azimuth: f64,
    /// Windows in the face.
    pub windows: usize,
    /// Tracker frames in them.
    pub frames: usize,
    /// First frame of the face's first window, ISO-8601 UTC.
    pub start: String,
    /// Last frame of its last window.
    pub end: String,
    /// χ² of its windows' residuals after the adjustment (against their white covariance).
    pub chi2: f64,
    /// Mean residual (north m, east m) of its windows.
    pub residual_m: [f64; 2],
}

/// A session: the windows of one station combined across faces (docs/interface.md fields first).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Session {
    /// `"SESSION"`.
    pub class: String,
    /// Session object counter, from 1.
    pub seq: u64,
    /// Mid-time of the span, ISO-8601 UTC.
    pub time: String,
    /// First frame of the first window.
    pub start: String,
    /// Last frame of the last window.
    pub end: String,
    /// Astronomical latitude, degrees.
    pub lat: f64,
    /// Astronomical longitude, degrees, east positive.
    pub lon: f64,
    /// 1σ north, m.
    pub sigma_n_m: f64,
    /// 1σ east, m.
    pub sigma_e_m: f64,
    /// Row-major 2×2 covariance of (north m, east m).
    pub cov: [f64; 4],
    /// Windows used.
    pub windows: usize,
    /// One per face, in the order they were first measured.
    pub faces: Vec<SessionFace>,
    /// The total calibration (configured plus found), or null where the session cannot
    /// separate bias from position (one face, no known point).
    pub calibration: Option<Calibration>,
    /// `single-face`, `known-point`, `faces-inconsistent`, `calibrated`.
    pub flags: Vec<String>,
    /// Station counter: a new station (a move, or a reset) starts a new one.
    pub station: u64,
    /// `faces`, `known-point` or `single-face`.
    pub mode: String,
    /// Residual χ² of every window against its white covariance.
    pub chi2: f64,
    /// Its degrees of freedom.
    pub dof: usize,
    /// Probability of a χ² at least this large if the faces agree (null without dof).
    pub p_upper: Option<f64>,
    /// Geodetic latitude, degrees (with `[site]`'s deflection).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lat_geodetic: Option<f64>,
    /// Geodetic longitude, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lon_geodetic: Option<f64>,
    /// 1σ north of the geodetic position, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geodetic_sigma_n_m: Option<f64>,
    /// 1σ east of the geodetic position, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geodetic_sigma_e_m: Option<f64>,
    /// The deflection geodetic output used, at the session's geodetic position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deflection_model: Option<DeflectionModel>,
    /// The deflection measured against its windows' mean geodetic reference.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deflection: Option<MeasuredDeflection>,
}

/// One pipeline output.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A fix.
    Fix(Box<Fix>),
    /// A discarded window.
    Discarded(Box<Discarded>),
}

impl Output {
    /// The object as one JSON line (no newline).
    pub fn to_json(&self) -> String {
        let mut buf = Vec::new();
        self.write_json(&mut buf);
        String::from_utf8(buf).unwrap_or_default()
    }

    /// [`Output::to_json`] appended to `buf` (a buffer reused from line to line).
    fn write_json(&self, buf: &mut Vec<u8>) {
        let start = buf.len();
        // Serialising plain structs of numbers and strings cannot fail; a non-finite float
        // becomes `null` in serde_json.
        let r = match self {
            Output::Fix(f) => serde_json::to_writer(&mut *buf, f),
            Output::Discarded(d) => serde_json::to_writer(&mut *buf, d),
        };
        if let Err(e) = r {
            buf.truncate(start);
            buf.extend_from_slice(
                format!("{{\"class\":\"ERROR\",\"message\":\"{e}\"}}").as_bytes(),
            );
        }
    }
}

/// Output formats of `starfix solve`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// One JSON object per line (FIX and WINDOW).
    Ndjson,
    /// One row per fix, with a header.
    Csv,
    /// A GeoJSON FeatureCollection of the fixes (points at lon, lat).
    Geojson,
}

/// CSV columns of a fix.
pub const CSV_HEADER: &str = "seq,time,lat,lon,azimuth,sigma_n_m,sigma_e_m,sigma_azimuth_arcsec,frames,rejected,samples,lat_geodetic,lon_geodetic,flags";

/// Writes outputs in one format.
#[derive(Debug)]
pub struct Writer<W: Write> {
    out: W,
    format: Format,
    started: bool,
    features: Vec<serde_json::Value>,
    /// The NDJSON line being written (kept: a FIX line is some kilobytes).
    line: Vec<u8>,
}

impl<W: Write> Writer<W> {
    /// A writer of `format` into `out`.
    pub fn new(out: W, format: Format) -> Self {
        Writer {
            out,
            format,
            started: false,
            features: Vec::new(),
            line: Vec::new(),
        }
    }

    /// Writes one output (CSV and GeoJSON carry fixes only).
    pub fn write(&mut self, o: &Output) -> std::io::Result<()> {
        match self.format {
            Format::Ndjson => {
                self.line.clear();
                o.write_json(&mut self.line);
                self.line.push(b'\n');
                self.out.write_all(&self.line)
            }
            Format::Csv => {
                if !self.started {
                    writeln!(self.out, "{CSV_HEADER}")?;
                    self.started = true;
                }
                if let Output::Fix(f) = o {
                    let opt = |v: Option<f64>| v.map(|x| format!("{x:.9}")).unwrap_or_default();
                    writeln!(
                        self.out,
                        "{},{},{:.9},{:.9},{:.7},{:.4},{:.4},{:.3},{},{},{},{},{},{}",
                        f.seq,
                        f.time,
                        f.lat,
                        f.lon,
                        f.azimuth,
                        f.sigma_n_m,
                        f.sigma_e_m,
                        f.sigma_azimuth_arcsec,
                        f.frames,
                        f.rejected,
                        f.samples,
                        opt(f.lat_geodetic),
                        opt(f.lon_geodetic),
                        f.flags.join(";")
                    )?;
                }
                Ok(())
            }
            Format::Geojson => {
                if let Output::Fix(f) = o {
                    let props = serde_json::to_value(f).unwrap_or(serde_json::Value::Null);
                    self.features.push(serde_json::json!({
                        "type": "Feature",
                        "geometry": {"type": "Point", "coordinates": [f.lon, f.lat]},
                        "properties": props,
                    }));
                }
                Ok(())
            }
        }
    }

    /// Writes a SESSION object (NDJSON only: CSV and GeoJSON carry fixes).
    pub fn write_session(&mut self, s: &Session) -> std::io::Result<()> {
        match self.format {
            Format::Ndjson => writeln!(self.out, "{}", s.to_json()),
            Format::Csv | Format::Geojson => Ok(()),
        }
    }

    /// Ends the document (GeoJSON is written here) and flushes.
    pub fn finish(mut self) -> std::io::Result<W> {
        match self.format {
            Format::Geojson => {
                let doc = serde_json::json!({
                    "type": "FeatureCollection",
                    "features": std::mem::take(&mut self.features),
                });
                writeln!(self.out, "{doc}")?;
            }
            Format::Csv if !self.started => writeln!(self.out, "{CSV_HEADER}")?,
            _ => {}
        }
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn sample_fix() -> Fix {
        Fix {
            class: "FIX",
            seq: 1,
            time: "2024-06-15T13:45:30.000000Z".into(),
            lat: 35.0,
            lon: 50.0,
            azimuth: 0.0,
            sigma_n_m: 1.0,
            sigma_e_m: 2.0,
            sigma_azimuth_arcsec: 3.0,
            cov: [1.0, 0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 2.1e-10],
            frames: 297,
            rejected: 3,
            lat_geodetic: None,
            lon_geodetic: None,
            geodetic_sigma_n_m: None,
            geodetic_sigma_e_m: None,
            samples: 1200,
            tilt_rejected: 0,
            start: "2024-06-15T13:45:00.000000Z".into(),
            end: "2024-06-15T13:46:00.000000Z".into(),
            sources: vec![],
            rejected_by: BTreeMap::new(),
            tilt_deg: [0.0, 0.0],
            scatter: Scatter {
                tracker_arcsec: [0.0; 3],
                tilt_arcsec: [0.0; 2],
                model_sigma_n_m: 0.0,
                model_sigma_e_m: 0.0,
                empirical_sigma_n_m: 0.0,
                empirical_sigma_e_m: 0.0,
                chi2: None,
                dof: None,
                p_upper: None,
            },
            corrections: Corrections {
                annual_aberration_arcsec: 0.0,
                diurnal_aberration_arcsec: 0.0,
                refraction_arcsec: 0.0,
                total_arcsec: 0.0,
                refraction_model: "none",
            },
            eop: EopInfo {
                age_days: -3.0,
                predicted: false,
            },
            clock: ClockInfo {
                sigma_s: 0.5,
                basis: "device",
                steps: 0,
            },
            flags: vec![],
            cov_white: [0.0; 9],
            cov_level: [0.0; 9],
            calibration: None,
            deflection_model: None,
            deflection: None,
            refraction: None,
        }
    }

    #[test]
    fn fix_json_has_contract_fields_and_no_geodetic_without_site() {
        let j: serde_json::Value =
            serde_json::from_str(&Output::Fix(Box::new(sample_fix())).to_json()).expect("json");
        for k in [
            "class",
            "seq",
            "time",
            "lat",
            "lon",
            "azimuth",
            "sigma_n_m",
            "sigma_e_m",
            "sigma_azimuth_arcsec",
            "cov",
            "frames",
            "rejected",
        ] {
            assert!(j.get(k).is_some(), "{k}");
        }
        assert_eq!(j["class"], "FIX");
        assert_eq!(j["cov"].as_array().map(Vec::len), Some(9));
        for k in [
            "lat_geodetic",
            "geodetic_sigma_n_m",
            "deflection_model",
            "deflection",
        ] {
            assert!(j.get(k).is_none(), "{k}");
        }
    }

    #[test]
    fn csv_and_geojson() {
        let o = Output::Fix(Box::new(sample_fix()));
        let mut w = Writer::new(Vec::new(), Format::Csv);
        w.write(&o).expect("write");
        let text = String::from_utf8(w.finish().expect("finish")).expect("utf8");
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(
            lines[0].split(',').count(),
            lines[1].split(',').count(),
            "{text}"
        );
        let mut w = Writer::new(Vec::new(), Format::Geojson);
        w.write(&o).expect("write");
        let doc: serde_json::Value =
            serde_json::from_slice(&w.finish().expect("finish")).expect("json");
        assert_eq!(doc["features"][0]["geometry"]["coordinates"][1], 35.0);
    }
}

/// The FIX's `refraction`: the model and the air a window was solved with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AirReport {
    /// `bennett`, `erfa` or `none`.
    pub model: &'static str,
    /// Pressure, hPa.
    pub pressure_hpa: f64,
    /// Temperature, °C.
    pub temperature_c: f64,
    /// Relative humidity, %.
    pub humidity_pct: f64,
    /// The meteo source's name, or `config` when the configured air stood in (for any of
    /// the three: the FIX is flagged `air-configured` when a meteo source is configured).
    pub source: String,
    /// Readings averaged over the window.
    pub samples: u32,
    /// 1σ of the refraction applied, arcsec (in `cov`).
    pub sigma_arcsec: f64,
}
