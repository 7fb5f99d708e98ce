//! [`LineFit`]: the clock model's sliding least-squares line.

use std::cell::Cell;
use std::collections::VecDeque;

/// Variance of the x values below which a fit estimates no rate (30 s of uniform spread).
const MIN_RATE_SPREAD_S2: f64 = 75.0;

/// Consecutive refused points that, agreeing with each other, restart a fit (a step of the
/// clock: an NTP step, a free-running host read as POSIX across a leap second). Five marks
/// at 1 Hz, 5 s: one wrong mark (or two) among good ones never restarts the fit, since a
/// good point in between clears the run, and five agreeing wrong marks in a row are a
/// lasting change, not noise; at 5 Hz device frames it is 1 s.
const STEP_POINTS: usize = 5;

/// A least-squares line `y = a + b (x − x̄)` over a sliding span of `x`, with running sums
/// (relative to the first point, against cancellation) so a prediction costs O(1).
#[derive(Debug, Clone)]
pub(super) struct LineFit {
    pub(super) span: f64,
    pub(super) outlier: f64,
    /// Floor of the per-point σ (the configured accuracy of a point).
    pub(super) sigma0: f64,
    pub(super) pts: VecDeque<(f64, f64)>,
    pub(super) origin: Option<(f64, f64)>,
    /// Σ1, Σx, Σy, Σx², Σxy, Σy² of the points relative to `origin`.
    pub(super) sums: [f64; 6],
    /// The latest run of consecutive refused points (at most [`STEP_POINTS`]).
    pub(super) refused: VecDeque<(f64, f64)>,
    /// Times the fit was restarted on a step.
    pub(super) steps: u64,
    /// The line of the current points, computed at the first prediction after they changed
    /// (a clock predicts every sample, 100 a second, and its points change once a second).
    pub(super) line: Cell<Option<Line>>,
}

/// The parts of [`LineFit::predict`] that do not depend on `x`, exactly as it computes them.
#[derive(Debug, Clone, Copy)]
pub(super) struct Line {
    pub(super) x0: f64,
    /// `y0 + ȳ`.
    pub(super) y0_ym: f64,
    pub(super) xm: f64,
    pub(super) slope: f64,
    pub(super) cxx: f64,
    pub(super) s2: f64,
    /// `1 / Σ1`.
    pub(super) inv_s1: f64,
}

/// A prediction of the line and its 1σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Predicted {
    pub(super) y: f64,
    pub(super) sigma: f64,
}

impl LineFit {
    pub(super) fn new(span: f64, outlier: f64, sigma0: f64) -> Self {
        LineFit {
            span,
            outlier,
            sigma0,
            pts: VecDeque::new(),
            origin: None,
            sums: [0.0; 6],
            refused: VecDeque::new(),
            steps: 0,
            line: Cell::new(None),
        }
    }

    fn accumulate(&mut self, x: f64, y: f64, sign: f64) {
        self.line.set(None);
        let (x0, y0) = self.origin.unwrap_or((x, y));
        let (u, v) = (x - x0, y - y0);
        let s = &mut self.sums;
        s[0] += sign;
        s[1] += sign * u;
        s[2] += sign * v;
        s[3] += sign * u * u;
        s[4] += sign * u * v;
        s[5] += sign * v * v;
    }

    /// Adds a point unless it is an outlier against the current fit; returns whether it
    /// was taken. Points older than the span are dropped. A point refused as the last of
    /// [`STEP_POINTS`] consecutive refused points that a line through them fits within the
    /// gate restarts the fit from those points (a step; counted) and is taken.
    pub(super) fn add(&mut self, x: f64, y: f64) -> bool {
        if self.pts.len() >= 3 {
            if let Some(p) = self.predict(x) {
                if (y - p.y).abs() > self.outlier {
                    return self.refuse(x, y);
                }
            }
        }
        self.refused.clear();
        self.push(x, y);
        true
    }

