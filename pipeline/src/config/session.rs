//! `[session]` (faces, the known point, the station rule, the state file) and `[calibration]`
//! (a tilt offset found by a session, removed from every window).

use std::path::{Path, PathBuf};

use toml::Table;

use super::reader::Reader;
use crate::ConfigError;

/// `[session]`: how windows are grouped into faces and sessions.
#[derive(Debug, Clone, PartialEq)]
pub struct Session {
    /// The station's astronomical latitude and longitude, degrees, when known: a single face
    /// then calibrates the tilt bias.
    pub known: Option<(f64, f64)>,
    /// Windows whose solved azimuths differ by at most this are one face, degrees.
    pub face_tolerance_deg: f64,
    /// A gap in valid tracker frames at least this long (the tracker lost or silent while the
    /// rig turns) closes the open window, seconds.
    pub turn_gap_s: f64,
    /// A tilt sample this far from the open window's first closes it (the rig swung), degrees.
    pub turn_tilt_deg: f64,
    /// A fix farther from the session than this many σ (of the two covariances together,
    /// Mahalanobis) starts a new session: the rig has moved to another station.
    pub new_station_sigma: f64,
    /// Where starfixd keeps the open session across a restart (default: `session.ndjson` in
    /// systemd's `$STATE_DIRECTORY`, when set).
    pub state_file: Option<PathBuf>,
}

impl Default for Session {
    fn default() -> Self {
        Session {
            known: None,
            face_tolerance_deg: 10.0,
            turn_gap_s: 5.0,
            turn_tilt_deg: 2.0,
            new_station_sigma: 5.0,
            state_file: None,
        }
    }
}

/// `[calibration]`: a tilt offset (what a SESSION reported) and its 1σ, arcseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Removed from every window's tilt: (roll, pitch), arcseconds.
    pub tilt_offset_arcsec: [f64; 2],
    /// Its 1σ (roll, pitch), arcseconds: replaces the misalignment about the body's horizontal
    /// axes in the FIX covariance.
    pub sigma_arcsec: [f64; 2],
}

pub(super) fn parse_session(file: &str, t: Table, dir: &Path) -> Result<Session, ConfigError> {
    let d = Session::default();
    let mut r = Reader::new(file, "session", t);
    let lat: Option<f64> = r.opt("known_lat_deg")?;
    let lon: Option<f64> = r.opt("known_lon_deg")?;
    let known = match (lat, lon) {
        (None, None) => None,
        (Some(_), None) => return Err(r.err("known_lon_deg", "missing: give both or neither")),
        (None, Some(_)) => return Err(r.err("known_lat_deg", "missing: give both or neither")),
        (Some(lat), Some(lon)) => {
            // A pole has no longitude: the solve refuses it too.
            let lat = r.check_range("known_lat_deg", lat, -89.999, 89.999)?;
            let lon = r.check_range("known_lon_deg", lon, -180.0, 360.0)?;
            Some((lat, lon))
        }
    };
    let v = Session {
        known,
        face_tolerance_deg: r.f64_in("face_tolerance_deg", d.face_tolerance_deg, 0.01, 89.0)?,
        turn_gap_s: r.f64_in("turn_gap_s", d.turn_gap_s, 0.01, 86400.0)?,
        turn_tilt_deg: r.f64_in("turn_tilt_deg", d.turn_tilt_deg, 0.001, 90.0)?,
        new_station_sigma: r.f64_in("new_station_sigma", d.new_station_sigma, 1.0, 1e6)?,
        state_file: r.path("state_file", dir)?,
    };
    r.finish()?;
    Ok(v)
}

fn pair(r: &mut Reader<'_>, k: &str, lo: f64, hi: f64) -> Result<[f64; 2], ConfigError> {
    let v: Vec<f64> = r.req(k)?;
    let [a, b] = v[..] else {
        return Err(r.err(
            k,
            format!(
                "must be [roll, pitch], two numbers (got {} values)",
                v.len()
            ),
        ));
    };
    for x in [a, b] {
        if !x.is_finite() || x < lo || x > hi {
            return Err(r.err(k, format!("{x} is not finite or out of range [{lo}, {hi}]")));
        }
    }
    Ok([a, b])
}

