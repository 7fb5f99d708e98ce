//! The deflection of the vertical for geodetic output: a gravity model (`[site]
//! gravity_model`, GeographicLib's format, [`fusion::gravity::GravityModel`]) or a configured
//! ξ, η, and the geodetic position an astronomical one gives with it. docs/deflection.md has
//! the background.
//!
//! A model is found as GeographicLib's `Gravity` finds one (C. Karney, GeographicLib
//! documentation, "Gravity models: installing"): `egm96` is bundled (degree 360,
//! `data/gravity/`); any other name is `NAME.egm` and `NAME.egm.cof` in
//! `$GEOGRAPHICLIB_GRAVITY_PATH`, `$GEOGRAPHICLIB_DATA/gravity`,
//! `/usr/share/GeographicLib/gravity` or `/usr/local/share/GeographicLib/gravity`, the first
//! that has it; a value with a `/` or ending in `.egm` is the metadata file itself, its `.cof`
//! beside it. Files are read once, when the configuration is loaded.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use fusion::covariance::EARTH_RADIUS_M;
use fusion::gravity::GravityModel;
use fusion::units::ARCSEC;

use crate::fixout::{DeflectionModel, MeasuredDeflection};

/// The bundled EGM96 (degree 360), GeographicLib's format.
const EGM96_EGM: &str = include_str!("../../data/gravity/egm96.egm");
const EGM96_COF: &[u8] = include_bytes!("../../data/gravity/egm96.egm.cof");

/// The name of the bundled model.
pub const BUNDLED: &str = "egm96";

/// The fixed directories searched after the environment's, in order (GeographicLib's Debian
/// package installs under `/usr/share`, a source build under `/usr/local/share`).
pub const SYSTEM_DIRS: [&str; 2] = [
    "/usr/share/GeographicLib/gravity",
    "/usr/local/share/GeographicLib/gravity",
];

/// The anchors of [`default_sigma_arcsec`]: EGM96 (degree 360) and EGM2008 (degree 2190)
/// against astrogeodetic deflections, arcsec per component.
const SIGMA_AT_360: f64 = 4.0;
const SIGMA_AT_2190: f64 = 1.3;

/// The model's own 1σ per deflection component, arcsec, by its maximum degree N:
/// 4.0″ · (360 / N)^p, p = ln(4.0 / 1.3) / ln(2190 / 360) ≈ 0.62, within [1″, 10″].
///
/// The anchors: EGM2008 (N = 2190) agrees with astrogeodetic deflections to 1.2–1.4″ per
/// component (Featherstone & Olliver 2013, Survey Review 45(333), 457–468: 1.3″); EGM96
/// (N = 360) leaves an omission error of 3–4″ per component (Jekeli 1999, J. Geod. 73,
/// 10–22), taken at its upper end for the commission error on top. Between and beyond them the
/// power law follows the omission error's fall with degree; 10″ (the typical deflection
/// itself, ~50 µg) bounds a low-degree model, 1″ the best any global model reaches.
pub fn default_sigma_arcsec(max_degree: usize) -> f64 {
    let p = (SIGMA_AT_360 / SIGMA_AT_2190).ln() / (2190.0f64 / 360.0).ln();
    let n = max_degree.max(1) as f64;
    (SIGMA_AT_360 * (360.0 / n).powf(p)).clamp(1.0, 10.0)
}

/// The geodetic 1σ (north, east, m) of a position whose astronomical σ is `all` and whose
/// `[errors] gravity_ug` part of it is `gravity` (a budget's `all` and `gravity` rows): σg's
/// part replaced by a model's `model_sigma_arcsec` per component. What a model buys against
/// σg, for `starfix budget`.
pub fn geodetic_sigma_m(all: [f64; 2], gravity: [f64; 2], model_sigma_arcsec: f64) -> [f64; 2] {
    let m = fusion::covariance::EARTH_RADIUS_M * model_sigma_arcsec * fusion::units::ARCSEC;
    [0, 1].map(|i| {
        (all[i] * all[i] - gravity[i] * gravity[i] + m * m)
            .max(0.0)
            .sqrt()
    })
}

