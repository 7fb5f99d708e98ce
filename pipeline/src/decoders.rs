//! The decoder factory: one protocol-agnostic decoder per `[[source]]`, built from the
//! protocol key and the protocol's own keys of the table, used by the service and by
//! `starfix decode` / `starfix solve` alike.
//!
//! ```text
//!   protocol = "cia410", { node_id = "0x10", resolution_deg = 0.01, swap_axes = true }
//!        │  SourceDecoder::new
//!        ▼
//!   SourceDecoder ── feed(bytes) / handle_can(id, data) ──► Observation (axes applied)
//!        └── stats() (the inner decoder's counters)
//! ```
//!
//! Numbers may be written as TOML integers or floats, or as strings (`"0x10"`, `"16"`,
//! `"0.01"`), as `starfix decode --node-id 0x10` passes them; booleans as `true`/`false` or
//! those strings. An unknown key is an error naming it. Keys per protocol are listed in
//! [`keys_of`] and in docs/protocols.md.

use embedded_can::{ExtendedId, Id, StandardId};
use protocols::{
    canopen_time::CanopenTimeDecoder,
    cia410::{Cia410Config, Cia410Decoder, SlopeWidth},
    j1939::{SlopeConfig, Ssi2Decoder, SsiDecoder, TimeDateDecoder},
    jewell::JewellDecoder,
    jsonl::JsonlDecoder,
    native::{NativeCanConfig, NativeCanDecoder, NativeDecoder},
    nivel::{NivelConfig, NivelDecoder, NivelUnit},
    nmea::NmeaDecoder,
    sagitta::SagittaDecoder,
    CanDecoder, DecodeStats, Decoder, Observation,
};

/// Whether a protocol runs over a byte stream or over CAN.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    /// A serial port (or a raw / stamped capture of one).
    Serial,
    /// A CAN bus (or a `candump -l` log).
    Can,
}

/// Every protocol key the factory builds, with its transport.
pub const PROTOCOLS: &[(&str, Transport)] = &[
    ("sagitta", Transport::Serial),
    ("native", Transport::Serial),
    ("jsonl", Transport::Serial),
    ("nivel", Transport::Serial),
    ("jewell", Transport::Serial),
    ("nmea", Transport::Serial),
    ("native-can", Transport::Can),
    ("cia410", Transport::Can),
    ("j1939-ssi2", Transport::Can),
    ("j1939-ssi", Transport::Can),
    ("j1939-time", Transport::Can),
    ("canopen-time", Transport::Can),
];

/// The keys every inclinometer protocol accepts (see [`Axes`] and [`AngleConvention`]).
const TILT_KEYS: &[&str] = &["angles", "swap_axes", "invert_first", "invert_second"];

/// The protocol-specific keys `protocol` accepts; `None` for an unknown protocol.
pub fn keys_of(protocol: &str) -> Option<Vec<&'static str>> {
    let own: &[&str] = match protocol {
        "sagitta" | "native" | "jsonl" | "nmea" => &[],
        "native-can" => &["base_id", "extended_id"],
        "nivel" => &["unit"],
        "jewell" => &[],
        "cia410" => &["node_id", "resolution_deg", "slope_bits"],
        "j1939-ssi2" | "j1939-ssi" | "j1939-time" => &["source_address"],
        "canopen-time" => &["cob_id"],
        _ => return None,
    };
    let tilt = matches!(
        protocol,
        "nivel" | "jewell" | "cia410" | "j1939-ssi2" | "j1939-ssi"
    );
    let mut keys = own.to_vec();
    if tilt {
        keys.extend_from_slice(TILT_KEYS);
    }
    Some(keys)
}

/// The transport of a protocol the factory knows.
pub fn transport_of(protocol: &str) -> Option<Transport> {
    PROTOCOLS
        .iter()
        .find(|(p, _)| *p == protocol)
        .map(|(_, t)| *t)
}

