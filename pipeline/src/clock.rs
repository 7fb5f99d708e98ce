//! The clock model: every frame gets a UTC time and a 1σ uncertainty.
//!
//! ```text
//!   time source marks (NMEA, J1939 Time/Date, CANopen TIME [+ PPS])
//!        │  UTC − host, fitted (offset + rate) over a sliding span
//!        ▼
//!   host clock model ──► frames with a receive time only: UTC = host + offset(host)
//!        │
//!        ▼  device time − UTC(receive), fitted (offset + rate) per source
//!   device clock model ─► frames with a device time stamp: UTC = device − error(device)
//! ```
//!
//! Without a time source nothing measures the host or device clocks: device time stamps
//! are taken as UTC, receive times as UTC, and σT is `[errors] clock_s`. In a recording the
//! recording's time stamps stand in for receive times.
//!
//! All arithmetic runs on a continuous (TAI-like) count of SI seconds since the first instant
//! seen, so the fit is unbroken across a leap second, and a device time stamp flagged as
//! lying inside 23:59:60 ([`protocols::DeviceTime::leap`]) maps to that second, not to the
//! following one. Receive times are host POSIX time, which cannot name 23:59:60: a receive
//! time inside a leap second is read as the following second (an error of at most 1 s for
//! that second only, caught by the fit's outlier gate).

use std::cell::Cell;

use fusion::time::{LeapTable, PosixDay, TaiOrigin, UtcDay};
use fusion::Utc;
use protocols::{DeviceTime, TimeMark, TimeScale};

use crate::config::{ClockConfig, PpsPairing, Timestamps};

mod fit;

use fit::{LineFit, Predicted};

/// Microseconds from TAI to GPS time (GPS = TAI − 19 s), for every count of GPS stamps.
pub const GPS_MINUS_TAI_US: i64 = -19_000_000;

/// How a frame's time was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeBasis {
    /// The device's own time stamp, taken as UTC (nothing measures it).
    Device,
    /// The device's time stamp, corrected by its fitted drift against UTC.
    DeviceFitted,
    /// The receive time, taken as UTC (no time source).
    Receive,
    /// The receive time, corrected by the host clock model.
    ReceiveMeasured,
}

impl TimeBasis {
    /// A short name for reports.
    pub fn name(self) -> &'static str {
        match self {
            TimeBasis::Device => "device",
            TimeBasis::DeviceFitted => "device-fitted",
            TimeBasis::Receive => "receive",
            TimeBasis::ReceiveMeasured => "receive-measured",
        }
    }
}

/// A frame's UTC time and its 1σ uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamp {
    /// The instant, UTC (an instant inside a leap second has `sod ≥ 86400`).
    pub utc: Utc,
    /// Continuous seconds since the clock's epoch (for differences and windows).
    pub t: f64,
    /// 1σ of `utc` against true UTC, seconds.
    pub sigma_s: f64,
    /// How it was obtained.
    pub basis: TimeBasis,
}

/// A [`Stamp`] without its UTC instant ([`Clock::seconds`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seconds {
    /// Continuous seconds since the clock's epoch.
    pub t: f64,
    /// 1σ against true UTC, seconds.
    pub sigma_s: f64,
    /// How it was obtained.
    pub basis: TimeBasis,
}

/// Why a frame could not be placed in time.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ClockError {
    /// Neither a device time nor a receive time.
    #[error("frame has neither a device time stamp nor a receive time")]
    NoTime,
    /// The time is outside what the leap-second table or calendar can express.
    #[error("time cannot be converted: {0}")]
    Convert(String),
}

/// The clock-related settings of one source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceClock {
    /// Which time stamps place its frames.
    pub timestamps: Timestamps,
    /// Fixed delay from sample to reception, seconds.
    pub latency_s: f64,
    /// For a time source: 1σ of one mark, seconds.
    pub mark_sigma_s: f64,
    /// For a time source: delay from the labelled instant to reception, seconds.
    pub mark_latency_s: f64,
    /// For a time source with PPS: which pulse a mark labels.
    pub pps: Option<PpsPairing>,
}

