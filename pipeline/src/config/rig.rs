//! The rig and solve sections: `[eop]`, `[mount]`, `[window]`, `[refraction]`, `[errors]`,
//! `[site]`, `[clock]` and `[budget]`.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Table;

use super::reader::Reader;
use crate::gravity::{Deflections, Reference, SharedDeflections};
use crate::ConfigError;

/// `[eop]`: Earth orientation data.
#[derive(Debug, Clone, PartialEq)]
pub struct Eop {
    /// IERS `finals2000A` file (resolved path).
    pub file: PathBuf,
    /// `Leap_Second.dat`: the configured path, or the file beside `file` when it exists.
    pub leap_seconds: Option<PathBuf>,
    /// `warn_days`: below this many days left in the table, fixes are flagged
    /// `eop-expiring` and the service warns once a day (default
    /// [`WARN_DAYS_DEFAULT`]).
    pub warn_days: f64,
}

/// Default of `[eop] warn_days`: days left below which fixes are flagged `eop-expiring` and
/// the service warns. IERS Bulletin A predicts a year ahead and is issued weekly, so a table
/// with 30 days left has missed weeks of updates: time to fetch one, well before it runs out.
pub const WARN_DAYS_DEFAULT: f64 = 30.0;

/// `[mount]`: nominal tracker-to-body rotation, `C_s^b = Rz(yaw) Ry(pitch) Rx(roll)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// Roll about x, degrees.
    pub roll_deg: f64,
    /// Pitch about y, degrees.
    pub pitch_deg: f64,
    /// Yaw about z, degrees.
    pub yaw_deg: f64,
}

/// How a window is delimited.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WindowLength {
    /// A fixed number of tracker frames.
    Frames(u32),
    /// A fixed duration, seconds.
    Seconds(f64),
}

/// `[window]`: how tracker frames are grouped into fixes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Frames or seconds per window.
    pub length: WindowLength,
    /// Fewest accepted tracker frames for a fix; a shorter window is discarded.
    pub min_frames: u32,
    /// Fewest tilt samples for a fix.
    pub min_tilt_samples: u32,
    /// Motion threshold: a change across the window larger than this many σ of its noise
    /// discards the window.
    pub motion_sigma: f64,
    /// Motion threshold floor, arcseconds: changes below it never count as motion.
    pub motion_floor_arcsec: f64,
    /// A window whose tracker or tilt scatter exceeds this many times the `[errors]` spec
    /// is unsteady (vibration, an oscillation no trend shows) and discarded as motion.
    pub max_scatter_ratio: f64,
}

impl Default for Window {
    fn default() -> Self {
        Window {
            length: WindowLength::Frames(300),
            min_frames: 150,
            min_tilt_samples: 1,
            motion_sigma: 6.0,
            motion_floor_arcsec: 0.5,
            max_scatter_ratio: 3.0,
        }
    }
}

/// Refraction model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RefractionModel {
    /// Bennett's formula, paper equation (2).
    Bennett,
    /// ERFA's `refco` (`A tan z + B tan³ z`): pressure, temperature, humidity, wavelength.
    Erfa,
    /// No refraction correction.
    None,
}

impl RefractionModel {
    /// The model's name in the configuration and the FIX.
    pub fn name(self) -> &'static str {
        match self {
            RefractionModel::Bennett => "bennett",
            RefractionModel::Erfa => "erfa",
            RefractionModel::None => "none",
        }
    }
}

/// `[refraction]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refraction {
    /// The model.
    pub model: RefractionModel,
    /// Air pressure, kPa.
    pub pressure_kpa: f64,
    /// Air temperature, °C.
    pub temperature_c: f64,
    /// Relative humidity, percent (`erfa` only).
    pub humidity_pct: f64,
    /// Effective wavelength of the tracker's passband, µm (`erfa` only).
    pub wavelength_um: f64,
    /// 1σ of a meteo source's pressure, hPa.
    pub pressure_sigma_hpa: f64,
    /// 1σ of a meteo source's temperature, °C.
    pub temperature_sigma_c: f64,
    /// 1σ of a meteo source's relative humidity, percent.
    pub humidity_sigma_pct: f64,
}

/// 1σ of the configured air when it stands in for a measured one (a site's weather over a
/// season): temperature ±5 °C, pressure ±10 hPa, humidity ±20 %, in that order.
pub const CONFIGURED_AIR_SIGMA: [f64; 3] = [5.0, 10.0, 20.0];