/// A protocol option that cannot be used; `key` is the table key (`node_id`), or `protocol`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ProtocolOptionError {
    /// The offending key.
    pub key: String,
    /// What is wrong with it.
    pub reason: String,
}

impl ProtocolOptionError {
    fn new(key: &str, reason: impl Into<String>) -> Self {
        ProtocolOptionError {
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    /// As the exit-78 error, naming `file` and the key under `prefix` (e.g. `source[1]`).
    pub fn into_config_error(self, file: &str, prefix: &str) -> crate::ConfigError {
        crate::ConfigError {
            file: file.to_string(),
            key: if prefix.is_empty() {
                self.key
            } else {
                format!("{prefix}.{}", self.key)
            },
            reason: self.reason,
        }
    }
}

/// What an inclinometer's two angles mean (the `angles` key; the pipeline reads it, the
/// decoders pass the angles through as sent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AngleConvention {
    /// Slopes of the body x and y axes (docs/interface.md; the default).
    #[default]
    Slopes,
    /// The paper's roll φb and pitch θb, equation (5).
    Euler,
}

/// Axis swap and signs applied to a tilt's angles, in this order: `swap_axes` exchanges
/// first and second as sent, then `invert_first` / `invert_second` negate the resulting
/// first / second angle. For a sensor mounted turned or upside down relative to the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Axes {
    /// Exchange the two angles.
    pub swap: bool,
    /// Negate the first angle (after the swap).
    pub invert_first: bool,
    /// Negate the second angle (after the swap).
    pub invert_second: bool,
}

impl Axes {
    /// Applies the swap and signs to `[first, second]`.
    pub fn apply(&self, a: [f64; 2]) -> [f64; 2] {
        let [f, s] = if self.swap { [a[1], a[0]] } else { a };
        [
            if self.invert_first { -f } else { f },
            if self.invert_second { -s } else { s },
        ]
    }
}

/// Reads keys of a protocol table, remembering which were used.
struct Opts<'a> {
    table: &'a toml::Table,
    allowed: Vec<&'static str>,
}

impl<'a> Opts<'a> {
    fn get(&self, key: &str) -> Option<&'a toml::Value> {
        debug_assert!(self.allowed.contains(&key), "{key} not in keys_of");
        self.table.get(key)
    }

    fn int(&self, key: &str, min: i64, max: i64) -> Result<Option<i64>, ProtocolOptionError> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        let n = match v {
            toml::Value::Integer(i) => Some(*i),
            toml::Value::String(s) => parse_int(s),
            _ => None,
        };
        let n = n.ok_or_else(|| {
            ProtocolOptionError::new(key, format!("{v} is not an integer (e.g. 16 or \"0x10\")"))
        })?;
        if !(min..=max).contains(&n) {
            return Err(ProtocolOptionError::new(
                key,
                format!("{n} (0x{n:X}) is out of range {min}..={max} (0x{max:X})"),
            ));
        }
        Ok(Some(n))
    }

    fn float(&self, key: &str) -> Result<Option<f64>, ProtocolOptionError> {
        let Some(v) = self.get(key) else {
            return Ok(None);
        };
        let x = match v {
            toml::Value::Float(f) => Some(*f),
            toml::Value::Integer(i) => Some(*i as f64),
            toml::Value::String(s) => s.trim().parse::<f64>().ok(),
            _ => None,
        };
        match x {
            Some(x) if x.is_finite() => Ok(Some(x)),
            _ => Err(ProtocolOptionError::new(
                key,
                format!("{v} is not a finite number"),
            )),
        }
    }

    fn bool(&self, key: &str) -> Result<bool, ProtocolOptionError> {
        match self.get(key) {
            None => Ok(false),
            Some(toml::Value::Boolean(b)) => Ok(*b),
            Some(toml::Value::String(s)) if s == "true" => Ok(true),
            Some(toml::Value::String(s)) if s == "false" => Ok(false),
            Some(v) => Err(ProtocolOptionError::new(
                key,
                format!("{v} is not true or false"),
            )),
        }
    }

    fn string(&self, key: &str) -> Result<Option<&'a str>, ProtocolOptionError> {
        match self.get(key) {
            None => Ok(None),
            Some(toml::Value::String(s)) => Ok(Some(s)),
            Some(v) => Err(ProtocolOptionError::new(
                key,
                format!("{v} is not a string"),
            )),
        }
    }
}

