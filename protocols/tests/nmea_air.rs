//! NMEA XDR and MDA: the air a meteorological sensor sends (golden lines, counts, round trips,
//! random input).

use proptest::prelude::*;
use protocols::nmea::{self, AirKind, NmeaDecoder, PressureUnit};
use protocols::{Air, Decoder, Quantity, Reading, TransducerId};

fn testdata(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("src")
        .join(rel)
}

fn airs(bytes: &[u8]) -> (Vec<nmea::AirSentence>, protocols::DecodeStats) {
    let mut d = NmeaDecoder::new();
    let out = d.feed(bytes);
    let a = out
        .iter()
        .filter_map(nmea::Sentence::air)
        .copied()
        .collect();
    (a, d.stats().clone())
}

#[test]
fn xdr_and_mda_capture() {
    let log = std::fs::read(testdata("nmea/testdata/air.nmea")).unwrap();
    let (a, st) = airs(&log);
    assert_eq!(a.len(), 4, "{st:?}");
    // A WXT-style XDR: two temperatures (ids 0 and 1), humidity, pressure in hPa (H).
    let wxt = &a[0].air;
    assert_eq!(a[0].kind, AirKind::Xdr);
    assert_eq!(a[0].talker, *b"WI");
    assert_eq!(wxt.get(Quantity::Temperature, None), Some(23.3));
    assert_eq!(wxt.get(Quantity::Temperature, Some(b"1")), Some(24.0));
    assert_eq!(wxt.get(Quantity::Pressure, Some(b"0")), Some(1009.5));
    assert_eq!(wxt.get(Quantity::Humidity, None), Some(50.1));
    // NMEA's bar (B) and Vaisala's Pa (P) both read in hPa.
    assert!((a[1].air.get(Quantity::Pressure, Some(b"B1")).unwrap() - 836.12).abs() < 1e-9);
    assert_eq!(a[1].air.get(Quantity::Temperature, Some(b"T1")), Some(5.12));
    assert!((a[2].air.get(Quantity::Pressure, None).unwrap() - 836.12).abs() < 1e-9);
    // MDA: bar to 0.001 (1 hPa), air temperature, humidity.
    assert_eq!(a[3].kind, AirKind::Mda);
    assert_eq!(a[3].air.get(Quantity::Pressure, None), Some(836.0));
    assert_eq!(a[3].air.get(Quantity::Temperature, None), Some(5.1));
    assert_eq!(a[3].air.get(Quantity::Humidity, None), Some(61.3));
    // The attitude XDR (angles only) and the empty one are not available; Fahrenheit is
    // not a unit of temperature XDR names.
    assert_eq!(st.not_available, 2, "{st:?}");
    assert_eq!(st.invalid, 1, "{st:?}");
    assert_eq!(st.frames, 4);
}

#[test]
fn broken_xdr_is_counted() {
    let line = |body: &str| format!("${body}*{:02X}\r\n", nmea::checksum(body.as_bytes()));
    for body in [
        "WIXDR,C,1.0",
        "WIXDR,C,abc,C,0",
        "WIXDR,P,1000,X,0",
        "WIXDR,C,1e3,C,0",
        "WIXDR,C,1.0,C,ABCDEFGHIJ",
        "WIMDA,1,I",
        "WIMDA,,X,0.8,B,5,C,,C,50",
    ] {
        let (a, st) = airs(line(body).as_bytes());
        assert!(a.is_empty(), "{body}");
        assert_eq!(st.invalid, 1, "{body}: {st:?}");
    }
}

fn reading() -> impl Strategy<Value = Reading> {
    (0..3u8, -60.0..60.0f64, "[A-Z0-9]{0,4}").prop_map(|(q, v, id)| {
        let (quantity, value) = match q {
            0 => (Quantity::Temperature, v),
            1 => (Quantity::Pressure, 900.0 + 3.0 * v),
            _ => (Quantity::Humidity, 50.0 + v / 1.5),
        };
        Reading {
            quantity,
            value,
            id: TransducerId::new(id.as_bytes()).unwrap(),
        }
    })
}

proptest! {
    #[test]
    fn xdr_round_trips(rs in prop::collection::vec(reading(), 1..=8), unit in 0..3u8) {
        let mut air = Air::default();
        for r in &rs {
            air.push(*r);
        }
        let unit = [PressureUnit::Bar, PressureUnit::Hpa, PressureUnit::Pa][usize::from(unit)];
        let mut w = Vec::new();
        nmea::encode_xdr(*b"WI", &air, unit, &mut w).unwrap();
        let (a, st) = airs(&w);
        prop_assert_eq!(a.len(), 1, "{:?} {:?}", String::from_utf8_lossy(&w), st);
        for (x, y) in a[0].air.iter().zip(air.iter()) {
            prop_assert_eq!(x.quantity, y.quantity);
            prop_assert_eq!(x.id, y.id);
            // Written with 2 decimals (°C, %, hPa), 5 of bar (0.01 hPa) or whole Pa.
            prop_assert!((x.value - y.value).abs() <= 0.0051, "{:?} {:?}", x, y);
        }
    }

    #[test]
    fn mda_round_trips(t in -40.0..40.0f64, p in 500.0..1100.0f64, h in 0.0..100.0f64) {
        let mut air = Air::default();
        for (quantity, value) in [(Quantity::Temperature, t), (Quantity::Pressure, p), (Quantity::Humidity, h)] {
            air.push(Reading { quantity, value, id: TransducerId::default() });
        }
        let mut w = Vec::new();
        nmea::encode_mda(*b"WI", &air, &mut w).unwrap();
        let (a, _) = airs(&w);
        prop_assert_eq!(a.len(), 1);
        let got = |q| a[0].air.get(q, None).unwrap();
        prop_assert!((got(Quantity::Temperature) - t).abs() <= 0.051);
        prop_assert!((got(Quantity::Pressure) - p).abs() <= 0.51);
        prop_assert!((got(Quantity::Humidity) - h).abs() <= 0.051);
    }

    #[test]
    fn random_air_lines_never_panic(fields in prop::collection::vec("[CPHAFBIM0-9.,-]{0,8}", 0..40)) {
        let body = format!("WIXDR,{}", fields.join(","));
        let line = format!("${body}*{:02X}\r\n", nmea::checksum(body.as_bytes()));
        let mut d = NmeaDecoder::new();
        let _ = d.feed(line.as_bytes());
        let st = d.stats();
        prop_assert_eq!(st.frames + st.invalid + st.not_available + st.overflow, 1, "{:?}", st);
        let body = format!("WIMDA,{}", fields.join(","));
        let line = format!("${body}*{:02X}\r\n", nmea::checksum(body.as_bytes()));
        let _ = NmeaDecoder::new().feed(line.as_bytes());
    }
}
