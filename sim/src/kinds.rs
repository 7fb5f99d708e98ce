//! What kinds of sensor and wire there are: a sensor's role, the protocols the simulator
//! writes and how each travels. A leaf: the scenario checks against it, the writers and
//! recordings dispatch on it.

use serde::{Deserialize, Serialize};

/// The role of a sensor (docs/interface.md `role`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// A star tracker.
    Tracker,
    /// An inclinometer.
    Inclinometer,
    /// A time source.
    Time,
}

impl Role {
    /// The `role` key of a `[[source]]` (docs/interface.md).
    pub fn key(self) -> &'static str {
        match self {
            Role::Tracker => "tracker",
            Role::Inclinometer => "inclinometer",
            Role::Time => "time",
        }
    }
}

/// A protocol the simulator can write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// Arcsec Sagitta, SLIP-framed solution telemetry, serial.
    Sagitta,
    /// The native starfix tracker frame on serial.
    Native,
    /// The native starfix tracker frame on CAN.
    NativeCan,
    /// CiA 410 inclinometer TPDO.
    Cia410,
    /// J1939 slope sensor, PGN 61481.
    J1939Ssi2,
    /// J1939 slope sensor, PGN 61459.
    J1939Ssi,
    /// Leica Nivel200-series, serial (stamped recording).
    Nivel,
    /// Jewell 0x68 BCD family, serial (stamped recording).
    Jewell,
    /// NMEA 0183 ZDA and RMC.
    Nmea,
    /// J1939 Time/Date, PGN 65254.
    J1939Time,
    /// CANopen TIME, COB-ID 0x100.
    CanopenTime,
}

/// The transport of a protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transport {
    /// A byte stream; recorded raw (frames carry their own time).
    Serial,
    /// A byte stream recorded in the stamped serial container (frames carry no time).
    StampedSerial,
    /// CAN; recorded as a `candump -l` log.
    Can,
}

impl Protocol {
    /// Every protocol key.
    pub const ALL: [&'static str; 11] = [
        "sagitta",
        "native",
        "native-can",
        "cia410",
        "j1939-ssi2",
        "j1939-ssi",
        "nivel",
        "jewell",
        "nmea",
        "j1939-time",
        "canopen-time",
    ];

    /// The protocol of a docs/interface.md protocol key.
    pub fn parse(key: &str) -> Option<Protocol> {
        Some(match key {
            "sagitta" => Protocol::Sagitta,
            "native" => Protocol::Native,
            "native-can" => Protocol::NativeCan,
            "cia410" => Protocol::Cia410,
            "j1939-ssi2" => Protocol::J1939Ssi2,
            "j1939-ssi" => Protocol::J1939Ssi,
            "nivel" => Protocol::Nivel,
            "jewell" => Protocol::Jewell,
            "nmea" => Protocol::Nmea,
            "j1939-time" => Protocol::J1939Time,
            "canopen-time" => Protocol::CanopenTime,
            _ => return None,
        })
    }

    /// What the protocol carries.
    pub fn role(self) -> Role {
        match self {
            Protocol::Sagitta | Protocol::Native | Protocol::NativeCan => Role::Tracker,
            Protocol::Cia410
            | Protocol::J1939Ssi2
            | Protocol::J1939Ssi
            | Protocol::Nivel
            | Protocol::Jewell => Role::Inclinometer,
            Protocol::Nmea | Protocol::J1939Time | Protocol::CanopenTime => Role::Time,
        }
    }

    /// How it travels and is recorded.
    pub fn transport(self) -> Transport {
        match self {
            Protocol::Sagitta | Protocol::Native | Protocol::Nmea => Transport::Serial,
            Protocol::Nivel | Protocol::Jewell => Transport::StampedSerial,
            _ => Transport::Can,
        }
    }
}
