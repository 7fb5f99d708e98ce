//! Sessions: the FIX objects of one station grouped into faces by their solved azimuth and
//! adjusted together ([`fusion::session::adjust`]), so the body-fixed tilt bias is estimated
//! instead of carried as error. docs/error-model.md §6 has the mathematics.
//!
//! A session is fed FIX objects, live ([`WindowRecord::from_fix`]) or from a fix log
//! ([`WindowRecord::from_json`]): both carry the same fields (solved position and azimuth,
//! the tilt used, the white-only and level-frame covariances, the calibration applied), so
//! `starfix session` rebuilds exactly what the service published.
//!
//! Rules (defaults in `[session]`, docs/configuration.md):
//! - **Faces.** A window joins the first face whose mean azimuth is within
//!   `face_tolerance_deg` (10°) of its own; otherwise it opens a new face.
//! - **New station.** A window whose difference from the session's prediction of it exceeds
//!   `new_station_sigma`² (25) in χ² (2 dof) starts a new session: the rig has been moved.
//!   The covariance of the difference holds the windows' white noise and the body-fixed
//!   bias as it depends on the face (a bias turns with the rig: two faces 180° apart differ
//!   by twice it), from `[errors] alignment_deg` or the calibration's σ
//!   ([`fusion::session::Session::station_test`]). So does a window whose GGA reference lies
//!   more than [`GGA_JUMP_M`] (or 5σ of the two references) from the previous window's. A
//!   reset does the same on request.
//! - **Weights.** An error model of zeros (noise-free data) cannot weigh the windows: they
//!   are weighted equally and the SESSION is flagged `weights-equal`.
//! - **Calibration.** Windows are taken back to the raw tilt (the calibration they applied
//!   added back, exactly) and the adjustment starts from the configured calibration, so the
//!   bias it finds is the total, ready to copy into `[calibration]`.
//! - **Bounded.** A face keeps its last [`MAX_WINDOWS_PER_FACE`] windows; older ones drop
//!   out (a rig runs for months: every window kept, and re-adjusted on every FIX, grew
//!   memory ~0.5 kB and the adjustment's work by one window per FIX without end).

use fusion::covariance::{Inconsistency, EARTH_RADIUS_M};
use fusion::session::{self, Adjustment, Mode};
use fusion::solver::{wrap_pi, Mount, Solution};
use fusion::tilt::Tilt;
use fusion::units::ARCSEC;
use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use crate::config;
use crate::fixout::{Calibration, Fix, MeasuredDeflection, Session as SessionObject, SessionFace};
use crate::gravity::Reference;

/// A window's GGA reference this far (m) from the previous window's, or 5σ of the two
/// references together if that is more, is a new station. An autonomous receiver at HDOP 1
/// wanders ~3.5 m per axis (HDOP × UERE / √2, [`crate::gravity::gga_uere_m`]): 25 m is
/// beyond its noise and far below what the astronomical position alone can tell (its σ is
/// tens of metres per window and the Mahalanobis test needs 5 of them).
pub const GGA_JUMP_M: f64 = 25.0;

/// Windows a face keeps: two hours of 30 s windows. Their white-noise part of the session
/// σ is then σ_window/√240 (29 m → 1.9 m for the Table 1 tracker and inclinometer), far
/// below the level-frame part that no number of windows averages away (gravity and clock,
/// ~300 m with the Table 1 defaults). Every FIX re-adjusts them on the service's I/O
/// thread (two faces re-solve each one), and unbounded, their buffers grow the heap
/// without end.
pub const MAX_WINDOWS_PER_FACE: usize = 240;

/// What a session takes from a FIX (the same fields live and in a fix log).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowRecord {
    /// FIX counter.
    pub seq: u64,
    /// Mid-time, ISO-8601 UTC.
    pub time: String,
    /// First frame.
    pub start: String,
    /// Last frame.
    pub end: String,
    /// Astronomical latitude, degrees.
    pub lat: f64,
    /// Astronomical longitude, degrees.
    pub lon: f64,
    /// Azimuth of body +x, degrees.
    pub azimuth: f64,
    /// Full covariance (north m, east m, azimuth rad), row-major.
    pub cov: [f64; 9],
    /// Its white-noise part.
    pub cov_white: [f64; 9],
    /// Its level-frame bias part (gravity, clock).
    pub cov_level: [f64; 9],
    /// Tilt used in the solve (after the calibration), degrees.
    pub tilt_deg: [f64; 2],
    /// Tracker frames.
    pub frames: usize,
    /// The calibration the window applied.
    #[serde(default)]
    pub calibration: Option<Calibration>,
    /// The deflection it measured against a geodetic reference (with the reference).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deflection: Option<MeasuredDeflection>,
}

