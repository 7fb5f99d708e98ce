//! Window contents and motion detection.
//!
//! A static rig's Earth-fixed tracker attitude and its tilt are constant; motion shows as a
//! trend across the window. Per axis, the least-squares slope of the residuals against time
//! gives the change over the window and its σ from the noise the window itself shows (the
//! detrended scatter: a t-test of the slope). The configured spec is not used as the noise:
//! about the boresight it is several times the real scatter (σb ≫ σc), and a slow turn in
//! azimuth at the zenith would hide under it. A change beyond `motion_sigma` σ and above the
//! floor is motion; the floor keeps noise-free data (σ → 0) from tripping on rounding.
//!
//! Before any of that the tilt samples are screened ([`screen_tilt`]): a J1939 SSI2 frame
//! carries no checksum, so one flipped bit decodes as a valid angle up to ~250° off, and one
//! such sample in a mean of a thousand moves it by 0.25° and its scatter by degrees. Per
//! source and axis the location is the median and the scale 1.4826 × the median absolute
//! deviation (the normal σ, 50 % breakdown); samples beyond [`TILT_GATE_K`] of it (never
//! closer than [`TILT_GATE_FLOOR_ARCSEC`]) are left out and counted. Isolated outliers are
//! corruption; a run of them is the rig moving (docs/robustness.md).

use fusion::Utc;

use crate::clock::TimeBasis;

/// One tracker frame, timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Source index.
    pub source: usize,
    /// Continuous seconds on the clock's count.
    pub t: f64,
    /// UTC.
    pub utc: Utc,
    /// 1σ of the time, s.
    pub sigma_t: f64,
    /// How it was timed.
    pub basis: TimeBasis,
    /// Quaternion w, x, y, z as reported (`C_s^i`).
    pub q: [f64; 4],
}

/// A tracker frame left out before the solve, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dropped {
    /// Source index.
    pub source: usize,
    /// `invalid` (the tracker's flag) or `bad-quaternion`.
    pub reason: &'static str,
}

/// One tilt sample, timed and converted to the body roll and pitch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Source index.
    pub source: usize,
    /// Continuous seconds on the clock's count.
    pub t: f64,
    /// Body tilt.
    pub tilt: fusion::tilt::Tilt,
    /// The unit specific force of the sample (what the window average sums).
    pub force: nalgebra::Vector3<f64>,
    /// Flagged degraded by the sender.
    pub degraded: bool,
}

/// A closed window waiting for its tilt samples.
#[derive(Debug, Clone, Default)]
pub struct Closed {
    /// Usable frames, in time order.
    pub frames: Vec<Frame>,
    /// Frames dropped before the solve.
    pub dropped: Vec<Dropped>,
    /// Closed at the end of the recording, shorter than configured.
    pub partial: bool,
    /// The geodetic reference of the window: the mean of the GGA positions received while
    /// it was open (`[site] gga_reference`), else the last one before it.
    pub reference: Option<crate::gravity::Reference>,
    /// The air measured while it was open (when a FIX reports its air: a meteo source or
    /// `[refraction] model = "erfa"`).
    pub air: Option<crate::air::WindowAir>,
}

impl Closed {
    /// Time of the first and last frame.
    pub fn span(&self) -> Option<(f64, f64)> {
        Some((self.frames.first()?.t, self.frames.last()?.t))
    }
}

/// Tilt samples of a window whose per-axis median is its swing reference.
pub const TURN_REF_SAMPLES: usize = 5;

/// Consecutive tilt samples beyond `[session] turn_tilt_deg` that make a turn: a swing that
/// persists (a quarter of a second at 20 Hz), not one sample. Corrupt samples are isolated
/// (one in ~250 at one flipped byte in 1500): five in a row is ~1e-12.
pub const TURN_PERSIST_SAMPLES: usize = 5;

/// The tilt outlier gate in robust σ (1.4826 × MAD): an honest Gaussian sample lies beyond
/// 6σ with probability 2e-9 (one in ~7 years of 20 Hz samples), so only corruption is lost.
pub const TILT_GATE_K: f64 = 6.0;

/// The gate is never closer than this, arcsec: noise-free or quantised data (MAD 0, an SSI2
/// step is 0.11″) keeps every honest sample; a corrupt sample within it moves a mean of N
/// samples by less than 10″/N.
pub const TILT_GATE_FLOOR_ARCSEC: f64 = 10.0;

/// The median of `v` (reordered; the mean of the middle two for an even length; 0 if empty).
pub fn median(v: &mut [f64]) -> f64 {
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    let (_, &mut hi, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return hi;
    }
    let lo = v[..n / 2].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    0.5 * (lo + hi)
}

/// `f64::total_cmp`'s order as an integer's (the same transform of the bits it compares), so
/// a selection compares with one instruction instead of two conversions per comparison.
fn order_key(x: f64) -> i64 {
    let b = x.to_bits() as i64;
    b ^ (((b >> 63) as u64) >> 1) as i64
}

