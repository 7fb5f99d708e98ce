//! `starfix decode`: decode one recording of one protocol and print every frame as JSON,
//! then a summary of what was decoded and dropped (like gpsd's gpsdecode).
//!
//! Input: a `candump -l` log for CAN protocols; for serial ones a raw capture, or a
//! time-stamped serial recording (detected by its `# starfix-stamped` header line).
//! Output, one JSON object per line: `ATTITUDE`, `TILT`, `TIME` or `POSITION` (an NMEA GGA)
//! per frame, then `SUMMARY`.

use std::collections::BTreeMap;
use std::io::{BufWriter, Read, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use protocols::candump::{CanFrame, CandumpDecoder, Record};
use protocols::stamped::{StampedDecoder, HEADER as STAMPED_HEADER};
use protocols::{Decoder, DeviceTime, Observation, TimeScale};
use serde_json::{json, Map, Value};

use pipeline::decoders::{SourceDecoder, Transport};
use pipeline::timefmt;

use crate::messages::decode_counts;

/// Arguments of `starfix decode`.
#[derive(Debug, clap::Args)]
#[command(
    after_help = "Protocol keys go after FILE as --key value (dashes or underscores), \
e.g. `starfix decode --protocol cia410 tilt.log --node-id 0x10 --resolution-deg 0.0001`; \
a key without a value means true (`--swap-axes`)."
)]
pub struct Args {
    /// Protocol key: sagitta, native, jsonl, nivel, jewell, nmea, native-can, cia410,
    /// j1939-ssi2, j1939-ssi, j1939-time, canopen-time.
    #[arg(long)]
    pub protocol: String,
    /// The recording, then the protocol's keys as `--key value` pairs.
    #[arg(required = true, num_args = 1.., trailing_var_arg = true, allow_hyphen_values = true)]
    pub rest: Vec<String>,
}

/// The input file and the protocol-options table from the words after `--protocol P`.
fn split_rest(rest: &[String]) -> Result<(PathBuf, toml::Table), pipeline::ConfigError> {
    let cli_err = |key: &str, reason: &str| pipeline::ConfigError {
        file: "command line".into(),
        key: key.into(),
        reason: reason.into(),
    };
    let mut file = None;
    let mut table = toml::Table::new();
    let mut i = 0;
    while i < rest.len() {
        let word = &rest[i];
        i += 1;
        let Some(flag) = word.strip_prefix("--") else {
            if file.replace(PathBuf::from(word)).is_some() {
                return Err(cli_err(word, "a second input file (only one is decoded)"));
            }
            continue;
        };
        let (key, value) = match flag.split_once('=') {
            Some((k, v)) => (k, v.to_string()),
            None => match rest.get(i) {
                Some(v) if !v.starts_with("--") => {
                    i += 1;
                    (flag, v.clone())
                }
                _ => (flag, "true".to_string()),
            },
        };
        if key.is_empty() {
            return Err(cli_err(word, "an option needs a name"));
        }
        table.insert(key.replace('-', "_"), toml::Value::String(value));
    }
    let file = file.ok_or_else(|| cli_err("FILE", "no input file given"))?;
    Ok((file, table))
}

fn opt_time(t: Option<DeviceTime>) -> Option<Value> {
    t.map(|t| Value::String(timefmt::iso_device_time(&t)))
}

/// The JSON object of one observation; `rx` is the recording's receive time, if it has one.
fn observation_json(o: &Observation, rx: Option<DeviceTime>) -> Value {
    let mut m = Map::new();
    match o {
        Observation::Attitude(a) => {
            m.insert("class".into(), "ATTITUDE".into());
            if let Some(t) = opt_time(a.time.or(rx)) {
                m.insert("time".into(), t);
            }
            m.insert("q".into(), json!(a.q));
            m.insert("valid".into(), a.valid.into());
            if let Some(s) = a.sigma_arcsec {
                m.insert("sigma_arcsec".into(), json!(s));
            }
            if let Some(n) = a.stars {
                m.insert("stars".into(), n.into());
            }
            if let Some(t) = a.time {
                m.insert("scale".into(), scale_name(t.scale).into());
            }
        }
        Observation::Tilt(t) => {
            m.insert("class".into(), "TILT".into());
            if let Some(tm) = opt_time(t.time.or(rx)) {
                m.insert("time".into(), tm);
            }
            m.insert("angles_deg".into(), json!(t.angles_deg));
            if let Some(c) = t.temperature_c {
                m.insert("temperature_c".into(), c.into());
            }
            m.insert("degraded".into(), t.degraded.into());
        }
        Observation::Time(t) => {
            m.insert("class".into(), "TIME".into());
            m.insert("time".into(), timefmt::iso_mark(t).into());
            m.insert("valid".into(), t.valid.into());
        }
        Observation::Position(p) => {
            m.insert("class".into(), "POSITION".into());
            if let Some(s) = p.second_of_day.and_then(time_of_day) {
                m.insert("time_of_day".into(), s.into());
            }
            m.insert("lat".into(), json!(p.lat_deg));
            m.insert("lon".into(), json!(p.lon_deg));
            m.insert("quality".into(), p.quality.into());
            m.insert("fix".into(), gga_fix_name(p.quality).into());
            if let Some(n) = p.satellites {
                m.insert("satellites".into(), n.into());
            }
            for (k, v) in [
                ("hdop", p.hdop),
                ("altitude_m", p.altitude_m),
                ("geoid_separation_m", p.geoid_separation_m),
            ] {
                if let Some(v) = v {
                    m.insert(k.into(), json!(v));
                }
            }
            // The σ it has as a `[site] gga_reference` (docs/deflection.md), if it is one.
            if let Some(r) = pipeline::gravity::gga_reference(p) {
                m.insert("reference_sigma_m".into(), json!(r.sigma_m));
            }
        }
        // A kind added to Observation later is printed by its debug form.
        #[allow(unreachable_patterns)]
        other => {
            m.insert("class".into(), "OTHER".into());
            m.insert("debug".into(), format!("{other:?}").into());
        }
    }
    if let Some(rx) = rx {
        m.insert("rx_time".into(), timefmt::iso_device_time(&rx).into());
    }
    Value::Object(m)
}