impl Refraction {
    /// The fusion model for this configured air, or for `air` measured (pressure hPa,
    /// temperature °C, humidity %) in its place. Errors: air out of range.
    pub fn model_for(
        &self,
        air: Option<(f64, f64, f64)>,
    ) -> Result<fusion::sky::Refraction, fusion::Error> {
        let (p_hpa, t_c, rh) = air.unwrap_or((
            self.pressure_kpa * 10.0,
            self.temperature_c,
            self.humidity_pct,
        ));
        match self.model {
            RefractionModel::None => Ok(fusion::sky::Refraction::None),
            RefractionModel::Bennett => Ok(fusion::sky::Refraction::Bennett {
                // The configured kPa as given (not through hPa: the same bits as before).
                pressure_kpa: if air.is_some() {
                    p_hpa / 10.0
                } else {
                    self.pressure_kpa
                },
                temperature_c: t_c,
            }),
            RefractionModel::Erfa => fusion::sky::Refraction::erfa(fusion::sky::Air {
                pressure_hpa: p_hpa,
                temperature_c: t_c,
                humidity_pct: rh,
                wavelength_um: self.wavelength_um,
            }),
        }
    }
}

/// The default effective wavelength, µm: an unfiltered silicon detector (0.4–1.0 µm, peak
/// response 0.6–0.7 µm) on the solar-type stars a tracker mostly identifies.
pub const DEFAULT_WAVELENGTH_UM: f64 = 0.65;

impl Default for Refraction {
    fn default() -> Self {
        Refraction {
            model: RefractionModel::Bennett,
            pressure_kpa: 101.0,
            temperature_c: 10.0,
            humidity_pct: 50.0,
            wavelength_um: DEFAULT_WAVELENGTH_UM,
            // A Vaisala PTB330 class B barometer (±0.3 hPa); a Pt100/Pt1000 air probe in a
            // radiation shield (±0.3 °C); a HUMICAP (±3 %, taken as 5 over its drift).
            pressure_sigma_hpa: 0.3,
            temperature_sigma_c: 0.3,
            humidity_sigma_pct: 5.0,
        }
    }
}

/// `[errors]`: 1σ sensor specs that feed the published covariance (paper Table 1 defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Errors {
    /// σc, tracker cross-boresight, arcsec.
    pub tracker_cross_arcsec: f64,
    /// σb, tracker roll about the boresight, arcsec.
    pub tracker_roll_arcsec: f64,
    /// σa, accelerometer (per axis), µg.
    pub accel_ug: f64,
    /// σe, tracker-to-inclinometer alignment (per axis), degrees.
    pub alignment_deg: f64,
    /// σg, deflection of gravity (horizontal components), µg.
    pub gravity_ug: f64,
    /// σT, clock, seconds: used where no time source measures the clock.
    pub clock_s: f64,
}

impl Default for Errors {
    fn default() -> Self {
        // Paper Table 1.
        Errors {
            tracker_cross_arcsec: 15.0,
            tracker_roll_arcsec: 100.0,
            accel_ug: 100.0,
            alignment_deg: 0.01,
            gravity_ug: 50.0,
            clock_s: 0.5,
        }
    }
}

/// `[site]`: the deflection of the vertical for geodetic output (a gravity model or a
/// configured ξ, η) and a geodetic reference for a measured deflection.
#[derive(Debug, Clone)]
pub struct Site {
    /// ξ, north-south component, arcsec (a configured deflection).
    pub deflection_xi_arcsec: f64,
    /// η, east-west component, arcsec.
    pub deflection_eta_arcsec: f64,
    /// `gravity_model` as written, when given.
    pub gravity_model: Option<String>,
    /// The deflection geodetic output uses: the model, or the configured ξ, η (also when
    /// `[site]` names neither a model nor a reference, as before models existed); None when
    /// `[site]` has only a reference.
    pub deflections: Option<SharedDeflections>,
    /// `height_m`: ellipsoidal height where the model is evaluated, m.
    pub height_m: f64,
    /// `model_sigma_arcsec`: overrides the model's own 1σ per component.
    pub model_sigma_arcsec: Option<f64>,
    /// `geodetic_lat_deg`, `geodetic_lon_deg`, `geodetic_sigma_m`: a known geodetic position.
    pub reference: Option<Reference>,
    /// `gga_reference` (default true): a time source's GGA positions are the geodetic reference.
    pub gga_reference: bool,
}

/// Default of `[site] geodetic_sigma_m`: a coordinate from a GNSS survey or a published
/// control point, per axis.
pub const GEODETIC_SIGMA_M_DEFAULT: f64 = 1.0;

