//! The scenario file of `starfix simulate`: where the rig stands, how it is oriented, which
//! sensors it carries, their error model and the faults to inject. Keys in docs/simulation.md.

use std::path::Path;

use serde::Deserialize;

use pipeline::timefmt::parse_iso_posix_micros;
use pipeline::ConfigError;

use crate::kinds::{Protocol, Role};

/// A simulated static rig and its sensors.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Seed of every random draw: the same scenario and seed give the same bytes.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Start of the recording, ISO-8601 UTC (`2025-06-21T20:00:00Z`).
    pub start: String,
    /// Length of the recording in seconds.
    pub duration_s: f64,
    /// Bias terms (misalignment, gravity deflection, accelerometer bias, σT clock error) are
    /// constant within an epoch of this length and redrawn for the next, so one recording can
    /// hold many independent set-ups (a Monte Carlo over windows, as the paper's Table 2);
    /// 0 draws them once for the whole recording.
    #[serde(default)]
    pub bias_epoch_s: f64,
    /// Where the rig stands.
    pub site: SiteSpec,
    /// The rig's attitude relative to the local plumb-line frame.
    #[serde(default)]
    pub attitude: AttitudeSpec,
    /// Nominal tracker mount (docs/interface.md `[mount]`).
    #[serde(default = "default_mount")]
    pub mount: MountSpec,
    /// The atmosphere refraction is computed in.
    #[serde(default)]
    pub atmosphere: Atmosphere,
    /// The sensor error model (the paper's σ's, biases, clock).
    #[serde(default)]
    pub errors: ErrorSpec,
    /// What goes into the generated `rig.toml` besides the sources.
    #[serde(default)]
    pub rig: RigSpec,
    /// A rig motion episode (the rig is bumped: every sensor sees it).
    #[serde(default)]
    pub motion: Option<Motion>,
    /// The sensors, one `[[source]]` each in `rig.toml`.
    #[serde(rename = "sensor", default)]
    pub sensors: Vec<SensorSpec>,
}

fn default_seed() -> u64 {
    1
}

/// The rig's position.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteSpec {
    /// Geodetic latitude, degrees.
    pub latitude_deg: f64,
    /// Geodetic longitude, degrees east.
    pub longitude_deg: f64,
    /// Height above the ellipsoid, metres.
    #[serde(default)]
    pub height_m: f64,
    /// Fixed deflection of the vertical, north component ξ (astronomical minus geodetic
    /// latitude), arcseconds. Without both ξ and η the deflection is drawn from
    /// `errors.gravity_ug` per bias epoch.
    #[serde(default)]
    pub deflection_xi_arcsec: Option<f64>,
    /// Fixed deflection of the vertical, east component η = (Λ − λ) cos φ, arcseconds.
    #[serde(default)]
    pub deflection_eta_arcsec: Option<f64>,
}

/// The rig body's attitude relative to the plumb-line NED frame, C_b^n = Rz(ψ) Ry(θ) Rx(φ)
/// (paper eq. 4).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeSpec {
    /// φ, degrees.
    #[serde(default)]
    pub roll_deg: f64,
    /// θ, degrees (positive: body +x above the horizon).
    #[serde(default)]
    pub pitch_deg: f64,
    /// ψ, azimuth of body +x, degrees clockwise from north.
    #[serde(default)]
    pub azimuth_deg: f64,
}

/// The nominal tracker mount, C_s^b = Rz(yaw) Ry(pitch) Rx(roll) (docs/interface.md `[mount]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountSpec {
    /// Roll, degrees.
    #[serde(default)]
    pub roll_deg: f64,
    /// Pitch, degrees.
    #[serde(default)]
    pub pitch_deg: f64,
    /// Yaw, degrees.
    #[serde(default)]
    pub yaw_deg: f64,
}

fn default_mount() -> MountSpec {
    MountSpec {
        roll_deg: 180.0,
        pitch_deg: 0.0,
        yaw_deg: 0.0,
    }
}

/// Pressure and temperature for the refraction the simulated tracker sees (Bennett, eq. 2).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Atmosphere {
    /// `"bennett"` or `"none"`.
    #[serde(default = "default_refraction")]
    pub refraction: String,
    /// Pressure, kPa.
    #[serde(default = "default_pressure")]
    pub pressure_kpa: f64,
    /// Temperature, °C.
    #[serde(default = "default_temperature")]
    pub temperature_c: f64,
}

fn default_refraction() -> String {
    "bennett".into()
}
fn default_pressure() -> f64 {
    101.0
}
fn default_temperature() -> f64 {
    10.0
}

