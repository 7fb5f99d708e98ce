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
    robust_scale(v, |&x| x, &mut Buckets::new(), &mut Vec::new()).0
}

/// [`median_mad`] of `x` over `v`, from [`Buckets`] where they apply (then true, and `b`
/// holds the buckets for [`Buckets::beyond`]), else by selection on all of the order keys.
fn robust_scale<T>(
    v: &[T],
    x: impl Fn(&T) -> f64 + Copy,
    b: &mut Buckets,
    keys: &mut Vec<i64>,
) -> ((f64, f64), bool) {
    if b.fill(v, x) {
        if let Some(r) = b.median_mad(v, x, keys) {
            return (r, true);
        }
    }
    keys.clear();
    keys.extend(v.iter().map(|t| order_key(x(t))));
    let m = median_of_keys(keys);
    keys.clear();
    keys.extend(v.iter().map(|t| order_key((x(t) - m).abs())));
    ((m, 1.4826 * median_of_keys(keys)), false)
}

/// The median as [`median_of_keys`] takes it, of a set whose ranks n/2 and (for an even n)
/// n/2 − 1 are ranks `r_hi` and `r_lo` of `keys`; of finite values (no NaN to pass over).
fn median_at(keys: &mut [i64], r_lo: usize, r_hi: usize) -> f64 {
    let (below, &mut hi, _) = keys.select_nth_unstable(r_hi);
    let hi = from_order_key(hi);
    if r_lo == r_hi {
        return hi;
    }
    let lo = from_order_key(below.iter().copied().max().unwrap_or(i64::MIN));
    0.5 * (lo + hi)
}

/// Buckets of [`Buckets`] (the index is a `u8`).
const BUCKETS: usize = 256;

/// Values strided through the input that place the buckets.
const GRID_SAMPLES: usize = 16;

/// Below this many values the selection on all of them is as cheap.
const BUCKETED_MIN: usize = 128;

/// The end of a bucket's chain.
const NO_POSITION: u32 = u32::MAX;

/// Equal-width buckets over the values' range: `(x − lo) · scale`, truncated; below 0 (and
/// a NaN) is bucket 0, beyond the last the last, so the first and last are unbounded.
#[derive(Debug, Clone, Copy, Default)]
struct Grid {
    lo: f64,
    scale: f64,
}

impl Grid {
    fn index(self, x: f64) -> usize {
        // `as u8` saturates: comparisons and a conversion, no branch.
        ((x - self.lo) * self.scale) as u8 as usize
    }
}

/// One axis's values in [`Grid`] buckets: the count per bucket and the chain of positions
/// in it, so that a median needs the values of a few buckets, not a selection over all.
///
/// A median and MAD of n ≈ 1200 values by `select_nth_unstable` on their keys take ~25
/// instructions per value, twice; one pass that buckets them takes ~18, and the rest looks
/// at a few dozen values. Why the answers are the selection's, bit for bit:
/// - The bucket is monotone in the value (in `total_cmp` order: −0 and +0 share one), so
///   the values of ranks n/2 (and n/2 − 1) are the ranks, less the count below, within
///   their bucket(s). An edge bucket there, and that path is not taken.
/// - The MAD is the median of |x − m|. With m in bucket jm, a value i buckets from it is
///   i − 1 to i + 1 widths from m (m's own bucket: 0 to 1), to within ~1e-13 width (the
///   grid's two roundings, relative to x − lo); |x − m| rounds monotonically. With
///   `inside(k)` the count within k buckets of jm, and k the least with `inside(k)` above
///   a rank r, more than r values lie within k + 1 widths and at most r nearer than k − 1:
///   the value of rank r is k − 1 to k + 1 widths out. Values 3 or more buckets nearer
///   (counted, not looked at) are below it, those 3 or more farther above it, both by a
///   width less the rounding; the rest, 5 buckets each side, are selected. Edge buckets in
///   that window, and that path is not taken.
struct Buckets {
    grid: Grid,
    count: [u32; BUCKETS],
    /// The latest position in each bucket, [`NO_POSITION`] for none.
    head: [u32; BUCKETS],
    /// Per position, the previous one in its bucket.
    next: Vec<u32>,
}

