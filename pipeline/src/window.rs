//! Window contents and motion detection.
//!
//! A static rig's Earth-fixed tracker attitude and its tilt are constant; motion shows as a
//! trend across the window. Per axis, the least-squares slope of the residuals against time
//! gives the change over the window and its σ from the noise the window itself shows (the
//! detrended scatter: a t-test of the slope). The configured spec is not used as the noise:
//! about the boresight it is several times the real scatter (σb ≫ σc), and a slow turn in
//! azimuth at the zenith would hide under it. A change beyond `motion_sigma` σ and above the
//! floor is motion; the floor keeps noise-free data (σ → 0) from tripping on rounding.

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
}

impl Closed {
    /// Time of the first and last frame.
    pub fn span(&self) -> Option<(f64, f64)> {
        Some((self.frames.first()?.t, self.frames.last()?.t))
    }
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
    let tm = pts.iter().map(|p| p.0).sum::<f64>() / nf;
    let ym = pts.iter().map(|p| p.1).sum::<f64>() / nf;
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
    let (t0, t1) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.0), b.max(p.0))
        });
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
}