/// The clock model of a rig: one host clock and one device clock per source.
#[derive(Debug, Clone)]
pub struct Clock {
    leaps: LeapTable,
    /// σT where nothing measures the clock (`[errors] clock_s`).
    clock_s: f64,
    sources: Vec<SourceClock>,
    /// The epoch of the continuous count.
    epoch: Option<Utc>,
    /// The epoch's TAI split, when it is a valid instant (saves two of the four leap-table
    /// conversions per frame).
    origin: Option<TaiOrigin>,
    /// The UTC day of the latest conversion from `origin` (see
    /// [`LeapTable::seconds_since_on`]); reset with the table.
    day: Option<UtcDay>,
    /// The UTC day of the latest POSIX µs time stamp converted from `origin` (see
    /// [`LeapTable::posix_seconds_since_on`]); reset with the table.
    posix_day: Option<PosixDay>,
    /// The UTC day of the latest conversion back to UTC ([`LeapTable::add_to_on`]; a
    /// `Cell`, as [`Clock::utc_at`] takes `&self`); reset with the table.
    utc_day: Cell<Option<UtcDay>>,
    /// UTC − host (s) against host time (continuous s).
    host: LineFit,
    /// Per source: device − UTC (s) against device time (continuous s).
    devices: Vec<LineFit>,
    /// Per time source: the host time of the latest PPS edge, and the one before.
    pps_edges: Vec<[Option<f64>; 2]>,
    marks: u64,
    marks_rejected: u64,
}

impl Clock {
    /// A model for `sources` (in configuration order).
    pub fn new(
        leaps: LeapTable,
        cfg: ClockConfig,
        clock_s: f64,
        sources: Vec<SourceClock>,
    ) -> Self {
        let n = sources.len();
        // The host fit's point accuracy is that of the marks; the coarsest one bounds it.
        let mark_sigma = sources
            .iter()
            .map(|s| s.mark_sigma_s)
            .fold(0.0f64, f64::max)
            .max(1e-9);
        Clock {
            leaps,
            clock_s,
            epoch: None,
            origin: None,
            day: None,
            posix_day: None,
            utc_day: Cell::new(None),
            host: LineFit::new(cfg.fit_span_s, cfg.outlier_s, mark_sigma),
            devices: (0..n)
                .map(|_| LineFit::new(cfg.fit_span_s, cfg.outlier_s, 1e-6))
                .collect(),
            pps_edges: vec![[None, None]; n],
            sources,
            marks: 0,
            marks_rejected: 0,
        }
    }

    /// Whether some time source has measured the host clock.
    pub fn measured(&self) -> bool {
        !self.host.is_empty()
    }

    /// Time marks taken and rejected (as outliers) so far.
    pub fn mark_counts(&self) -> (u64, u64) {
        (self.marks, self.marks_rejected)
    }

    /// Steps of a clock (host or device) the model has followed so far: times a fit was
    /// restarted because `STEP_POINTS` (5) consecutive points refused as outliers agreed.
    pub fn steps(&self) -> u64 {
        self.devices
            .iter()
            .fold(self.host.steps, |n, d| n.saturating_add(d.steps))
    }

    /// The leap-second table in use.
    pub fn leaps(&self) -> &LeapTable {
        &self.leaps
    }

    /// Takes a reloaded leap-second table when it extends the one in use (the same steps,
    /// perhaps more after them, perhaps a later expiry), so every time already counted keeps
    /// its value. A table that rewrites past steps is not taken; returns whether it was.
    pub fn extend_leaps(&mut self, leaps: &LeapTable) -> bool {
        if !leaps.entries().starts_with(self.leaps.entries()) {
            return false;
        }
        self.leaps = leaps.clone();
        // The epoch's TAI split is recomputed against the new table (same value, by the above).
        self.origin = self.epoch.and_then(|e| self.leaps.origin(e).ok());
        // A new step may end the day in use with a leap second: its length is read again.
        self.day = None;
        self.posix_day = None;
        self.utc_day.set(None);
        true
    }