pub(super) fn parse_calibration(file: &str, t: Table) -> Result<Calibration, ConfigError> {
    let mut r = Reader::new(file, "calibration", t);
    // One degree is far beyond any zero offset or mount misalignment a session would find.
    let v = Calibration {
        tilt_offset_arcsec: pair(&mut r, "tilt_offset_arcsec", -3600.0, 3600.0)?,
        sigma_arcsec: pair(&mut r, "sigma_arcsec", 0.0, 3600.0)?,
    };
    r.finish()?;
    Ok(v)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use crate::config::Config;

    fn err(text: &str) -> String {
        match Config::parse(text, "rig.toml", Path::new("/rigs")) {
            Ok(_) => panic!("accepted: {text}"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn calibration_and_known_point_parse_and_default() {
        let c = Config::parse(
            "[session]\nknown_lat_deg = 48.21\nknown_lon_deg = 16.37\n\
             [calibration]\ntilt_offset_arcsec = [12.3, -45.6]\nsigma_arcsec = [0.8, 0.8]\n",
            "rig.toml",
            Path::new("/rigs"),
        )
        .expect("parse");
        assert_eq!(c.session.known, Some((48.21, 16.37)));
        let cal = c.calibration.expect("calibration");
        assert_eq!(cal.tilt_offset_arcsec, [12.3, -45.6]);
        assert_eq!(cal.sigma_arcsec, [0.8, 0.8]);
        let d = Config::parse("", "rig.toml", Path::new("/rigs")).expect("parse");
        assert_eq!(d.session, super::Session::default());
        assert!(d.calibration.is_none());
    }

    #[test]
    fn bad_calibration_and_known_point_name_the_key() {
        let e = err("[calibration]\ntilt_offset_arcsec = [1.0]\nsigma_arcsec = [1.0, 1.0]\n");
        assert!(
            e.contains("calibration.tilt_offset_arcsec") && e.contains("1 values"),
            "{e}"
        );
        let e =
            err("[calibration]\ntilt_offset_arcsec = [1.0, 2.0, 3.0]\nsigma_arcsec = [1.0, 1.0]\n");
        assert!(e.contains("calibration.tilt_offset_arcsec"), "{e}");
        let e = err("[calibration]\ntilt_offset_arcsec = [1.0, nan]\nsigma_arcsec = [1.0, 1.0]\n");
        assert!(
            e.contains("calibration.tilt_offset_arcsec") && e.contains("not finite"),
            "{e}"
        );
        let e = err("[calibration]\ntilt_offset_arcsec = [1.0, 2.0]\nsigma_arcsec = [1.0, -inf]\n");
        assert!(e.contains("calibration.sigma_arcsec"), "{e}");
        let e = err("[calibration]\ntilt_offset_arcsec = [1.0, 2.0]\n");
        assert!(
            e.contains("calibration.sigma_arcsec") && e.contains("missing"),
            "{e}"
        );
        let e = err("[session]\nknown_lat_deg = 91.0\nknown_lon_deg = 16.0\n");
        assert!(
            e.contains("session.known_lat_deg") && e.contains("out of range"),
            "{e}"
        );
        let e = err("[session]\nknown_lat_deg = 48.0\nknown_lon_deg = 400.0\n");
        assert!(e.contains("session.known_lon_deg"), "{e}");
        let e = err("[session]\nknown_lat_deg = 48.0\n");
        assert!(e.contains("session.known_lon_deg"), "{e}");
        let e = err("[session]\nface_tolerance = 3.0\n");
        assert!(
            e.contains("session.face_tolerance") && e.contains("unknown key"),
            "{e}"
        );
    }
}
