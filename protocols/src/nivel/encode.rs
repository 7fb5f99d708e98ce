//! Encoder (for the simulator and tests) and the measurement request.

use super::frame::{Reading, ETX, STX, SYN};

/// The request that asks channel 0 node 0 for one measurement (applied-geodesy/nivel).
pub const REQUEST: &[u8] = b"\x16\x02N0C0 G A\x03\r\n";

/// Appends `r` as the instrument would answer, with CR LF as the two trailing bytes. Values
/// are written in Rust's shortest round-trip form, so they decode to the same `f64`.
pub fn encode(r: &Reading, out: &mut Vec<u8>) {
    out.extend_from_slice(&[SYN, STX]);
    let mut text = format!("C{}N{} X:{} Y:{}", r.channel, r.node, r.x, r.y);
    if let Some(t) = r.temperature_c {
        text.push_str(&format!(" T:{t}"));
    }
    out.extend_from_slice(text.as_bytes());
    out.extend_from_slice(&[ETX, b'\r', b'\n']);
}