impl Buckets {
    fn new() -> Self {
        Buckets {
            grid: Grid::default(),
            count: [0; BUCKETS],
            head: [NO_POSITION; BUCKETS],
            next: Vec::new(),
        }
    }

    /// Sorts `x` of `v` into buckets over three times the middle 3/4 of a strided sample
    /// of the values (an outlier in it moves the grid little; values past the grid go to
    /// the edge buckets). False, and the buckets unusable, with too few values, no spread
    /// in the sample, or a value that is not finite (the selection's NaN rules apply).
    fn fill<T>(&mut self, v: &[T], x: impl Fn(&T) -> f64) -> bool {
        let n = v.len();
        if !(BUCKETED_MIN..NO_POSITION as usize).contains(&n) {
            return false;
        }
        let mut s = [0; GRID_SAMPLES];
        for (j, k) in s.iter_mut().enumerate() {
            *k = order_key(x(&v[j * n / GRID_SAMPLES]));
        }
        s.sort_unstable();
        let q0 = from_order_key(s[GRID_SAMPLES / 8]);
        let q1 = from_order_key(s[GRID_SAMPLES - 1 - GRID_SAMPLES / 8]);
        let span = q1 - q0;
        self.grid = Grid {
            lo: q0 - span,
            scale: BUCKETS as f64 / (3.0 * span),
        };
        if !(span > 0.0 && self.grid.lo.is_finite() && self.grid.scale.is_normal()) {
            return false;
        }
        self.count = [0; BUCKETS];
        self.head = [NO_POSITION; BUCKETS];
        self.next.clear();
        let (grid, count, head) = (self.grid, &mut self.count, &mut self.head);
        self.next.extend(v.iter().zip(0u32..).map(|(t, i)| {
            let b = grid.index(x(t));
            count[b] += 1;
            std::mem::replace(&mut head[b], i)
        }));
        // A value that is not finite is in an edge bucket.
        let mut edges = self.members(0).chain(self.members(BUCKETS - 1));
        edges.all(|i| x(&v[i]).is_finite())
    }

