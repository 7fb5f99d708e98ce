//! The records of a candump log.

use embedded_can::Id;

use crate::{DeviceTime, TimeScale};

/// The error-frame flag in a SocketCAN `can_id` (`linux/can.h`).
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
/// The error-class bits of an error frame's id (`linux/can.h`, `CAN_ERR_MASK`).
pub const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;

/// How many decimals the log's time stamps carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// 6 decimals, microseconds (`candump -l`, the default).
    #[default]
    Micros,
    /// 9 decimals, nanoseconds (newer can-utils with nanosecond time stamps).
    Nanos,
}

/// A record's receive time: POSIX seconds and the fraction, as logged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timestamp {
    /// Whole seconds since 1970-01-01T00:00:00 UTC (POSIX).
    pub secs: u64,
    /// Nanoseconds within the second (a multiple of 1000 at [`Precision::Micros`]).
    pub nanos: u32,
    /// How many decimals the line carried (and a writer will write).
    pub precision: Precision,
}

impl Timestamp {
    /// The largest `secs` whose microseconds still fit an `i64` ([`DeviceTime::micros`]).
    pub const MAX_SECS: u64 = (i64::MAX as u64) / 1_000_000 - 1;

    /// A microsecond time stamp (`candump -l`), from POSIX microseconds.
    pub fn from_micros(micros: u64) -> Self {
        Timestamp {
            secs: micros / 1_000_000,
            nanos: (micros % 1_000_000) as u32 * 1000,
            precision: Precision::Micros,
        }
    }

    /// The receive time as a UTC [`DeviceTime`] (microseconds; nanoseconds are truncated).
    pub fn device_time(&self) -> DeviceTime {
        // secs ≤ MAX_SECS (checked by the parser; callers building a Timestamp by hand are
        // saturated) so the product cannot overflow.
        let secs = self.secs.min(Self::MAX_SECS) as i64;
        DeviceTime {
            scale: TimeScale::Utc,
            micros: secs * 1_000_000 + i64::from(self.nanos.min(999_999_999) / 1000),
            leap: false,
        }
    }
}

/// A CAN (FD) payload of up to 64 bytes, stored inline so records need no allocation.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Payload {
    len: u8,
    bytes: [u8; 64],
}

impl Payload {
    /// The largest payload (CAN FD).
    pub const MAX: usize = 64;

    /// A payload holding `data`, or `None` when it is longer than [`Payload::MAX`].
    pub fn new(data: &[u8]) -> Option<Self> {
        if data.len() > Self::MAX {
            return None;
        }
        let mut bytes = [0; 64];
        bytes[..data.len()].copy_from_slice(data);
        Some(Payload {
            len: data.len() as u8,
            bytes,
        })
    }

    /// The bytes.
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len)]
    }

    /// Up to 8 bytes, `bytes` in little-endian order (`len` ≤ 8, else clamped; the bytes
    /// past `len` must be zero, as in [`Payload::from_array`]).
    #[inline]
    pub(crate) fn from_u64(bytes: u64, len: usize) -> Self {
        let mut p = Payload {
            len: len.min(8) as u8,
            bytes: [0; 64],
        };
        p.bytes[..8].copy_from_slice(&bytes.to_le_bytes());
        p
    }

    /// The first `len` bytes of `bytes` (`len` ≤ 64, else clamped).
    pub(crate) fn from_array(bytes: [u8; 64], len: usize) -> Self {
        Payload {
            len: len.min(Self::MAX) as u8,
            bytes,
        }
    }
}

impl std::fmt::Debug for Payload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Payload({:02X?})", self.as_slice())
    }
}

/// An interface name (at most 15 bytes, as Linux's IFNAMSIZ allows), stored inline.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Iface {
    len: u8,
    bytes: [u8; 15],
}

impl Iface {
    /// The longest name Linux allows (IFNAMSIZ − 1).
    pub const MAX: usize = 15;

    /// A name of 1–15 printable ASCII characters, or `None`.
    pub fn new(name: &str) -> Option<Self> {
        Self::from_bytes(name.as_bytes())
    }

    pub(crate) fn from_bytes(name: &[u8]) -> Option<Self> {
        if name.is_empty() || name.len() > Self::MAX || !name.iter().all(u8::is_ascii_graphic) {
            return None;
        }
        let mut bytes = [0; 15];
        bytes[..name.len()].copy_from_slice(name);
        Some(Iface {
            len: name.len() as u8,
            bytes,
        })
    }