impl Site {
    /// The deflection's own 1σ per component, arcsec: `model_sigma_arcsec`, else the model's
    /// by its degree ([`crate::gravity::default_sigma_arcsec`]); a configured deflection is
    /// known no better than `[errors] gravity_ug` says unless `model_sigma_arcsec` is given.
    pub fn model_sigma_arcsec(&self, gravity_ug: f64) -> f64 {
        if let Some(s) = self.model_sigma_arcsec {
            return s;
        }
        match self.deflections.as_ref().and_then(|d| d.max_degree()) {
            Some(n) => crate::gravity::default_sigma_arcsec(n),
            // g·(δg/g): µg of horizontal gravity are µrad of the plumb line.
            None => gravity_ug * 1e-6 / fusion::units::ARCSEC,
        }
    }
}

impl PartialEq for Site {
    // The model by name (its coefficients are the files it was read from).
    fn eq(&self, o: &Self) -> bool {
        self.deflection_xi_arcsec == o.deflection_xi_arcsec
            && self.deflection_eta_arcsec == o.deflection_eta_arcsec
            && self.gravity_model == o.gravity_model
            && self.deflections.as_ref().map(|d| d.name().to_string())
                == o.deflections.as_ref().map(|d| d.name().to_string())
            && self.height_m == o.height_m
            && self.model_sigma_arcsec == o.model_sigma_arcsec
            && self.reference == o.reference
            && self.gga_reference == o.gga_reference
    }
}

/// `[clock]`: the clock model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockConfig {
    /// Span of the sliding least-squares fit of a device clock against UTC, seconds.
    pub fit_span_s: f64,
    /// A time mark that disagrees with the model by more than this is an outlier, seconds.
    pub outlier_s: f64,
}

impl Default for ClockConfig {
    fn default() -> Self {
        ClockConfig {
            fit_span_s: 600.0,
            outlier_s: 0.5,
        }
    }
}

/// `[budget]`: the attitude and position `starfix budget` evaluates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// Latitude, degrees.
    pub latitude_deg: f64,
    /// Longitude, degrees, east positive.
    pub longitude_deg: f64,
    /// Rig roll φb, degrees.
    pub roll_deg: f64,
    /// Rig pitch θb, degrees.
    pub pitch_deg: f64,
    /// Rig azimuth ψb, degrees.
    pub yaw_deg: f64,
    /// Frames averaged.
    pub frames: u32,
}

pub(super) fn parse_eop(file: &str, t: Table, dir: &Path) -> Result<Eop, ConfigError> {
    let mut r = Reader::new(file, "eop", t);
    let f = r
        .path("file", dir)?
        .ok_or_else(|| r.err("file", "missing (required)"))?;
    let leap = r.path("leap_seconds", dir)?;
    let warn_days = r.f64_in("warn_days", WARN_DAYS_DEFAULT, 0.0, 3660.0)?;
    r.finish()?;
    let leap_seconds = leap.or_else(|| {
        let beside = f.with_file_name("Leap_Second.dat");
        beside.is_file().then_some(beside)
    });
    Ok(Eop {
        file: f,
        leap_seconds,
        warn_days,
    })
}

pub(super) fn parse_window(file: &str, t: Table) -> Result<Window, ConfigError> {
    let d = Window::default();
    let mut r = Reader::new(file, "window", t);
    let frames: Option<u32> = r.opt("frames")?;
    let seconds: Option<f64> = r.opt("seconds")?;
    let length = match (frames, seconds) {
        (Some(_), Some(_)) => {
            return Err(r.err(
                "seconds",
                "give either window.frames or window.seconds, not both",
            ))
        }
        (Some(0), None) => return Err(r.err("frames", "must be at least 1")),
        (Some(n), None) => WindowLength::Frames(n),
        (None, Some(s)) => {
            if !(s.is_finite() && s > 0.0 && s <= 86400.0) {
                return Err(r.err("seconds", format!("{s} is out of range (0, 86400]")));
            }
            WindowLength::Seconds(s)
        }
        (None, None) => d.length,
    };
    let default_min = match length {
        WindowLength::Frames(n) => n.div_ceil(2),
        WindowLength::Seconds(_) => 10,
    };
    let min_frames: u32 = r.or("min_frames", default_min)?;
    if min_frames == 0 {
        return Err(r.err("min_frames", "must be at least 1"));
    }
    if let WindowLength::Frames(n) = length {
        if min_frames > n {
            return Err(r.err(
                "min_frames",
                format!("{min_frames} exceeds window.frames = {n}"),
            ));
        }
    }
    let min_tilt_samples: u32 = r.or("min_tilt_samples", d.min_tilt_samples)?;
    if min_tilt_samples == 0 {
        return Err(r.err("min_tilt_samples", "must be at least 1"));
    }
    let motion_sigma = r.f64_in("motion_sigma", d.motion_sigma, 1.0, 1e6)?;
    let motion_floor_arcsec = r.f64_in("motion_floor_arcsec", d.motion_floor_arcsec, 0.0, 1e7)?;
    let max_scatter_ratio = r.f64_in("max_scatter_ratio", d.max_scatter_ratio, 1.0, 1e9)?;
    r.finish()?;
    Ok(Window {
        length,
        min_frames,
        min_tilt_samples,
        motion_sigma,
        motion_floor_arcsec,
        max_scatter_ratio,
    })
}