    /// The positions in bucket `b`.
    fn members(&self, b: usize) -> impl Iterator<Item = usize> + '_ {
        let mut i = self.head[b];
        std::iter::from_fn(move || {
            let here = i;
            (here != NO_POSITION).then(|| {
                i = self.next[here as usize];
                here as usize
            })
        })
    }

    /// The median and MAD of the values [`Buckets::fill`] took (the struct doc), or None
    /// where the argument does not hold.
    fn median_mad<T>(
        &self,
        v: &[T],
        x: impl Fn(&T) -> f64,
        keys: &mut Vec<i64>,
    ) -> Option<(f64, f64)> {
        let n = v.len();
        let (r_lo, r_hi) = ((n - 1) / 2, n / 2);
        let count = |j: usize| self.count[j] as usize;
        // The buckets of the two ranks, ja ≤ jb, and the count below ja.
        let (mut below, mut ja) = (0, 0);
        while below + count(ja) <= r_lo {
            below += count(ja);
            ja += 1;
        }
        let (mut jb, mut upto) = (ja, below + count(ja));
        while upto <= r_hi {
            jb += 1;
            upto += count(jb);
        }
        if ja == 0 || jb == BUCKETS - 1 {
            return None;
        }
        keys.clear();
        for j in ja..=jb {
            keys.extend(self.members(j).map(|i| order_key(x(&v[i]))));
        }
        let m = median_at(keys, r_lo - below, r_hi - below);

        // The least k (k_lo, then k) with more than r_lo (r_hi) values within k buckets
        // of m's, and the window of k + 2 buckets clear of the edges.
        let jm = self.grid.index(m);
        let (mut k, mut inside, mut k_lo) = (0, count(jm), None);
        loop {
            if jm < k + 3 || jm + k + 3 >= BUCKETS {
                return None;
            }
            if inside > r_lo && k_lo.is_none() {
                k_lo = Some(k);
            }
            if inside > r_hi {
                break;
            }
            k += 1;
            inside += count(jm - k) + count(jm + k);
        }
        let k_lo = k_lo.unwrap_or(k);
        // Below the ranks: within k_lo − 3 buckets; theirs: k_lo − 2 to k + 2 out.
        let near = k_lo.saturating_sub(2);
        let nearer: usize = match near {
            0 => 0,
            _ => (jm + 1 - near..jm + near).map(count).sum(),
        };
        let distance = |i| order_key((x(&v[i]) - m).abs());
        keys.clear();
        for i in near..=k + 2 {
            keys.extend(self.members(jm - i).map(distance));
            if i > 0 {
                keys.extend(self.members(jm + i).map(distance));
            }
        }
        // What the argument guarantees (the plain path, were it ever not so).
        let fits = nearer <= r_lo && r_hi < nearer + keys.len();
        debug_assert!(fits);
        if !fits {
            return None;
        }
        Some((m, 1.4826 * median_at(keys, r_lo - nearer, r_hi - nearer)))
    }

    /// Appends (some perhaps twice) every position whose |x − m| may exceed `gate`, m
    /// being the median from [`Buckets::median_mad`]: a value i buckets from m's is within
    /// i + 1 widths of it, so only the edge buckets and those gate/width − 2 or more out.
    fn beyond(&self, m: f64, gate: f64, out: &mut Vec<usize>) {
        let jm = self.grid.index(m);
        let reach = ((gate * self.grid.scale) as usize).saturating_sub(2);
        let left = 0..=jm.saturating_sub(reach);
        let right = jm.saturating_add(reach).min(BUCKETS - 1)..BUCKETS;
        for j in left.chain(right) {
            out.extend(self.members(j));
        }
    }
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
    // The distinct sources (a handful), ascending; one, the common case, found by a pass
    // without a branch per sample.
    let first = samples.first().map_or(0, |s| s.source);
    let mut ids: Vec<usize> = Vec::new();
    if samples.iter().fold(0, |d, s| d | (s.source ^ first)) == 0 {
        ids.extend(samples.first().map(|s| s.source));
    } else {
        for s in samples {
            if ids.last() != Some(&s.source) && !ids.contains(&s.source) {
                ids.push(s.source);
            }
        }
        ids.sort_unstable();
    }
    let mut axes = [Buckets::new(), Buckets::new()];
    let (mut keys, mut check) = (Vec::new(), Vec::new());
    let (mut own, mut index) = (Vec::new(), Vec::new());
    for &src in &ids {
        // The source's samples: the window's own when there is one source.
        let mine: &[Sample] = if ids.len() == 1 {
            samples
        } else {
            own.clear();
            index.clear();
            for (i, s) in samples.iter().enumerate().filter(|(_, s)| s.source == src) {
                own.push(*s);
                index.push(i);
            }
            &own
        };
        let [roll, pitch] = &mut axes;
        let ((mr, sr), bucketed_r) = robust_scale(mine, |s| s.tilt.roll, roll, &mut keys);
        let ((mp, sp), bucketed_p) = robust_scale(mine, |s| s.tilt.pitch, pitch, &mut keys);
        let (gr, gp) = (
            (TILT_GATE_K * sr).max(floor_rad),
            (TILT_GATE_K * sp).max(floor_rad),
        );
        out.gate_rad = out.gate_rad.max(gr).max(gp);
        // The positions that may be beyond a gate, ascending: the buckets' few, else all.
        check.clear();
        if bucketed_r && bucketed_p {
            roll.beyond(mr, gr, &mut check);
            pitch.beyond(mp, gp, &mut check);
            check.sort_unstable();
            check.dedup();
        } else {
            check.extend(0..mine.len());
        }
        let (mut run, mut last) = (0, None);
        for &k in &check {
            let s = &mine[k];
            if (s.tilt.roll - mr).abs() > gr || (s.tilt.pitch - mp).abs() > gp {
                out.rejected.push(if ids.len() == 1 { k } else { index[k] });
                if let Some(c) = out.per_source.get_mut(src) {
                    *c += 1;
                }
                run = if last == Some(k.wrapping_sub(1)) {
                    run + 1
                } else {
                    1
                };
                last = Some(k);
                if run > out.longest_run.0 {
                    out.longest_run = (run, src);
                }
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

    /// `median_mad` and `screen_tilt` as they were before the buckets (the definition the
    /// bucketed paths must match bit for bit).
    mod reference {
        use super::super::*;

        pub fn median_mad(v: &[f64]) -> (f64, f64) {
            let mut w: Vec<i64> = v.iter().map(|&x| order_key(x)).collect();
            let m = median_of_keys(&mut w);
            for (k, x) in w.iter_mut().zip(v) {
                *k = order_key((x - m).abs());
            }
            (m, 1.4826 * median_of_keys(&mut w))
        }

        pub fn screen_tilt(samples: &[Sample], sources: usize, floor_rad: f64) -> TiltScreen {
            let mut out = TiltScreen {
                per_source: vec![0; sources],
                ..TiltScreen::default()
            };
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
    }

    /// How one axis's values are drawn: noise of `sigma` about `center`, perhaps
    /// quantised (ties), with far outliers, signed zeros and NaNs mixed in.
    #[derive(Debug, Clone, Copy)]
    struct Axis {
        center: f64,
        sigma: f64,
        /// Quantum in σ (0: none).
        quantum: f64,
        /// Fractions of outliers (of each kind), signed zeros and NaNs.
        outliers: f64,
        zeros: f64,
        nans: f64,
    }

    impl Axis {
        fn draw(&self, rng: &mut rand::rngs::StdRng) -> f64 {
            use rand::Rng;
            let u: f64 = rng.random();
            let z: f64 = rng.sample(rand_distr::StandardNormal);
            let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
            if u < self.nans {
                // Either sign, any payload, quiet or signalling.
                return f64::from_bits(rng.random::<u64>() | 0x7FF0_0000_0000_0001);
            }
            if u < self.nans + self.zeros {
                return sign * 0.0;
            }
            let far = (u - self.nans - self.zeros) / self.outliers.max(f64::MIN_POSITIVE);
            let x = match far {
                f if f < 1.0 => self.center + z * self.sigma * 1e3,
                f if f < 2.0 => self.center + sign * 250f64.to_radians(),
                f if f < 3.0 => {
                    [f64::MAX, f64::INFINITY, 1e300, 1e-300][rng.random_range(0..4)] * sign
                }
                _ => self.center + z * self.sigma,
            };
            if self.quantum > 0.0 && x.is_finite() {
                let q = self.quantum * self.sigma;
                let r = (x / q).round() * q;
                if r.is_finite() {
                    return r;
                }
            }
            x
        }
    }

    fn axis() -> impl proptest::strategy::Strategy<Value = Axis> {
        use proptest::prelude::*;
        (
            prop_oneof![
                Just(0.0),
                (
                    prop_oneof![8 => -12.0..12.0f64, 1 => -307.0..-290.0, 1 => 290.0..306.0],
                    any::<bool>()
                )
                    .prop_map(|(e, neg)| if neg { -1.0 } else { 1.0 } * 10f64.powf(e)),
            ],
            -16.0..3.0f64,
            prop_oneof![Just(0.0), 0.01..3.0f64],
            prop_oneof![Just(0.0), 0.0..0.02f64],
            prop_oneof![3 => Just(0.0), 1 => 0.0..0.2f64],
            prop_oneof![4 => Just(0.0), 1 => 0.0..0.01f64],
        )
            .prop_map(|(center, e, quantum, outliers, zeros, nans)| Axis {
                center,
                // σ relative to the centre (down to a few ulps) or absolute.
                sigma: 10f64.powf(e) * if center == 0.0 { 1.0 } else { center.abs() },
                quantum,
                outliers,
                zeros,
                nans,
            })
    }

    fn same_bits(a: (f64, f64), b: (f64, f64)) -> bool {
        a.0.to_bits() == b.0.to_bits() && a.1.to_bits() == b.1.to_bits()
    }

    mod props {
        use super::*;
        use proptest::prelude::*;
        use rand::{Rng, SeedableRng};

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(512))]

            /// The bucketed median and MAD are the selection's, bit for bit.
            #[test]
            fn median_mad_is_the_selections(
                n in prop_oneof![0..3000usize, 120..140usize, 1195..1205usize],
                a in axis(),
                seed in any::<u64>(),
            ) {
                let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
                let v: Vec<f64> = (0..n).map(|_| a.draw(&mut rng)).collect();
                let (got, want) = (median_mad(&v), reference::median_mad(&v));
                prop_assert!(same_bits(got, want), "{got:?} {want:?}");
            }

            /// The screen is the one by selection and a look at every sample: the same
            /// rejections, counts, run and gate, with sources interleaved.
            #[test]
            fn screen_is_the_selections(
                n in prop_oneof![0..3000usize, 1195..1205usize],
                sources in 1..4usize,
                mixed in any::<bool>(),
                roll in axis(),
                pitch in axis(),
                floor in prop_oneof![
                    Just(TILT_GATE_FLOOR_ARCSEC * fusion::units::ARCSEC),
                    0.0..1e-3f64,
                ],
                seed in any::<u64>(),
            ) {
                let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
                let s: Vec<Sample> = (0..n)
                    .map(|i| {
                        let source =
                            if mixed { rng.random_range(0..sources) } else { i % sources };
                        let mut x = sample(source, i as f64, 0.0, 0.0);
                        x.tilt.roll = roll.draw(&mut rng);
                        x.tilt.pitch = pitch.draw(&mut rng);
                        x
                    })
                    .collect();
                let got = screen_tilt(&s, sources, floor);
                let want = reference::screen_tilt(&s, sources, floor);
                prop_assert_eq!(&got, &want);
                prop_assert_eq!(got.gate_rad.to_bits(), want.gate_rad.to_bits());
            }
        }
    }

    #[test]
    fn typical_windows_take_the_buckets() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let floor = TILT_GATE_FLOOR_ARCSEC * fusion::units::ARCSEC;
        for (n, corrupt) in [(1199, 0), (1200, 0), (1199, 3), (1200, 5), (300, 1)] {
            // 20″ noise about −0.25° (roll) and 0.49° (pitch), a few samples 3° off.
            let mut s: Vec<Sample> = (0..n)
                .map(|i| {
                    let z: [f64; 2] = [0, 1].map(|_| rng.sample(rand_distr::StandardNormal));
                    sample(
                        0,
                        i as f64 * 0.05,
                        -900.0 + 20.0 * z[0],
                        1764.0 + 20.0 * z[1],
                    )
                })
                .collect();
            let mut bad: Vec<usize> = (0..corrupt).map(|k| (k * 397 + 11) % n).collect();
            bad.sort_unstable();
            for &i in &bad {
                s[i].tilt.roll += 3f64.to_radians();
            }
            for x in [|s: &Sample| s.tilt.roll, |s: &Sample| s.tilt.pitch] {
                let values: Vec<f64> = s.iter().map(x).collect();
                let (got, bucketed) = robust_scale(&s, x, &mut Buckets::new(), &mut Vec::new());
                assert!(bucketed, "n {n}, {corrupt} corrupt");
                assert!(same_bits(got, reference::median_mad(&values)));
            }
            let r = screen_tilt(&s, 1, floor);
            assert_eq!(r, reference::screen_tilt(&s, 1, floor));
            assert_eq!(r.rejected, bad);
        }
    }
}