impl Default for Atmosphere {
    fn default() -> Self {
        Atmosphere {
            refraction: default_refraction(),
            pressure_kpa: default_pressure(),
            temperature_c: default_temperature(),
        }
    }
}

/// The sensor error model, 1σ unless said otherwise. All zero by default (a perfect rig).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorSpec {
    /// σc: white tracker noise about each cross-boresight axis, arcseconds (eq. 1).
    #[serde(default)]
    pub tracker_cross_arcsec: f64,
    /// σb: white tracker noise about the boresight, arcseconds (eq. 1).
    #[serde(default)]
    pub tracker_roll_arcsec: f64,
    /// White accelerometer noise per axis and sample, µg (eq. 6).
    #[serde(default)]
    pub accel_ug: f64,
    /// Accelerometer bias per axis, µg, drawn per bias epoch (eq. 6 as the paper's Monte
    /// Carlo draws it: once per run).
    #[serde(default)]
    pub accel_bias_ug: f64,
    /// σe: tracker-to-inclinometer misalignment per axis, degrees, drawn per bias epoch (eq. 9).
    #[serde(default)]
    pub alignment_deg: f64,
    /// σg: horizontal gravity deviation per component, µg, drawn per bias epoch (eq. 7)
    /// unless `[site]` fixes the deflection.
    #[serde(default)]
    pub gravity_ug: f64,
    /// σT: clock error of the tracker's time tags, seconds, drawn per bias epoch (eq. 8).
    /// Not observable from a time source: it is the paper's unknown δT.
    #[serde(default)]
    pub clock_s: f64,
    /// Fixed offset of the tracker's clock, seconds (added to every time tag).
    #[serde(default)]
    pub clock_offset_s: f64,
    /// Drift of the tracker's clock, parts per million from the start.
    #[serde(default)]
    pub clock_drift_ppm: f64,
    /// A fixed tracker misalignment δe, arcseconds, sensor frame (`C_s^b = M exp([δe×])`):
    /// replaces the per-epoch draw from `alignment_deg` (a rig whose mount is simply off).
    #[serde(default)]
    pub misalignment_arcsec: Option<[f64; 3]>,
    /// A fixed zero offset of the inclinometer's two angles as it sends them (in its
    /// `angles` convention), arcseconds.
    #[serde(default)]
    pub inclinometer_offset_arcsec: Option<[f64; 2]>,
}

/// Settings of the generated `rig.toml`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSpec {
    /// Tracker frames per fix window (`[window] frames`).
    #[serde(default = "default_frames")]
    pub window_frames: u32,
    /// `"copy"`: copy the EOP files into the output (self-contained); `"repo"`: point at
    /// the EOP file by absolute path; anything else is written as the `[eop] file` path as
    /// given (relative to `rig.toml`), e.g. `"../../../data/eop/finals2000A.all"`.
    #[serde(default = "default_eop")]
    pub eop: String,
    /// Write the simulated deflection of the vertical into `rig.toml` `[site]` (only when it
    /// is fixed in the scenario), so the solve also reports geodetic coordinates.
    #[serde(default)]
    pub declare_deflection: bool,
    /// `[errors]` of `rig.toml`; by default derived from the scenario's error model.
    #[serde(default)]
    pub errors: Option<toml::Table>,
}

fn default_frames() -> u32 {
    300
}
fn default_eop() -> String {
    "copy".into()
}

impl Default for RigSpec {
    fn default() -> Self {
        RigSpec {
            window_frames: default_frames(),
            eop: default_eop(),
            declare_deflection: false,
            errors: None,
        }
    }
}

/// A motion episode: the rig's attitude oscillates, then returns to rest.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    /// Start, seconds after `start`.
    pub start_s: f64,
    /// Length, seconds.
    pub duration_s: f64,
    /// Peak excursion in roll, pitch and azimuth, degrees.
    #[serde(default = "default_amplitude")]
    pub amplitude_deg: f64,
    /// Period of the oscillation, seconds.
    #[serde(default = "default_period")]
    pub period_s: f64,
}

fn default_amplitude() -> f64 {
    0.5
}
fn default_period() -> f64 {
    2.0
}

/// One simulated sensor and its recording.
#[derive(Debug, Clone, Deserialize)]
pub struct SensorSpec {
    /// Source name (`[[source]] name`), also the recording's file stem.
    pub name: String,
    /// What it measures.
    pub role: Role,
    /// Protocol key (docs/interface.md protocol table plus `native`, `native-can`, `nivel`, `jewell`).
    pub protocol: String,
    /// Output rate, Hz.
    pub rate_hz: f64,
    /// Delay from the sample's time to its arrival at the host (receive stamps), seconds.
    #[serde(default)]
    pub latency_s: f64,
    /// Faults to inject into this sensor's stream.
    #[serde(default)]
    pub faults: Faults,
    /// Protocol-specific keys, copied into `[[source]]` (`node_id`, `source_address`,
    /// `resolution_deg`, `angles`, …) and used by the writer.
    #[serde(flatten)]
    pub keys: toml::Table,
}