pub(super) fn parse_mount(file: &str, t: Table) -> Result<Mount, ConfigError> {
    let mut r = Reader::new(file, "mount", t);
    let m = Mount {
        roll_deg: r.f64_in("roll_deg", 0.0, -360.0, 360.0)?,
        pitch_deg: r.f64_in("pitch_deg", 0.0, -360.0, 360.0)?,
        yaw_deg: r.f64_in("yaw_deg", 0.0, -360.0, 360.0)?,
    };
    r.finish()?;
    Ok(m)
}

pub(super) fn parse_refraction(file: &str, t: Table) -> Result<Refraction, ConfigError> {
    let d = Refraction::default();
    let mut r = Reader::new(file, "refraction", t);
    let v = Refraction {
        model: r.or("model", d.model)?,
        pressure_kpa: r.f64_in("pressure_kpa", d.pressure_kpa, 0.0, 200.0)?,
        temperature_c: r.f64_in("temperature_c", d.temperature_c, -100.0, 100.0)?,
        humidity_pct: r.f64_in("humidity_pct", d.humidity_pct, 0.0, 100.0)?,
        wavelength_um: r.f64_in("wavelength_um", d.wavelength_um, 0.3, 100.0)?,
        pressure_sigma_hpa: r.f64_in("pressure_sigma_hpa", d.pressure_sigma_hpa, 0.0, 100.0)?,
        temperature_sigma_c: r.f64_in("temperature_sigma_c", d.temperature_sigma_c, 0.0, 50.0)?,
        humidity_sigma_pct: r.f64_in("humidity_sigma_pct", d.humidity_sigma_pct, 0.0, 100.0)?,
    };
    r.finish()?;
    Ok(v)
}

pub(super) fn parse_errors(file: &str, t: Table) -> Result<Errors, ConfigError> {
    let d = Errors::default();
    let mut r = Reader::new(file, "errors", t);
    let big = 1e9;
    let v = Errors {
        tracker_cross_arcsec: r.f64_in("tracker_cross_arcsec", d.tracker_cross_arcsec, 0.0, big)?,
        tracker_roll_arcsec: r.f64_in("tracker_roll_arcsec", d.tracker_roll_arcsec, 0.0, big)?,
        accel_ug: r.f64_in("accel_ug", d.accel_ug, 0.0, big)?,
        alignment_deg: r.f64_in("alignment_deg", d.alignment_deg, 0.0, 180.0)?,
        gravity_ug: r.f64_in("gravity_ug", d.gravity_ug, 0.0, big)?,
        clock_s: r.f64_in("clock_s", d.clock_s, 0.0, big)?,
    };
    r.finish()?;
    Ok(v)
}

