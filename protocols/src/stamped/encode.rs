//! Writer (recorder, simulator, tests).

use crate::Error;

/// The first line a recorder writes (followed by its own `key=value` notes).
pub const HEADER: &str = "# starfix-stamped v1";

/// Appends the bytes of one read received at `time_us` (POSIX µs, ≥ 0), split into lines of
/// at most [`super::MAX_CHUNK`] bytes with the same time. An empty read writes nothing.
pub fn encode(time_us: i64, bytes: &[u8], out: &mut Vec<u8>) -> Result<(), Error> {
    if time_us < 0 {
        return Err(Error::Unencodable {
            field: "time_us",
            reason: "before 1970".into(),
        });
    }
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    for part in bytes.chunks(super::MAX_CHUNK) {
        let stamp = format!("({:010}.{:06}) ", time_us / 1_000_000, time_us % 1_000_000);
        out.extend_from_slice(stamp.as_bytes());
        for &b in part {
            out.extend_from_slice(&[HEX[usize::from(b >> 4)], HEX[usize::from(b & 15)]]);
        }
        out.push(b'\n');
    }
    Ok(())
}