    fn conv<T>(r: Result<T, fusion::Error>) -> Result<T, ClockError> {
        r.map_err(|e| ClockError::Convert(e.to_string()))
    }

    /// Continuous seconds of `u` since the epoch (set by the first call).
    fn cont(&mut self, u: Utc) -> Result<f64, ClockError> {
        let epoch = match self.epoch {
            Some(e) => e,
            None => {
                self.origin = self.leaps.origin(u).ok();
                *self.epoch.insert(u)
            }
        };
        match &self.origin {
            Some(o) => Self::conv(self.leaps.seconds_since_on(o, u, &mut self.day)),
            // An epoch that is no valid instant: the conversion's own error.
            None => Self::conv(self.leaps.seconds_between(epoch, u)),
        }
    }

    /// The UTC instant `t` continuous seconds after the epoch.
    pub fn utc_at(&self, t: f64) -> Result<Utc, ClockError> {
        let epoch = self.epoch.ok_or(ClockError::NoTime)?;
        match &self.origin {
            Some(o) => {
                let mut day = self.utc_day.get();
                let u = self.leaps.add_to_on(o, t, &mut day);
                self.utc_day.set(day);
                Self::conv(u)
            }
            None => Self::conv(self.leaps.add_seconds(epoch, t)),
        }
    }

    /// Continuous seconds of a host POSIX µs time stamp.
    #[inline(always)]
    fn host_cont(&mut self, posix_us: i64) -> Result<f64, ClockError> {
        self.posix_cont(posix_us, false)
    }

    /// Continuous seconds of POSIX µs `micros` (`leap`: inside 23:59:60, see
    /// [`Utc::from_posix_micros`]): `cont` of it, with the day kept for the next.
    #[inline(always)]
    fn posix_cont(&mut self, micros: i64, leap: bool) -> Result<f64, ClockError> {
        if let (false, Some(o)) = (leap, &self.origin) {
            return Self::conv(
                self.leaps
                    .posix_seconds_since_on(o, micros, &mut self.posix_day),
            );
        }
        let u = Self::conv(Utc::from_posix_micros(micros, leap))?;
        self.cont(u)
    }

    /// Continuous seconds of a device time stamp.
    fn device_cont(&mut self, d: &DeviceTime) -> Result<f64, ClockError> {
        match d.scale {
            TimeScale::Utc => self.posix_cont(d.micros, d.leap),
            _ => {
                // Counted from 1970-01-01T00:00:00 on that scale. Split the TAI count into
                // day and µs (exact), then let the leap table place it: 0h UTC of that day
                // is TAI − UTC (of the UTC day) later on the TAI count, and `add_seconds`
                // walks across the day boundary and into 23:59:60 when the instant lies
                // past it (TAI − UTC of the TAI day is wrong there: in the last TAI − UTC
                // seconds of a UTC day that ends in a leap second, and inside that second).
                const DAY_US: i64 = 86_400_000_000;
                let shift_us = if d.scale == TimeScale::Gps {
                    -GPS_MINUS_TAI_US
                } else {
                    0
                };
                let tai_us = d.micros.saturating_add(shift_us);
                let day0 = Utc {
                    mjd: tai_us.div_euclid(DAY_US) + 40_587,
                    sod: 0.0,
                };
                let dat = Self::conv(self.leaps.tai_minus_utc(day0.mjd))?;
                let dt = tai_us.rem_euclid(DAY_US) as f64 * 1e-6 - dat;
                let u = Self::conv(self.leaps.add_seconds(day0, dt))?;
                self.cont(u)
            }
        }
    }

