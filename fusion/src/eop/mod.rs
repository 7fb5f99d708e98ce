//! IERS Earth orientation parameters: the daily table and its interpolation.
//!
//! An [`EopTable`] holds the daily rows of `finals2000A.all` (Bulletin A: polar motion xp, yp,
//! UT1−UTC, the celestial pole offsets dX, dY w.r.t. IAU 2000A), as [`columns`] reads them.
//! Predicted values are used and flagged. Past the end of the dX/dY predictions those two are
//! taken as zero (they are below 1 mas) and flagged as predicted.
//!
//! Interpolation is 4-point Lagrange (cubic) on the daily rows, as IERS `interp.f` does
//! (without its sub-daily tidal terms, ≲ 0.1 ms in UT1). UT1 is interpolated as UT1−TAI,
//! which has no leap-second steps. A date outside the table is [`Error::OutsideEop`]: never
//! extrapolated.
//!
//! No I/O: text in, table out.

pub mod columns;

use crate::time::{LeapTable, Utc};
use crate::units::{ARCSEC, MAS};
use crate::Error;

/// One daily row of `finals2000A.all` (0h UTC of `mjd`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EopRow {
    /// UTC day.
    pub mjd: i64,
    /// Polar motion x, arcsec.
    pub xp_arcsec: f64,
    /// Polar motion y, arcsec.
    pub yp_arcsec: f64,
    /// UT1 − UTC, s.
    pub ut1_minus_utc_s: f64,
    /// UT1 − TAI, s (UT1−UTC minus the day's TAI−UTC): continuous across leap seconds.
    pub ut1_minus_tai_s: f64,
    /// Celestial pole offset dX w.r.t. IAU 2000A, mas (`None` where the file has none).
    pub dx_mas: Option<f64>,
    /// Celestial pole offset dY w.r.t. IAU 2000A, mas.
    pub dy_mas: Option<f64>,
    /// Any of polar motion, UT1 or nutation on this row is a prediction (`P`) or missing.
    pub predicted: bool,
}

impl EopRow {
    /// A row as both line readers build it: polar motion (″), UT1−UTC and the day's TAI−UTC
    /// (s), the pole offsets (mas).
    fn of(
        mjd: i64,
        pm: [f64; 2],
        dut: f64,
        dat: f64,
        d: [Option<f64>; 2],
        predicted: bool,
    ) -> Self {
        EopRow {
            mjd,
            xp_arcsec: pm[0],
            yp_arcsec: pm[1],
            ut1_minus_utc_s: dut,
            ut1_minus_tai_s: dut - dat,
            dx_mas: d[0],
            dy_mas: d[1],
            predicted,
        }
    }
}

/// Earth orientation at one instant, interpolated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EopSample {
    /// Polar motion x, radians.
    pub xp: f64,
    /// Polar motion y, radians.
    pub yp: f64,
    /// Celestial pole offset dX, radians (added to the IAU 2006/2000A X).
    pub dx: f64,
    /// Celestial pole offset dY, radians.
    pub dy: f64,
    /// UT1 − TAI, s.
    pub ut1_minus_tai_s: f64,
    /// The interpolation used a predicted row.
    pub predicted: bool,
    /// Days since the last observed (non-predicted) row; negative inside observed data.
    pub age_days: f64,
}

/// The parsed table of daily EOP rows plus the leap-second table it was read with.
#[derive(Debug, Clone, PartialEq)]
pub struct EopTable {
    rows: Vec<EopRow>,
    leaps: LeapTable,
    last_observed_mjd: Option<i64>,
}

impl EopTable {
    /// The rows, oldest first (consecutive days).
    pub fn rows(&self) -> &[EopRow] {
        &self.rows
    }

    /// The leap-second table the EOP were read with.
    pub fn leaps(&self) -> &LeapTable {
        &self.leaps
    }

    /// First and last usable UTC MJD.
    pub fn range(&self) -> (i64, i64) {
        // Invariant: parse() keeps at least two rows.
        (self.rows[0].mjd, self.rows[self.rows.len() - 1].mjd)
    }

    /// Last day whose values are all observed (not predicted): the age of the data.
    pub fn last_observed_mjd(&self) -> Option<i64> {
        self.last_observed_mjd
    }