/// Faults injected into one sensor's stream; fractions are per frame.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Faults {
    /// Bursts of random bytes (serial) or random frames (CAN) per second.
    #[serde(default)]
    pub garbage_per_s: f64,
    /// Fraction of frames with one byte changed after encoding.
    #[serde(default)]
    pub corrupt_fraction: f64,
    /// Fraction of frames cut short.
    #[serde(default)]
    pub truncate_fraction: f64,
    /// Fraction of tracker frames whose star field was misidentified: the attitude is off by
    /// a rotation of 1–3° about a random axis.
    #[serde(default)]
    pub misidentified_fraction: f64,
    /// Fraction of tracker frames sent as −q (the same attitude).
    #[serde(default)]
    pub sign_flip_fraction: f64,
    /// Intervals with no output at all.
    #[serde(default)]
    pub dropout: Vec<Dropout>,
    /// SocketCAN error frames to log among a CAN sensor's frames.
    #[serde(default)]
    pub error_frames: Vec<ErrorFrameSpec>,
}

/// An error frame in a CAN recording.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorFrameSpec {
    /// When, seconds after the scenario start.
    pub at_s: f64,
    /// `"bus-off"`, `"controller"`, `"protocol"`, `"no-ack"` or `"bus-error"`.
    pub class: String,
}

/// A silent interval of one sensor.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dropout {
    /// Start, seconds after the scenario start.
    pub start_s: f64,
    /// Length, seconds.
    pub duration_s: f64,
}

