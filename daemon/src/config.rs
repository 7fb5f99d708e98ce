//! The rig configuration (TOML): the CONTRACT keys, parsed and validated.
//!
//! [`Config::load`] parses every section that is present and checks each value; a command
//! then asks for the sections it needs ([`Config::for_solve`], [`Config::for_service`],
//! [`Config::for_budget`], or the `need_*` accessors). Every error is an
//! [`ConfigError`] naming the file, the dotted key and what is wrong (exit 78).
//!
//! Unknown keys are errors: each table is read key by key and whatever is left over is
//! reported. The one exception is `[[source]]`: keys this module does not know are the
//! protocol's own (`node_id`, `resolution_deg`, …) and are kept in [`Source::protocol_keys`]
//! for the protocol decoder to validate. Relative paths resolve against the directory of the
//! configuration file. Every key and default is documented in `docs/configuration.md`.

use std::collections::HashSet;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Deserialize;
use toml::{Table, Value};

use crate::exit::ConfigError;

/// Protocols a `[[source]]` may name, with the transport each one uses.
pub const PROTOCOLS: &[(&str, Transport)] = &[
    ("sagitta", Transport::Serial),
    ("native", Transport::Serial),
    ("jsonl", Transport::Serial),
    ("nmea", Transport::Serial),
    ("nivel", Transport::Serial),
    ("jewell", Transport::Serial),
    ("native-can", Transport::Can),
    ("cia410", Transport::Can),
    ("j1939-ssi2", Transport::Can),
    ("j1939-ssi", Transport::Can),
    ("j1939-time", Transport::Can),
    ("canopen-time", Transport::Can),
];

/// Whether a protocol runs over a byte stream or over CAN.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    /// A serial port (or a raw / stamped capture of one).
    Serial,
    /// A CAN bus (or a `candump -l` log).
    Can,
}

/// The transport of a protocol key, `None` when the protocol is unknown.
pub fn transport_of(protocol: &str) -> Option<Transport> {
    PROTOCOLS
        .iter()
        .find(|(p, _)| *p == protocol)
        .map(|(_, t)| *t)
}

/// A parsed, validated rig configuration.
#[derive(Debug, Clone)]
pub struct Config {
    /// The file it was read from (for error messages).
    pub file: PathBuf,
    /// The directory relative paths resolve against.
    pub dir: PathBuf,
    /// `[eop]`, when present.
    pub eop: Option<Eop>,
    /// `[mount]`, when present.
    pub mount: Option<Mount>,
    /// `[window]` (defaults when absent).
    pub window: Window,
    /// `[refraction]` (defaults when absent).
    pub refraction: Refraction,
    /// `[errors]` (defaults, the paper's Table 1, when absent).
    pub errors: Errors,
    /// Whether `[errors]` was present in the file.
    pub errors_present: bool,
    /// `[site]`, when present: geodetic output is produced only then.
    pub site: Option<Site>,
    /// `[clock]` (defaults when absent).
    pub clock: ClockConfig,
    /// `[[source]]`, in file order.
    pub sources: Vec<Source>,
    /// `[publish]`, when present.
    pub publish: Option<Publish>,
    /// `[budget]`, when present.
    pub budget: Option<Budget>,
}

/// `[eop]`: Earth orientation data.
#[derive(Debug, Clone, PartialEq)]
pub struct Eop {
    /// IERS `finals2000A` file (resolved path).
    pub file: PathBuf,
    /// `Leap_Second.dat`: the configured path, or the file beside `file` when it exists.
    pub leap_seconds: Option<PathBuf>,
}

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
    /// No refraction correction.
    None,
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
}

impl Default for Refraction {
    fn default() -> Self {
        Refraction {
            model: RefractionModel::Bennett,
            pressure_kpa: 101.0,
            temperature_c: 10.0,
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

/// `[site]`: deflection of the vertical, for geodetic output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Site {
    /// ξ, north-south component, arcsec.
    pub deflection_xi_arcsec: f64,
    /// η, east-west component, arcsec.
    pub deflection_eta_arcsec: f64,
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

/// What a source contributes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Star tracker attitudes.
    Tracker,
    /// Inclinometer tilt.
    Inclinometer,
    /// UTC time marks.
    Time,
}

/// Serial parity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Parity {
    /// No parity (8N1).
    #[default]
    None,
    /// Even parity.
    Even,
    /// Odd parity.
    Odd,
}

/// Serial flow control.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FlowControl {
    /// None.
    #[default]
    None,
    /// XON/XOFF.
    Software,
    /// RTS/CTS.
    Hardware,
}

/// A serial port.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialPort {
    /// Device path.
    pub device: PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// Parity.
    pub parity: Parity,
    /// Data bits, 5–8.
    pub data_bits: u8,
    /// Stop bits, 1 or 2.
    pub stop_bits: u8,
    /// Flow control.
    pub flow_control: FlowControl,
}