    /// A name from its zero-padded bytes; the caller has checked them (`len` in 1–15, the
    /// first `len` bytes printable ASCII, the rest zero), as [`Iface::from_bytes`] would.
    pub(crate) fn from_padded(bytes: [u8; 15], len: u8) -> Self {
        Iface { len, bytes }
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        // Invariant: only printable ASCII is ever stored (checked in `from_bytes`).
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("")
    }
}

impl std::fmt::Debug for Iface {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Iface({:?})", self.as_str())
    }
}

/// A SocketCAN error frame: the class bits of its id and its 8 data bytes (`linux/can/error.h`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorFrame {
    /// The error class bits (the id without [`CAN_ERR_FLAG`]).
    pub class: u32,
    /// The payload as logged (8 bytes from the kernel; detail per class in `data[0..8]`).
    pub data: Payload,
}

impl ErrorFrame {
    /// TX timeout (by the netdevice driver).
    pub const TX_TIMEOUT: u32 = 0x001;
    /// Lost arbitration (bit in `data[0]`).
    pub const LOST_ARBITRATION: u32 = 0x002;
    /// Controller problems (`data[1]`).
    pub const CONTROLLER: u32 = 0x004;
    /// Protocol violations (`data[2..3]`).
    pub const PROTOCOL: u32 = 0x008;
    /// Transceiver status (`data[4]`).
    pub const TRANSCEIVER: u32 = 0x010;
    /// No ACK received on transmission.
    pub const NO_ACK: u32 = 0x020;
    /// Bus off.
    pub const BUS_OFF: u32 = 0x040;
    /// Bus error (may flood).
    pub const BUS_ERROR: u32 = 0x080;
    /// Controller restarted.
    pub const RESTARTED: u32 = 0x100;
    /// TX/RX error counters in `data[6]`/`data[7]`.
    pub const COUNTERS: u32 = 0x200;

    /// Whether the controller went bus-off.
    pub fn bus_off(&self) -> bool {
        self.class & Self::BUS_OFF != 0
    }

    /// Whether the frame reports a controller problem (overflow, warning or passive level).
    pub fn controller(&self) -> bool {
        self.class & Self::CONTROLLER != 0
    }

    /// The names of the class bits set, for reports.
    pub fn class_names(&self) -> impl Iterator<Item = &'static str> + '_ {
        const NAMES: [(u32, &str); 10] = [
            (ErrorFrame::TX_TIMEOUT, "tx-timeout"),
            (ErrorFrame::LOST_ARBITRATION, "lost-arbitration"),
            (ErrorFrame::CONTROLLER, "controller"),
            (ErrorFrame::PROTOCOL, "protocol"),
            (ErrorFrame::TRANSCEIVER, "transceiver"),
            (ErrorFrame::NO_ACK, "no-ack"),
            (ErrorFrame::BUS_OFF, "bus-off"),
            (ErrorFrame::BUS_ERROR, "bus-error"),
            (ErrorFrame::RESTARTED, "restarted"),
            (ErrorFrame::COUNTERS, "counters"),
        ];
        NAMES
            .iter()
            .filter(move |(bit, _)| self.class & bit != 0)
            .map(|(_, n)| *n)
    }
}

/// One logged CAN frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CanFrame {
    /// A classic data frame (0–8 bytes).
    Data {
        /// The identifier.
        id: Id,
        /// The payload.
        data: Payload,
    },
    /// A remote transmission request.
    Remote {
        /// The identifier.
        id: Id,
        /// The requested length, 0–8 (0 when the log line gives none).
        len: u8,
    },
    /// A CAN FD data frame (0–64 bytes).
    Fd {
        /// The identifier.
        id: Id,
        /// The FD flags nibble: 1 BRS (bit-rate switch), 2 ESI (error-state indicator).
        flags: u8,
        /// The payload.
        data: Payload,
    },
    /// An error frame.
    Error(ErrorFrame),
}

impl CanFrame {
    /// The identifier and payload of a data frame (classic or FD), the input of a
    /// [`crate::CanDecoder`]; `None` for remote and error frames.
    pub fn data(&self) -> Option<(Id, &[u8])> {
        match self {
            CanFrame::Data { id, data } | CanFrame::Fd { id, data, .. } => {
                Some((*id, data.as_slice()))
            }
            CanFrame::Remote { .. } | CanFrame::Error(_) => None,
        }
    }
}

/// One line of a candump log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record {
    /// Receive time.
    pub time: Timestamp,
    /// Interface name as logged.
    pub iface: Iface,
    /// The frame.
    pub frame: CanFrame,
}