/// `16`, `0x10`, `0X10`, `-3`; surrounding spaces allowed.
fn parse_int(s: &str) -> Option<i64> {
    let s = s.trim();
    let (neg, digits) = match s.strip_prefix('-') {
        Some(d) => (true, d),
        None => (false, s),
    };
    let v = if let Some(h) = digits
        .strip_prefix("0x")
        .or_else(|| digits.strip_prefix("0X"))
    {
        i64::from_str_radix(h, 16).ok()?
    } else {
        digits.parse::<i64>().ok()?
    };
    Some(if neg { -v } else { v })
}

enum Kind {
    Sagitta(SagittaDecoder),
    Native(NativeDecoder),
    Jsonl(JsonlDecoder),
    Nivel(NivelDecoder),
    Jewell(JewellDecoder),
    Nmea(NmeaDecoder),
    NativeCan(NativeCanDecoder),
    Cia410(Cia410Decoder),
    Ssi2(Ssi2Decoder),
    Ssi(SsiDecoder),
    J1939Time(TimeDateDecoder),
    CanopenTime(CanopenTimeDecoder),
}

/// One source's decoder, whatever its protocol.
///
/// Serial protocols take bytes ([`SourceDecoder::feed`]), CAN protocols frames
/// ([`SourceDecoder::handle_can`]); input of the other transport yields nothing and is
/// counted as `ignored`. Tilts come out with the configured [`Axes`] applied.
pub struct SourceDecoder {
    protocol: &'static str,
    kind: Kind,
    axes: Axes,
    angles: AngleConvention,
    misrouted: u64,
}

impl std::fmt::Debug for SourceDecoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SourceDecoder")
            .field("protocol", &self.protocol)
            .field("axes", &self.axes)
            .field("angles", &self.angles)
            .field("stats", &self.stats())
            .finish_non_exhaustive()
    }
}