/// One CAN acceptance filter: a frame passes when `id & mask == self.id & mask`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanFilter {
    /// Identifier to match.
    pub id: u32,
    /// Bits of the identifier that must match.
    pub mask: u32,
}

impl CanFilter {
    /// Whether `raw_id` passes.
    pub fn matches(&self, raw_id: u32) -> bool {
        raw_id & self.mask == self.id & self.mask
    }
}

/// How a recording is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplayFormat {
    /// Chosen by protocol and content: `candump` for CAN protocols; for serial, `stamped`
    /// when the file starts with the stamped-format header, else `raw`.
    Auto,
    /// Raw serial bytes, no receive times.
    Raw,
    /// The time-stamped serial recording format.
    Stamped,
    /// A can-utils `candump -l` log.
    Candump,
}

/// Pace of a recording played by the service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pace {
    /// As recorded.
    Realtime,
    /// As fast as it can be read.
    Fast,
}

/// Where a source's bytes come from.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// A serial port.
    Serial(SerialPort),
    /// A SocketCAN interface.
    Can {
        /// Interface name, e.g. `can0`.
        iface: String,
    },
    /// A recording.
    Replay {
        /// The file (resolved path).
        path: PathBuf,
        /// How it is stored.
        format: ReplayFormat,
        /// Pace in the service.
        pace: Pace,
    },
}

/// Which edge of a PPS pulse a time sentence labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PpsPairing {
    /// The sentence follows the pulse it labels (most receivers).
    Before,
    /// The sentence labels the next pulse (u-blox TIM-TP style).
    After,
}

/// Which time stamps a source's frames are placed by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Timestamps {
    /// The device's own time stamp where the frame carries one, else the receive time.
    Device,
    /// Always the (host or recording) receive time.
    Receive,
}

/// A time source's options.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeOptions {
    /// PPS device (`/dev/pps0`), when a pulse disciplines the time marks.
    pub pps: Option<PathBuf>,
    /// Which pulse a sentence labels.
    pub pps_pairing: PpsPairing,
    /// 1σ of one time mark against UTC, seconds.
    pub sigma_s: f64,
    /// Mean delay from the labelled instant to reception, seconds (subtracted).
    pub latency_s: f64,
}

/// One `[[source]]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    /// Unique name.
    pub name: String,
    /// What it contributes.
    pub role: Role,
    /// Protocol key (see [`PROTOCOLS`]).
    pub protocol: String,
    /// Where the bytes come from.
    pub input: Input,
    /// CAN acceptance filters (empty: everything passes).
    pub filters: Vec<CanFilter>,
    /// Which time stamps place the frames.
    pub timestamps: Timestamps,
    /// Fixed delay from sample to reception, seconds, subtracted from receive times.
    pub latency_s: f64,
    /// Time-source options (role `time` only; defaults otherwise).
    pub time: TimeOptions,
    /// Keys this module does not know: the protocol's own, for its decoder.
    pub protocol_keys: Table,
}

impl Source {
    /// The transport of the protocol.
    pub fn transport(&self) -> Transport {
        transport_of(&self.protocol).unwrap_or(Transport::Serial)
    }
}

/// When the fix log file is flushed to disk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fsync {
    /// After every line.
    Always,
    /// At most every this many seconds while something is unsynced (`fsync = "interval"`,
    /// `fsync_interval_s`): bounds the fixes a power cut can lose, for slow flash.
    Interval(f64),
    /// Left to the operating system.
    Never,
}

/// `[publish]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Publish {
    /// gpsd-style TCP service address.
    pub tcp: Option<SocketAddr>,
    /// Unix socket path.
    pub unix: Option<PathBuf>,
    /// Fixes on stdout.
    pub stdout: bool,
    /// NDJSON log file.
    pub file: Option<PathBuf>,
    /// Flush policy of `file`.
    pub fsync: Fsync,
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

/// Reads one table key by key, so errors name the key and leftovers are caught.
struct Reader<'a> {
    file: &'a str,
    prefix: String,
    table: Table,
}

impl<'a> Reader<'a> {
    fn new(file: &'a str, prefix: impl Into<String>, table: Table) -> Self {
        Reader {
            file,
            prefix: prefix.into(),
            table,
        }
    }

    fn key(&self, k: &str) -> String {
        if self.prefix.is_empty() {
            k.to_string()
        } else {
            format!("{}.{k}", self.prefix)
        }
    }

    fn err(&self, k: &str, reason: impl Into<String>) -> ConfigError {
        ConfigError {
            file: self.file.to_string(),
            key: self.key(k),
            reason: reason.into(),
        }
    }

    fn opt<T: DeserializeOwned>(&mut self, k: &str) -> Result<Option<T>, ConfigError> {
        match self.table.remove(k) {
            None => Ok(None),
            Some(v) => {
                let shown = short(&v);
                v.try_into::<T>()
                    .map(Some)
                    .map_err(|e| self.err(k, format!("{} (got {shown})", clean(&e.to_string()))))
            }
        }
    }

