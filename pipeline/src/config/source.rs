//! `[[source]]`: what a source is (role, protocol), where its bytes come from (a serial
//! port, a CAN interface, a recording) and how its times are read.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Table;

use super::reader::{resolve, Reader};
use super::{transport_of, PROTOCOLS};
use crate::decoders::Transport;
use crate::ConfigError;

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
    /// The air (pressure, temperature, humidity) refraction is computed with.
    Meteo,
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

/// Pace of a recording played by the service: `pace = "realtime"` (the default), `"fast"`,
/// or a multiplier of real time, `"x100"` or `100` (a day in 14.4 minutes; every source of
/// the rig keeps the recorded spacing between its frames, divided by the multiplier).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// As recorded.
    Realtime,
    /// As fast as it can be read.
    Fast,
    /// The recorded spacing divided by this (> 0, finite; 1 is `realtime`).
    Times(f64),
}

/// Largest `pace` multiplier: a day in under a second is `fast` in all but name.
pub const PACE_MAX: f64 = 100_000.0;

impl Pace {
    /// `"realtime"`, `"fast"`, `"xN"` or a number `N` (0 < N ≤ `PACE_MAX` (1e5)).
    pub fn parse(v: &toml::Value) -> Result<Pace, String> {
        let n = match v {
            toml::Value::String(s) if s == "realtime" => return Ok(Pace::Realtime),
            toml::Value::String(s) if s == "fast" => return Ok(Pace::Fast),
            toml::Value::String(s) => s
                .strip_prefix('x')
                .and_then(|n| n.parse::<f64>().ok())
                .ok_or_else(|| {
                    format!("{s:?} is not \"realtime\", \"fast\" or a multiplier like \"x100\"")
                })?,
            toml::Value::Integer(i) => *i as f64,
            toml::Value::Float(f) => *f,
            other => {
                return Err(format!(
                    "{other} is not \"realtime\", \"fast\" or a multiplier"
                ))
            }
        };
        if !(n.is_finite() && n > 0.0 && n <= PACE_MAX) {
            return Err(format!("multiplier {n} is out of range (0, {PACE_MAX}]"));
        }
        Ok(if n == 1.0 {
            Pace::Realtime
        } else {
            Pace::Times(n)
        })
    }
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
        /// The files, read in this order as one recording (resolved paths; a glob already
        /// expanded and sorted by name; `.gz` ones are decompressed as they are read).
        paths: Vec<PathBuf>,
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
    /// Which transducers a meteo source's readings come from (XDR ids: `temperature_id`,
    /// `pressure_id`, `humidity_id`; `None`: the first of each kind).
    pub meteo_ids: [Option<String>; 3],
    /// Keys this module does not know: the protocol's own, for its decoder.
    pub protocol_keys: Table,
}

impl Source {
    /// The transport of the protocol.
    pub fn transport(&self) -> Transport {
        transport_of(&self.protocol).unwrap_or(Transport::Serial)
    }
}

pub(super) fn parse_source(
    file: &str,
    i: usize,
    t: Table,
    dir: &Path,
) -> Result<Source, ConfigError> {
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
        "nmea" => matches!(role, Role::Time | Role::Meteo),
        "j1939-time" | "canopen-time" => role == Role::Time,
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
    let replay = replay_paths(&mut r, dir)?;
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
    let pace: Option<toml::Value> = r.opt("pace")?;
    let pace = match pace {
        None => None,
        Some(v) => Some(Pace::parse(&v).map_err(|e| r.err("pace", e))?),
    };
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
        } else if let Some(paths) = replay {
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
                paths,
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

    let meteo_ids = [
        r.opt::<String>("temperature_id")?,
        r.opt::<String>("pressure_id")?,
        r.opt::<String>("humidity_id")?,
    ];
    for (k, id) in ["temperature_id", "pressure_id", "humidity_id"]
        .iter()
        .zip(&meteo_ids)
    {
        match id {
            Some(_) if role != Role::Meteo => {
                return Err(r.err(k, "only meaningful with role = \"meteo\""))
            }
            Some(v) if v.len() > 8 || v.contains([',', '*']) => {
                return Err(r.err(k, "an XDR transducer id: up to 8 characters, no , or *"))
            }
            _ => {}
        }
    }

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
        meteo_ids,
        // What is left is the protocol's own; its decoder validates it.
        protocol_keys: r.table,
    })
}

/// Whether a `replay` entry is a glob rather than a path: it has a wildcard or a class.
fn is_glob(s: &str) -> bool {
    s.contains(['*', '?', '['])
}

/// `replay`: one path, a glob (sorted by name) or a list of either, resolved against the
/// configuration's directory, in order. A glob that matches nothing is an error here; a
/// named file that is missing is found when it is opened (the service may start first).
fn replay_paths(r: &mut Reader, dir: &Path) -> Result<Option<Vec<PathBuf>>, ConfigError> {
    let entries: Vec<String> = match r.table.get("replay") {
        None => return Ok(None),
        Some(toml::Value::Array(_)) => r.req("replay")?,
        Some(_) => vec![r.req("replay")?],
    };
    if entries.is_empty() {
        return Err(r.err("replay", "an empty list: give at least one file"));
    }
    let mut paths = Vec::new();
    for (i, e) in entries.iter().enumerate() {
        // Errors name the key `replay` and, in a list, the entry.
        let key = "replay";
        let at = if entries.len() > 1 {
            format!("entry {i}: ")
        } else {
            String::new()
        };
        if e.is_empty() {
            return Err(r.err(key, format!("{at}empty path")));
        }
        let full = resolve(dir, e);
        if !is_glob(e) {
            paths.push(full);
            continue;
        }
        let pattern = full.to_string_lossy();
        // `glob` yields matches in alphabetical order (its documented behaviour), which is
        // the order of rotated logs named by date or sequence number.
        let matches = glob::glob(&pattern)
            .map_err(|err| r.err(key, format!("{at}bad glob {pattern:?}: {err}")))?;
        let mut found = Vec::new();
        for m in matches {
            let p = m.map_err(|err| r.err(key, format!("{at}glob {pattern:?}: {err}")))?;
            if p.is_file() {
                found.push(p);
            }
        }
        if found.is_empty() {
            return Err(r.err(key, format!("{at}glob {pattern:?} matches no file")));
        }
        paths.extend(found);
    }
    Ok(Some(paths))
}