impl SourceDecoder {
    /// Builds the decoder of `protocol` from its keys (the `[[source]]` keys that are not
    /// the common ones). Fails naming the key: an unknown protocol (key `protocol`), an
    /// unknown key, a missing required key, a value of the wrong type or out of range.
    pub fn new(protocol: &str, options: &toml::Table) -> Result<Self, ProtocolOptionError> {
        let (name, _) = PROTOCOLS
            .iter()
            .find(|(p, _)| *p == protocol)
            .ok_or_else(|| {
                let known: Vec<&str> = PROTOCOLS.iter().map(|(p, _)| *p).collect();
                ProtocolOptionError::new(
                    "protocol",
                    format!(
                        "unknown protocol {protocol:?} (known: {})",
                        known.join(", ")
                    ),
                )
            })?;
        let allowed = keys_of(name).unwrap_or_default();
        if let Some(k) = options.keys().find(|k| !allowed.contains(&k.as_str())) {
            let reason = if allowed.is_empty() {
                format!("unknown key for protocol {name} (it takes none)")
            } else {
                format!(
                    "unknown key for protocol {name} (known: {})",
                    allowed.join(", ")
                )
            };
            return Err(ProtocolOptionError::new(k, reason));
        }
        let o = Opts {
            table: options,
            allowed,
        };
        let bad = |key: &str, e: protocols::Error| ProtocolOptionError::new(key, e.to_string());
        let source_address = |o: &Opts| -> Result<SlopeConfig, ProtocolOptionError> {
            Ok(SlopeConfig {
                source_address: o.int("source_address", 0, 0xFF)?.map(|v| v as u8),
            })
        };
        let kind = match *name {
            "sagitta" => Kind::Sagitta(SagittaDecoder::new()),
            "native" => Kind::Native(NativeDecoder::new()),
            "jsonl" => Kind::Jsonl(JsonlDecoder::new()),
            "nmea" => Kind::Nmea(NmeaDecoder::new()),
            "jewell" => Kind::Jewell(JewellDecoder::new()),
            "nivel" => {
                let unit = match o.string("unit")? {
                    None => NivelUnit::default(),
                    Some(u) => NivelUnit::parse(u).ok_or_else(|| {
                        ProtocolOptionError::new(
                            "unit",
                            format!("{u:?} is not one of mrad, urad, mm/m, deg, arcsec"),
                        )
                    })?,
                };
                Kind::Nivel(NivelDecoder::new(NivelConfig { unit }))
            }
            "native-can" => {
                let extended = o.bool("extended_id")?;
                let max = if extended { 0x1FFF_FFFF } else { 0x7FF };
                let base = match o.int("base_id", 0, max)? {
                    None if extended => {
                        return Err(ProtocolOptionError::new(
                            "base_id",
                            "required with extended_id = true",
                        ))
                    }
                    None => NativeCanConfig::default().base,
                    // In range by the check above: the constructors cannot fail.
                    Some(v) if extended => {
                        Id::Extended(ExtendedId::new(v as u32).unwrap_or(ExtendedId::ZERO))
                    }
                    Some(v) => Id::Standard(StandardId::new(v as u16).unwrap_or(StandardId::ZERO)),
                };
                Kind::NativeCan(
                    NativeCanDecoder::new(NativeCanConfig { base })
                        .map_err(|e| bad("base_id", e))?,
                )
            }
            "cia410" => {
                let node = o.int("node_id", 1, 127)?.ok_or_else(|| {
                    ProtocolOptionError::new("node_id", "required (the CANopen node id, 1..=127)")
                })?;
                let res = o.float("resolution_deg")?.unwrap_or(0.01);
                let width = match o.int("slope_bits", 0, 64)? {
                    None => SlopeWidth::Auto,
                    Some(16) => SlopeWidth::Bits16,
                    Some(32) => SlopeWidth::Bits32,
                    Some(n) => {
                        return Err(ProtocolOptionError::new(
                            "slope_bits",
                            format!("{n} is not 16 or 32"),
                        ))
                    }
                };
                let cfg = Cia410Config::new(node as u8, res)
                    .map_err(|e| bad("resolution_deg", e))?
                    .with_width(width);
                Kind::Cia410(Cia410Decoder::new(cfg))
            }
            "j1939-ssi2" => Kind::Ssi2(Ssi2Decoder::new(source_address(&o)?)),
            "j1939-ssi" => Kind::Ssi(SsiDecoder::new(source_address(&o)?)),
            "j1939-time" => Kind::J1939Time(TimeDateDecoder::new(source_address(&o)?)),
            "canopen-time" => {
                let cob = o.int("cob_id", 1, 0x7FF)?.unwrap_or(0x100);
                // In range by the check above.
                let cob = StandardId::new(cob as u16).unwrap_or(StandardId::ZERO);
                Kind::CanopenTime(CanopenTimeDecoder::new(cob))
            }
            other => {
                return Err(ProtocolOptionError::new(
                    "protocol",
                    format!("no decoder for {other:?}"),
                ))
            }
        };
        let (axes, angles) = if o.allowed.contains(&"angles") {
            let angles = match o.string("angles")? {
                None | Some("slopes") => AngleConvention::Slopes,
                Some("euler") => AngleConvention::Euler,
                Some(a) => {
                    return Err(ProtocolOptionError::new(
                        "angles",
                        format!("{a:?} is not \"slopes\" or \"euler\""),
                    ))
                }
            };
            let axes = Axes {
                swap: o.bool("swap_axes")?,
                invert_first: o.bool("invert_first")?,
                invert_second: o.bool("invert_second")?,
            };
            (axes, angles)
        } else {
            (Axes::default(), AngleConvention::default())
        };
        Ok(SourceDecoder {
            protocol: name,
            kind,
            axes,
            angles,
            misrouted: 0,
        })
    }

