//! CANopen TIME encoder (simulator, tests).

use embedded_can::{Id, StandardId};

use super::frame::TimeOfDay;

/// The TIME frame at `cob_id` carrying `t` (the 4 reserved bits written as 0).
pub fn encode_time(cob_id: StandardId, t: &TimeOfDay) -> (Id, Vec<u8>) {
    let mut d = Vec::with_capacity(6);
    d.extend_from_slice(&(t.ms & 0x0FFF_FFFF).to_le_bytes());
    d.extend_from_slice(&t.days.to_le_bytes());
    (Id::Standard(cob_id), d)
}
