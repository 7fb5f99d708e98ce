//! CiA 410 configuration and frame.

use crate::{Error, Observation, Tilt};

/// TPDO1's COB-ID base: the frame id is this plus the node id.
pub const TPDO1_BASE: u16 = 0x180;

/// The width of each slope in the PDO.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SlopeWidth {
    /// From the payload length: 4 bytes → 16-bit pair, 8 bytes → 32-bit pair.
    #[default]
    Auto,
    /// Two i16 (objects 0x6010, 0x6020), 4 bytes.
    Bits16,
    /// Two i32 (objects 0x6110, 0x6120), 8 bytes.
    Bits32,
}

/// How a CiA 410 source is read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cia410Config {
    node_id: u8,
    resolution_deg: f64,
    width: SlopeWidth,
}

impl Cia410Config {
    /// Node id 1–127, resolution in degrees per count (finite, > 0), width `Auto`.
    pub fn new(node_id: u8, resolution_deg: f64) -> Result<Self, Error> {
        if !(1..=127).contains(&node_id) {
            return Err(Error::InvalidConfig {
                field: "node_id",
                reason: format!("{node_id} is not a CANopen node id (1..=127)"),
            });
        }
        if !(resolution_deg.is_finite() && resolution_deg > 0.0) {
            return Err(Error::InvalidConfig {
                field: "resolution_deg",
                reason: format!("{resolution_deg} is not a positive resolution"),
            });
        }
        Ok(Cia410Config {
            node_id,
            resolution_deg,
            width: SlopeWidth::Auto,
        })
    }

    /// The same, expecting one slope width only (a frame of the other length is `bad_length`).
    pub fn with_width(self, width: SlopeWidth) -> Self {
        Cia410Config { width, ..self }
    }

    /// The node id.
    pub fn node_id(&self) -> u8 {
        self.node_id
    }

    /// Degrees per count.
    pub fn resolution_deg(&self) -> f64 {
        self.resolution_deg
    }

    /// The expected width.
    pub fn width(&self) -> SlopeWidth {
        self.width
    }

    /// The TPDO1 COB-ID, 0x180 + node id.
    pub fn cob_id(&self) -> u16 {
        TPDO1_BASE + u16::from(self.node_id)
    }
}

/// One TPDO: the two slopes as counts and in degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Slopes {
    /// The width the frame had (never `Auto`).
    pub width: SlopeWidth,
    /// First then second slope, in counts (sign-extended).
    pub raw: [i32; 2],
    /// First then second slope, degrees: `raw × resolution_deg`.
    pub angles_deg: [f64; 2],
}

impl Slopes {
    /// As a tilt observation (no device time; CiA 410 sends no status).
    pub fn to_observation(&self) -> Observation {
        Observation::Tilt(Tilt {
            time: None,
            angles_deg: self.angles_deg,
            temperature_c: None,
            degraded: false,
        })
    }
}