impl Scenario {
    /// Reads and checks a scenario file; errors name the file and the key.
    pub fn from_file(path: &Path) -> anyhow::Result<Scenario> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read scenario {}: {e}", path.display()))?;
        Scenario::from_toml(&text, &path.display().to_string())
    }

    /// Parses and checks scenario text; `file` names it in errors.
    pub fn from_toml(text: &str, file: &str) -> anyhow::Result<Scenario> {
        let sc: Scenario = toml::from_str(text).map_err(|e| ConfigError {
            file: file.into(),
            key: e
                .span()
                .map(|s| format!("at byte {}", s.start))
                .unwrap_or_else(|| "(document)".into()),
            reason: e.message().to_string(),
        })?;
        sc.check(file)?;
        Ok(sc)
    }

    /// Start time as POSIX microseconds.
    pub fn start_us(&self) -> Result<i64, ConfigError> {
        parse_iso_posix_micros(&self.start).ok_or_else(|| ConfigError {
            file: "scenario".into(),
            key: "start".into(),
            reason: format!(
                "{:?} is not ISO-8601 UTC like 2025-06-21T20:00:00Z",
                self.start
            ),
        })
    }

    fn check(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |key: &str, reason: String| ConfigError {
            file: file.into(),
            key: key.into(),
            reason,
        };
        if parse_iso_posix_micros(&self.start).is_none() {
            return Err(bad(
                "start",
                format!(
                    "{:?} is not ISO-8601 UTC like 2025-06-21T20:00:00Z",
                    self.start
                ),
            ));
        }
        let finite_pos = |v: f64| v.is_finite() && v > 0.0;
        if !finite_pos(self.duration_s) || self.duration_s > 7.0 * 86400.0 {
            return Err(bad("duration_s", "must be > 0 and at most a week".into()));
        }
        if !(self.bias_epoch_s.is_finite() && self.bias_epoch_s >= 0.0) {
            return Err(bad("bias_epoch_s", "must be ≥ 0".into()));
        }
        if !(self.site.latitude_deg.abs() < 89.0 && self.site.longitude_deg.is_finite()) {
            return Err(bad(
                "site.latitude_deg",
                "must lie within ±89° (longitude finite)".into(),
            ));
        }
        let a = &self.attitude;
        if !(a.roll_deg.abs() < 80.0 && a.pitch_deg.abs() < 80.0 && a.azimuth_deg.is_finite()) {
            return Err(bad(
                "attitude",
                "roll and pitch must lie within ±80°".into(),
            ));
        }
        let e = &self.errors;
        for (k, v) in [
            ("errors.tracker_cross_arcsec", e.tracker_cross_arcsec),
            ("errors.tracker_roll_arcsec", e.tracker_roll_arcsec),
            ("errors.accel_ug", e.accel_ug),
            ("errors.accel_bias_ug", e.accel_bias_ug),
            ("errors.alignment_deg", e.alignment_deg),
            ("errors.gravity_ug", e.gravity_ug),
            ("errors.clock_s", e.clock_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(k, "must be a finite σ ≥ 0".into()));
            }
        }
        if e.misalignment_arcsec
            .is_some_and(|v| v.iter().any(|x| !x.is_finite() || x.abs() > 3600.0))
        {
            return Err(bad(
                "errors.misalignment_arcsec",
                "must be finite, within ±3600″".into(),
            ));
        }
        if e.inclinometer_offset_arcsec
            .is_some_and(|v| v.iter().any(|x| !x.is_finite() || x.abs() > 3600.0))
        {
            return Err(bad(
                "errors.inclinometer_offset_arcsec",
                "must be finite, within ±3600″".into(),
            ));
        }
        if !(e.clock_offset_s.is_finite() && e.clock_drift_ppm.is_finite()) {
            return Err(bad("errors.clock_offset_s", "must be finite".into()));
        }
        if !matches!(self.atmosphere.refraction.as_str(), "bennett" | "none") {
            return Err(bad(
                "atmosphere.refraction",
                "must be \"bennett\" or \"none\"".into(),
            ));
        }
        if self.rig.eop.is_empty() {
            return Err(bad(
                "rig.eop",
                "must be \"copy\", \"repo\" or a path".into(),
            ));
        }
        if self.rig.window_frames == 0 {
            return Err(bad("rig.window_frames", "must be ≥ 1".into()));
        }
        if let Some(m) = &self.motion {
            if !(m.start_s.is_finite()
                && finite_pos(m.duration_s)
                && finite_pos(m.period_s)
                && m.amplitude_deg.abs() < 45.0)
            {
                return Err(bad(
                    "motion",
                    "start finite, duration and period > 0, amplitude < 45°".into(),
                ));
            }
        }
        if self.sensors.is_empty() {
            return Err(bad("sensor", "at least one [[sensor]] is needed".into()));
        }
        let mut names = std::collections::HashSet::new();
        for (i, s) in self.sensors.iter().enumerate() {
            let key = |k: &str| format!("sensor[{i}].{k}");
            if s.name.is_empty()
                || !s
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(bad(&key("name"), "must be non-empty [A-Za-z0-9_-]".into()));
            }
            if !names.insert(s.name.clone()) {
                return Err(bad(&key("name"), format!("{:?} is used twice", s.name)));
            }
            if !(finite_pos(s.rate_hz) && s.rate_hz <= 1000.0) {
                return Err(bad(&key("rate_hz"), "must lie in (0, 1000]".into()));
            }
            if !(s.latency_s.is_finite() && (0.0..10.0).contains(&s.latency_s)) {
                return Err(bad(&key("latency_s"), "must lie in [0, 10) s".into()));
            }
            let Some(p) = Protocol::parse(&s.protocol) else {
                return Err(bad(
                    &key("protocol"),
                    format!(
                        "unknown protocol {:?} (one of {})",
                        s.protocol,
                        Protocol::ALL.join(", ")
                    ),
                ));
            };
            if p.role() != s.role {
                return Err(bad(
                    &key("role"),
                    format!(
                        "protocol {} carries a {:?}, not a {:?}",
                        s.protocol,
                        p.role(),
                        s.role
                    ),
                ));
            }
            let f = &s.faults;
            for (k, v) in [
                ("faults.corrupt_fraction", f.corrupt_fraction),
                ("faults.truncate_fraction", f.truncate_fraction),
                ("faults.misidentified_fraction", f.misidentified_fraction),
                ("faults.sign_flip_fraction", f.sign_flip_fraction),
            ] {
                if !(0.0..=1.0).contains(&v) {
                    return Err(bad(&key(k), "must lie in [0, 1]".into()));
                }
            }
            if !(f.garbage_per_s.is_finite() && f.garbage_per_s >= 0.0) {
                return Err(bad(&key("faults.garbage_per_s"), "must be ≥ 0".into()));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use pipeline::timefmt::iso_posix_micros;

    use super::*;

    #[test]
    fn iso_round_trip() {
        // 2024-06-15T13:45:30Z: 19889 days after 1970-01-01 (protocol-facts J1939 worked frame).
        let us = parse_iso_posix_micros("2024-06-15T13:45:30Z").unwrap();
        assert_eq!(us, (19889 * 86400 + 13 * 3600 + 45 * 60 + 30) * 1_000_000);
        assert_eq!(
            iso_posix_micros(us + 7, false),
            "2024-06-15T13:45:30.000007Z"
        );
        assert!(parse_iso_posix_micros("2024-13-01T00:00:00Z").is_none());
        assert!(parse_iso_posix_micros("2024-06-15 13:45:30").is_none());
    }
}
