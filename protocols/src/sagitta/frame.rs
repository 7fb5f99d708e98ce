//! The Sagitta solution telemetry frame (id 0x18), byte for byte as docs/interface.md lays it out.

use crate::{Attitude, DeviceTime, Observation, TimeScale};

/// The tracker's bus address (first byte of every frame it sends).
pub const ADDRESS: u8 = 0x21;
/// Telemetry id of the solution frame.
pub const SOLUTION_ID: u8 = 0x18;
/// Seed of the frame's XXH32.
pub const CHECKSUM_SEED: u32 = 1425;
/// Unescaped length of a solution frame, address through checksum.
pub const SOLUTION_LEN: usize = 87;

/// How the frame was sent (byte 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MessageType {
    /// 0x82: the reply to a telemetry request (command 0x02).
    Reply,
    /// 0x84: asynchronous telemetry the host subscribed to.
    #[default]
    Telemetry,
}

impl MessageType {
    /// The wire byte.
    pub fn byte(self) -> u8 {
        match self {
            MessageType::Reply => 0x82,
            MessageType::Telemetry => 0x84,
        }
    }

    /// Reads the wire byte; `None` for other message types (parameter replies, actions).
    pub fn from_byte(b: u8) -> Option<Self> {
        match b {
            0x82 => Some(MessageType::Reply),
            0x84 => Some(MessageType::Telemetry),
            _ => None,
        }
    }
}

/// One solution telemetry frame, every field as sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    /// Reply or subscribed telemetry (byte 1).
    pub kind: MessageType,
    /// Telemetry status byte (3), as sent.
    pub status: u8,
    /// Frame counter (4).
    pub counter: u32,
    /// Exposure time, microseconds since 1970 in POSIX time (UTC) (8).
    pub time_us: u64,
    /// Solution quaternion w, x, y, z (16): scalar first, Hamilton, matrix = C_s^i.
    pub quaternion: [f32; 4],
    /// Tracking confidence (32).
    pub tracking_confidence: f32,
    /// Tracking quaternion w, x, y, z (36).
    pub tracking_quaternion: [f32; 4],
    /// Stars removed (52).
    pub stars_removed: u8,
    /// Stars centroided (53).
    pub stars_centroided: u8,
    /// Stars matched to the catalogue (54).
    pub stars_matched: u8,
    /// LISA (lost-in-space) quaternion w, x, y, z (55).
    pub lisa_quaternion: [f32; 4],
    /// LISA percentage close (71).
    pub lisa_percentage_close: f32,
    /// LISA close stars (75).
    pub lisa_close_stars: u8,
    /// Tracker mode (76), as sent.
    pub mode: u8,
    /// Validity flag (77): non-zero means the tracker declares the solution valid.
    pub valid: u8,
    /// Stable count (78).
    pub stable_count: u32,
    /// Solution strategy (82), as sent.
    pub solution_strategy: u8,
}

impl Default for Solution {
    /// An identity attitude, valid, at the epoch: a starting point for tests and simulators.
    fn default() -> Self {
        Self {
            kind: MessageType::Telemetry,
            status: 0,
            counter: 0,
            time_us: 0,
            quaternion: [1.0, 0.0, 0.0, 0.0],
            tracking_confidence: 0.0,
            tracking_quaternion: [1.0, 0.0, 0.0, 0.0],
            stars_removed: 0,
            stars_centroided: 0,
            stars_matched: 0,
            lisa_quaternion: [1.0, 0.0, 0.0, 0.0],
            lisa_percentage_close: 0.0,
            lisa_close_stars: 0,
            mode: 0,
            valid: 1,
            stable_count: 0,
            solution_strategy: 0,
        }
    }
}

/// XXH32 with the Sagitta seed over `bytes` (for a solution frame: bytes 0..=82).
pub fn checksum(bytes: &[u8]) -> u32 {
    xxhash_rust::xxh32::xxh32(bytes, CHECKSUM_SEED)
}