    /// Records a PPS edge seen by the host at `host_us` (POSIX µs) for time source `src`.
    pub fn handle_pps(&mut self, src: usize, host_us: i64) -> Result<(), ClockError> {
        let t = self.host_cont(host_us)?;
        if let Some(e) = self.pps_edges.get_mut(src) {
            *e = [Some(t), e[0]];
        }
        Ok(())
    }

    /// A time mark from time source `src`, received at `receive_us` (host POSIX µs; `None`
    /// in a raw capture, where the mark cannot measure anything). Returns the measured
    /// UTC − host offset when it was taken.
    pub fn handle_mark(
        &mut self,
        src: usize,
        receive_us: Option<i64>,
        mark: &TimeMark,
    ) -> Result<Option<f64>, ClockError> {
        if !mark.valid {
            return Ok(None);
        }
        let Some(r) = receive_us else {
            return Ok(None);
        };
        let sc = self.sources.get(src).copied();
        let u = Self::conv(Utc::from_calendar(
            mark.year,
            mark.month,
            mark.day,
            mark.second_of_day,
        ))?;
        let utc = self.cont(u)?;
        let host = match sc.and_then(|s| s.pps) {
            Some(pairing) => {
                let edges = self.pps_edges.get(src).copied().unwrap_or([None, None]);
                // Before: the sentence follows the pulse it labels (the latest edge); After:
                // it labels the next pulse, so the edge it names has not come yet and the
                // pairing is made when it does — here approximated by the latest edge + 1 s.
                match (pairing, edges[0]) {
                    (PpsPairing::Before, Some(e)) => e,
                    (PpsPairing::After, Some(e)) => e + 1.0,
                    (_, None) => self.host_cont(r)? - sc.map_or(0.0, |s| s.mark_latency_s),
                }
            }
            None => self.host_cont(r)? - sc.map_or(0.0, |s| s.mark_latency_s),
        };
        self.marks += 1;
        if self.host.add(host, utc - host) {
            Ok(Some(utc - host))
        } else {
            self.marks_rejected += 1;
            Ok(None)
        }
    }

    /// The UTC time of a frame of source `src` with device time `device` and receive time
    /// `receive_us` (host POSIX µs).
    pub fn stamp(
        &mut self,
        src: usize,
        receive_us: Option<i64>,
        device: Option<DeviceTime>,
    ) -> Result<Stamp, ClockError> {
        let s = self.seconds(src, receive_us, device)?;
        // `utc_at`, its day kept in place (no copy in and out of the cell).
        let utc = match &self.origin {
            Some(o) => Self::conv(self.leaps.add_to_on(o, s.t, self.utc_day.get_mut()))?,
            None => self.utc_at(s.t)?,
        };
        Ok(Stamp {
            utc,
            t: s.t,
            sigma_s: s.sigma_s,
            basis: s.basis,
        })
    }

    /// [`Clock::stamp`] without the UTC instant: what an inclinometer sample needs (its
    /// continuous seconds place it in a window; the conversion back to UTC was a third of
    /// the clock's cost at 100 Hz). Errors as `stamp`, and a time that is not finite.
    #[inline(always)]
    pub fn seconds(
        &mut self,
        src: usize,
        receive_us: Option<i64>,
        device: Option<DeviceTime>,
    ) -> Result<Seconds, ClockError> {
        let s = self.seconds_unchecked(src, receive_us, device)?;
        if s.t.is_finite() {
            Ok(s)
        } else {
            Err(ClockError::NoTime)
        }
    }