    /// The protocol key.
    pub fn protocol(&self) -> &'static str {
        self.protocol
    }

    /// Serial (bytes) or CAN (frames).
    pub fn transport(&self) -> Transport {
        // Invariant: `protocol` was found in PROTOCOLS by `new`.
        transport_of(self.protocol).unwrap_or(Transport::Serial)
    }

    /// The configured meaning of a tilt's two angles.
    pub fn angles(&self) -> AngleConvention {
        self.angles
    }

    /// The configured axis swap and signs.
    pub fn axes(&self) -> Axes {
        self.axes
    }

    /// Feeds serial bytes; every observation now complete.
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<Observation> {
        fn map<F>(frames: Vec<F>, f: impl Fn(&F) -> Option<Observation>) -> Vec<Observation> {
            frames.iter().filter_map(f).collect()
        }
        let obs = match &mut self.kind {
            Kind::Sagitta(d) => map(d.feed(bytes), |f| f.observation()),
            Kind::Native(d) => map(d.feed(bytes), |f| f.observation()),
            Kind::Jsonl(d) => map(d.feed(bytes), |f| f.observation()),
            Kind::Nivel(d) => map(d.feed(bytes), |f| f.observation()),
            Kind::Jewell(d) => map(d.feed(bytes), |f| f.observation()),
            Kind::Nmea(d) => map(d.feed(bytes), |f| f.observation()),
            Kind::NativeCan(_)
            | Kind::Cia410(_)
            | Kind::Ssi2(_)
            | Kind::Ssi(_)
            | Kind::J1939Time(_)
            | Kind::CanopenTime(_) => {
                if !bytes.is_empty() {
                    self.misrouted += 1;
                }
                Vec::new()
            }
        };
        let mut obs = obs;
        for o in &mut obs {
            self.orient(o);
        }
        obs
    }

    /// [`SourceDecoder::feed`] without collecting: `out` gets each observation as it
    /// completes, in order.
    pub fn feed_each(&mut self, bytes: &[u8], out: &mut dyn FnMut(Observation)) {
        let axes = self.axes;
        let mut each = |o: Option<Observation>| {
            if let Some(mut o) = o {
                orient(axes, &mut o);
                out(o);
            }
        };
        match &mut self.kind {
            Kind::Sagitta(d) => d.feed_each(bytes, |f| each(f.observation())),
            Kind::Nmea(d) => d.feed_each(bytes, |f| each(f.observation())),
            _ => {
                for o in self.feed(bytes) {
                    out(o);
                }
            }
        }
    }

    /// Decodes one CAN frame.
    pub fn handle_can(&mut self, id: Id, data: &[u8]) -> Option<Observation> {
        let obs = match &mut self.kind {
            Kind::NativeCan(d) => d.handle(id, data).and_then(|f| f.observation()),
            Kind::Cia410(d) => d.handle(id, data).map(|f| f.to_observation()),
            Kind::Ssi2(d) => d.handle(id, data).map(|f| f.to_observation()),
            Kind::Ssi(d) => d.handle(id, data).map(|f| f.to_observation()),
            Kind::J1939Time(d) => d.handle(id, data).map(|f| f.to_observation()),
            Kind::CanopenTime(d) => d.handle(id, data).map(|f| f.to_observation()),
            Kind::Sagitta(_)
            | Kind::Native(_)
            | Kind::Jsonl(_)
            | Kind::Nivel(_)
            | Kind::Jewell(_)
            | Kind::Nmea(_) => {
                self.misrouted += 1;
                None
            }
        };
        let mut obs = obs;
        if let Some(o) = &mut obs {
            self.orient(o);
        }
        obs
    }

    /// The inner decoder's counters (plus input of the wrong transport, as `ignored`), made
    /// when asked: copied after every frame they cost 2 M instructions an hour of `starfix
    /// solve`.
    pub fn stats(&self) -> DecodeStats {
        let inner = match &self.kind {
            Kind::Sagitta(d) => d.stats(),
            Kind::Native(d) => d.stats(),
            Kind::Jsonl(d) => d.stats(),
            Kind::Nivel(d) => d.stats(),
            Kind::Jewell(d) => d.stats(),
            Kind::Nmea(d) => d.stats(),
            Kind::NativeCan(d) => d.stats(),
            Kind::Cia410(d) => d.stats(),
            Kind::Ssi2(d) => d.stats(),
            Kind::Ssi(d) => d.stats(),
            Kind::J1939Time(d) => d.stats(),
            Kind::CanopenTime(d) => d.stats(),
        };
        let mut s = inner.clone();
        s.ignored += self.misrouted;
        s
    }

    fn orient(&self, o: &mut Observation) {
        orient(self.axes, o);
    }
}

