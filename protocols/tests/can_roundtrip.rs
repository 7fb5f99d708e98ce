//! Encode → decode round trips over random values, for every CAN protocol and the candump
//! log format.

use embedded_can::{ExtendedId, Id, StandardId};
use proptest::prelude::*;
use protocols::candump::{
    self, CanFrame, CandumpDecoder, ErrorFrame, Iface, Payload, Precision, Record, Timestamp,
};
use protocols::canopen_time::{self, CanopenTimeDecoder, TimeOfDay};
use protocols::cia410::{self, Cia410Config, Cia410Decoder, SlopeWidth};
use protocols::j1939::{
    self, Compensation, FigureOfMerit, J1939Id, SlopeConfig, Ssi, Ssi2, Ssi2Decoder, SsiDecoder,
    TimeDate, TimeDateDecoder,
};
use protocols::{CanDecoder, Decoder};

fn id() -> impl Strategy<Value = Id> {
    prop_oneof![
        (0u16..=0x7FF).prop_map(|v| Id::Standard(StandardId::new(v).unwrap())),
        (0u32..=0x1FFF_FFFF).prop_map(|v| Id::Extended(ExtendedId::new(v).unwrap())),
    ]
}

fn payload(max: usize) -> impl Strategy<Value = Payload> {
    prop::collection::vec(any::<u8>(), 0..=max).prop_map(|d| Payload::new(&d).unwrap())
}

fn frame() -> impl Strategy<Value = CanFrame> {
    prop_oneof![
        (id(), payload(8)).prop_map(|(id, data)| CanFrame::Data { id, data }),
        (id(), 0u8..=8).prop_map(|(id, len)| CanFrame::Remote { id, len }),
        (id(), 0u8..16, payload(64)).prop_map(|(id, flags, data)| CanFrame::Fd { id, flags, data }),
        (0u32..=0x1FFF_FFFF, payload(8))
            .prop_map(|(class, data)| CanFrame::Error(ErrorFrame { class, data })),
    ]
}

fn record() -> impl Strategy<Value = Record> {
    (
        0u64..=Timestamp::MAX_SECS,
        0u32..1_000_000_000,
        any::<bool>(),
        "[a-z][a-z0-9_-]{0,14}",
        frame(),
    )
        .prop_map(|(secs, nanos, ns, iface, frame)| Record {
            time: Timestamp {
                secs,
                nanos: if ns { nanos } else { nanos / 1000 * 1000 },
                precision: if ns {
                    Precision::Nanos
                } else {
                    Precision::Micros
                },
            },
            iface: Iface::new(&iface).unwrap(),
            frame,
        })
}

fn merit() -> impl Strategy<Value = FigureOfMerit> {
    // Error is dropped by the decoder by design; the others survive.
    prop_oneof![
        Just(FigureOfMerit::Normal),
        Just(FigureOfMerit::Degraded),
        Just(FigureOfMerit::NotAvailable)
    ]
}

fn comp() -> impl Strategy<Value = Compensation> {
    prop_oneof![
        Just(Compensation::Off),
        Just(Compensation::On),
        Just(Compensation::Error),
        Just(Compensation::NotAvailable)
    ]
}

fn latency() -> impl Strategy<Value = Option<f64>> {
    prop::option::of((0u8..=0xFA).prop_map(|r| f64::from(r) * 0.5))
}