impl WindowRecord {
    /// From a FIX of this process.
    pub fn from_fix(f: &Fix) -> Self {
        WindowRecord {
            seq: f.seq,
            time: f.time.clone(),
            start: f.start.clone(),
            end: f.end.clone(),
            lat: f.lat,
            lon: f.lon,
            azimuth: f.azimuth,
            cov: f.cov,
            cov_white: f.cov_white,
            cov_level: f.cov_level,
            tilt_deg: f.tilt_deg,
            frames: f.frames,
            calibration: f.calibration,
            deflection: f.deflection.clone(),
        }
    }

    /// From a logged object: `None` unless it is a FIX with every field a session needs
    /// (a FIX written before sessions existed lacks `cov_white`).
    pub fn from_json(v: &serde_json::Value) -> Option<Self> {
        if v.get("class")?.as_str()? != "FIX" {
            return None;
        }
        serde_json::from_value(v.clone()).ok()
    }

    fn block(m: &[f64; 9]) -> Matrix2<f64> {
        Matrix2::new(m[0], m[1], m[3], m[4])
    }

    fn applied(&self) -> Vector2<f64> {
        self.calibration.map_or_else(Vector2::zeros, |c| {
            Vector2::new(c.tilt_offset_arcsec[0], c.tilt_offset_arcsec[1]) * ARCSEC
        })
    }

    /// The window as the adjustment takes it, at its raw (uncalibrated) tilt.
    fn to_window(&self, mount: &Mount, face: usize) -> Result<session::Window, fusion::Error> {
        let solved = Solution {
            lat: self.lat.to_radians(),
            lon: self.lon.to_radians(),
            azimuth: self.azimuth.to_radians(),
        };
        let tilt = Tilt::from_degrees(self.tilt_deg[0], self.tilt_deg[1]);
        let a = self.applied();
        // Exactly what the window would have solved without its calibration.
        let solution = session::corrected(&solved, &tilt, mount, &(-a))?;
        let white = Self::block(&self.cov_white);
        Ok(session::Window {
            solution,
            tilt: Tilt {
                roll: tilt.roll + a.x,
                pitch: tilt.pitch + a.y,
            },
            white,
            level: Self::block(&self.cov_level),
            bias: Self::block(&self.cov) - white,
            face,
        })
    }
}

/// Settings of a session.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionSettings {
    /// `[session]`.
    pub session: config::Session,
    /// `[mount]`.
    pub mount: Mount,
    /// `[calibration]`: the starting bias.
    pub calibration: Option<config::Calibration>,
    /// Windows a face keeps ([`MAX_WINDOWS_PER_FACE`]).
    pub max_windows_per_face: usize,
    /// `[errors] alignment_deg`: the prior σ of the body-fixed bias per axis in the
    /// new-station test (without a calibration; 0: [`UNMODELLED_BIAS_DEG`]).
    pub alignment_deg: f64,
    /// `[site]`: the deflection for the session's geodetic position.
    pub site: Option<config::Site>,
    /// `[errors] gravity_ug`: its part of the session's σ, which the model's σ replaces.
    pub gravity_ug: f64,
}

/// How far, as a fraction of its prior σ, the body-fixed bias of a new window may have moved
/// from the session's in the new-station test: a rig knocked or an inclinometer re-zeroed
/// changes the bias, and one window cannot tell that from a move (any displacement is some
/// bias at its azimuth). At σe = 0.01°, 9″ (280 m): a bias change of 30″ stays one station
/// (`faces-inconsistent` says what happened), a move of 1.4 km or more does not.
pub const BIAS_STABILITY: f64 = 0.25;

/// The body-fixed bias σ the new-station test assumes when `[errors] alignment_deg` is zero
/// (an error model of zeros, noise-free data): the paper's σe (Table 1). A bias is not
/// excluded by configuring it away, and with no term for it two faces of one station, which
/// differ by twice the bias, would always be two stations.
pub const UNMODELLED_BIAS_DEG: f64 = 0.01;

