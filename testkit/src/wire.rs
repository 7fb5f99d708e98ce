//! The recording lines the rig writes, through the protocols crate's encoders: SSI2 frames of
//! a `candump -l` log and ZDA sentences of a stamped serial recording.

use fusion::tilt::Slopes;
use fusion::Utc;
use protocols::candump;
use protocols::j1939::{encode_ssi2, Compensation, FigureOfMerit, Ssi2};
use protocols::nmea::{SentenceKind, TimeSentence};
use protocols::TimeMark;

/// 1/32768°: the SSI2 resolution; slopes on this grid are sent exactly.
pub const SSI2_LSB_DEG: f64 = 1.0 / 32768.0;

/// Calendar date and second of day of a POSIX µs instant.
pub(crate) fn sod(posix_us: i64) -> (i32, u8, u8, f64) {
    let u = Utc::from_posix_micros(posix_us, false).expect("utc");
    let c = u.to_calendar();
    (c.year, c.month, c.day, u.sod)
}

/// Appends the candump -l line of an SSI2 frame (source address 0xE2, slopes snapped to the
/// SSI2 grid) received at POSIX µs `r_us`.
pub(crate) fn ssi2_candump(out: &mut String, m: &Slopes, r_us: i64) {
    let snap = |r: f64| (r.to_degrees() / SSI2_LSB_DEG).round() * SSI2_LSB_DEG;
    let f = Ssi2 {
        pitch_deg: snap(m.first),
        roll_deg: snap(m.second),
        pitch_compensation: Compensation::On,
        pitch_merit: FigureOfMerit::Normal,
        roll_compensation: Compensation::On,
        roll_merit: FigureOfMerit::Normal,
        latency_ms: Some(1.0),
    };
    let (id, data) = encode_ssi2(&f, 0xE2).expect("ssi2");
    let record = candump::Record {
        time: candump::Timestamp::from_micros(
            u64::try_from(r_us).expect("receive time after 1970"),
        ),
        iface: candump::Iface::new("can0").expect("iface"),
        frame: candump::CanFrame::Data {
            id,
            data: candump::Payload::new(&data).expect("payload"),
        },
    };
    let mut line = Vec::new();
    candump::write_record(&mut line, &record);
    out.push_str(std::str::from_utf8(&line).expect("ascii"));
}

/// Appends the stamped-recording line of a ZDA sentence for `mark`, read at POSIX µs `r_us`.
pub(crate) fn stamped_zda(out: &mut String, mark: TimeMark, r_us: i64) {
    let ts = TimeSentence {
        kind: SentenceKind::Zda,
        talker: *b"GP",
        mark,
        local_offset_min: Some(0),
    };
    let mut line = Vec::new();
    protocols::nmea::encode(&ts, 2, &mut line).expect("zda");
    let mut rec = Vec::new();
    protocols::stamped::encode(r_us, &line, &mut rec).expect("stamped");
    out.push_str(std::str::from_utf8(&rec).expect("ascii"));
}

/// The header line of a stamped recording of `protocol` read from `device`.
pub(crate) fn stamped_header(protocol: &str, device: &str) -> String {
    format!(
        "{} protocol={protocol} device={device}\n",
        protocols::stamped::HEADER
    )
}

/// The header of the stamped NMEA recording.
pub(crate) fn nmea_header() -> String {
    stamped_header("nmea", "/dev/ttyS1")
}

/// A stamped recording of XDR sentences (`WIXDR`, pressure in hPa, Vaisala's `H`) from a
/// meteo sensor on `/dev/ttyS2`: one line per `(receive POSIX µs, air)`.
pub fn stamped_xdr(samples: &[(i64, protocols::Air)]) -> String {
    let mut out = stamped_header("nmea", "/dev/ttyS2");
    for (r_us, air) in samples {
        let mut line = Vec::new();
        protocols::nmea::encode_xdr(*b"WI", air, protocols::nmea::PressureUnit::Hpa, &mut line)
            .expect("xdr");
        let mut rec = Vec::new();
        protocols::stamped::encode(*r_us, &line, &mut rec).expect("stamped");
        out.push_str(std::str::from_utf8(&rec).expect("ascii"));
    }
    out
}
