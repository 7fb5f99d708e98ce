//! The common vocabulary every protocol's frames map into: what the pipeline and
//! `starfix decode` consume without knowing the protocol.

/// The time scale a device time stamp is expressed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum TimeScale {
    /// UTC; `micros` are POSIX time (leap seconds not counted, see [`DeviceTime::leap`]).
    Utc,
    /// TAI, counted from 1970-01-01T00:00:00 TAI.
    Tai,
    /// GPS time, counted from 1970-01-01T00:00:00 on the GPS scale (TAI − 19 s).
    Gps,
}

/// A time stamp as a device sent it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeviceTime {
    /// The scale of `micros`.
    pub scale: TimeScale,
    /// Microseconds since 1970-01-01T00:00:00 in `scale`.
    pub micros: i64,
    /// UTC only: the instant lies inside a positive leap second (23:59:60), which POSIX time
    /// cannot name; `micros` then repeats the following second's POSIX value.
    pub leap: bool,
}

/// A UTC calendar time as a time source sent it (NMEA, J1939, CANopen TIME).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeMark {
    /// Calendar year.
    pub year: i32,
    /// Month 1–12.
    pub month: u8,
    /// Day of month 1–31.
    pub day: u8,
    /// Seconds since the start of the UTC day, 0 ≤ s < 86401 (a leap second reads 86400.x).
    pub second_of_day: f64,
    /// Whether the source declares the time valid (NMEA RMC status `A`, for example).
    pub valid: bool,
}

/// A star-tracker attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    /// Exposure time, when the frame carries one.
    pub time: Option<DeviceTime>,
    /// Quaternion w, x, y, z (scalar first, Hamilton) as sent: its matrix is `C_s^i`.
    pub q: [f64; 4],
    /// The tracker's own validity flag.
    pub valid: bool,
    /// Per-axis 1σ (cross x, cross y, roll about boresight) in arcseconds, when sent.
    pub sigma_arcsec: Option<[f64; 3]>,
    /// Stars used in the solution, when sent.
    pub stars: Option<u16>,
}

/// An inclinometer sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tilt {
    /// Sample time, when the frame carries one.
    pub time: Option<DeviceTime>,
    /// The two angles in degrees, first then second, as sent (after scaling), in the
    /// convention the source is configured with (`slopes` or `euler`).
    pub angles_deg: [f64; 2],
    /// Sensor temperature, when sent.
    pub temperature_c: Option<f64>,
    /// The sender flags the sample as degraded (figure of merit, compensation off).
    pub degraded: bool,
}

/// A GNSS receiver's geodetic position (NMEA GGA): a reference for the deflection of the
/// vertical, not a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Position {
    /// UTC time of the fix, seconds of the day, when sent (GGA carries no date).
    pub second_of_day: Option<f64>,
    /// Geodetic latitude, degrees, north positive (the receiver's datum, normally WGS84).
    pub lat_deg: f64,
    /// Geodetic longitude, degrees, east positive.
    pub lon_deg: f64,
    /// GGA fix quality: 1 autonomous, 2 differential, 3 PPS, 4 RTK fixed, 5 RTK float,
    /// 6 estimated, 7 manual input, 8 simulator (0, no fix, is never an observation).
    pub quality: u8,
    /// Satellites used, when sent.
    pub satellites: Option<u8>,
    /// Horizontal dilution of precision, when sent.
    pub hdop: Option<f64>,
    /// Antenna altitude above mean sea level (the geoid), metres, when sent.
    pub altitude_m: Option<f64>,
    /// Geoid separation (geoid above the ellipsoid), metres, when sent.
    pub geoid_separation_m: Option<f64>,
}

/// What a meteorological transducer measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// Air temperature, °C.
    Temperature,
    /// Air pressure, hPa.
    Pressure,
    /// Relative humidity, percent.
    Humidity,
}

/// A transducer's name as sent (NMEA XDR's id field), up to 8 bytes; empty when not sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TransducerId {
    bytes: [u8; 8],
    len: u8,
}

impl TransducerId {
    /// The id of `s`, or `None` when longer than 8 bytes.
    pub fn new(s: &[u8]) -> Option<Self> {
        let mut bytes = [0; 8];
        bytes.get_mut(..s.len())?.copy_from_slice(s);
        Some(Self {
            bytes,
            len: s.len() as u8,
        })
    }

    /// The id's bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len)]
    }
}

/// One transducer reading, in °C, hPa or percent whatever unit it was sent in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// What it measures.
    pub quantity: Quantity,
    /// The value in the quantity's unit.
    pub value: f64,
    /// The transducer's id.
    pub id: TransducerId,
}

/// Most readings one air observation keeps (a WXT sends five in one XDR).
pub const AIR_READINGS: usize = 8;

/// A meteorological sensor's readings (NMEA XDR or MDA): what refraction needs of the air.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Air {
    /// The readings in the order sent; `None` past the last.
    pub readings: [Option<Reading>; AIR_READINGS],
}

impl Air {
    /// Adds a reading; false when full.
    pub fn push(&mut self, r: Reading) -> bool {
        match self.readings.iter_mut().find(|x| x.is_none()) {
            Some(slot) => {
                *slot = Some(r);
                true
            }
            None => false,
        }
    }

    /// The readings sent.
    pub fn iter(&self) -> impl Iterator<Item = &Reading> {
        self.readings.iter().flatten()
    }

    /// The first reading of `quantity`, from transducer `id` when given.
    pub fn get(&self, quantity: Quantity, id: Option<&[u8]>) -> Option<f64> {
        self.iter()
            .find(|r| r.quantity == quantity && id.is_none_or(|i| r.id.as_bytes() == i))
            .map(|r| r.value)
    }
}

/// One decoded reading, protocol-independent. Air is boxed: its eight readings are twice the
/// size of every other variant, and observations are moved through every queue of a reader.
#[derive(Debug, Clone, PartialEq)]
pub enum Observation {
    /// A tracker attitude.
    Attitude(Attitude),
    /// An inclinometer sample.
    Tilt(Tilt),
    /// A UTC time mark from a time source.
    Time(TimeMark),
    /// A geodetic position from a GNSS receiver (a time source's NMEA GGA).
    Position(Position),
    /// Air temperature, pressure and humidity from a meteorological sensor (NMEA XDR, MDA).
    Air(Box<Air>),
}

/// A frame that maps to the common observation: what a frame wrapped with its receive time
/// (`stamped::Stamped`) needs of it. Each protocol implements it next to its frame type.
pub trait Observe {
    /// The frame's observation, if it has one.
    fn observation(&self) -> Option<Observation>;
}
