//! Encoder (simulator, tests) and the continuous-mode command.

use super::frame::{to_bcd3, Reading, READING_CMD, READING_LEN, START};

/// Command that puts the sensor at address 1 into continuous output (TIMflight).
pub const CONTINUOUS_MODE: [u8; 6] = [0x68, 0x05, 0x01, 0x0C, 0x01, 0x13];

/// Appends `r` as a reading frame. Values beyond ±99.999 are clamped to what five BCD digits
/// can hold.
pub fn encode(r: &Reading, out: &mut Vec<u8>) {
    let mut f = [0u8; 14];
    f[0] = START;
    f[1] = READING_LEN;
    f[2] = r.address;
    f[3] = READING_CMD;
    f[4..7].copy_from_slice(&to_bcd3(r.x_mdeg));
    f[7..10].copy_from_slice(&to_bcd3(r.y_mdeg));
    f[10..13].copy_from_slice(&to_bcd3(r.t_mc));
    f[13] = f[1..13].iter().fold(0u8, |s, &b| s.wrapping_add(b));
    out.extend_from_slice(&f);
}
