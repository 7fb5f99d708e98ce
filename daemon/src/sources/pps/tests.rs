use std::collections::VecDeque;
use std::mem::{align_of, offset_of, size_of};
use std::sync::Arc;

use tokio::sync::{mpsc, watch};

use super::sys::*;
use super::*;
use crate::health::{SourceHealth, SourceInfo};

/// The request codes from pps.h's definitions (`_IOR('p', 0xa1, struct pps_kparams *)` …)
/// through asm-generic/ioctl.h: `dir << 30 | size << 16 | 'p' << 8 | nr`, 'p' = 0x70,
/// read = 2, write = 1, size the pointer's.
#[test]
fn request_codes_are_the_kernels() {
    let (w, r) = (1, 2);
    // 64-bit (x86_64, aarch64, riscv64): size 8.
    assert_eq!(ioc(r, 0xa1, 8), 0x8008_70a1);
    assert_eq!(ioc(w, 0xa2, 8), 0x4008_70a2);
    assert_eq!(ioc(r, 0xa3, 8), 0x8008_70a3);
    assert_eq!(ioc(w | r, 0xa4, 8), 0xc008_70a4);
    // 32-bit (armv7, i686): size 4.
    assert_eq!(ioc(r, 0xa1, 4), 0x8004_70a1);
    assert_eq!(ioc(w, 0xa2, 4), 0x4004_70a2);
    assert_eq!(ioc(r, 0xa3, 4), 0x8004_70a3);
    assert_eq!(ioc(w | r, 0xa4, 4), 0xc004_70a4);
    // This target's, with its own pointer size.
    let p = size_of::<usize>();
    assert_eq!(PPS_GETPARAMS, ioc(r, 0xa1, p));
    assert_eq!(PPS_SETPARAMS, ioc(w, 0xa2, p));
    assert_eq!(PPS_GETCAP, ioc(r, 0xa3, p));
    assert_eq!(PPS_FETCH, ioc(w | r, 0xa4, p));
    if p == 8 {
        assert_eq!(
            [PPS_GETPARAMS, PPS_SETPARAMS, PPS_GETCAP, PPS_FETCH],
            [0x800870a1, 0x400870a2, 0x800870a3, 0xc00870a4]
        );
    }
}

/// The structs as pps.h lays them out in C: `pps_ktime` is s64, s32, u32 (16 bytes, the
/// alignment of s64); `pps_kinfo` two u32, two ktimes, an int — 44 bytes, padded to 48 where
/// s64 aligns to 8 (x86_64, aarch64, armv7 EABI), 44 where to 4 (i386); `pps_kparams` two
/// ints and two ktimes, 40; `pps_fdata` a kinfo and a ktime, 64 (60 on i386).
#[test]
fn struct_layouts_are_the_kernels() {
    assert_eq!(size_of::<PpsKtime>(), 16);
    assert_eq!(offset_of!(PpsKtime, nsec), 8);
    assert_eq!(offset_of!(PpsKtime, flags), 12);
    assert_eq!(offset_of!(PpsKinfo, clear_sequence), 4);
    assert_eq!(offset_of!(PpsKinfo, assert_tu), 8);
    assert_eq!(offset_of!(PpsKinfo, clear_tu), 24);
    assert_eq!(offset_of!(PpsKinfo, current_mode), 40);
    assert_eq!(offset_of!(PpsKparams, mode), 4);
    assert_eq!(offset_of!(PpsKparams, assert_off_tu), 8);
    assert_eq!(offset_of!(PpsKparams, clear_off_tu), 24);
    assert_eq!(size_of::<PpsKparams>(), 40);
    let s64 = align_of::<i64>();
    assert_eq!(align_of::<PpsKtime>(), s64);
    let kinfo = if s64 == 8 { 48 } else { 44 };
    assert_eq!(size_of::<PpsKinfo>(), kinfo);
    assert_eq!(offset_of!(PpsFdata, timeout), kinfo);
    assert_eq!(size_of::<PpsFdata>(), kinfo + 16);
}

fn edge(sequence: u32, sec: i64, nsec: i32) -> Edge {
    Edge {
        sequence,
        sec,
        nsec,
    }
}