    #[inline(always)]
    fn seconds_unchecked(
        &mut self,
        src: usize,
        receive_us: Option<i64>,
        device: Option<DeviceTime>,
    ) -> Result<Seconds, ClockError> {
        let sc = self.sources.get(src).copied();
        let latency = sc.map_or(0.0, |s| s.latency_s);
        let use_device = sc.is_none_or(|s| s.timestamps == Timestamps::Device);
        let device = if use_device { device } else { None };
        // UTC of the receive instant, when there is one.
        let received = match receive_us {
            Some(r) => {
                let h = self.host_cont(r)? - latency;
                Some(match self.host.predict(h) {
                    Some(p) => (h + p.y, p.sigma, true),
                    None => (h, self.clock_s, false),
                })
            }
            None => None,
        };
        match (device, received) {
            (Some(d), rec) => {
                let x = self.device_cont(&d)?;
                let fit = self.devices.get_mut(src);
                match (rec, fit) {
                    (Some((u, su, true)), Some(fit)) => {
                        fit.add(x, x - u);
                        // `add` keeps the line current; its prediction at x is the error.
                        let p = fit.predict(x).unwrap_or(Predicted { y: 0.0, sigma: su });
                        let t = x - p.y;
                        Ok(Seconds {
                            t,
                            sigma_s: (p.sigma * p.sigma + su * su).sqrt(),
                            basis: TimeBasis::DeviceFitted,
                        })
                    }
                    _ => Ok(Seconds {
                        t: x,
                        sigma_s: self.clock_s,
                        basis: TimeBasis::Device,
                    }),
                }
            }
            (None, Some((u, su, measured))) => Ok(Seconds {
                t: u,
                sigma_s: if measured { su } else { self.clock_s },
                basis: if measured {
                    TimeBasis::ReceiveMeasured
                } else {
                    TimeBasis::Receive
                },
            }),
            (None, None) => Err(ClockError::NoTime),
        }
    }

    /// [`Clock::seconds`]'s continuous seconds alone: what an inclinometer sample needs (they
    /// place it in a window), without its σ and basis. The same value and errors.
    #[inline]
    pub fn seconds_t(
        &mut self,
        src: usize,
        receive_us: Option<i64>,
        device: Option<DeviceTime>,
    ) -> Result<f64, ClockError> {
        let sc = self.sources.get(src);
        let use_device = sc.is_none_or(|s| s.timestamps == Timestamps::Device);
        match (receive_us, device.filter(|_| use_device)) {
            // A receive time only: `seconds_unchecked`'s receive path without σ.
            (Some(r), None) => {
                let latency = sc.map_or(0.0, |s| s.latency_s);
                let h = self.host_cont(r)? - latency;
                let t = match self.host.predict_y(h) {
                    Some(y) => h + y,
                    None => h,
                };
                if t.is_finite() {
                    Ok(t)
                } else {
                    Err(ClockError::NoTime)
                }
            }
            _ => self.seconds(src, receive_us, device).map(|s| s.t),
        }
    }