/// A GGA's seconds of the UTC day as `HH:MM:SS.sss` (rounded to the millisecond first, so
/// 59.9999 s carries into the minute); None out of [0, 86 401) s (a leap second is 23:59:60).
fn time_of_day(s: f64) -> Option<String> {
    if !(0.0..86_401.0).contains(&s) {
        return None;
    }
    let ms = (s * 1000.0).round() as u64;
    let h = (ms / 3_600_000).min(23);
    let rest = ms - h * 3_600_000;
    let m = (rest / 60_000).min(59);
    let rest = rest - m * 60_000;
    Some(format!(
        "{h:02}:{m:02}:{:02}.{:03}",
        rest / 1000,
        rest % 1000
    ))
}

/// The GGA fix quality's name (NMEA 0183).
fn gga_fix_name(quality: u8) -> &'static str {
    match quality {
        1 => "autonomous",
        2 => "differential",
        3 => "pps",
        4 => "rtk-fixed",
        5 => "rtk-float",
        6 => "estimated",
        7 => "manual",
        8 => "simulator",
        _ => "other",
    }
}

fn scale_name(s: TimeScale) -> &'static str {
    match s {
        TimeScale::Utc => "UTC",
        TimeScale::Tai => "TAI",
        TimeScale::Gps => "GPS",
        _ => "other",
    }
}

/// What the CAN log itself contained, beside the protocol's frames.
#[derive(Default)]
struct CanTally {
    remote: u64,
    fd: u64,
    error_frames: u64,
    error_classes: BTreeMap<&'static str, u64>,
}

impl CanTally {
    fn record(&mut self, r: &Record) {
        match &r.frame {
            CanFrame::Remote { .. } => self.remote += 1,
            CanFrame::Fd { .. } => self.fd += 1,
            CanFrame::Error(e) => {
                self.error_frames += 1;
                for n in e.class_names() {
                    *self.error_classes.entry(n).or_default() += 1;
                }
            }
            CanFrame::Data { .. } => {}
        }
    }
}

/// Writes `v` as one line, `"class"` first (as gpsd does; serde_json's map sorts keys).
fn write_line(out: &mut impl Write, v: &Value) -> anyhow::Result<()> {
    let Value::Object(m) = v else {
        serde_json::to_writer(&mut *out, v)?;
        out.write_all(b"\n")?;
        return Ok(());
    };
    let class = m.get_key_value("class");
    let rest = m.iter().filter(|(k, _)| k.as_str() != "class");
    out.write_all(b"{")?;
    for (i, (k, v)) in class.into_iter().chain(rest).enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        serde_json::to_writer(&mut *out, k)?;
        out.write_all(b":")?;
        serde_json::to_writer(&mut *out, v)?;
    }
    out.write_all(b"}\n")?;
    Ok(())
}

const CHUNK: usize = 64 * 1024;

/// Reads `input` in chunks, calling `f` on each.
fn each_chunk(
    mut input: impl Read,
    mut f: impl FnMut(&[u8]) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let mut buf = vec![0u8; CHUNK];
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => return Ok(()),
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e.into()),
        };
        f(&buf[..n])?;
    }
}