#[test]
fn repeated_edges_are_taken_once_and_gaps_counted() {
    let mut e = Edges::default();
    assert_eq!(e.accept(edge(0, 0, 0)), None, "no edge yet");
    assert_eq!(
        e.accept(edge(7, 1_700_000_000, 1_499)),
        Some(1_700_000_000_000_001)
    );
    assert_eq!(e.accept(edge(7, 1_700_000_000, 1_499)), None);
    assert_eq!(
        e.accept(edge(8, 1_700_000_001, 999_999_600)),
        Some(1_700_000_002_000_000)
    );
    assert_eq!(
        e.accept(edge(11, 1_700_000_004, 0)),
        Some(1_700_000_004_000_000)
    );
    assert_eq!(e.missed, 2);
    // The counter wraps.
    let mut w = Edges::default();
    w.accept(edge(u32::MAX, 1, 0));
    assert!(w.accept(edge(1, 3, 0)).is_some());
    assert_eq!(w.missed, 1);
}

/// A device that returns scripted fetches, then fails (unplugged).
struct Fake {
    script: VecDeque<io::Result<Option<Edge>>>,
    wait: bool,
}

impl Fetch for Fake {
    fn fetch(&mut self, _: Duration) -> io::Result<Option<Edge>> {
        self.script
            .pop_front()
            .unwrap_or_else(|| Err(io::Error::from_raw_os_error(libc::ENODEV)))
    }
    fn can_wait(&self) -> bool {
        self.wait
    }
}

#[test]
fn the_pump_emits_new_edges_until_the_device_fails() {
    let mut f = Fake {
        script: VecDeque::from(vec![
            Ok(Some(edge(1, 10, 0))),
            Ok(None),
            Err(io::Error::from(io::ErrorKind::Interrupted)),
            Ok(Some(edge(1, 10, 0))),
            Ok(Some(edge(2, 11, 0))),
        ]),
        wait: true,
    };
    let mut got = Vec::new();
    let err = pump(&mut f, &mut Edges::default(), &|| false, &mut |us| {
        got.push(us)
    });
    assert_eq!(got, vec![10_000_000, 11_000_000]);
    assert_eq!(err.and_then(|e| e.raw_os_error()), Some(libc::ENODEV));
}

/// The source: an edge to the fusion task, `down` when the device goes, `open` again when
/// it is back (a second open), stopping on shutdown.
#[test]
fn a_vanishing_device_is_down_and_comes_back() {
    let (tx, mut rx) = mpsc::channel(16);
    let (stop_tx, stop_rx) = watch::channel(false);
    let health = Arc::new(SourceHealth::new(SourceInfo {
        name: "gps".into(),
        role: "time".into(),
        protocol: "nmea".into(),
        transport: "serial",
        path: "/dev/ttyS1".into(),
    }));
    let ctx = SourceCtx {
        index: 2,
        health: health.clone(),
        decoder: pipeline::decoders::SourceDecoder::new("nmea", &toml::Table::new())
            .expect("decoder"),
        tx,
        shutdown: stop_rx,
    };
    let mut opens = 0;
    let stop = std::sync::Mutex::new(Some(stop_tx));
    run_with(Path::new("/dev/pps0"), &ctx, |_| {
        opens += 1;
        match opens {
            1 => Ok(Fake {
                script: VecDeque::from(vec![Ok(Some(edge(5, 100, 0)))]),
                wait: true,
            }),
            2 => Err(io::Error::from_raw_os_error(libc::ENOENT)),
            _ => {
                // Back; then the service stops.
                if let Some(s) = stop.lock().unwrap().take() {
                    s.send(true).unwrap();
                }
                Ok(Fake {
                    script: VecDeque::new(),
                    wait: false,
                })
            }
        }
    });
    assert_eq!(opens, 3);
    let mut pps = Vec::new();
    let mut states = 0;
    while let Ok(m) = rx.try_recv() {
        match m {
            Input::Pps { source, host_us } => pps.push((source, host_us)),
            Input::State { source } => {
                assert_eq!(source, 2);
                states += 1;
            }
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(pps, vec![(2, 100_000_000)]);
    // open, down (vanished), open.
    assert!(states >= 3, "{states}");
    assert_eq!(health.state(), SourceState::Open);
}