    fn req<T: DeserializeOwned>(&mut self, k: &str) -> Result<T, ConfigError> {
        self.opt(k)?
            .ok_or_else(|| self.err(k, "missing (required)"))
    }

    fn or<T: DeserializeOwned>(&mut self, k: &str, default: T) -> Result<T, ConfigError> {
        Ok(self.opt(k)?.unwrap_or(default))
    }

    /// A finite float, within `[lo, hi]`.
    fn f64_in(&mut self, k: &str, default: f64, lo: f64, hi: f64) -> Result<f64, ConfigError> {
        let v: f64 = self.or(k, default)?;
        self.check_range(k, v, lo, hi)
    }

    fn check_range(&self, k: &str, v: f64, lo: f64, hi: f64) -> Result<f64, ConfigError> {
        if !v.is_finite() || v < lo || v > hi {
            return Err(self.err(k, format!("{v} is out of range [{lo}, {hi}]")));
        }
        Ok(v)
    }

    fn path(&mut self, k: &str, dir: &Path) -> Result<Option<PathBuf>, ConfigError> {
        let p: Option<String> = self.opt(k)?;
        match p {
            None => Ok(None),
            Some(s) if s.is_empty() => Err(self.err(k, "empty path")),
            Some(s) => Ok(Some(resolve(dir, &s))),
        }
    }

    fn finish(self) -> Result<(), ConfigError> {
        if let Some(k) = self.table.keys().next() {
            return Err(self.err(k, "unknown key"));
        }
        Ok(())
    }
}

fn resolve(dir: &Path, s: &str) -> PathBuf {
    let p = PathBuf::from(s);
    if p.is_absolute() {
        p
    } else {
        dir.join(p)
    }
}

/// A value shown in an error message, shortened.
fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.len() > 40 {
        let cut = (0..=40).rev().find(|&i| s.is_char_boundary(i)).unwrap_or(0);
        format!("{}…", &s[..cut])
    } else {
        s
    }
}

/// toml's messages sometimes carry a trailing newline.
fn clean(s: &str) -> String {
    s.trim().replace('\n', " ")
}