/// A tilt's angles with `axes` applied.
fn orient(axes: Axes, o: &mut Observation) {
    if let Observation::Tilt(t) = o {
        t.angles_deg = axes.apply(t.angles_deg);
    }
}

/// A protocol decoder as its readers drive it: bytes or CAN frames in, observations out,
/// and its counters. Implemented by [`SourceDecoder`] and by stand-ins in tests; the
/// recording reader and the service's live sources take any `Decode` (bound it `Send`
/// where a decoder crosses threads).
pub trait Decode {
    /// Serial bytes in; every observation now complete, in order.
    fn feed(&mut self, bytes: &[u8]) -> Vec<Observation>;
    /// [`Decode::feed`], each observation handed to `out` instead of collected.
    fn feed_each(&mut self, bytes: &[u8], out: &mut dyn FnMut(Observation)) {
        for o in self.feed(bytes) {
            out(o);
        }
    }
    /// One CAN frame in; its observation, if it yields one.
    fn handle_can(&mut self, id: Id, data: &[u8]) -> Option<Observation>;
    /// The counters so far.
    fn stats(&self) -> DecodeStats;
}

impl Decode for SourceDecoder {
    fn feed(&mut self, bytes: &[u8]) -> Vec<Observation> {
        SourceDecoder::feed(self, bytes)
    }
    fn feed_each(&mut self, bytes: &[u8], out: &mut dyn FnMut(Observation)) {
        SourceDecoder::feed_each(self, bytes, out)
    }
    fn handle_can(&mut self, id: Id, data: &[u8]) -> Option<Observation> {
        SourceDecoder::handle_can(self, id, data)
    }
    fn stats(&self) -> DecodeStats {
        SourceDecoder::stats(self)
    }
}

impl<D: Decode + ?Sized> Decode for &mut D {
    fn feed(&mut self, bytes: &[u8]) -> Vec<Observation> {
        (**self).feed(bytes)
    }
    fn feed_each(&mut self, bytes: &[u8], out: &mut dyn FnMut(Observation)) {
        (**self).feed_each(bytes, out)
    }
    fn handle_can(&mut self, id: Id, data: &[u8]) -> Option<Observation> {
        (**self).handle_can(id, data)
    }
    fn stats(&self) -> DecodeStats {
        (**self).stats()
    }
}