impl SessionSettings {
    /// From a configuration (`[mount]` absent: the zenith mount's 0° would be wrong, so the
    /// caller must have checked it; identity is used).
    pub fn from_config(c: &config::Config) -> Self {
        let m = c.mount.unwrap_or(config::Mount {
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_deg: 0.0,
        });
        SessionSettings {
            session: c.session.clone(),
            mount: Mount::from_degrees(m.roll_deg, m.pitch_deg, m.yaw_deg),
            calibration: c.calibration,
            max_windows_per_face: MAX_WINDOWS_PER_FACE,
            alignment_deg: c.errors.alignment_deg,
            site: c.site.clone(),
            gravity_ug: c.errors.gravity_ug,
        }
    }

    /// The prior covariance of the body-fixed bias (roll, pitch), rad²: a calibration's own
    /// σ, else the alignment σ of `[errors]` (eq. 9, its two horizontal components).
    pub fn bias_cov(&self) -> Matrix2<f64> {
        let s = match self.calibration {
            Some(c) => Vector2::new(c.sigma_arcsec[0], c.sigma_arcsec[1]) * ARCSEC,
            None => {
                let deg = if self.alignment_deg > 0.0 {
                    self.alignment_deg
                } else {
                    UNMODELLED_BIAS_DEG
                };
                Vector2::repeat(deg.to_radians())
            }
        };
        Matrix2::from_diagonal(&s.component_mul(&s))
    }
}

#[derive(Debug, Clone)]
struct Face {
    /// Σ (cos ψ, sin ψ) of its windows: the circular mean.
    sum: Vector2<f64>,
}

impl Face {
    fn azimuth_deg(&self) -> f64 {
        let a = self.sum.y.atan2(self.sum.x).to_degrees().rem_euclid(360.0);
        if a >= 360.0 {
            0.0
        } else {
            a
        }
    }
}

/// The session state: windows of the current station, their faces, the latest SESSION.
#[derive(Debug, Clone)]
pub struct SessionState {
    settings: SessionSettings,
    windows: Vec<(WindowRecord, usize)>,
    faces: Vec<Face>,
    /// The windows as the adjustment takes them, entered once each; `None` once one could
    /// not be entered (then no SESSION until the next station, as a singular window has).
    fit: Option<session::Session>,
    seq: u64,
    station: u64,
    current: Option<SessionObject>,
    /// Why there is no SESSION, when there is none though windows came in.
    unavailable: Option<String>,
}

impl SessionState {
    /// An empty session.
    pub fn new(settings: SessionSettings) -> Self {
        SessionState {
            fit: Some(Self::empty_fit(&settings)),
            settings,
            windows: Vec::new(),
            faces: Vec::new(),
            seq: 0,
            station: 1,
            current: None,
            unavailable: None,
        }
    }

    /// The latest SESSION object, if any window has come in.
    pub fn current(&self) -> Option<&SessionObject> {
        self.current.as_ref()
    }

    /// Why the windows of the current station give no SESSION (a window the adjustment could
    /// not take, or an adjustment that failed); `None` when there is one or no window yet.
    pub fn why_no_session(&self) -> Option<&str> {
        self.unavailable.as_deref()
    }

    /// The windows of the current session, in order (for the state file and plots).
    pub fn windows(&self) -> impl Iterator<Item = &WindowRecord> {
        self.windows.iter().map(|(w, _)| w)
    }