/// [`geodetic_sigma_m`] of a budget's rows (its `all` and `gravity` rows), if it has both.
pub fn geodetic_budget(rows: &[fusion::budget::Row], model_sigma_arcsec: f64) -> Option<[f64; 2]> {
    let pick = |name: &str| {
        rows.iter()
            .find(|r| r.name() == name)
            .map(|r| [r.sigma_n_m, r.sigma_e_m])
    };
    Some(geodetic_sigma_m(
        pick("all")?,
        pick("gravity")?,
        model_sigma_arcsec,
    ))
}

/// The directories a model name is looked up in, in order, given the two environment
/// variables GeographicLib reads.
pub fn search_dirs(gravity_path: Option<OsString>, data: Option<OsString>) -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(p) = gravity_path.filter(|p| !p.is_empty()) {
        dirs.push(PathBuf::from(p));
    }
    if let Some(d) = data.filter(|d| !d.is_empty()) {
        dirs.push(PathBuf::from(d).join("gravity"));
    }
    dirs.extend(SYSTEM_DIRS.iter().map(PathBuf::from));
    dirs
}

/// Loads the model `value` names (`[site] gravity_model`): the bundled `egm96`, a name looked
/// up in `dirs`, or a path (relative ones against `config_dir`). The error is the reason,
/// naming the files tried.
pub fn load(value: &str, config_dir: &Path, dirs: &[PathBuf]) -> Result<GravityModel, String> {
    if value == BUNDLED {
        return GravityModel::parse(BUNDLED, EGM96_EGM, EGM96_COF)
            .map_err(|e| format!("the bundled model: {e}"));
    }
    let is_path = value.contains('/') || value.ends_with(".egm");
    let egm = if is_path {
        let p = PathBuf::from(value);
        if p.is_absolute() {
            p
        } else {
            config_dir.join(p)
        }
    } else {
        if value.is_empty()
            || !value
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
        {
            return Err(format!(
                "{value:?} is not a model name (letters, digits, '_', '-', '.') nor a path \
                 to a .egm file"
            ));
        }
        let file = format!("{value}.egm");
        match dirs.iter().map(|d| d.join(&file)).find(|p| p.is_file()) {
            Some(p) => p,
            None => {
                let tried: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
                return Err(format!(
                    "no gravity model {value:?}: {file} is in none of {} (set \
                     GEOGRAPHICLIB_GRAVITY_PATH, install it with `geographiclib-get-gravity \
                     {value}`, or give a path to the .egm file)",
                    tried.join(", ")
                ));
            }
        }
    };
    let cof = {
        let mut s = egm.clone().into_os_string();
        s.push(".cof");
        PathBuf::from(s)
    };
    let text = std::fs::read_to_string(&egm)
        .map_err(|e| format!("{}: cannot read: {e}", egm.display()))?;
    let bytes = std::fs::read(&cof).map_err(|e| format!("{}: cannot read: {e}", cof.display()))?;
    let name = egm
        .file_name()
        .and_then(|n| n.to_str())
        .map_or(value, |n| n.strip_suffix(".egm").unwrap_or(n));
    GravityModel::parse(name, &text, &bytes).map_err(|e| format!("{}: {e}", egm.display()))
}

/// A deflection of the vertical, arcsec.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XiEta {
    /// ξ, arcsec.
    pub xi_arcsec: f64,
    /// η, arcsec.
    pub eta_arcsec: f64,
}

/// The deflection in use for geodetic output.
pub enum Deflections {
    /// `[site] deflection_xi_arcsec`, `deflection_eta_arcsec`: one value everywhere.
    Configured {
        /// ξ, arcsec.
        xi_arcsec: f64,
        /// η, arcsec.
        eta_arcsec: f64,
    },
    /// A gravity model evaluated at `height_m` above the ellipsoid.
    Model {
        /// The model.
        model: Box<GravityModel>,
        /// Ellipsoidal height of the evaluation, m.
        height_m: f64,
        /// The last evaluation: (lat, lon) in degrees and its value. Same input, same bits
        /// out, so a hit never changes an output, whichever thread asks first.
        last: Mutex<Option<([f64; 2], XiEta)>>,
    },
}