pub(super) fn parse_site(file: &str, t: Table, dir: &Path) -> Result<Site, ConfigError> {
    let mut r = Reader::new(file, "site", t);
    let configured = r.table.contains_key("deflection_xi_arcsec")
        || r.table.contains_key("deflection_eta_arcsec");
    let height_given = r.table.contains_key("height_m");
    let xi = r.f64_in("deflection_xi_arcsec", 0.0, -3600.0, 3600.0)?;
    let eta = r.f64_in("deflection_eta_arcsec", 0.0, -3600.0, 3600.0)?;
    let gravity_model: Option<String> = r.opt("gravity_model")?;
    let height_m = r.f64_in("height_m", 0.0, -11_000.0, 100_000.0)?;
    let model_sigma_arcsec = match r.opt::<f64>("model_sigma_arcsec")? {
        Some(v) => Some(r.check_range("model_sigma_arcsec", v, 0.0, 3600.0)?),
        None => None,
    };
    let lat: Option<f64> = r.opt("geodetic_lat_deg")?;
    let lon: Option<f64> = r.opt("geodetic_lon_deg")?;
    let sigma: Option<f64> = r.opt("geodetic_sigma_m")?;
    let reference = match (lat, lon) {
        (Some(lat), Some(lon)) => Some(Reference {
            kind: "site",
            lat_deg: r.check_range("geodetic_lat_deg", lat, -90.0, 90.0)?,
            lon_deg: r.check_range("geodetic_lon_deg", lon, -360.0, 360.0)?,
            sigma_m: r.check_range(
                "geodetic_sigma_m",
                sigma.unwrap_or(GEODETIC_SIGMA_M_DEFAULT),
                0.0,
                1e6,
            )?,
        }),
        (None, None) if sigma.is_some() => {
            return Err(r.err(
                "geodetic_sigma_m",
                "only meaningful with geodetic_lat_deg and geodetic_lon_deg",
            ))
        }
        (None, None) => None,
        (Some(_), None) => return Err(r.err("geodetic_lon_deg", "missing: give both or neither")),
        (None, Some(_)) => return Err(r.err("geodetic_lat_deg", "missing: give both or neither")),
    };
    // On by default: the GNSS receiver that gives the time usually sends GGA too, and its
    // position is what a deflection is measured against. `false` ignores it.
    let gga_key: Option<bool> = r.opt("gga_reference")?;
    let gga_reference = gga_key.unwrap_or(true);
    if gravity_model.is_some() && configured {
        return Err(r.err(
            "gravity_model",
            "give either a gravity model or deflection_xi_arcsec/deflection_eta_arcsec, not both",
        ));
    }
    if gravity_model.is_none() && height_given {
        return Err(r.err("height_m", "only meaningful with gravity_model"));
    }
    let deflections = match &gravity_model {
        Some(name) => {
            let dirs = crate::gravity::search_dirs(
                std::env::var_os("GEOGRAPHICLIB_GRAVITY_PATH"),
                std::env::var_os("GEOGRAPHICLIB_DATA"),
            );
            let model = crate::gravity::load(name, dir, &dirs)
                .map_err(|reason| r.err("gravity_model", reason))?;
            Some(Deflections::model(model, height_m))
        }
        // A [site] with neither a model nor a reference is the configured deflection (0, 0
        // by default), as it always was.
        None if configured || (reference.is_none() && gga_key != Some(true)) => {
            Some(Deflections::Configured {
                xi_arcsec: xi,
                eta_arcsec: eta,
            })
        }
        None => None,
    };
    r.finish()?;
    Ok(Site {
        deflection_xi_arcsec: xi,
        deflection_eta_arcsec: eta,
        gravity_model,
        deflections: deflections.map(std::sync::Arc::new),
        height_m,
        model_sigma_arcsec,
        reference,
        gga_reference,
    })
}

pub(super) fn parse_clock(file: &str, t: Table) -> Result<ClockConfig, ConfigError> {
    let d = ClockConfig::default();
    let mut r = Reader::new(file, "clock", t);
    let v = ClockConfig {
        fit_span_s: r.f64_in("fit_span_s", d.fit_span_s, 1.0, 1e7)?,
        outlier_s: r.f64_in("outlier_s", d.outlier_s, 1e-6, 1e6)?,
    };
    r.finish()?;
    Ok(v)
}

pub(super) fn parse_budget(file: &str, t: Table) -> Result<Budget, ConfigError> {
    let mut r = Reader::new(file, "budget", t);
    let lat: f64 = r.req("latitude_deg")?;
    let lat = r.check_range("latitude_deg", lat, -90.0, 90.0)?;
    let lon: f64 = r.req("longitude_deg")?;
    let lon = r.check_range("longitude_deg", lon, -360.0, 360.0)?;
    let frames: u32 = r.or("frames", 1)?;
    if frames == 0 {
        return Err(r.err("frames", "must be at least 1"));
    }
    let v = Budget {
        latitude_deg: lat,
        longitude_deg: lon,
        roll_deg: r.f64_in("roll_deg", 0.0, -180.0, 180.0)?,
        pitch_deg: r.f64_in("pitch_deg", 0.0, -90.0, 90.0)?,
        yaw_deg: r.f64_in("yaw_deg", 0.0, -360.0, 360.0)?,
        frames,
    };
    r.finish()?;
    Ok(v)
}