    /// The face of each window, in order.
    pub fn faces_of_windows(&self) -> impl Iterator<Item = usize> + '_ {
        self.windows.iter().map(|(_, f)| *f)
    }

    /// Counters to persist: (SESSION seq, station).
    pub fn counters(&self) -> (u64, u64) {
        (self.seq, self.station)
    }

    /// Restores the counters (after a restart, before the windows are fed again).
    pub fn restore_counters(&mut self, seq: u64, station: u64) {
        self.seq = seq;
        self.station = station.max(1);
    }

    /// Starts a new session (a new station): the windows so far are forgotten.
    pub fn reset(&mut self) {
        self.windows.clear();
        self.faces.clear();
        self.fit = Some(Self::empty_fit(&self.settings));
        self.current = None;
        self.unavailable = None;
        self.station += 1;
    }

    /// The open session as text for a state file: one header line
    /// `{"class":"SESSION-STATE","seq":…,"station":…}`, then one line per window (the FIX
    /// fields a session needs). [`SessionState::restore`] reads it back.
    pub fn to_state_text(&self) -> String {
        let mut out = serde_json::json!({
            "class": "SESSION-STATE",
            "seq": self.seq,
            "station": self.station,
        })
        .to_string();
        out.push('\n');
        for w in self.windows() {
            let mut v = serde_json::to_value(w).unwrap_or_default();
            if let Some(m) = v.as_object_mut() {
                m.insert("class".into(), "FIX".into());
            }
            out.push_str(&v.to_string());
            out.push('\n');
        }
        out
    }

    /// Restores a session from [`SessionState::to_state_text`]'s text (or any fix log: its
    /// FIX lines are replayed through the station rule). Lines that are not a usable FIX are
    /// skipped and counted: returns (windows restored, lines skipped).
    pub fn restore(&mut self, text: &str) -> (usize, usize) {
        let (mut ok, mut skipped) = (0, 0);
        let mut counters = None;
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
                skipped += 1;
                continue;
            };
            if v["class"] == "SESSION-STATE" {
                counters = Some((
                    v["seq"].as_u64().unwrap_or(0),
                    v["station"].as_u64().unwrap_or(1),
                ));
                continue;
            }
            match WindowRecord::from_json(&v) {
                Some(w) => {
                    self.handle_fix(w);
                    ok += 1;
                }
                None => skipped += 1,
            }
        }
        if let Some((seq, station)) = counters {
            self.seq = seq;
            self.station = station.max(1);
            if let Some(c) = self.current.as_mut() {
                c.seq = self.seq;
                c.station = self.station;
            }
        }
        (ok, skipped)
    }

    fn face_for(&mut self, azimuth_deg: f64) -> usize {
        let tol = self.settings.session.face_tolerance_deg;
        let dir = Vector2::new(
            azimuth_deg.to_radians().cos(),
            azimuth_deg.to_radians().sin(),
        );
        for (i, f) in self.faces.iter_mut().enumerate() {
            let d = (azimuth_deg - f.azimuth_deg() + 180.0).rem_euclid(360.0) - 180.0;
            if d.abs() <= tol {
                f.sum += dir;
                return i;
            }
        }
        self.faces.push(Face { sum: dir });
        self.faces.len() - 1
    }

    /// Whether `w` was measured at another station: the new-station test
    /// ([`fusion::session::Session::station_test`]) — the difference between the window
    /// and the session's prediction of it, against the covariance of that difference with
    /// the body-fixed bias's dependence on the face in it — beyond `new_station_sigma`²
    /// (χ² with 2 degrees of freedom: 25 for the default 5, a false alarm once in 2.7e5
    /// windows). docs/robustness.md has the rule and what it can and cannot see.
    fn moved(&self, w: &WindowRecord) -> bool {
        let Some(fit) = self.fit.as_ref() else {
            return false;
        };
        let Ok(win) = w.to_window(&self.settings.mount, 0) else {
            return false;
        };
        let k = self.settings.session.new_station_sigma;
        let prior = self.settings.bias_cov();
        let change = prior * BIAS_STABILITY.powi(2);
        match fit.station_test(&win, &prior, &change) {
            Ok(Some(t)) => t.chi2 > k * k,
            // No windows yet, or a test that cannot be formed (a pole): not a move.
            _ => false,
        }
    }

    /// Whether `w`'s GGA reference lies farther than [`GGA_JUMP_M`] (or 5σ of the two) from
    /// the last GGA reference of the session: the receiver, and with it the rig, moved.
    fn reference_jumped(&self, w: &WindowRecord) -> bool {
        let Some(a) = w.deflection.as_ref().filter(|d| d.reference == "gga") else {
            return false;
        };
        let Some(b) = self
            .windows
            .iter()
            .rev()
            .find_map(|(p, _)| p.deflection.as_ref().filter(|d| d.reference == "gga"))
        else {
            return false;
        };
        let dn = (a.reference_lat - b.reference_lat).to_radians();
        let de = wrap_pi((a.reference_lon - b.reference_lon).to_radians())
            * b.reference_lat.to_radians().cos();
        let d = EARTH_RADIUS_M * dn.hypot(de);
        d > GGA_JUMP_M.max(5.0 * a.reference_sigma_m.hypot(b.reference_sigma_m))
    }

    /// The mean geodetic reference of the session's windows, if they have one (its kind the
    /// latest window's; its σ their mean: a reference's errors are not independent from one
    /// window to the next).
    fn reference(&self) -> Option<Reference> {
        let refs: Vec<&MeasuredDeflection> = self
            .windows
            .iter()
            .filter_map(|(w, _)| w.deflection.as_ref())
            .collect();
        let last = refs.last()?;
        let n = refs.len() as f64;
        let (lat0, lon0) = (refs[0].reference_lat, refs[0].reference_lon);
        let mean =
            |f: &dyn Fn(&MeasuredDeflection) -> f64| refs.iter().map(|d| f(d)).sum::<f64>() / n;
        Some(Reference {
            kind: if last.reference == "gga" {
                "gga"
            } else {
                "site"
            },
            lat_deg: lat0 + mean(&|d| d.reference_lat - lat0),
            lon_deg: crate::gravity::wrap180(
                lon0 + mean(&|d| crate::gravity::wrap180(d.reference_lon - lon0)),
            ),
            sigma_m: mean(&|d| d.reference_sigma_m),
        })
    }

    /// Adds a window and returns the new SESSION object (`None` only when not even the
    /// weighted mean can be formed: a singular covariance, which a FIX never has).
    pub fn handle_fix(&mut self, w: WindowRecord) -> Option<SessionObject> {
        if self.moved(&w) || self.reference_jumped(&w) {
            self.reset();
        }
        let face = self.face_for(w.azimuth);
        let mount = self.settings.mount;
        if let Some(mut fit) = self.fit.take() {
            match w.to_window(&mount, face).and_then(|x| fit.push(x)) {
                Ok(()) => self.fit = Some(fit),
                Err(e) => {
                    self.unavailable = Some(format!("FIX {} cannot be adjusted: {e}", w.seq));
                }
            }
        }
        self.windows.push((w, face));
        let kept = self.settings.max_windows_per_face.max(1);
        if self.windows.iter().filter(|(_, f)| *f == face).count() > kept {
            if let Some(i) = self.windows.iter().position(|(_, f)| *f == face) {
                let (old, _) = self.windows.remove(i);
                if let Some(fit) = self.fit.as_mut() {
                    fit.remove(i);
                }
                let a = old.azimuth.to_radians();
                self.faces[face].sum -= Vector2::new(a.cos(), a.sin());
            }
        }
        self.current = self.adjust_or_say();
        if self.current.is_some() {
            self.seq += 1;
            if let Some(c) = self.current.as_mut() {
                c.seq = self.seq;
            }
        }
        self.current.clone()
    }

    fn empty_fit(settings: &SessionSettings) -> session::Session {
        let prior = settings.calibration.map_or_else(Vector2::zeros, |c| {
            Vector2::new(c.tilt_offset_arcsec[0], c.tilt_offset_arcsec[1]) * ARCSEC
        });
        session::Session::new(settings.mount, prior)
    }

    fn adjust(&self) -> Option<SessionObject> {
        let known = self
            .settings
            .session
            .known
            .map(|(a, b)| (a.to_radians(), b.to_radians()));
        let fit = self.fit.as_ref()?;
        let faces = self.faces.len();
        let mut flags = Vec::new();
        let a = match fit.adjust(faces, known) {
            Ok(a) => a,
            Err(_) if faces >= 2 && known.is_none() => {
                // Faces too close in azimuth to separate the bias: the mean, honestly.
                flags.push("faces-unseparable".to_string());
                fit.adjust(1, None).ok()?
            }
            Err(_) => return None,
        };
        Some(self.object(&a, flags))
    }

    /// [`SessionState::adjust`], saying why when it gives nothing.
    fn adjust_or_say(&mut self) -> Option<SessionObject> {
        let out = self.adjust();
        if out.is_some() {
            self.unavailable = None;
        } else if self.unavailable.is_none() {
            let known = self
                .settings
                .session
                .known
                .map(|(a, b)| (a.to_radians(), b.to_radians()));
            self.unavailable = Some(match self.fit.as_ref().map(|f| f.adjust(1, known)) {
                Some(Err(e)) => format!("the session cannot be adjusted: {e}"),
                _ => "the session cannot be adjusted".into(),
            });
        }
        out
    }

    fn object(&self, a: &Adjustment, mut flags: Vec<String>) -> SessionObject {
        match a.mode {
            Mode::SingleFace => flags.push("single-face".into()),
            Mode::KnownPoint => flags.push("known-point".into()),
            Mode::Faces => {}
        }
        if a.consistency.and_then(|c| c.flag) == Some(Inconsistency::ScatterTooLarge) {
            flags.push("faces-inconsistent".into());
        }
        if a.weights_equal {
            flags.push("weights-equal".into());
        }
        if self.settings.calibration.is_some() {
            flags.push("calibrated".into());
        }
        let calibration = match (a.bias, a.bias_cov) {
            (Some(b), Some(c)) => Some(Calibration {
                tilt_offset_arcsec: [b.x / ARCSEC, b.y / ARCSEC],
                sigma_arcsec: [
                    c[(0, 0)].max(0.0).sqrt() / ARCSEC,
                    c[(1, 1)].max(0.0).sqrt() / ARCSEC,
                ],
            }),
            _ => None,
        };
        let faces = self
            .faces
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let mine: Vec<usize> = (0..self.windows.len())
                    .filter(|&k| self.windows[k].1 == i)
                    .collect();
                let n = mine.len().max(1) as f64;
                let r = mine.iter().map(|&k| a.residuals[k]).sum::<Vector2<f64>>() / n;
                SessionFace {
                    azimuth: f.azimuth_deg(),
                    windows: mine.len(),
                    frames: mine.iter().map(|&k| self.windows[k].0.frames).sum(),
                    start: mine
                        .first()
                        .map(|&k| self.windows[k].0.start.clone())
                        .unwrap_or_default(),
                    end: mine
                        .last()
                        .map(|&k| self.windows[k].0.end.clone())
                        .unwrap_or_default(),
                    chi2: mine.iter().map(|&k| a.chi2_per_window[k]).sum(),
                    residual_m: [r.x, r.y],
                }
            })
            .collect();
        let start = self
            .windows
            .first()
            .map(|(w, _)| w.start.clone())
            .unwrap_or_default();
        let end = self
            .windows
            .last()
            .map(|(w, _)| w.end.clone())
            .unwrap_or_default();
        let parse = crate::timefmt::parse_iso_posix_micros;
        let time = match (parse(&start), parse(&end)) {
            (Some(s), Some(e)) => crate::timefmt::iso_posix_micros(s + (e - s) / 2, false),
            _ => start.clone(),
        };
        let astro = [a.lat.to_degrees(), a.lon.to_degrees()];
        let var = [a.cov[(0, 0)], a.cov[(1, 1)]];
        // Every window's gravity part is (R σg)² on each axis (`crate::gravity::geodetic`),
        // and no number of windows or faces averages it: the session carries it whole.
        let g = (EARTH_RADIUS_M * self.settings.gravity_ug * 1e-6).powi(2);
        let geo = self.settings.site.as_ref().and_then(|site| {
            let sigma = site.model_sigma_arcsec(self.settings.gravity_ug);
            let d = site.deflections.as_deref()?;
            Some(crate::gravity::geodetic(d, sigma, astro, var, [g, g], None))
        });
        let deflection = self
            .reference()
            .map(|r| crate::gravity::measured(&r, astro, var, [g, g]));
        SessionObject {
            class: "SESSION".into(),
            seq: self.seq,
            time,
            start,
            end,
            lat: a.lat.to_degrees(),
            lon: a.lon.to_degrees(),
            sigma_n_m: a.cov[(0, 0)].max(0.0).sqrt(),
            sigma_e_m: a.cov[(1, 1)].max(0.0).sqrt(),
            cov: [a.cov[(0, 0)], a.cov[(0, 1)], a.cov[(1, 0)], a.cov[(1, 1)]],
            windows: self.windows.len(),
            faces,
            calibration,
            flags,
            station: self.station,
            mode: match a.mode {
                Mode::Faces => "faces",
                Mode::KnownPoint => "known-point",
                Mode::SingleFace => "single-face",
            }
            .into(),
            chi2: a.chi2,
            dof: a.dof,
            p_upper: a.consistency.map(|c| c.p_upper),
            lat_geodetic: geo.as_ref().map(|g| g.lat),
            lon_geodetic: geo.as_ref().map(|g| g.lon),
            geodetic_sigma_n_m: geo.as_ref().map(|g| g.sigma_m[0]),
            geodetic_sigma_e_m: geo.as_ref().map(|g| g.sigma_m[1]),
            deflection_model: geo.map(|g| g.model),
            deflection,
        }
    }
}