impl<D: Decode + ?Sized> Decode for Box<D> {
    fn feed(&mut self, bytes: &[u8]) -> Vec<Observation> {
        (**self).feed(bytes)
    }
    fn feed_each(&mut self, bytes: &[u8], out: &mut dyn FnMut(Observation)) {
        (**self).feed_each(bytes, out)
    }
    fn handle_can(&mut self, id: Id, data: &[u8]) -> Option<Observation> {
        (**self).handle_can(id, data)
    }
    fn stats(&self) -> DecodeStats {
        (**self).stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(s: &str) -> toml::Table {
        s.parse().unwrap()
    }

    fn std_id(v: u16) -> Id {
        Id::Standard(StandardId::new(v).unwrap())
    }

    #[test]
    fn every_protocol_builds_with_defaults_except_cia410() {
        for (p, _) in PROTOCOLS {
            let r = SourceDecoder::new(p, &toml::Table::new());
            if *p == "cia410" {
                assert_eq!(r.unwrap_err().key, "node_id");
            } else {
                assert_eq!(r.unwrap().protocol(), *p);
            }
        }
    }

    #[test]
    fn unknown_protocol_and_key_are_named() {
        let e = SourceDecoder::new("cia411", &toml::Table::new()).unwrap_err();
        assert_eq!(e.key, "protocol");
        let e = SourceDecoder::new("cia410", &table("node_id = 16\nnode = 3")).unwrap_err();
        assert_eq!(e.key, "node");
        let e = SourceDecoder::new("sagitta", &table("swap_axes = true")).unwrap_err();
        assert_eq!(e.key, "swap_axes");
        let e = SourceDecoder::new("cia410", &table("node_id = \"0x80\"")).unwrap_err();
        assert_eq!(e.key, "node_id");
        let e = SourceDecoder::new("cia410", &table("node_id = 1\nangles = \"yaw\"")).unwrap_err();
        assert_eq!(e.key, "angles");
        let e =
            SourceDecoder::new("cia410", &table("node_id = 1\nresolution_deg = 0")).unwrap_err();
        assert_eq!(e.key, "resolution_deg");
    }

    #[test]
    fn hex_strings_and_axes_apply_to_the_worked_frame() {
        // protocol-facts.md: node 0x10, 0.01° → 0x190 [D2 04 0C FE] = +12.34°, −5.00°.
        let t = table(
            "node_id = \"0x10\"\nresolution_deg = \"0.01\"\nswap_axes = true\ninvert_first = \"true\"",
        );
        let mut d = SourceDecoder::new("cia410", &t).unwrap();
        assert_eq!(d.transport(), Transport::Can);
        let Some(Observation::Tilt(tilt)) = d.handle_can(std_id(0x190), &[0xD2, 0x04, 0x0C, 0xFE])
        else {
            panic!("no tilt")
        };
        // Swapped: first = −5.00, second = 12.34; then the first negated.
        assert!((tilt.angles_deg[0] - 5.0).abs() < 1e-12);
        assert!((tilt.angles_deg[1] - 12.34).abs() < 1e-12);
        assert_eq!(d.stats().frames, 1);
        // Serial bytes into a CAN decoder are counted, not decoded.
        assert!(d.feed(b"junk").is_empty());
        assert_eq!(d.stats().ignored, 1);
    }

    #[test]
    fn source_address_filter() {
        // protocol-facts.md SSI2 worked frame from SA 0xE2.
        let data = [0x00, 0xC0, 0x7D, 0x00, 0xA0, 0x7C, 0x11, 0x00];
        let id = Id::Extended(ExtendedId::new(0x0CF0_29E2).unwrap());
        let mut d = SourceDecoder::new("j1939-ssi2", &table("source_address = 0xE3")).unwrap();
        assert!(d.handle_can(id, &data).is_none());
        let mut d = SourceDecoder::new("j1939-ssi2", &table("source_address = \"0xE2\"")).unwrap();
        assert!(d.handle_can(id, &data).is_some());
    }

    #[test]
    fn same_protocols_as_the_configuration() {
        let mut mine = PROTOCOLS.to_vec();
        let mut config = crate::config::PROTOCOLS.to_vec();
        mine.sort_by_key(|(p, _)| *p);
        config.sort_by_key(|(p, _)| *p);
        assert_eq!(mine, config);
    }

    #[test]
    fn parse_int_forms() {
        assert_eq!(parse_int("0x10"), Some(16));
        assert_eq!(parse_int(" 16 "), Some(16));
        assert_eq!(parse_int("-0X1f"), Some(-31));
        assert_eq!(parse_int("0x"), None);
        assert_eq!(parse_int("1.5"), None);
    }
}