impl std::fmt::Debug for Deflections {
    // Not the model's coefficients (a degree-360 model has 130 000).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Deflections::Configured {
                xi_arcsec,
                eta_arcsec,
            } => write!(f, "Configured({xi_arcsec}, {eta_arcsec})"),
            Deflections::Model {
                model, height_m, ..
            } => write!(
                f,
                "Model({}, degree {}, at {height_m} m)",
                model.name(),
                model.max_degree()
            ),
        }
    }
}

impl Deflections {
    /// A gravity model's.
    pub fn model(model: GravityModel, height_m: f64) -> Self {
        Deflections::Model {
            model: Box::new(model),
            height_m,
            last: Mutex::new(None),
        }
    }

    /// The name a FIX reports: the model's, or `config`.
    pub fn name(&self) -> &str {
        match self {
            Deflections::Configured { .. } => "config",
            Deflections::Model { model, .. } => model.name(),
        }
    }

    /// The model's maximum degree (None for a configured deflection).
    pub fn max_degree(&self) -> Option<usize> {
        match self {
            Deflections::Configured { .. } => None,
            Deflections::Model { model, .. } => Some(model.max_degree()),
        }
    }

    /// ξ, η at geodetic (lat, lon), degrees.
    pub fn at(&self, lat_deg: f64, lon_deg: f64) -> XiEta {
        match self {
            Deflections::Configured {
                xi_arcsec,
                eta_arcsec,
            } => XiEta {
                xi_arcsec: *xi_arcsec,
                eta_arcsec: *eta_arcsec,
            },
            Deflections::Model {
                model,
                height_m,
                last,
            } => {
                let key = [lat_deg, lon_deg];
                // A poisoned lock only loses the cache.
                if let Ok(g) = last.lock() {
                    if let Some((k, d)) = *g {
                        if k == key {
                            return d;
                        }
                    }
                }
                let d = model.deflection(lat_deg, lon_deg, *height_m);
                let d = XiEta {
                    xi_arcsec: d.xi_arcsec,
                    eta_arcsec: d.eta_arcsec,
                };
                if let Ok(mut g) = last.lock() {
                    *g = Some((key, d));
                }
                d
            }
        }
    }

    /// The geodetic position (degrees) of astronomical (lat, lon) and the deflection there:
    /// φ = Φ − ξ(φ, λ), λ = Λ − η(φ, λ) / cos Φ, by fixed-point iteration from (Φ, Λ). A
    /// degree-360 model changes by a few hundredths of an arcsecond over the first step's
    /// ~300 m, and each further step shrinks the error by the same factor (~0.003 per
    /// arcsecond moved): three evaluations settle it to ~1e-5″.
    pub fn geodetic(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64, XiEta) {
        let apply = |d: &XiEta| {
            let lat = lat_deg - d.xi_arcsec / 3600.0;
            let lon = lon_deg - d.eta_arcsec / 3600.0 / lat_deg.to_radians().cos();
            (lat, wrap180(lon))
        };
        let mut d = self.at(lat_deg, lon_deg);
        if matches!(self, Deflections::Model { .. }) {
            for _ in 0..2 {
                let (lat, lon) = apply(&d);
                d = self.at(lat, lon);
            }
        }
        let (lat, lon) = apply(&d);
        (lat, lon, d)
    }
}

/// A geodetic reference for the measured deflection: a GNSS receiver's GGA or the `[site]`
/// coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// `gga` or `site`.
    pub kind: &'static str,
    /// Geodetic latitude, degrees.
    pub lat_deg: f64,
    /// Geodetic longitude, degrees.
    pub lon_deg: f64,
    /// 1σ per horizontal axis, m.
    pub sigma_m: f64,
}

/// User equivalent range error (1σ, m) by GGA fix quality: 1 autonomous, 2 differential
/// (DGPS, SBAS), 3 PPS, 4 RTK fixed, 5 RTK float. Single-frequency autonomous: ~5 m
/// (Kaplan & Hegarty, *Understanding GPS/GNSS*, 3rd ed. 2017, the UERE budget of the
/// standard positioning service); code differential ~1 m; RTK fixed ~2 cm and float a few
/// decimetres (Teunissen & Montenbruck, *Springer Handbook of GNSS*, 2017, ch. 25–26). 6
/// (estimated), 7 (manual) and 8 (simulator) are no reference.
pub fn gga_uere_m(quality: u8) -> Option<f64> {
    match quality {
        1 => Some(5.0),
        2 => Some(1.0),
        3 => Some(3.0),
        4 => Some(0.02),
        5 => Some(0.3),
        _ => None,
    }
}