/// Inverse of [`order_key`] (the transform is its own inverse: it keeps the sign bit).
fn from_order_key(k: i64) -> f64 {
    f64::from_bits((k ^ (((k >> 63) as u64) >> 1) as i64) as u64)
}

/// [`median`] of values given as their [`order_key`]s: the same order, so the same result.
fn median_of_keys(v: &mut [i64]) -> f64 {
    let n = v.len();
    if n == 0 {
        return 0.0;
    }
    let (_, &mut hi, _) = v.select_nth_unstable(n / 2);
    let hi = from_order_key(hi);
    if n % 2 == 1 {
        return hi;
    }
    // The lower half's largest, by its key: `f64::max`'s answer unless that is a NaN (a
    // half of negative NaNs, which `f64::max` passes over).
    let lo = from_order_key(v[..n / 2].iter().copied().max().unwrap_or(i64::MIN));
    let lo = if lo.is_nan() {
        v[..n / 2]
            .iter()
            .map(|&k| from_order_key(k))
            .fold(f64::NEG_INFINITY, f64::max)
    } else {
        lo
    };
    0.5 * (lo + hi)
}

/// The robust location and scale of `v`: the median and 1.4826 × the median absolute
/// deviation (the σ of a normal sample).
pub fn median_mad(v: &[f64]) -> (f64, f64) {
    let mut w: Vec<i64> = v.iter().map(|&x| order_key(x)).collect();
    let m = median_of_keys(&mut w);
    for (k, x) in w.iter_mut().zip(v) {
        *k = order_key((x - m).abs());
    }
    (m, 1.4826 * median_of_keys(&mut w))
}

/// What [`screen_tilt`] found in a window's tilt samples.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TiltScreen {
    /// Indices (into the window's samples) of the samples left out, ascending.
    pub rejected: Vec<usize>,
    /// Per source index, how many were left out.
    pub per_source: Vec<usize>,
    /// The longest run of consecutive rejected samples of one source, and that source.
    pub longest_run: (usize, usize),
    /// The largest gate used, radians (for a report).
    pub gate_rad: f64,
}

/// Screens a window's tilt samples for far outliers (the module doc): per source and axis
/// (roll, pitch), a sample farther than `max(TILT_GATE_K × 1.4826 MAD, floor)` from the
/// median is rejected. `sources` is how many sources there are (for `per_source`).
pub fn screen_tilt(samples: &[Sample], sources: usize, floor_rad: f64) -> TiltScreen {
    let mut out = TiltScreen {
        per_source: vec![0; sources],
        ..TiltScreen::default()
    };
    // The distinct sources (a handful), ascending.
    let mut ids: Vec<usize> = Vec::new();
    for s in samples {
        if ids.last() != Some(&s.source) && !ids.contains(&s.source) {
            ids.push(s.source);
        }
    }
    ids.sort_unstable();
    for src in ids {
        let mine: Vec<usize> = (0..samples.len())
            .filter(|&i| samples[i].source == src)
            .collect();
        let roll: Vec<f64> = mine.iter().map(|&i| samples[i].tilt.roll).collect();
        let pitch: Vec<f64> = mine.iter().map(|&i| samples[i].tilt.pitch).collect();
        let (mr, sr) = median_mad(&roll);
        let (mp, sp) = median_mad(&pitch);
        let (gr, gp) = (
            (TILT_GATE_K * sr).max(floor_rad),
            (TILT_GATE_K * sp).max(floor_rad),
        );
        out.gate_rad = out.gate_rad.max(gr).max(gp);
        let mut run = 0;
        for (k, &i) in mine.iter().enumerate() {
            if (roll[k] - mr).abs() > gr || (pitch[k] - mp).abs() > gp {
                out.rejected.push(i);
                if let Some(c) = out.per_source.get_mut(src) {
                    *c += 1;
                }
                run += 1;
                if run > out.longest_run.0 {
                    out.longest_run = (run, src);
                }
            } else {
                run = 0;
            }
        }
    }
    out.rejected.sort_unstable();
    out
}

/// Trend of one scalar series: its change over the span and the σ of that change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trend {
    /// slope × span.
    pub change: f64,
    /// σ of `change` from the noise level used.
    pub sigma: f64,
    /// The detrended scatter (sample standard deviation).
    pub scatter: f64,
}

