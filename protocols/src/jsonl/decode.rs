//! Line decoder.

use crate::lines::LineBuffer;
use crate::native::Solution;
use crate::{DecodeStats, Decoder, DeviceTime, TimeScale};
use serde_json::Value;

/// Longest line accepted, in bytes (a full object is about 200).
pub const MAX_LINE: usize = 4096;

/// Decodes JSON lines into [`Solution`]s.
///
/// Counts: `invalid` (not JSON, not an object, a required key missing, a value of the wrong
/// type or out of range), `ignored` (an object whose `class` is not `"ATTITUDE"`), `overflow`
/// (a line over [`MAX_LINE`]; the rest of it is skipped). Blank lines are ignored; a final
/// line without a newline is held until its newline arrives.
#[derive(Debug, Clone, Default)]
pub struct JsonlDecoder {
    lines: LineBuffer<MAX_LINE>,
    stats: DecodeStats,
}

impl JsonlDecoder {
    /// A decoder; it needs no configuration.
    pub fn new() -> Self {
        Self::default()
    }
}

enum Refusal {
    Unknown,
    Invalid,
}

fn num_array<const N: usize>(v: &Value) -> Option<[f64; N]> {
    let a = v.as_array()?;
    if a.len() != N {
        return None;
    }
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(a) {
        *o = x.as_f64()?;
    }
    Some(out)
}

fn parse(line: &[u8]) -> Result<Solution, Refusal> {
    use Refusal::Invalid;
    let v: Value = serde_json::from_slice(line).map_err(|_| Invalid)?;
    let o = v.as_object().ok_or(Invalid)?;
    if let Some(c) = o.get("class") {
        if c.as_str() != Some("ATTITUDE") {
            return Err(Refusal::Unknown);
        }
    }
    let scale = match o.get("scale").map(Value::as_str) {
        None | Some(Some("UTC")) => TimeScale::Utc,
        Some(Some("TAI")) => TimeScale::Tai,
        Some(Some("GPS")) => TimeScale::Gps,
        Some(_) => return Err(Invalid),
    };
    let opt_bool = |k: &str| match o.get(k) {
        None => Ok(false),
        Some(b) => b.as_bool().ok_or(Invalid),
    };
    let sigma = match o.get("sigma_arcsec") {
        None | Some(Value::Null) => None,
        Some(s) => Some(num_array::<3>(s).ok_or(Invalid)?.map(|v| v as f32)),
    };
    let opt_uint = |k: &str, max: u64| match o.get(k) {
        None => Ok(0),
        Some(n) => n.as_u64().filter(|&n| n <= max).ok_or(Invalid),
    };
    let s = Solution {
        counter: opt_uint("counter", u64::from(u32::MAX))? as u32,
        time: DeviceTime {
            scale,
            micros: o.get("time_us").and_then(Value::as_i64).ok_or(Invalid)?,
            leap: opt_bool("leap")?,
        },
        q: num_array::<4>(o.get("q").ok_or(Invalid)?).ok_or(Invalid)?,
        sigma_arcsec: sigma,
        stars: opt_uint("stars", u64::from(u16::MAX))? as u16,
        valid: o.get("valid").and_then(Value::as_bool).ok_or(Invalid)?,
    };
    s.check().map_err(|_| Invalid)?;
    Ok(s)
}

impl Decoder for JsonlDecoder {
    type Frame = Solution;

    fn feed(&mut self, bytes: &[u8]) -> Vec<Solution> {
        let mut out = Vec::new();
        self.lines.feed(bytes, &mut self.stats, |line, stats| {
            if line.trim_ascii().is_empty() {
                return;
            }
            match parse(line) {
                Ok(s) => {
                    stats.frames += 1;
                    out.push(s);
                }
                Err(Refusal::Unknown) => stats.ignored += 1,
                Err(Refusal::Invalid) => stats.invalid += 1,
            }
        });
        out
    }

    fn stats(&self) -> &DecodeStats {
        &self.stats
    }
}