impl SessionObject {
    /// The object as one JSON line (no newline).
    pub fn to_json(&self) -> String {
        // Plain numbers and strings: serialising cannot fail (non-finite floats become null).
        serde_json::to_string(self)
            .unwrap_or_else(|e| format!("{{\"class\":\"ERROR\",\"message\":\"{e}\"}}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A FIX of a noise-free rig at (35°, 50°) whose tilt reads `bias` too much, at azimuth
    /// `az`: its solved position is the truth moved by the bias (fusion::session's model).
    fn record(seq: u64, az: f64, bias_arcsec: [f64; 2]) -> WindowRecord {
        let mount = Mount::zenith();
        let tilt = Tilt::from_degrees(0.3, -0.2);
        let c = fusion::solver::forward(
            35f64.to_radians(),
            50f64.to_radians(),
            &tilt,
            az.to_radians(),
            &mount,
        );
        let read = Tilt {
            roll: tilt.roll + bias_arcsec[0] * ARCSEC,
            pitch: tilt.pitch + bias_arcsec[1] * ARCSEC,
        };
        let s = fusion::solver::solve(&c, &read, &mount).expect("solve");
        let diag = |n: f64, e: f64| [n, 0.0, 0.0, 0.0, e, 0.0, 0.0, 0.0, 1e-10];
        WindowRecord {
            seq,
            time: format!("2024-06-15T20:{:02}:30.000000Z", seq),
            start: format!("2024-06-15T20:{:02}:00.000000Z", seq),
            end: format!("2024-06-15T20:{:02}:59.800000Z", seq),
            lat: s.lat.to_degrees(),
            lon: s.lon.to_degrees(),
            azimuth: s.azimuth.to_degrees(),
            cov: diag(1.2e6, 1.2e6),
            cov_white: diag(2000.0, 2000.0),
            cov_level: diag(0.0, 0.0),
            tilt_deg: [read.roll.to_degrees(), read.pitch.to_degrees()],
            frames: 300,
            calibration: None,
            deflection: None,
        }
    }

    fn settings() -> SessionSettings {
        SessionSettings {
            session: config::Session::default(),
            mount: Mount::zenith(),
            calibration: None,
            max_windows_per_face: MAX_WINDOWS_PER_FACE,
            alignment_deg: 0.01,
            site: None,
            gravity_ug: 50.0,
        }
    }

    #[test]
    fn one_face_is_single_face_then_a_second_face_calibrates() {
        let mut s = SessionState::new(settings());
        let one = s
            .handle_fix(record(1, 30.0, [45.0, -5.0]))
            .expect("session");
        assert_eq!(one.flags, vec!["single-face"]);
        assert!(one.calibration.is_none());
        assert!(one.sigma_n_m > 1000.0);
        let two = s
            .handle_fix(record(2, 210.0, [45.0, -5.0]))
            .expect("session");
        assert_eq!(two.faces.len(), 2);
        assert!(two.flags.is_empty(), "{:?}", two.flags);
        let cal = two.calibration.expect("calibration");
        assert!((cal.tilt_offset_arcsec[0] - 45.0).abs() < 1e-3, "{cal:?}");
        assert!((cal.tilt_offset_arcsec[1] + 5.0).abs() < 1e-3, "{cal:?}");
        assert!(((two.lat - 35.0) * 3600.0).abs() < 1e-4);
        // √(2000/2) m: two windows' white variance halved.
        assert!(
            (two.sigma_n_m - 1000f64.sqrt()).abs() < 0.5,
            "{}",
            two.sigma_n_m
        );
        assert_eq!(two.seq, 2);
        assert_eq!(two.start, "2024-06-15T20:01:00.000000Z");
        assert_eq!(two.time, "2024-06-15T20:01:59.900000Z");
    }

    #[test]
    fn a_face_keeps_its_last_windows_only() {
        // Three kept per face: face A gets windows 1–5 (azimuths 28–32°), face B 6–7, then
        // A gets 8 (33°): A keeps 4, 5 and 8, B both of its own.
        let mut s = SessionState::new(SessionSettings {
            max_windows_per_face: 3,
            ..settings()
        });
        for seq in 1..=5 {
            s.handle_fix(record(seq, 27.0 + seq as f64, [45.0, -5.0]));
        }
        s.handle_fix(record(6, 210.0, [45.0, -5.0]));
        s.handle_fix(record(7, 211.0, [45.0, -5.0]));
        let last = s
            .handle_fix(record(8, 33.0, [45.0, -5.0]))
            .expect("session");
        let seqs: Vec<u64> = s.windows().map(|w| w.seq).collect();
        assert_eq!(seqs, vec![4, 5, 6, 7, 8]);
        assert_eq!(last.windows, 5);
        assert_eq!(last.faces[0].windows, 3);
        assert_eq!(last.faces[0].start, "2024-06-15T20:04:00.000000Z");
        assert_eq!(last.faces[1].windows, 2);
        // The face's mean azimuth is of the windows kept: (31 + 32 + 33) / 3, not 30.5 of
        // all six (the solved azimuths differ from these by the same small bias term).
        assert!(
            (last.faces[0].azimuth - 32.0).abs() < 0.05,
            "{:?}",
            last.faces[0]
        );
        // Noise-free windows: any subset of two faces recovers the bias exactly.
        let cal = last.calibration.expect("calibration");
        assert!((cal.tilt_offset_arcsec[0] - 45.0).abs() < 1e-3, "{cal:?}");
        assert!((cal.tilt_offset_arcsec[1] + 5.0).abs() < 1e-3, "{cal:?}");
    }

    #[test]
    fn a_window_far_away_starts_a_new_station_and_logged_fixes_rebuild_it() {
        let mut s = SessionState::new(settings());
        s.handle_fix(record(1, 30.0, [0.0, 0.0]));
        let mut far = record(2, 30.0, [0.0, 0.0]);
        // 0.1° = 11 km north: 7σ of two 1.1 km σ added.
        far.lat += 0.1;
        let n = s.handle_fix(far).expect("session");
        assert_eq!(n.station, 2);
        assert_eq!(n.windows, 1);
        // JSON round trip: the same record.
        let r = record(3, 30.0, [1.0, 2.0]);
        let v = serde_json::to_value(&r).expect("json");
        let mut v = v.as_object().expect("object").clone();
        v.insert("class".into(), "FIX".into());
        let back = WindowRecord::from_json(&serde_json::Value::Object(v)).expect("record");
        assert_eq!(back, r);
        assert!(WindowRecord::from_json(&serde_json::json!({"class":"FIX","seq":1})).is_none());
    }

    fn with_gga(mut r: WindowRecord, lat: f64, lon: f64, sigma_m: f64) -> WindowRecord {
        r.deflection = Some(MeasuredDeflection {
            xi_arcsec: 0.0,
            eta_arcsec: 0.0,
            sigma_xi_arcsec: 1.0,
            sigma_eta_arcsec: 1.0,
            reference: "gga".into(),
            reference_lat: lat,
            reference_lon: lon,
            reference_sigma_m: sigma_m,
        });
        r
    }

    #[test]
    fn a_gga_reference_that_jumps_starts_a_new_station() {
        let mut s = SessionState::new(settings());
        s.handle_fix(with_gga(record(1, 30.0, [0.0; 2]), 35.0, 50.0, 0.5));
        // 10 m north: the receiver's noise, the same station.
        let same = s
            .handle_fix(with_gga(record(2, 30.0, [0.0; 2]), 35.00009, 50.0, 0.5))
            .expect("session");
        assert_eq!((same.station, same.windows), (1, 2));
        let d = same.deflection.expect("deflection");
        assert_eq!(d.reference, "gga");
        assert!((d.reference_lat - 35.000045).abs() < 1e-9, "{d:?}");
        // 40 m east (beyond 25 m and 5σ): moved, though the astronomical position cannot
        // tell (its σ is 1.1 km here).
        let moved = s
            .handle_fix(with_gga(record(3, 30.0, [0.0; 2]), 35.00009, 50.00044, 0.5))
            .expect("session");
        assert_eq!((moved.station, moved.windows), (2, 1));
        // With a poor receiver (σ 10 m each) 40 m is within 5σ: not a move.
        let mut s = SessionState::new(settings());
        s.handle_fix(with_gga(record(1, 30.0, [0.0; 2]), 35.0, 50.0, 10.0));
        let same = s
            .handle_fix(with_gga(record(2, 30.0, [0.0; 2]), 35.0, 50.00044, 10.0))
            .expect("session");
        assert_eq!(same.station, 1);
    }

    #[test]
    fn state_text_restores_the_same_session() {
        let mut s = SessionState::new(settings());
        s.handle_fix(record(1, 30.0, [45.0, -5.0]));
        s.reset();
        s.handle_fix(record(2, 30.0, [45.0, -5.0]));
        let a = s
            .handle_fix(record(3, 210.0, [45.0, -5.0]))
            .expect("session");
        let text = s.to_state_text();
        let mut back = SessionState::new(settings());
        assert_eq!(back.restore(&format!("{text}not json\n")), (2, 1));
        let b = back.current().expect("session");
        assert_eq!(b, &a);
        // The next window continues the counters.
        let c = back
            .handle_fix(record(4, 30.0, [45.0, -5.0]))
            .expect("session");
        assert_eq!((c.seq, c.station, c.windows), (a.seq + 1, 2, 3));
    }
}