/// Least-squares trend of `(t, y)` over its span, the noise being the detrended scatter
/// (`fallback` where that is not finite). `None` with fewer than 3 points or no spread.
pub fn trend(pts: &[(f64, f64)], fallback: f64) -> Option<Trend> {
    let n = pts.len();
    if n < 3 {
        return None;
    }
    let nf = n as f64;
    // Sums and span in one pass (the sums in the order `Iterator::sum` takes them; the span
    // by comparisons, which pass over a NaN as `f64::min` and `max` do, in fewer steps).
    let (mut st, mut sy, mut t0, mut t1) = (-0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY);
    for &(t, y) in pts {
        st += t;
        sy += y;
        if t < t0 {
            t0 = t;
        }
        if t > t1 {
            t1 = t;
        }
    }
    let (tm, ym) = (st / nf, sy / nf);
    let (mut sxx, mut sxy) = (0.0, 0.0);
    for &(t, y) in pts {
        sxx += (t - tm) * (t - tm);
        sxy += (t - tm) * (y - ym);
    }
    if sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    let rss: f64 = pts
        .iter()
        .map(|&(t, y)| (y - ym - slope * (t - tm)).powi(2))
        .sum();
    let scatter = (rss / (nf - 2.0)).sqrt();
    let span = t1 - t0;
    let noise = if scatter.is_finite() {
        scatter
    } else {
        fallback
    };
    Some(Trend {
        change: slope * span,
        sigma: noise * span / sxx.sqrt(),
        scatter,
    })
}

/// Whether a trend is motion: beyond `k` σ and above `floor` (same unit as the series).
pub fn is_motion(t: &Trend, k: f64, floor: f64) -> bool {
    t.change.abs() > (k * t.sigma).max(floor)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn static_series_is_not_motion_and_a_drift_is() {
        // ±1 alternating noise (σ = 1 exactly for even n) and no drift.
        let flat: Vec<_> = (0..100)
            .map(|i| (i as f64, if i % 2 == 0 { 1.0 } else { -1.0 }))
            .collect();
        let t = trend(&flat, f64::NAN).expect("trend");
        assert!(!is_motion(&t, 6.0, 0.0), "{t:?}");
        // The same noise plus a drift of 10 over the span: σ of the change is
        // 1 · 99 / √(Σ(t−t̄)²) = 99 / √83325 ≈ 0.34, so 10 is ~29σ.
        let drift: Vec<_> = flat
            .iter()
            .map(|&(t, y)| (t, y + 10.0 * t / 99.0))
            .collect();
        let d = trend(&drift, f64::NAN).expect("trend");
        assert!((d.change - 10.0).abs() < 0.5, "{d:?}");
        assert!(is_motion(&d, 6.0, 0.0));
        // A floor above the change suppresses it.
        assert!(!is_motion(&d, 6.0, 20.0));
        assert!(trend(&flat[..2], 1.0).is_none());
    }

    fn sample(source: usize, t: f64, roll_arcsec: f64, pitch_arcsec: f64) -> Sample {
        let tilt = fusion::tilt::Tilt {
            roll: roll_arcsec * fusion::units::ARCSEC,
            pitch: pitch_arcsec * fusion::units::ARCSEC,
        };
        Sample {
            source,
            t,
            tilt,
            force: tilt.specific_force(),
            degraded: false,
        }
    }

    #[test]
    fn median_and_mad() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut []), 0.0);
        // ±1 alternating: MAD 1, the normal σ 1.4826; one wild value changes neither.
        let mut v: Vec<f64> = (0..101)
            .map(|i| if i % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        v[7] = 1e6;
        let (m, s) = median_mad(&v);
        assert_eq!((m, s), (1.0, 0.0));
        v.pop();
        let (m, s) = median_mad(&v);
        assert!(m.abs() <= 1.0 && (s - 1.4826).abs() < 1e-12, "{m} {s}");
    }

    #[test]
    fn isolated_outliers_are_rejected_and_a_persistent_step_is_a_run() {
        let floor = TILT_GATE_FLOOR_ARCSEC * fusion::units::ARCSEC;
        // Two sources, ±20″ alternating noise; source 1 has two corrupt samples (3° and
        // 300″), source 0 none. An honest ±20″ sample is 1 robust σ (MAD 20″ × 1.4826).
        let mut s: Vec<Sample> = (0..400)
            .map(|i| {
                let n = if (i / 2) % 2 == 0 { 20.0 } else { -20.0 };
                sample(i % 2, i as f64 * 0.05, 100.0 + n, -50.0 - n)
            })
            .collect();
        s[11].tilt.roll += 3.0 * 3600.0 * fusion::units::ARCSEC;
        s[201].tilt.pitch += 300.0 * fusion::units::ARCSEC;
        let r = screen_tilt(&s, 3, floor);
        assert_eq!(r.rejected, vec![11, 201]);
        assert_eq!(r.per_source, vec![0, 2, 0]);
        assert_eq!(r.longest_run.0, 1);
        // The rig tilted by 1000″ for the last fifth: a run, not isolated samples (a smaller
        // step stays inside the gate, for the trend test to find).
        for x in s.iter_mut().skip(320) {
            x.tilt.roll += 1000.0 * fusion::units::ARCSEC;
        }
        let r = screen_tilt(&s, 2, floor);
        assert!(r.longest_run.0 >= 40, "{:?}", r.longest_run);
        // Noise-free samples one quantisation step apart are all kept (the floor).
        let q: Vec<Sample> = (0..50)
            .map(|i| sample(0, i as f64, 0.11 * (i % 2) as f64, 0.0))
            .collect();
        assert!(screen_tilt(&q, 1, floor).rejected.is_empty());
    }
}