    /// A refused point: kept in the run of refused points; restarts the fit when the run
    /// is a step.
    fn refuse(&mut self, x: f64, y: f64) -> bool {
        self.refused.push_back((x, y));
        if self.refused.len() > STEP_POINTS {
            self.refused.pop_front();
        }
        if self.refused.len() < STEP_POINTS {
            return false;
        }
        let mut fresh = LineFit::new(self.span, self.outlier, self.sigma0);
        for &(xr, yr) in &self.refused {
            fresh.push(xr, yr);
        }
        let agree = self.refused.iter().all(|&(xr, yr)| {
            fresh
                .predict(xr)
                .is_some_and(|p| (yr - p.y).abs() <= self.outlier)
        });
        if !agree {
            return false;
        }
        fresh.steps = self.steps + 1;
        *self = fresh;
        true
    }

    /// Adds a point without the gate.
    fn push(&mut self, x: f64, y: f64) {
        if self.origin.is_none() {
            self.origin = Some((x, y));
        }
        self.pts.push_back((x, y));
        self.accumulate(x, y, 1.0);
        while let Some(&(xo, yo)) = self.pts.front() {
            if x - xo > self.span {
                self.pts.pop_front();
                self.accumulate(xo, yo, -1.0);
            } else {
                break;
            }
        }
        if self.pts.is_empty() {
            self.origin = None;
            self.sums = [0.0; 6];
            self.line.set(None);
        }
    }

    pub(super) fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }

    /// Ordinary least squares; with fewer than three points (or all at one x) the offset
    /// only.
    #[inline]
    pub(super) fn predict(&self, x: f64) -> Option<Predicted> {
        let l = self.line()?;
        let u = x - l.x0;
        let lever = if l.slope != 0.0 {
            (u - l.xm).powi(2) / l.cxx
        } else {
            0.0
        };
        let var = l.s2 * (l.inv_s1 + lever);
        Some(Predicted {
            y: l.y0_ym + l.slope * (u - l.xm),
            sigma: var.sqrt(),
        })
    }

    /// [`LineFit::predict`]'s `y` alone (the same arithmetic).
    #[inline]
    pub(super) fn predict_y(&self, x: f64) -> Option<f64> {
        let l = self.line()?;
        let u = x - l.x0;
        Some(l.y0_ym + l.slope * (u - l.xm))
    }

    /// The fitted line, fitted once after the points change.
    #[inline]
    fn line(&self) -> Option<Line> {
        if let Some(l) = self.line.get() {
            return Some(l);
        }
        let l = self.fit_line()?;
        self.line.set(Some(l));
        Some(l)
    }

    #[cold]
    fn fit_line(&self) -> Option<Line> {
        let (x0, y0) = self.origin?;
        let n = self.pts.len();
        if n == 0 {
            return None;
        }
        let [s1, sx, sy, sxx, sxy, syy] = self.sums;
        let xm = sx / s1;
        let ym = sy / s1;
        let cxx = (sxx - s1 * xm * xm).max(0.0);
        let cxy = sxy - s1 * xm * ym;
        let cyy = (syy - s1 * ym * ym).max(0.0);
        // A rate needs a spread of x: under 30 s of span (variance of a uniform spread
        // 30²/12 = 75 s²) receive jitter dominates the slope, so fit the offset only.
        let slope = if n >= 3 && cxx / s1 >= MIN_RATE_SPREAD_S2 {
            cxy / cxx
        } else {
            0.0
        };
        let (dof, rss) = if slope != 0.0 {
            (n - 2, (cyy - slope * cxy).max(0.0))
        } else {
            (n - 1, cyy)
        };
        let s2_emp = if dof > 0 { rss / dof as f64 } else { 0.0 };
        Some(Line {
            x0,
            y0_ym: y0 + ym,
            xm,
            slope,
            cxx,
            s2: s2_emp.max(self.sigma0 * self.sigma0),
            inv_s1: 1.0 / s1,
        })
    }
}