    /// Interpolated EOP at UTC `t`. Errors: `t` outside the table, or not a valid UTC time.
    pub fn at(&self, t: Utc) -> Result<EopSample, Error> {
        let x = t.mjd_f64(&self.leaps)?;
        self.at_mjd(x)
    }

    /// Interpolated EOP at a fractional UTC MJD (see [`Utc::mjd_f64`]).
    pub fn at_mjd(&self, x: f64) -> Result<EopSample, Error> {
        let (first, last) = self.range();
        if !x.is_finite() || x < first as f64 || x > last as f64 {
            return Err(Error::OutsideEop {
                mjd: x,
                first: first as f64,
                last: last as f64,
            });
        }
        let n = self.rows.len();
        let rel = x - first as f64;
        // Interval [i, i+1] containing x (the last point belongs to the last interval).
        let i = (rel.floor() as usize).min(n - 2);
        // 4-point stencil i-1..=i+2, shifted inside the table at its ends.
        let lo = i.saturating_sub(1).min(n.saturating_sub(4));
        let hi = (lo + 4).min(n);
        let stencil = &self.rows[lo..hi];
        let mut xs = [0.0f64; 4];
        for (x, r) in xs.iter_mut().zip(stencil) {
            *x = (r.mjd - first) as f64;
        }
        let w = lagrange_weights(&xs[..stencil.len()], rel);
        let mut acc = [0.0f64; 5];
        for (r, wk) in stencil.iter().zip(&w) {
            let v = [
                r.xp_arcsec,
                r.yp_arcsec,
                r.dx_mas.unwrap_or(0.0),
                r.dy_mas.unwrap_or(0.0),
                r.ut1_minus_tai_s,
            ];
            for (a, vk) in acc.iter_mut().zip(v) {
                *a += wk * vk;
            }
        }
        let frac = rel - i as f64;
        let predicted = self.rows[i].predicted || (frac > 0.0 && self.rows[i + 1].predicted);
        let age_days = match self.last_observed_mjd {
            Some(m) => x - m as f64,
            None => x - first as f64,
        };
        Ok(EopSample {
            xp: acc[0] * ARCSEC,
            yp: acc[1] * ARCSEC,
            dx: acc[2] * MAS,
            dy: acc[3] * MAS,
            ut1_minus_tai_s: acc[4],
            predicted,
            age_days,
        })
    }
}