fn f32_at(b: &[u8; SOLUTION_LEN], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn u32_at(b: &[u8; SOLUTION_LEN], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn quat_at(b: &[u8; SOLUTION_LEN], at: usize) -> [f32; 4] {
    [
        f32_at(b, at),
        f32_at(b, at + 4),
        f32_at(b, at + 8),
        f32_at(b, at + 12),
    ]
}

impl Solution {
    /// Whether the tracker declares the solution valid.
    pub fn is_valid(&self) -> bool {
        self.valid != 0
    }

    /// Reads the fields of an unescaped, checksum-verified solution frame. `None` when the
    /// message type is neither 0x82 nor 0x84.
    pub fn parse(b: &[u8; SOLUTION_LEN]) -> Option<Self> {
        Some(Self {
            kind: MessageType::from_byte(b[1])?,
            status: b[3],
            counter: u32_at(b, 4),
            time_us: u64::from_le_bytes([b[8], b[9], b[10], b[11], b[12], b[13], b[14], b[15]]),
            quaternion: quat_at(b, 16),
            tracking_confidence: f32_at(b, 32),
            tracking_quaternion: quat_at(b, 36),
            stars_removed: b[52],
            stars_centroided: b[53],
            stars_matched: b[54],
            lisa_quaternion: quat_at(b, 55),
            lisa_percentage_close: f32_at(b, 71),
            lisa_close_stars: b[75],
            mode: b[76],
            valid: b[77],
            stable_count: u32_at(b, 78),
            solution_strategy: b[82],
        })
    }

    /// The unescaped frame: address through checksum.
    pub fn to_bytes(&self) -> [u8; SOLUTION_LEN] {
        let mut b = [0u8; SOLUTION_LEN];
        b[0] = ADDRESS;
        b[1] = self.kind.byte();
        b[2] = SOLUTION_ID;
        b[3] = self.status;
        b[4..8].copy_from_slice(&self.counter.to_le_bytes());
        b[8..16].copy_from_slice(&self.time_us.to_le_bytes());
        let mut put_quat = |at: usize, q: &[f32; 4]| {
            for (i, v) in q.iter().enumerate() {
                b[at + 4 * i..at + 4 * i + 4].copy_from_slice(&v.to_le_bytes());
            }
        };
        put_quat(16, &self.quaternion);
        put_quat(36, &self.tracking_quaternion);
        put_quat(55, &self.lisa_quaternion);
        b[32..36].copy_from_slice(&self.tracking_confidence.to_le_bytes());
        b[52] = self.stars_removed;
        b[53] = self.stars_centroided;
        b[54] = self.stars_matched;
        b[71..75].copy_from_slice(&self.lisa_percentage_close.to_le_bytes());
        b[75] = self.lisa_close_stars;
        b[76] = self.mode;
        b[77] = self.valid;
        b[78..82].copy_from_slice(&self.stable_count.to_le_bytes());
        b[82] = self.solution_strategy;
        let sum = checksum(&b[..83]);
        b[83..87].copy_from_slice(&sum.to_le_bytes());
        b
    }

    /// The exposure time as a device time (POSIX UTC, docs/interface.md "Tracker time"); `None` when
    /// the u64 exceeds i64 microseconds (year 294 247).
    pub fn time(&self) -> Option<DeviceTime> {
        Some(DeviceTime {
            scale: TimeScale::Utc,
            micros: i64::try_from(self.time_us).ok()?,
            leap: false,
        })
    }

    /// The common observation: the solution quaternion, its time and validity, and the
    /// matched star count. Sagitta sends no per-axis accuracy (take it from configuration).
    pub fn observation(&self) -> Option<Observation> {
        Some(Observation::Attitude(Attitude {
            time: self.time(),
            q: self.quaternion.map(f64::from),
            valid: self.is_valid(),
            sigma_arcsec: None,
            stars: Some(u16::from(self.stars_matched)),
        }))
    }
}

impl crate::Observe for Solution {
    fn observation(&self) -> Option<Observation> {
        Solution::observation(self)
    }
}
