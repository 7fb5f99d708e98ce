//! The rig configuration (TOML): the interface keys, parsed and validated.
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
//!
//! One file per idea: [`Config`] and what each command needs here; the rig and solve sections
//! (`[eop]`, `[mount]`, `[window]`, `[refraction]`, `[errors]`, `[site]`, `[clock]`,
//! `[budget]`) in `rig`; `[session]` and `[calibration]` in `session`; `[[source]]` in
//! `source`; `[publish]` in `publish`; the key-by-key table reader every section uses in
//! `reader`. A protocol's transport is the decoder factory's ([`crate::decoders::Transport`]).

mod publish;
mod reader;
mod rig;
mod session;
mod source;
#[cfg(test)]
mod tests;

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use toml::Table;

use crate::decoders::Transport;
use crate::ConfigError;
use reader::{clean, Reader};

pub use publish::{
    Fsync, Mqtt, Publish, CLIENT_IDLE_S_DEFAULT, MAX_CLIENTS_DEFAULT, SPOOL_MAX_MB_DEFAULT,
};
pub use rig::{
    Budget, ClockConfig, Eop, Errors, Mount, Refraction, RefractionModel, Site, Window,
    WindowLength, CONFIGURED_AIR_SIGMA, DEFAULT_WAVELENGTH_UM, GEODETIC_SIGMA_M_DEFAULT,
    WARN_DAYS_DEFAULT,
};
pub use session::{Calibration, Session};
pub use source::{
    CanFilter, FlowControl, Input, Pace, Parity, PpsPairing, ReplayFormat, Role, SerialPort,
    Source, TimeOptions, Timestamps,
};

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
    /// `[session]` (defaults when absent).
    pub session: Session,
    /// `[calibration]`, when present.
    pub calibration: Option<Calibration>,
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
            Some(t) => Some(rig::parse_eop(file, t, dir)?),
        };
        let mount = match top.opt::<Table>("mount")? {
            None => None,
            Some(t) => Some(rig::parse_mount(file, t)?),
        };
        let window = match top.opt::<Table>("window")? {
            None => Window::default(),
            Some(t) => rig::parse_window(file, t)?,
        };
        let refraction = match top.opt::<Table>("refraction")? {
            None => Refraction::default(),
            Some(t) => rig::parse_refraction(file, t)?,
        };
        let errors_table = top.opt::<Table>("errors")?;
        let errors_present = errors_table.is_some();
        let errors = match errors_table {
            None => Errors::default(),
            Some(t) => rig::parse_errors(file, t)?,
        };
        let site = match top.opt::<Table>("site")? {
            None => None,
            Some(t) => Some(rig::parse_site(file, t, dir)?),
        };
        let clock = match top.opt::<Table>("clock")? {
            None => ClockConfig::default(),
            Some(t) => rig::parse_clock(file, t)?,
        };
        let sources = match top.opt::<Vec<Table>>("source")? {
            None => Vec::new(),
            Some(list) => {
                let mut out = Vec::with_capacity(list.len());
                let mut names = HashSet::new();
                for (i, t) in list.into_iter().enumerate() {
                    let s = source::parse_source(file, i, t, dir)?;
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
            Some(t) => Some(publish::parse_publish(file, t, dir)?),
        };
        let budget = match top.opt::<Table>("budget")? {
            None => None,
            Some(t) => Some(rig::parse_budget(file, t)?),
        };
        let session = match top.opt::<Table>("session")? {
            None => Session::default(),
            Some(t) => session::parse_session(file, t, dir)?,
        };
        let calibration = match top.opt::<Table>("calibration")? {
            None => None,
            Some(t) => Some(session::parse_calibration(file, t)?),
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
            session,
            calibration,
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