/// The reference a GGA position gives: σ per axis = HDOP × UERE / √2 (HDOP × UERE is the
/// horizontal RMS of both axes together). None without HDOP or for a quality that is no
/// reference.
pub fn gga_reference(p: &protocols::Position) -> Option<Reference> {
    let uere = gga_uere_m(p.quality)?;
    let hdop = p.hdop.filter(|h| h.is_finite() && *h > 0.0)?;
    (p.lat_deg.abs() <= 90.0 && p.lon_deg.is_finite()).then(|| Reference {
        kind: "gga",
        lat_deg: p.lat_deg,
        lon_deg: p.lon_deg,
        sigma_m: hdop * uere / std::f64::consts::SQRT_2,
    })
}

/// A geodetic position, its σ and the deflection that gave it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct GeodeticOut {
    /// Latitude, longitude, degrees.
    pub(crate) lat: f64,
    pub(crate) lon: f64,
    /// 1σ north, east, m.
    pub(crate) sigma_m: [f64; 2],
    pub(crate) model: DeflectionModel,
}

/// The geodetic position of astronomical `astro` (degrees) with deflection `d`, and its σ: the
/// astronomical variance `var` (north, east, m²) less its `[errors] gravity_ug` part
/// `gravity_var`, plus the model's own σ `sigma` (arcsec; its position effect is R·σ on each axis, as σg's
/// is R·σg: both tilt the plumb line the solve levels to). `fused`: what the solve's
/// configured deflection gave (kept to the bit for a configured deflection).
pub(crate) fn geodetic(
    d: &Deflections,
    sigma: f64,
    astro: [f64; 2],
    var: [f64; 2],
    gravity_var: [f64; 2],
    fused: Option<&fusion::solver::Geodetic>,
) -> GeodeticOut {
    let (lat, lon, xe) = match (d, fused) {
        (Deflections::Configured { .. }, Some(g)) => (
            g.lat.to_degrees(),
            g.lon.to_degrees(),
            d.at(astro[0], astro[1]),
        ),
        _ => d.geodetic(astro[0], astro[1]),
    };
    let model_var = (EARTH_RADIUS_M * sigma * ARCSEC).powi(2);
    let sd = |i: usize| (var[i] - gravity_var[i] + model_var).max(0.0).sqrt();
    GeodeticOut {
        lat,
        lon,
        sigma_m: [sd(0), sd(1)],
        model: DeflectionModel {
            model: d.name().to_string(),
            xi_arcsec: xe.xi_arcsec,
            eta_arcsec: xe.eta_arcsec,
            sigma_arcsec: sigma,
        },
    }
}

/// The deflection measured at astronomical `astro` (degrees) against `r`: ξ = Φ − φ,
/// η = (Λ − λ) cos φ, with the astronomical variance less its gravity part (the quantity
/// measured is the plumb line itself) and the reference's σ.
pub(crate) fn measured(
    r: &Reference,
    astro: [f64; 2],
    var: [f64; 2],
    gravity_var: [f64; 2],
) -> MeasuredDeflection {
    let xi = (astro[0] - r.lat_deg) * 3600.0;
    let dlon = crate::gravity::wrap180(astro[1] - r.lon_deg);
    let eta = dlon * 3600.0 * r.lat_deg.to_radians().cos();
    let sd = |i: usize| {
        ((var[i] - gravity_var[i]).max(0.0) + r.sigma_m * r.sigma_m).sqrt()
            / EARTH_RADIUS_M
            / ARCSEC
    };
    MeasuredDeflection {
        xi_arcsec: xi,
        eta_arcsec: eta,
        sigma_xi_arcsec: sd(0),
        sigma_eta_arcsec: sd(1),
        reference: r.kind.to_string(),
        reference_lat: r.lat_deg,
        reference_lon: r.lon_deg,
        reference_sigma_m: r.sigma_m,
    }
}