    /// Continuous seconds of a UTC instant on this clock's count (for windows).
    pub fn seconds_of(&mut self, u: Utc) -> Result<f64, ClockError> {
        self.cont(u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PpsPairing;

    fn src(ts: Timestamps, pps: Option<PpsPairing>) -> SourceClock {
        SourceClock {
            timestamps: ts,
            latency_s: 0.0,
            mark_sigma_s: 1e-3,
            mark_latency_s: 0.0,
            pps,
        }
    }

    /// The kept line is the line of the current points: after every step of a run of
    /// points (outliers, a step restart, points leaving the span) a prediction equals that
    /// of the same fit with nothing kept.
    #[test]
    fn kept_line_follows_the_points() {
        let mut f = LineFit::new(20.0, 0.01, 1e-6);
        let mut x = 0.0;
        for i in 0..200u32 {
            x += 0.5 + f64::from(i % 3) * 0.25;
            // A slope, jitter, an outlier every 17th point and a step at point 120.
            let jitter = f64::from((i * 7919) % 13) * 1e-4;
            let y = 2e-5 * x
                + jitter
                + if i % 17 == 5 { 0.5 } else { 0.0 }
                + if i >= 120 { 0.2 } else { 0.0 };
            f.add(x, y);
            for probe in [x - 3.0, x, x + 0.7] {
                let fresh = LineFit {
                    line: Cell::new(None),
                    ..f.clone()
                };
                assert_eq!(f.predict(probe), fresh.predict(probe), "point {i}");
            }
        }
        assert!(f.steps >= 1, "the step restarted the fit");
    }

    fn clock(n: usize) -> Clock {
        Clock::new(
            LeapTable::builtin(),
            ClockConfig::default(),
            0.5,
            vec![src(Timestamps::Device, None); n],
        )
    }

    // 2024-06-15T13:45:30Z = 1718459130 POSIX (the J1939 worked frame of the protocol notes).
    const T0: i64 = 1_718_459_130;

    fn mark_at(posix_s: f64) -> TimeMark {
        let day = (posix_s / 86400.0).floor();
        let sod = posix_s - day * 86400.0;
        // 1718409600 = 2024-06-15T00:00:00Z.
        assert_eq!(day as i64 * 86400, 1_718_409_600);
        TimeMark {
            year: 2024,
            month: 6,
            day: 15,
            second_of_day: sod,
            valid: true,
        }
    }

    #[test]
    fn no_time_source_uses_clock_s() {
        let mut c = clock(1);
        let d = DeviceTime {
            scale: TimeScale::Utc,
            micros: T0 * 1_000_000 + 250_000,
            leap: false,
        };
        let s = c.stamp(0, Some(T0 * 1_000_000), Some(d)).expect("stamp");
        assert_eq!(s.basis, TimeBasis::Device);
        assert_eq!(s.sigma_s, 0.5);
        assert_eq!(s.utc.to_posix_micros(), (T0 * 1_000_000 + 250_000, false));
        let s = c.stamp(0, Some(T0 * 1_000_000), None).expect("stamp");
        assert_eq!(s.basis, TimeBasis::Receive);
        assert!(c.stamp(0, None, None).is_err());
    }

    #[test]
    fn host_offset_and_rate_are_fitted() {
        // Host clock 0.3 s behind UTC and running 50 ppm slow; marks once a second.
        let mut c = clock(2);
        let (off, rate) = (0.3, -50e-6);
        for k in 0..120 {
            let utc = T0 as f64 + k as f64;
            let host = utc - off - rate * k as f64;
            let r = (host * 1e6).round() as i64;
            c.handle_mark(1, Some(r), &mark_at(utc)).expect("mark");
        }
        assert!(c.measured());
        // A frame received at host time for UTC T0 + 150 (30 s past the last mark).
        let k = 150.0;
        let host = T0 as f64 + k - off - rate * k;
        let s = c
            .stamp(0, Some((host * 1e6).round() as i64), None)
            .expect("stamp");
        assert_eq!(s.basis, TimeBasis::ReceiveMeasured);
        let (us, _) = s.utc.to_posix_micros();
        assert!((us - (T0 + 150) * 1_000_000).abs() <= 2, "{us}");
        // Marks are consistent to 1 µs: the model σ is the configured mark σ over √n-ish.
        assert!(s.sigma_s < 1e-3 && s.sigma_s > 1e-5, "{}", s.sigma_s);
    }

    #[test]
    fn drifting_device_clock_is_fitted_against_receive_times() {
        // Host = UTC (marks say so); the device clock runs 2 s ahead and gains 100 ppm.
        let mut c = clock(2);
        for k in 0..600 {
            let utc = T0 as f64 + k as f64;
            c.handle_mark(1, Some((utc * 1e6) as i64), &mark_at(utc))
                .expect("mark");
        }
        let mut last = None;
        for k in 0..3000 {
            let utc = T0 as f64 + 0.2 * k as f64;
            let dev = utc + 2.0 + 100e-6 * (0.2 * k as f64);
            // Receive jitter ±2 ms, deterministic.
            let jitter = 0.002 * (((k * 7919) % 1000) as f64 / 500.0 - 1.0);
            let d = DeviceTime {
                scale: TimeScale::Utc,
                micros: (dev * 1e6).round() as i64,
                leap: false,
            };
            let s = c
                .stamp(0, Some(((utc + jitter) * 1e6).round() as i64), Some(d))
                .expect("stamp");
            last = Some((s, utc));
        }
        let (s, utc) = last.expect("frames");
        assert_eq!(s.basis, TimeBasis::DeviceFitted);
        let err = s.utc.to_posix_micros().0 as f64 * 1e-6 - utc;
        // 2.0 s offset and 0.06 s of drift removed to within the jitter averaged down.
        assert!(err.abs() < 1e-3, "{err}");
        assert!(s.sigma_s < 1e-3, "{}", s.sigma_s);
    }

    #[test]
    fn outlier_marks_are_rejected() {
        let mut c = clock(2);
        for k in 0..10 {
            let utc = T0 as f64 + k as f64;
            c.handle_mark(1, Some((utc * 1e6) as i64), &mark_at(utc))
                .expect("mark");
        }
        // A mark 3 s wrong.
        let utc = T0 as f64 + 10.0;
        let taken = c
            .handle_mark(1, Some((utc * 1e6) as i64), &mark_at(utc + 3.0))
            .expect("mark");
        assert_eq!(taken, None);
        assert_eq!(c.mark_counts(), (11, 1));
    }

    #[test]
    fn host_fit_restarts_after_a_sustained_step() {
        // 60 marks with the host 0.3 s behind UTC, then it is stepped 1 s (> outlier_s =
        // 0.5 s): UTC − host = 1.3 s from mark 60 on.
        let mut c = clock(2);
        let off = |k: i64| if k < 60 { 0.3 } else { 1.3 };
        let mut taken = Vec::new();
        for k in 0..80 {
            let utc = T0 as f64 + k as f64;
            let host = ((utc - off(k)) * 1e6).round() as i64;
            taken.push(c.handle_mark(1, Some(host), &mark_at(utc)).expect("mark"));
        }
        // Marks 60–63 refused; the fifth agreeing one (64) restarts the fit and is taken.
        assert!(taken[..60].iter().all(Option::is_some));
        assert!(taken[60..64].iter().all(Option::is_none), "{taken:?}");
        for t in &taken[64..] {
            let t = t.expect("taken after the step");
            assert!((t - 1.3).abs() < 1e-6, "{t}");
        }
        assert_eq!(c.mark_counts(), (80, 4));
        assert_eq!(c.steps(), 1);
        // A frame received now is placed with the new offset.
        let host = T0 as f64 + 80.0 - 1.3;
        let s = c
            .stamp(0, Some((host * 1e6).round() as i64), None)
            .expect("stamp");
        let err = s.utc.to_posix_micros().0 - (T0 + 80) * 1_000_000;
        assert!(err.abs() <= 2, "{err} µs");
    }

    #[test]
    fn wrong_marks_that_do_not_agree_or_last_do_not_restart_the_fit() {
        let mut c = clock(2);
        let mut feed = |k: i64, wrong_s: f64| {
            let utc = T0 as f64 + k as f64;
            c.handle_mark(1, Some((utc * 1e6) as i64), &mark_at(utc + wrong_s))
                .expect("mark")
        };
        for k in 0..20 {
            assert!(feed(k, 0.0).is_some());
        }
        // Four marks 3 s wrong, then a good one: the run is broken.
        for k in 20..24 {
            assert!(feed(k, 3.0).is_none());
        }
        assert!(feed(24, 0.0).is_some());
        // Eight wrong marks alternating ±3 s: no five of them agree within 0.5 s.
        for k in 25..33 {
            let w = if k % 2 == 0 { 3.0 } else { -3.0 };
            assert!(feed(k, w).is_none(), "{k}");
        }
        assert!(feed(33, 0.0).is_some());
        assert_eq!(c.steps(), 0);
        assert_eq!(c.mark_counts(), (34, 12));
    }

    #[test]
    fn leap_second_frames_are_not_shifted() {
        // 2016-12-31T23:59:60.5: POSIX 1483228800.5 with the leap flag (DeviceTime docs).
        let mut c = clock(1);
        let before = DeviceTime {
            scale: TimeScale::Utc,
            micros: 1_483_228_799_500_000,
            leap: false,
        };
        let inside = DeviceTime {
            scale: TimeScale::Utc,
            micros: 1_483_228_800_500_000,
            leap: true,
        };
        let after = DeviceTime {
            scale: TimeScale::Utc,
            micros: 1_483_228_800_500_000,
            leap: false,
        };
        let a = c.stamp(0, None, Some(before)).expect("a");
        let b = c.stamp(0, None, Some(inside)).expect("b");
        let d = c.stamp(0, None, Some(after)).expect("d");
        // Inside the leap second: one SI second after 23:59:59.5, named 23:59:60.5.
        assert!((b.t - a.t - 1.0).abs() < 1e-9);
        assert!((b.utc.sod - 86_400.5).abs() < 1e-9, "{:?}", b.utc);
        // 00:00:00.5 is two SI seconds after 23:59:59.5.
        assert!((d.t - a.t - 2.0).abs() < 1e-9);
    }

    #[test]
    fn tai_and_gps_stamps_near_a_leap_second_use_the_utc_day() {
        // Leap_Second.dat: TAI − UTC = 36 s through 2016-12-31 (23:59:60 included), 37 s
        // from 2017-01-01; GPS = TAI − 19 s. POSIX 1483228800 = 2017-01-01T00:00:00Z, so
        // UTC 2016-12-31 `sod` has TAI count 1483228800 − 86400 + sod + 36 (sod ≤ 86401).
        let dec31_tai = |sod: f64| 1_483_142_400.0 + sod + 36.0;
        let cases = [
            // (TAI count, s; expected MJD, sod)
            (dec31_tai(86_363.5), 57_753, 86_363.5), // 23:59:23.5: TAI day still Dec 31
            (dec31_tai(86_364.5), 57_753, 86_364.5), // 23:59:24.5: TAI day already Jan 1
            (dec31_tai(86_399.5), 57_753, 86_399.5), // 23:59:59.5
            (dec31_tai(86_400.5), 57_753, 86_400.5), // 23:59:60.5
            (1_483_228_800.5 + 37.0, 57_754, 0.5),   // 2017-01-01T00:00:00.5
        ];
        for scale in [TimeScale::Tai, TimeScale::Gps] {
            let mut c = clock(1);
            let shift = if scale == TimeScale::Gps { -19.0 } else { 0.0 };
            for (tai, mjd, sod) in cases {
                let d = DeviceTime {
                    scale,
                    micros: ((tai + shift) * 1e6).round() as i64,
                    leap: false,
                };
                let s = c.stamp(0, None, Some(d)).expect("stamp");
                assert_eq!(s.utc.mjd, mjd, "{scale:?} {tai}: {:?}", s.utc);
                assert!(
                    (s.utc.sod - sod).abs() < 1e-6,
                    "{scale:?} {tai}: {:?}",
                    s.utc
                );
            }
        }
    }

    #[test]
    fn pps_marks_use_the_edge() {
        let mut c = Clock::new(
            LeapTable::builtin(),
            ClockConfig::default(),
            0.5,
            vec![
                src(Timestamps::Device, None),
                src(Timestamps::Device, Some(PpsPairing::Before)),
            ],
        );
        // Host 0.1 s behind UTC; the sentence arrives 0.4 s after the pulse it labels.
        for k in 0..5 {
            let utc = T0 as f64 + k as f64;
            let edge = utc - 0.1;
            c.handle_pps(1, (edge * 1e6).round() as i64).expect("pps");
            let off = c
                .handle_mark(1, Some(((edge + 0.4) * 1e6).round() as i64), &mark_at(utc))
                .expect("mark")
                .expect("taken");
            assert!((off - 0.1).abs() < 1e-6, "{off}");
        }
    }
}