proptest! {
    #[test]
    fn candump_records_round_trip(recs in prop::collection::vec(record(), 1..20), cut in any::<prop::sample::Index>()) {
        let mut log = Vec::new();
        for r in &recs {
            candump::write_record(&mut log, r);
        }
        // Whole, and split at an arbitrary byte: the same records.
        let mut d = CandumpDecoder::new();
        prop_assert_eq!(&d.feed(&log), &recs);
        let at = cut.index(log.len() + 1);
        let mut d = CandumpDecoder::new();
        let mut got = d.feed(&log[..at]);
        got.extend(d.feed(&log[at..]));
        got.extend(d.finish());
        prop_assert_eq!(&got, &recs);
        prop_assert_eq!(d.stats().frames, recs.len() as u64);
    }

    #[test]
    fn j1939_id_round_trips(raw in 0u32..=0x1FFF_FFFF) {
        prop_assert_eq!(J1939Id::from_raw(raw).raw(), raw);
    }

    #[test]
    fn cia410_round_trips(node in 1u8..=127, exp in -6i32..=0, raw in any::<[i32; 2]>(), w16 in any::<bool>()) {
        let res = 10f64.powi(exp);
        let cfg = Cia410Config::new(node, res).unwrap();
        let (width, raw) = if w16 {
            (SlopeWidth::Bits16, raw.map(|v| v as i16 as i32))
        } else {
            (SlopeWidth::Bits32, raw)
        };
        let (id, data) = cia410::encode_slopes(&cfg, width, raw).unwrap();
        let mut d = Cia410Decoder::new(cfg);
        let s = d.handle(id, &data).unwrap();
        prop_assert_eq!(s.raw, raw);
        prop_assert_eq!(s.width, width);
        prop_assert_eq!(s.angles_deg, raw.map(|v| f64::from(v) * res));
        // From degrees: the same counts back.
        let (_, data2) = cia410::encode_slopes_deg(&cfg, width, s.angles_deg).unwrap();
        prop_assert_eq!(data2, data);
    }

    #[test]
    fn ssi2_round_trips(p in 0u32..=0xFA_FFFF, r in 0u32..=0xFA_FFFF, pm in merit(), rm in merit(),
                        pc in comp(), rc in comp(), lat in latency(), sa in any::<u8>()) {
        let f = Ssi2 {
            pitch_deg: f64::from(p) / 32768.0 - 250.0,
            roll_deg: f64::from(r) / 32768.0 - 250.0,
            pitch_compensation: pc,
            pitch_merit: pm,
            roll_compensation: rc,
            roll_merit: rm,
            latency_ms: lat,
        };
        let (id, data) = j1939::encode_ssi2(&f, sa).unwrap();
        let mut d = Ssi2Decoder::new(SlopeConfig { source_address: Some(sa) });
        prop_assert_eq!(d.handle(id, &data), Some(f));
    }

    #[test]
    fn ssi_round_trips(p in 0u32..=0xFAFF, r in 0u32..=0xFAFF, rate in prop::option::of(0u32..=0xFAFF),
                       pm in merit(), rm in merit(), qm in merit(), c in comp(), lat in latency(), sa in any::<u8>()) {
        let s = |v: u32| f64::from(v) * 0.002 - 64.0;
        let f = Ssi {
            pitch_deg: s(p),
            roll_deg: s(r),
            pitch_rate_dps: rate.map(s),
            pitch_merit: pm,
            roll_merit: rm,
            pitch_rate_merit: qm,
            compensation: c,
            latency_ms: lat,
        };
        let (id, data) = j1939::encode_ssi(&f, sa).unwrap();
        let got = SsiDecoder::default().handle(id, &data).unwrap();
        // 0.002 is not a binary fraction: the counts round-trip, the degrees to 1 ulp-ish.
        prop_assert!((got.pitch_deg - f.pitch_deg).abs() < 1e-9);
        prop_assert!((got.roll_deg - f.roll_deg).abs() < 1e-9);
        prop_assert_eq!(got.pitch_rate_dps.is_some(), f.pitch_rate_dps.is_some());
        prop_assert_eq!((got.pitch_merit, got.roll_merit, got.pitch_rate_merit, got.compensation), (pm, rm, qm, c));
        prop_assert_eq!(got.latency_ms, lat);
        prop_assert_eq!(j1939::encode_ssi(&got, sa).unwrap().1, data);
    }

    #[test]
    fn time_date_round_trips(year in 1985i32..=2235, month in 1u8..=12, day in 1u8..=28, hour in 0u8..=23,
                             minute in 0u8..=59, q in 0u8..=239, mo in prop::option::of(-59i8..=59),
                             ho in prop::option::of(-24i8..=24), sa in any::<u8>()) {
        let t = TimeDate {
            year, month, day, hour, minute,
            second: f64::from(q) * 0.25,
            local_minute_offset: mo,
            local_hour_offset: ho,
        };
        let (id, data) = j1939::encode_time_date(&t, sa).unwrap();
        prop_assert_eq!(TimeDateDecoder::default().handle(id, &data), Some(t));
    }

    #[test]
    fn canopen_time_round_trips(ms in 0u32..86_401_000, days in any::<u16>(), cob in 1u16..=0x7FF) {
        let t = TimeOfDay { ms, days };
        let cob = StandardId::new(cob).unwrap();
        let (id, data) = canopen_time::encode_time(cob, &t);
        prop_assert_eq!(CanopenTimeDecoder::new(cob).handle(id, &data), Some(t));
        // Through the calendar and back.
        let m = t.to_time_mark();
        prop_assert_eq!(TimeOfDay::from_civil(m.year, m.month, m.day, ms).unwrap(), t);
    }
}