/// `x` in (−180, 180].
pub(crate) fn wrap180(x: f64) -> f64 {
    let r = x.rem_euclid(360.0);
    if r > 180.0 {
        r - 360.0
    } else {
        r
    }
}

/// A shared handle: settings are cloned, the model (several MB) is not.
pub type SharedDeflections = Arc<Deflections>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sigma_rule_meets_its_anchors() {
        assert!((default_sigma_arcsec(360) - 4.0).abs() < 1e-12);
        assert!((default_sigma_arcsec(2190) - 1.3).abs() < 1e-12);
        assert_eq!(default_sigma_arcsec(2), 10.0);
        assert_eq!(default_sigma_arcsec(100_000), 1.0);
        assert!(default_sigma_arcsec(180) > 4.0);
    }

    #[test]
    fn budget_with_egm96_against_sigma_g() {
        // σg = 50 µg alone: 319 m, and EGM96's 4″ instead: 124 m.
        let spec = fusion::covariance::ErrorSpec {
            tracker_cross_arcsec: 0.0,
            tracker_roll_arcsec: 0.0,
            accel_ug: 0.0,
            alignment_deg: 0.0,
            gravity_ug: 50.0,
            clock_s: 0.0,
        };
        let rig = fusion::covariance::Rig::at(
            &fusion::solver::Solution {
                lat: 35f64.to_radians(),
                lon: 50f64.to_radians(),
                azimuth: 0.3,
            },
            fusion::tilt::Tilt::from_degrees(0.5, -0.2),
            fusion::solver::Mount::zenith(),
        );
        let rows = fusion::budget::analytic(
            &rig,
            &spec,
            fusion::covariance::Averaging {
                frames: 1,
                samples: 1,
            },
        )
        .expect("budget");
        let g = geodetic_budget(&rows, default_sigma_arcsec(360)).expect("rows");
        let astro = rows
            .iter()
            .find(|r| r.name() == "all")
            .expect("all")
            .sigma_n_m;
        assert!((astro - 319.0).abs() < 1.0, "{astro}");
        assert!(g[0] > 15.0 && g[0] < 0.8 * astro, "{g:?}");
        assert!(
            (g[0] - 123.7).abs() < 0.5 && (g[1] - 123.7).abs() < 0.5,
            "{g:?}"
        );
    }

    #[test]
    fn search_order_is_geographiclibs() {
        let d = search_dirs(Some("/a".into()), Some("/b".into()));
        assert_eq!(d[0], PathBuf::from("/a"));
        assert_eq!(d[1], PathBuf::from("/b/gravity"));
        assert_eq!(d[2], PathBuf::from(SYSTEM_DIRS[0]));
        assert_eq!(search_dirs(None, Some("".into())).len(), 2);
    }

    #[test]
    fn unknown_name_names_every_directory() {
        let dirs = search_dirs(Some("/nonexistent-gravity".into()), None);
        let e = load("nosuchmodel", Path::new("."), &dirs).expect_err("missing");
        assert!(e.contains("/nonexistent-gravity"), "{e}");
        assert!(e.contains(SYSTEM_DIRS[1]), "{e}");
        assert!(e.contains("nosuchmodel.egm"), "{e}");
        assert!(load("bad name!", Path::new("."), &dirs).is_err());
    }

    #[test]
    fn bundled_model_and_its_fixed_point() {
        let m = load(BUNDLED, Path::new("."), &[]).expect("bundled");
        assert_eq!((m.name(), m.max_degree()), ("egm96", 360));
        let d = Deflections::model(m, 0.0);
        let (lat, lon, x) = d.geodetic(45.0, 10.0);
        // Self-consistent: the deflection at the geodetic position maps it back.
        let y = d.at(lat, lon);
        assert!((x.xi_arcsec - y.xi_arcsec).abs() < 1e-4, "{x:?} {y:?}");
        assert!((x.eta_arcsec - y.eta_arcsec).abs() < 1e-4, "{x:?} {y:?}");
        assert!(((45.0 - lat) * 3600.0 - x.xi_arcsec).abs() < 1e-9);
        let eta = (10.0 - lon) * 3600.0 * 45f64.to_radians().cos();
        assert!((eta - x.eta_arcsec).abs() < 1e-9);
    }
}