/// Runs `starfix decode`.
pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (path, options) = split_rest(&args.rest)?;
    let mut dec = SourceDecoder::new(&args.protocol, &options).map_err(|e| {
        let key = if e.key == "protocol" {
            "--protocol".to_string()
        } else {
            format!("--{}", e.key.replace('_', "-"))
        };
        pipeline::ConfigError {
            file: "command line".into(),
            key,
            reason: e.reason,
        }
    })?;
    let file = std::fs::File::open(&path).with_context(|| format!("opening {}", path.display()))?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut emit = |v: &Value| write_line(&mut out, v);
    let mut summary = Map::new();
    summary.insert("class".into(), "SUMMARY".into());
    summary.insert("protocol".into(), dec.protocol().into());
    summary.insert("file".into(), path.display().to_string().into());

    match dec.transport() {
        Transport::Can => {
            let mut log = CandumpDecoder::new();
            let mut tally = CanTally::default();
            let mut on_records = |recs: Vec<Record>,
                                  dec: &mut SourceDecoder,
                                  emit: &mut dyn FnMut(&Value) -> anyhow::Result<()>|
             -> anyhow::Result<()> {
                for r in recs {
                    tally.record(&r);
                    if let Some((id, data)) = r.frame.data() {
                        if let Some(o) = dec.handle_can(id, data) {
                            emit(&observation_json(&o, Some(r.time.device_time())))?;
                        }
                    }
                }
                Ok(())
            };
            each_chunk(file, |bytes| {
                let recs = log.feed(bytes);
                on_records(recs, &mut dec, &mut emit)
            })
            .with_context(|| format!("reading {}", path.display()))?;
            let last: Vec<Record> = log.finish().into_iter().collect();
            on_records(last, &mut dec, &mut emit)?;
            summary.extend(decode_counts(&dec.stats()));
            summary.insert("errors".into(), dec.stats().errors().into());
            summary.insert("can_records".into(), log.stats().frames.into());
            summary.insert("can_remote_frames".into(), tally.remote.into());
            summary.insert("can_fd_frames".into(), tally.fd.into());
            summary.insert("can_error_frames".into(), tally.error_frames.into());
            summary.insert("can_error_classes".into(), json!(tally.error_classes));
            summary.insert("log".into(), Value::Object(decode_counts(log.stats())));
        }
        Transport::Serial => {
            let mut first = true;
            let mut stamped: Option<StampedDecoder> = None;
            each_chunk(file, |bytes| {
                if first {
                    first = false;
                    if bytes.starts_with(STAMPED_HEADER.as_bytes()) {
                        stamped = Some(StampedDecoder::new());
                    }
                }
                match &mut stamped {
                    Some(lines) => {
                        for chunk in lines.feed(bytes) {
                            let rx = DeviceTime {
                                scale: TimeScale::Utc,
                                micros: chunk.time_us,
                                leap: false,
                            };
                            for o in dec.feed(&chunk.bytes) {
                                emit(&observation_json(&o, Some(rx)))?;
                            }
                        }
                    }
                    None => {
                        for o in dec.feed(bytes) {
                            emit(&observation_json(&o, None))?;
                        }
                    }
                }
                Ok(())
            })
            .with_context(|| format!("reading {}", path.display()))?;
            summary.extend(decode_counts(&dec.stats()));
            summary.insert("errors".into(), dec.stats().errors().into());
            summary.insert(
                "format".into(),
                if stamped.is_some() { "stamped" } else { "raw" }.into(),
            );
            if let Some(lines) = &stamped {
                summary.insert("log".into(), Value::Object(decode_counts(lines.stats())));
            }
        }
    }
    emit(&Value::Object(summary))?;
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn words(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn options_from_words() {
        let (f, t) = split_rest(&words(
            "x.log --node-id 0x10 --resolution-deg=0.0001 --swap-axes",
        ))
        .unwrap();
        assert_eq!(f, PathBuf::from("x.log"));
        assert_eq!(t["node_id"].as_str(), Some("0x10"));
        assert_eq!(t["resolution_deg"].as_str(), Some("0.0001"));
        assert_eq!(t["swap_axes"].as_str(), Some("true"));
        assert!(split_rest(&words("--node-id 3")).is_err());
        assert!(split_rest(&words("a b")).is_err());
    }

    #[test]
    fn time_of_day_rounds_and_keeps_the_leap_second() {
        assert_eq!(time_of_day(75_601.5).as_deref(), Some("21:00:01.500"));
        assert_eq!(time_of_day(59.9999).as_deref(), Some("00:01:00.000"));
        assert_eq!(time_of_day(86_400.25).as_deref(), Some("23:59:60.250"));
        assert_eq!(time_of_day(-1.0), None);
        assert_eq!(time_of_day(f64::NAN), None);
    }

    #[test]
    fn class_comes_first_and_the_line_is_json() {
        let v = json!({"angles_deg": [1.0, 2.0], "class": "TILT", "degraded": false});
        let mut out = Vec::new();
        write_line(&mut out, &v).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.starts_with("{\"class\":\"TILT\","), "{text}");
        assert!(text.ends_with('\n'));
        assert_eq!(serde_json::from_str::<Value>(&text).unwrap(), v);
    }
}