/// Lagrange basis weights at `x` for nodes `xs` (2 to 4 distinct nodes).
fn lagrange_weights(xs: &[f64], x: f64) -> [f64; 4] {
    let mut w = [0.0; 4];
    for (j, wj) in w.iter_mut().enumerate().take(xs.len()) {
        let mut p = 1.0;
        for (k, &xk) in xs.iter().enumerate() {
            if k != j {
                p *= (x - xk) / (xs[j] - xk);
            }
        }
        *wj = p;
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::FINALS;

    /// Rows read by hand from `data/eop/finals2000A.all` (lines 16069-16072, MJD 57752-57755):
    /// (MJD, PM-x ″, PM-y ″, UT1-UTC s, dX mas, dY mas).
    type Row = (i64, f64, f64, f64, f64, f64);

    const HAND: [Row; 4] = [
        (57752, 0.082883, 0.263539, -0.4069180, 0.022, -0.155),
        (57753, 0.081400, 0.263094, -0.4077601, 0.025, -0.169),
        (57754, 0.080504, 0.263145, 0.5912821, 0.012, -0.168),
        (57755, 0.080285, 0.263605, 0.5901752, -0.001, -0.156),
    ];

    /// TAI−UTC before and after the 2017-01-01 leap second (Bulletin C).
    fn dat(mjd: i64) -> f64 {
        if mjd < 57754 {
            36.0
        } else {
            37.0
        }
    }

    #[test]
    fn interpolation_hits_the_rows_and_the_cubic_midpoint() {
        let t = EopTable::from_files(FINALS, None).unwrap();
        for &(mjd, xp, yp, dut, dx, dy) in &HAND {
            let e = t.at_mjd(mjd as f64).unwrap();
            assert!((e.xp - xp * ARCSEC).abs() < 1e-15);
            assert!((e.yp - yp * ARCSEC).abs() < 1e-15);
            assert!((e.dx - dx * MAS).abs() < 1e-17);
            assert!((e.dy - dy * MAS).abs() < 1e-17);
            assert!((e.ut1_minus_tai_s - (dut - dat(mjd))).abs() < 1e-12);
            assert!(!e.predicted);
        }
        // Midway between 57753 and 57754 the 4-point Lagrange weights are (−1, 9, 9, −1)/16.
        let w = [-1.0 / 16.0, 9.0 / 16.0, 9.0 / 16.0, -1.0 / 16.0];
        let mid =
            |f: &dyn Fn(&Row) -> f64| -> f64 { HAND.iter().zip(w).map(|(r, w)| w * f(r)).sum() };
        let e = t.at_mjd(57753.5).unwrap();
        assert!((e.xp - mid(&|r| r.1) * ARCSEC).abs() < 1e-15);
        assert!((e.yp - mid(&|r| r.2) * ARCSEC).abs() < 1e-15);
        assert!((e.ut1_minus_tai_s - mid(&|r| r.3 - dat(r.0))).abs() < 1e-12);
    }

    #[test]
    fn ut1_is_continuous_across_the_2016_leap_second() {
        let t = EopTable::from_files(FINALS, None).unwrap();
        let l = t.leaps().clone();
        let before = Utc::from_calendar(2016, 12, 31, 86399.5).unwrap();
        let inside = Utc::from_calendar(2016, 12, 31, 86400.5).unwrap();
        let after = Utc::from_calendar(2017, 1, 1, 0.5).unwrap();
        let e = [before, inside, after].map(|u| t.at(u).unwrap().ut1_minus_tai_s);
        // LOD ≈ 1 ms/day: UT1−TAI moves by ~1e-8 s per second; no 1 s step.
        assert!(
            (e[1] - e[0]).abs() < 1e-6 && (e[2] - e[1]).abs() < 1e-6,
            "{e:?}"
        );
        // UT1 itself advances like the SI seconds elapsed (one each step).
        let ut1 = |u: Utc, k: usize| l.tai(u).unwrap().ut1(e[k]);
        let (a, b, c) = (ut1(before, 0), ut1(inside, 1), ut1(after, 2));
        let d = |x: crate::time::Ut1, y: crate::time::Ut1| {
            ((y.0.hi - x.0.hi) + (y.0.lo - x.0.lo)) * 86400.0
        };
        assert!((d(a, b) - 1.0).abs() < 1e-6 && (d(b, c) - 1.0).abs() < 1e-6);
        // while UT1−UTC steps by +1 s (−0.408 s → +0.591 s in the file).
        let dut = |u: Utc, k: usize| e[k] + l.tai_minus_utc(u.mjd).unwrap();
        assert!((dut(after, 2) - dut(before, 0) - 1.0).abs() < 2e-3);
    }

    #[test]
    fn outside_the_table_is_an_error_not_an_extrapolation() {
        let t = EopTable::from_files(FINALS, None).unwrap();
        // First row 41684 (1973-01-02); last usable row 61742 (2027-12-03, line 20059); the
        // rows after it hold only dates.
        assert_eq!(t.range(), (41684, 61742));
        for x in [41683.99, 61742.01, f64::NAN, 1e9] {
            assert!(matches!(t.at_mjd(x), Err(Error::OutsideEop { .. })), "{x}");
        }
        assert!(t.at_mjd(61742.0).is_ok() && t.at_mjd(41684.0).is_ok());
        let late = Utc::from_calendar(2030, 1, 1, 0.0).unwrap();
        assert!(matches!(t.at(late), Err(Error::OutsideEop { .. })));
    }

    #[test]
    fn predictions_are_flagged_and_the_age_reported() {
        let t = EopTable::from_files(FINALS, None).unwrap();
        // Line 19678, MJD 61361, is the last row with I flags for PM, UT1 and nutation.
        assert_eq!(t.last_observed_mjd(), Some(61361));
        let e = t.at_mjd(61361.0).unwrap();
        assert!(!e.predicted && e.age_days == 0.0);
        let e = t.at_mjd(61500.25).unwrap();
        assert!(e.predicted && (e.age_days - 139.25).abs() < 1e-9);
        // Past the dX/dY predictions (NutFlag blank from MJD 61453) they are zero.
        let e = t.at_mjd(61600.0).unwrap();
        assert!(e.predicted && e.dx == 0.0 && e.dy == 0.0);
    }
}
