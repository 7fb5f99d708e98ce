//! Encoder (for the simulator and tests) and the measurement request.

use super::decode::MAX_TEXT;
use super::frame::{Reading, ETX, STX, SYN};
use crate::Error;

/// The request that asks channel 0 node 0 for one measurement (applied-geodesy/nivel).
pub const REQUEST: &[u8] = b"\x16\x02N0C0 G A\x03\r\n";

/// Appends `r` as the instrument would answer, with CR LF as the two trailing bytes. Values
/// are written in Rust's shortest round-trip form, so they decode to the same `f64`. Fails on
/// non-finite values and on text longer than the decoder accepts.
pub fn encode(r: &Reading, out: &mut Vec<u8>) -> Result<(), Error> {
    let finite = [r.x, r.y, r.temperature_c.unwrap_or(0.0)]
        .iter()
        .all(|v| v.is_finite());
    if !finite {
        return Err(Error::Unencodable {
            field: "x/y/temperature",
            reason: "not finite".into(),
        });
    }
    let mut text = format!("C{}N{} X:{} Y:{}", r.channel, r.node, r.x, r.y);
    if let Some(t) = r.temperature_c {
        text.push_str(&format!(" T:{t}"));
    }
    if text.len() > MAX_TEXT {
        return Err(Error::Unencodable {
            field: "text",
            reason: format!("{} bytes, over {MAX_TEXT}", text.len()),
        });
    }
    out.extend_from_slice(&[SYN, STX]);
    out.extend_from_slice(text.as_bytes());
    out.extend_from_slice(&[ETX, b'\r', b'\n']);
    Ok(())
}