impl Config {
    /// Reads and validates `path`. Sections that are present are checked in full; whether a
    /// command has what it needs is checked by [`Config::for_solve`] and friends.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: file.clone(),
            key: "(file)".into(),
            reason: format!("cannot read: {e}"),
        })?;
        let dir = path
            .parent()
            .map(|p| {
                if p.as_os_str().is_empty() {
                    PathBuf::from(".")
                } else {
                    p.to_path_buf()
                }
            })
            .unwrap_or_else(|| PathBuf::from("."));
        Self::parse(&text, &file, &dir).map(|mut c| {
            c.file = path.to_path_buf();
            c
        })
    }

    /// Parses configuration text; `file` names it in errors, `dir` resolves relative paths.
    pub fn parse(text: &str, file: &str, dir: &Path) -> Result<Config, ConfigError> {
        let table: Table = text.parse::<Table>().map_err(|e| ConfigError {
            file: file.to_string(),
            key: "(syntax)".into(),
            reason: clean(&e.to_string()),
        })?;
        let mut top = Reader::new(file, "", table);

        let eop = match top.opt::<Table>("eop")? {
            None => None,
            Some(t) => Some(parse_eop(file, t, dir)?),
        };
        let mount = match top.opt::<Table>("mount")? {
            None => None,
            Some(t) => {
                let mut r = Reader::new(file, "mount", t);
                let m = Mount {
                    roll_deg: r.f64_in("roll_deg", 0.0, -360.0, 360.0)?,
                    pitch_deg: r.f64_in("pitch_deg", 0.0, -360.0, 360.0)?,
                    yaw_deg: r.f64_in("yaw_deg", 0.0, -360.0, 360.0)?,
                };
                r.finish()?;
                Some(m)
            }
        };
        let window = match top.opt::<Table>("window")? {
            None => Window::default(),
            Some(t) => parse_window(file, t)?,
        };
        let refraction = match top.opt::<Table>("refraction")? {
            None => Refraction::default(),
            Some(t) => {
                let d = Refraction::default();
                let mut r = Reader::new(file, "refraction", t);
                let v = Refraction {
                    model: r.or("model", d.model)?,
                    pressure_kpa: r.f64_in("pressure_kpa", d.pressure_kpa, 0.0, 200.0)?,
                    temperature_c: r.f64_in("temperature_c", d.temperature_c, -100.0, 100.0)?,
                };
                r.finish()?;
                v
            }
        };
        let errors_table = top.opt::<Table>("errors")?;
        let errors_present = errors_table.is_some();
        let errors = match errors_table {
            None => Errors::default(),
            Some(t) => {
                let d = Errors::default();
                let mut r = Reader::new(file, "errors", t);
                let big = 1e9;
                let v = Errors {
                    tracker_cross_arcsec: r.f64_in(
                        "tracker_cross_arcsec",
                        d.tracker_cross_arcsec,
                        0.0,
                        big,
                    )?,
                    tracker_roll_arcsec: r.f64_in(
                        "tracker_roll_arcsec",
                        d.tracker_roll_arcsec,
                        0.0,
                        big,
                    )?,
                    accel_ug: r.f64_in("accel_ug", d.accel_ug, 0.0, big)?,
                    alignment_deg: r.f64_in("alignment_deg", d.alignment_deg, 0.0, 180.0)?,
                    gravity_ug: r.f64_in("gravity_ug", d.gravity_ug, 0.0, big)?,
                    clock_s: r.f64_in("clock_s", d.clock_s, 0.0, big)?,
                };
                r.finish()?;
                v
            }
        };
        let site = match top.opt::<Table>("site")? {
            None => None,
            Some(t) => {
                let mut r = Reader::new(file, "site", t);
                let v = Site {
                    deflection_xi_arcsec: r.f64_in("deflection_xi_arcsec", 0.0, -3600.0, 3600.0)?,
                    deflection_eta_arcsec: r.f64_in(
                        "deflection_eta_arcsec",
                        0.0,
                        -3600.0,
                        3600.0,
                    )?,
                };
                r.finish()?;
                Some(v)
            }
        };
        let clock = match top.opt::<Table>("clock")? {
            None => ClockConfig::default(),
            Some(t) => {
                let d = ClockConfig::default();
                let mut r = Reader::new(file, "clock", t);
                let v = ClockConfig {
                    fit_span_s: r.f64_in("fit_span_s", d.fit_span_s, 1.0, 1e7)?,
                    outlier_s: r.f64_in("outlier_s", d.outlier_s, 1e-6, 1e6)?,
                };
                r.finish()?;
                v
            }
        };
        let sources = match top.opt::<Vec<Table>>("source")? {
            None => Vec::new(),
            Some(list) => {
                let mut out = Vec::with_capacity(list.len());
                let mut names = HashSet::new();
                for (i, t) in list.into_iter().enumerate() {
                    let s = parse_source(file, i, t, dir)?;
                    if !names.insert(s.name.clone()) {
                        return Err(ConfigError {
                            file: file.to_string(),
                            key: format!("source[{i}].name"),
                            reason: format!("duplicate source name {:?}", s.name),
                        });
                    }
                    out.push(s);
                }
                out
            }
        };
        let publish = match top.opt::<Table>("publish")? {
            None => None,
            Some(t) => Some(parse_publish(file, t, dir)?),
        };
        let budget = match top.opt::<Table>("budget")? {
            None => None,
            Some(t) => {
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
                Some(v)
            }
        };
        top.finish()?;
        Ok(Config {
            file: PathBuf::from(file),
            dir: dir.to_path_buf(),
            eop,
            mount,
            window,
            refraction,
            errors,
            errors_present,
            site,
            clock,
            sources,
            publish,
            budget,
        })
    }

    fn missing(&self, key: &str, why: &str) -> ConfigError {
        ConfigError {
            file: self.file.display().to_string(),
            key: key.to_string(),
            reason: format!("missing section ({why})"),
        }
    }

    /// `[eop]`, or an error naming it.
    pub fn need_eop(&self) -> Result<&Eop, ConfigError> {
        self.eop
            .as_ref()
            .ok_or_else(|| self.missing("eop", "Earth orientation data is required"))
    }

    /// `[mount]`, or an error naming it.
    pub fn need_mount(&self) -> Result<&Mount, ConfigError> {
        self.mount
            .as_ref()
            .ok_or_else(|| self.missing("mount", "the tracker mount rotation is required"))
    }

    /// `[errors]`, or an error naming it.
    pub fn need_errors(&self) -> Result<&Errors, ConfigError> {
        if self.errors_present {
            Ok(&self.errors)
        } else {
            Err(self.missing("errors", "the sensor error specs are required"))
        }
    }

    /// `[budget]`, or an error naming it.
    pub fn need_budget(&self) -> Result<&Budget, ConfigError> {
        self.budget
            .as_ref()
            .ok_or_else(|| self.missing("budget", "the attitude and position to evaluate"))
    }

    /// `starfix budget` needs `[mount]`, `[errors]` and `[budget]`.
    pub fn for_budget(&self) -> Result<(), ConfigError> {
        self.need_mount()?;
        self.need_errors()?;
        self.need_budget()?;
        Ok(())
    }

    /// What every pipeline needs: EOP, mount, a tracker and an inclinometer.
    fn for_pipeline(&self) -> Result<(), ConfigError> {
        self.need_eop()?;
        self.need_mount()?;
        for (role, what) in [
            (Role::Tracker, "tracker"),
            (Role::Inclinometer, "inclinometer"),
        ] {
            if !self.sources.iter().any(|s| s.role == role) {
                return Err(ConfigError {
                    file: self.file.display().to_string(),
                    key: "source".into(),
                    reason: format!("no [[source]] with role = \"{what}\""),
                });
            }
        }
        Ok(())
    }

    /// `starfix solve` needs `[eop]`, `[mount]`, a tracker and an inclinometer, and every
    /// source read from a `replay` recording.
    pub fn for_solve(&self) -> Result<(), ConfigError> {
        self.for_pipeline()?;
        for (i, s) in self.sources.iter().enumerate() {
            if !matches!(s.input, Input::Replay { .. }) {
                return Err(ConfigError {
                    file: self.file.display().to_string(),
                    key: format!("source[{i}].replay"),
                    reason: format!(
                        "source {:?} has no replay recording (starfix solve reads recordings only)",
                        s.name
                    ),
                });
            }
        }
        Ok(())
    }

    /// `starfixd` needs what `solve` needs (sources may be live) and a `[publish]` section.
    pub fn for_service(&self) -> Result<(), ConfigError> {
        self.for_pipeline()?;
        if self.publish.is_none() {
            return Err(self.missing("publish", "the service must publish somewhere"));
        }
        Ok(())
    }
}

fn parse_eop(file: &str, t: Table, dir: &Path) -> Result<Eop, ConfigError> {
    let mut r = Reader::new(file, "eop", t);
    let f = r
        .path("file", dir)?
        .ok_or_else(|| r.err("file", "missing (required)"))?;
    let leap = r.path("leap_seconds", dir)?;
    r.finish()?;
    let leap_seconds = leap.or_else(|| {
        let beside = f.with_file_name("Leap_Second.dat");
        beside.is_file().then_some(beside)
    });
    Ok(Eop {
        file: f,
        leap_seconds,
    })
}

fn parse_window(file: &str, t: Table) -> Result<Window, ConfigError> {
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

fn parse_source(file: &str, i: usize, t: Table, dir: &Path) -> Result<Source, ConfigError> {
    let mut r = Reader::new(file, format!("source[{i}]"), t);
    let name: String = r.req("name")?;
    if name.is_empty() {
        return Err(r.err("name", "empty"));
    }
    let role: Role = r.req("role")?;
    let protocol: String = r.req("protocol")?;
    let Some(transport) = transport_of(&protocol) else {
        let known: Vec<&str> = PROTOCOLS.iter().map(|(p, _)| *p).collect();
        return Err(r.err(
            "protocol",
            format!(
                "unknown protocol {protocol:?} (known: {})",
                known.join(", ")
            ),
        ));
    };
    let expected_role_ok = match protocol.as_str() {
        "sagitta" | "native" | "native-can" => role == Role::Tracker,
        "nmea" | "j1939-time" | "canopen-time" => role == Role::Time,
        "cia410" | "j1939-ssi2" | "j1939-ssi" | "nivel" | "jewell" => role == Role::Inclinometer,
        _ => true,
    };
    if !expected_role_ok {
        return Err(r.err(
            "role",
            format!("protocol {protocol:?} cannot serve role {role:?}"),
        ));
    }

    let device = r.path("device", dir)?;
    let can: Option<String> = r.opt("can")?;
    let replay = r.path("replay", dir)?;
    let given = [device.is_some(), can.is_some(), replay.is_some()]
        .iter()
        .filter(|b| **b)
        .count();
    if given != 1 {
        return Err(r.err(
            "replay",
            format!("give exactly one of device, can or replay (got {given})"),
        ));
    }
    // Serial keys are only meaningful with `device`; reject them elsewhere so a typo shows.
    let baud: Option<u32> = r.opt("baud")?;
    let parity: Option<Parity> = r.opt("parity")?;
    let data_bits: Option<u8> = r.opt("data_bits")?;
    let stop_bits: Option<u8> = r.opt("stop_bits")?;
    let flow: Option<FlowControl> = r.opt("flow_control")?;
    let replay_format: Option<ReplayFormat> = r.opt("replay_format")?;
    let pace: Option<Pace> = r.opt("pace")?;
    let filters: Vec<CanFilter> = r.or("filters", Vec::new())?;

    let input = if let Some(device) = device {
        if transport == Transport::Can {
            return Err(r.err(
                "device",
                format!("protocol {protocol:?} is a CAN protocol: use can = \"can0\""),
            ));
        }
        let baud = baud.unwrap_or(115_200);
        if baud == 0 {
            return Err(r.err("baud", "must be positive"));
        }
        let data_bits = data_bits.unwrap_or(8);
        if !(5..=8).contains(&data_bits) {
            return Err(r.err("data_bits", format!("{data_bits} is not 5, 6, 7 or 8")));
        }
        let stop_bits = stop_bits.unwrap_or(1);
        if !(1..=2).contains(&stop_bits) {
            return Err(r.err("stop_bits", format!("{stop_bits} is not 1 or 2")));
        }
        Input::Serial(SerialPort {
            device,
            baud,
            parity: parity.unwrap_or_default(),
            data_bits,
            stop_bits,
            flow_control: flow.unwrap_or_default(),
        })
    } else {
        for (k, set) in [
            ("baud", baud.is_some()),
            ("parity", parity.is_some()),
            ("data_bits", data_bits.is_some()),
            ("stop_bits", stop_bits.is_some()),
            ("flow_control", flow.is_some()),
        ] {
            if set {
                return Err(r.err(k, "only meaningful with device = \"/dev/…\""));
            }
        }
        if let Some(iface) = can {
            if transport == Transport::Serial {
                return Err(r.err(
                    "can",
                    format!("protocol {protocol:?} is a serial protocol: use device = \"/dev/…\""),
                ));
            }
            if iface.is_empty() {
                return Err(r.err("can", "empty interface name"));
            }
            Input::Can { iface }
        } else if let Some(path) = replay {
            let format = replay_format.unwrap_or(ReplayFormat::Auto);
            match (transport, format) {
                (Transport::Can, ReplayFormat::Raw | ReplayFormat::Stamped) => {
                    return Err(r.err(
                        "replay_format",
                        "a CAN protocol is recorded as a candump -l log",
                    ))
                }
                (Transport::Serial, ReplayFormat::Candump) => {
                    return Err(r.err(
                        "replay_format",
                        "a serial protocol is recorded as a raw or stamped capture",
                    ))
                }
                _ => {}
            }
            Input::Replay {
                path,
                format,
                pace: pace.unwrap_or(Pace::Realtime),
            }
        } else {
            // `given == 1` above guarantees one of the three.
            return Err(r.err("replay", "give exactly one of device, can or replay"));
        }
    };
    if !matches!(input, Input::Replay { .. }) {
        if replay_format.is_some() {
            return Err(r.err("replay_format", "only meaningful with replay = \"…\""));
        }
        if pace.is_some() {
            return Err(r.err("pace", "only meaningful with replay = \"…\""));
        }
    }
    if !filters.is_empty() && transport != Transport::Can {
        return Err(r.err("filters", "only meaningful for CAN protocols"));
    }

    let timestamps: Timestamps = r.or("timestamps", Timestamps::Device)?;
    let latency_s = r.f64_in("latency_s", 0.0, -10.0, 10.0)?;

    let pps = r.path("pps", dir)?;
    let pps_pairing: Option<PpsPairing> = r.opt("pps_pairing")?;
    let sigma: Option<f64> = r.opt("time_sigma_s")?;
    let time_latency: Option<f64> = r.opt("time_latency_s")?;
    if role != Role::Time {
        for (k, set) in [
            ("pps", pps.is_some()),
            ("pps_pairing", pps_pairing.is_some()),
            ("time_sigma_s", sigma.is_some()),
            ("time_latency_s", time_latency.is_some()),
        ] {
            if set {
                return Err(r.err(k, "only meaningful with role = \"time\""));
            }
        }
    }
    if pps_pairing.is_some() && pps.is_none() {
        return Err(r.err("pps_pairing", "only meaningful with pps = \"/dev/pps…\""));
    }
    // Without PPS an NMEA sentence or a CAN time frame is good to tens of milliseconds;
    // with PPS the pulse edge to a few microseconds.
    let default_sigma = if pps.is_some() { 1e-5 } else { 0.02 };
    let sigma_s = sigma.unwrap_or(default_sigma);
    let sigma_s = r.check_range("time_sigma_s", sigma_s, 1e-9, 100.0)?;
    let time_latency_s = time_latency.unwrap_or(0.0);
    let time_latency_s = r.check_range("time_latency_s", time_latency_s, -10.0, 10.0)?;

    // What is left is the protocol's own: its decoder says whether it can use it.
    if let Err(e) = crate::decoders::SourceDecoder::new(&protocol, &r.table) {
        return Err(e.into_config_error(file, &r.prefix));
    }
    Ok(Source {
        name,
        role,
        protocol,
        input,
        filters,
        timestamps,
        latency_s,
        time: TimeOptions {
            pps,
            pps_pairing: pps_pairing.unwrap_or(PpsPairing::Before),
            sigma_s,
            latency_s: time_latency_s,
        },
        // What is left is the protocol's own; its decoder validates it.
        protocol_keys: r.table,
    })
}

fn parse_publish(file: &str, t: Table, dir: &Path) -> Result<Publish, ConfigError> {
    let mut r = Reader::new(file, "publish", t);
    let tcp: Option<String> = r.opt("tcp")?;
    let tcp = match tcp {
        None => None,
        Some(s) => Some(s.parse::<SocketAddr>().map_err(|e| {
            r.err(
                "tcp",
                format!("{s:?} is not an address:port like \"127.0.0.1:2949\" ({e})"),
            )
        })?),
    };
    let unix = r.path("unix", dir)?;
    let stdout: bool = r.or("stdout", false)?;
    let fpath = r.path("file", dir)?;
    let fsync_key: Option<String> = r.opt("fsync")?;
    let interval: Option<f64> = r.opt("fsync_interval_s")?;
    if fsync_key.is_some() && fpath.is_none() {
        return Err(r.err("fsync", "only meaningful with file = \"…\""));
    }
    let fsync = match (fsync_key.as_deref(), interval) {
        (None | Some("always"), None) => Some(Fsync::Always),
        (Some("never"), None) => Some(Fsync::Never),
        (Some("interval"), Some(s)) if s.is_finite() && s > 0.0 && s <= 3600.0 => {
            Some(Fsync::Interval(s))
        }
        (Some("interval"), Some(s)) => {
            return Err(r.err(
                "fsync_interval_s",
                format!("{s} is not a number of seconds in (0, 3600]"),
            ))
        }
        (Some("interval"), None) => {
            return Err(r.err("fsync_interval_s", "required with fsync = \"interval\""))
        }
        (_, Some(_)) => {
            return Err(r.err(
                "fsync_interval_s",
                "only meaningful with fsync = \"interval\"",
            ))
        }
        (Some(other), None) => {
            return Err(r.err(
                "fsync",
                format!("{other:?} is not one of \"always\", \"interval\", \"never\""),
            ))
        }
    };
    r.finish()?;
    Ok(Publish {
        tcp,
        unix,
        stdout,
        file: fpath,
        fsync: fsync.unwrap_or(Fsync::Always),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, "rig.toml", Path::new("/rigs"))
    }

    const FULL: &str = r#"
[eop]
file = "eop/finals2000A.all"

[mount]
roll_deg = 180.0
pitch_deg = 0.0
yaw_deg = 0.0

[window]
frames = 300

[refraction]
model = "bennett"
pressure_kpa = 101.0
temperature_c = 10.0

[errors]
tracker_cross_arcsec = 15.0
tracker_roll_arcsec = 100.0
accel_ug = 100.0
alignment_deg = 0.01
gravity_ug = 50.0
clock_s = 0.5

[site]
deflection_xi_arcsec = 0.0
deflection_eta_arcsec = 0.0

[[source]]
name = "tracker"
role = "tracker"
protocol = "sagitta"
device = "/dev/ttyUSB0"
baud = 115200

[[source]]
name = "tilt"
role = "inclinometer"
protocol = "cia410"
can = "can0"
node_id = 0x10
resolution_deg = 0.0001

[[source]]
name = "gps"
role = "time"
protocol = "nmea"
replay = "rec/nmea.bin"
pace = "fast"

[publish]
tcp = "127.0.0.1:2949"

[budget]
latitude_deg = 35.0
longitude_deg = 50.0
"#;

    #[test]
    fn contract_example_parses() {
        let c = parse(FULL).expect("valid");
        assert_eq!(
            c.eop.as_ref().map(|e| e.file.clone()),
            Some(PathBuf::from("/rigs/eop/finals2000A.all"))
        );
        assert_eq!(c.mount.map(|m| m.roll_deg), Some(180.0));
        assert_eq!(c.window.length, WindowLength::Frames(300));
        assert_eq!(c.window.min_frames, 150);
        assert_eq!(c.sources.len(), 3);
        assert_eq!(c.sources[1].protocol_keys.len(), 2);
        assert_eq!(
            c.sources[2].input,
            Input::Replay {
                path: PathBuf::from("/rigs/rec/nmea.bin"),
                format: ReplayFormat::Auto,
                pace: Pace::Fast
            }
        );
        assert!(c.site.is_some());
        assert_eq!(
            c.publish.as_ref().and_then(|p| p.tcp),
            "127.0.0.1:2949".parse::<SocketAddr>().ok()
        );
        assert!(c.for_budget().is_ok());
        // A live serial tracker is not something `solve` can read.
        let e = c.for_solve().expect_err("live source");
        assert_eq!(e.key, "source[0].replay");
        assert!(c.for_service().is_ok());
    }

    fn err(text: &str) -> ConfigError {
        parse(text).expect_err("should be rejected")
    }

    #[test]
    fn fsync_policies() {
        let publish = |extra: &str| {
            parse(&format!("[publish]\nfile = \"fix.log\"\n{extra}"))
                .map(|c| c.publish.map(|p| p.fsync))
        };
        assert_eq!(publish("").ok(), Some(Some(Fsync::Always)));
        assert_eq!(
            publish("fsync = \"never\"\n").ok(),
            Some(Some(Fsync::Never))
        );
        assert_eq!(
            publish("fsync = \"interval\"\nfsync_interval_s = 2.5\n").ok(),
            Some(Some(Fsync::Interval(2.5)))
        );
        let key = |extra: &str| publish(extra).expect_err("rejected").key;
        assert_eq!(key("fsync = \"interval\"\n"), "publish.fsync_interval_s");
        assert_eq!(
            key("fsync = \"interval\"\nfsync_interval_s = 0.0\n"),
            "publish.fsync_interval_s"
        );
        assert_eq!(key("fsync_interval_s = 1.0\n"), "publish.fsync_interval_s");
        assert_eq!(key("fsync = \"sometimes\"\n"), "publish.fsync");
    }

    #[test]
    fn unknown_keys_are_named() {
        let e = err("[window]\nframs = 300\n");
        assert_eq!(e.key, "window.frams");
        assert!(e.reason.contains("unknown"), "{e}");
        assert_eq!(err("[windows]\nframes = 3\n").key, "windows");
        assert_eq!(err("[errors]\nclock = 1.0\n").key, "errors.clock");
    }

    #[test]
    fn bad_values_are_named() {
        let e = err("[window]\nframes = \"many\"\n");
        assert_eq!(e.key, "window.frames");
        assert_eq!(err("[window]\nframes = 0\n").key, "window.frames");
        assert_eq!(
            err("[window]\nframes = 10\nseconds = 5.0\n").key,
            "window.seconds"
        );
        assert_eq!(
            err("[window]\nframes = 10\nmin_frames = 11\n").key,
            "window.min_frames"
        );
        assert_eq!(
            err("[refraction]\nmodel = \"saastamoinen\"\n").key,
            "refraction.model"
        );
        assert_eq!(err("[errors]\naccel_ug = -1.0\n").key, "errors.accel_ug");
        assert_eq!(err("[publish]\ntcp = \"localhost\"\n").key, "publish.tcp");
        assert_eq!(
            err("[budget]\nlatitude_deg = 95.0\nlongitude_deg = 0.0\n").key,
            "budget.latitude_deg"
        );
        assert_eq!(
            err("[budget]\nlongitude_deg = 0.0\n").key,
            "budget.latitude_deg"
        );
        assert_eq!(err("[eop]\n").key, "eop.file");
        assert_eq!(err("window = 3\n").key, "window");
        assert_eq!(err("[window\n").key, "(syntax)");
    }

    #[test]
    fn source_errors_are_named() {
        let base = "[[source]]\nname = \"t\"\nrole = \"tracker\"\n";
        let e = err(&format!("{base}protocol = \"sagita\"\nreplay = \"x\"\n"));
        assert_eq!(e.key, "source[0].protocol");
        let e = err(&format!("{base}protocol = \"sagitta\"\n"));
        assert_eq!(e.key, "source[0].replay");
        let e = err(&format!(
            "{base}protocol = \"sagitta\"\nreplay = \"x\"\nbaud = 9600\n"
        ));
        assert_eq!(e.key, "source[0].baud");
        let e = err(&format!("{base}protocol = \"sagitta\"\ncan = \"can0\"\n"));
        assert_eq!(e.key, "source[0].can");
        let e = err(&format!("{base}protocol = \"cia410\"\nreplay = \"x\"\n"));
        assert_eq!(e.key, "source[0].role");
        let e = err(&format!(
            "{base}protocol = \"sagitta\"\nreplay = \"x\"\npps = \"/dev/pps0\"\n"
        ));
        assert_eq!(e.key, "source[0].pps");
        let e = err(&format!(
            "{base}protocol = \"sagitta\"\nreplay = \"x\"\n[[source]]\nname = \"t\"\nrole = \"tracker\"\nprotocol = \"sagitta\"\nreplay = \"y\"\n"
        ));
        assert_eq!(e.key, "source[1].name");
    }

    #[test]
    fn command_requirements() {
        let c = parse("[budget]\nlatitude_deg = 1.0\nlongitude_deg = 2.0\n[mount]\n").expect("ok");
        assert_eq!(c.for_budget().expect_err("no errors").key, "errors");
        assert_eq!(c.for_solve().expect_err("no eop").key, "eop");
        let c = parse("[eop]\nfile = \"f\"\n[mount]\n").expect("ok");
        assert_eq!(c.for_solve().expect_err("no sources").key, "source");
    }

    #[test]
    fn defaults_and_time_options() {
        let c = parse(
            "[[source]]\nname = \"g\"\nrole = \"time\"\nprotocol = \"nmea\"\nreplay = \"g.bin\"\npps = \"/dev/pps0\"\n",
        )
        .expect("ok");
        let s = &c.sources[0];
        assert_eq!(s.time.pps, Some(PathBuf::from("/dev/pps0")));
        assert_eq!(s.time.pps_pairing, PpsPairing::Before);
        assert!(s.time.sigma_s < 1e-3);
        assert_eq!(c.errors, Errors::default());
        assert_eq!(c.window, Window::default());
        let c = parse("[window]\nseconds = 60.0\n").expect("ok");
        assert_eq!(c.window.length, WindowLength::Seconds(60.0));
        assert_eq!(c.window.min_frames, 10);
    }
}
