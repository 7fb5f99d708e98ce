//! Celestial ↔ terrestrial: the CIO-based IAU 2006/2000A chain (IERS Conventions 2010,
//! ch. 5) built on `sofars`.
//!
//! `C_e^i = (W(t) R(ERA) Q(X, Y, s))ᵀ`, i.e. the transpose of ERFA's `c2tcio` matrix:
//! - `Q`: celestial-to-intermediate from the CIP coordinates X, Y and the CIO locator s of
//!   `xys06a`, plus the IERS offsets dX, dY (`c2ixys`);
//! - `R(ERA)`: the Earth rotation angle from UT1 (`era00`);
//! - `W`: polar motion xp, yp with the TIO locator s′ (`sp00`, `pom00`).
//!
//! X, Y, s change slowly (nutation periods ≥ 5 days), so [`Earth`] evaluates `xys06a` on a
//! 3-hour TT grid and interpolates with a 4-point Lagrange polynomial: the error is below
//! 0.1 µas (test `interpolated_xys_matches_direct`), and a frame costs well under a
//! microsecond instead of the ~tens of µs of the full nutation series.
//!
//! **Caching and threads.** The grid is computed lazily, one TT day at a time, and kept in a
//! small least-recently-used cache behind a `Mutex`: `Earth` is `Send + Sync` and is used
//! through `&self`; several threads may share one (they serialise only on the cache lookup).

use std::sync::Mutex;

use nalgebra::{Matrix3, Rotation3};
use sofars::erst::era00;
use sofars::pnp::{c2ixys, c2tcio, pom00, sp00, xys06a};

use crate::eop::{EopSample, EopTable};
use crate::time::{LeapTable, Tt, Ut1, Utc};
use crate::Error;

/// Grid spacing of the X, Y, s cache, days (3 h).
const GRID_H: f64 = 0.125;
/// Nodes per cached day: one before, eight in the day, two after (for the 4-point stencil).
const NODES: usize = 11;
/// Days kept in the cache.
const CACHE_DAYS: usize = 8;
const DJM0: f64 = 2_400_000.5;

type Segment = [[f64; 3]; NODES];

/// Earth orientation: EOP and leap seconds, with a lazily filled X, Y, s grid.
#[derive(Debug)]
pub struct Earth {
    eop: EopTable,
    cache: Mutex<Vec<(i64, Segment)>>,
}

/// Converts an ERFA row-major matrix into nalgebra's.
pub(crate) fn mat(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

/// X, Y, s of IAU 2006/2000A straight from `xys06a` (no dX, dY), radians.
pub fn xys_direct(tt: Tt) -> [f64; 3] {
    let (x, y, s) = xys06a(tt.0.hi, tt.0.lo);
    [x, y, s]
}

/// ERFA's celestial-to-terrestrial matrix (`c2tcio`, GCRS → ITRS) for given X, Y, s (with
/// dX, dY already added), UT1 and polar motion: the shared tail of the chain.
fn c2t(xys: [f64; 3], tt: Tt, ut1: Ut1, eop: &EopSample) -> Matrix3<f64> {
    let rc2i = c2ixys(xys[0], xys[1], xys[2]);
    let era = era00(ut1.0.hi, ut1.0.lo);
    let sp = sp00(tt.0.hi, tt.0.lo);
    let rpom = pom00(eop.xp, eop.yp, sp);
    mat(&c2tcio(&rc2i, era, &rpom))
}

/// `C_e^i` (ITRS → GCRS) from explicit TT, UT1 and EOP values, evaluating `xys06a` directly:
/// the reference the cached path is tested against.
pub fn c_e_i_direct(tt: Tt, ut1: Ut1, eop: &EopSample) -> Rotation3<f64> {
    let mut xys = xys_direct(tt);
    xys[0] += eop.dx;
    xys[1] += eop.dy;
    Rotation3::from_matrix_unchecked(c2t(xys, tt, ut1, eop).transpose())
}

impl Earth {
    /// An Earth from its EOP table (which carries the leap-second table).
    pub fn new(eop: EopTable) -> Earth {
        Earth {
            eop,
            cache: Mutex::new(Vec::with_capacity(CACHE_DAYS)),
        }
    }

    /// The EOP table.
    pub fn eop(&self) -> &EopTable {
        &self.eop
    }

    /// The leap-second table.
    pub fn leaps(&self) -> &LeapTable {
        self.eop.leaps()
    }

    /// X, Y, s (radians, without dX, dY) interpolated from the cached 3-hour grid.
    pub fn xys(&self, tt: Tt) -> Result<[f64; 3], Error> {
        let mjd = (tt.0.hi - DJM0) + tt.0.lo;
        if !mjd.is_finite() || !(-1e6..1e6).contains(&mjd) {
            return Err(Error::InvalidInput {
                what: "TT date",
                reason: format!("MJD {mjd} is out of range"),
            });
        }
        let day = mjd.floor();
        let u = (mjd - day) / GRID_H; // 0 ≤ u < 8
        let j = (u.floor() as usize).min(7);
        let nodes = self.segment_nodes(day as i64, j);
        // Nodes j-1, j, j+1, j+2 at u = j-1 .. j+2; Lagrange weights at p = u - j ∈ [0, 1).
        let p = u - j as f64;
        let w = [
            -p * (p - 1.0) * (p - 2.0) / 6.0,
            (p + 1.0) * (p - 1.0) * (p - 2.0) / 2.0,
            -(p + 1.0) * p * (p - 2.0) / 2.0,
            (p + 1.0) * p * (p - 1.0) / 6.0,
        ];
        let mut out = [0.0; 3];
        for (node, wk) in nodes.iter().zip(w) {
            for (o, v) in out.iter_mut().zip(node) {
                *o += wk * v;
            }
        }
        Ok(out)
    }

    /// The four grid nodes j-1..=j+2 of TT day `day`, computing the day if not cached.
    fn segment_nodes(&self, day: i64, j: usize) -> [[f64; 3]; 4] {
        let pick = |s: &Segment| [s[j], s[j + 1], s[j + 2], s[j + 3]];
        // A poisoned lock only means another thread panicked mid-insert: the data are
        // plain numbers written whole, so keep using them.
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(pos) = cache.iter().position(|(d, _)| *d == day) {
            let out = pick(&cache[pos].1);
            if pos != 0 {
                let e = cache.remove(pos);
                cache.insert(0, e);
            }
            return out;
        }
        drop(cache);
        let mut seg = [[0.0; 3]; NODES];
        for (k, node) in seg.iter_mut().enumerate() {
            let (x, y, s) = xys06a(DJM0 + day as f64, (k as f64 - 1.0) * GRID_H);
            *node = [x, y, s];
        }
        let out = pick(&seg);
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        if !cache.iter().any(|(d, _)| *d == day) {
            cache.insert(0, (day, seg));
            cache.truncate(CACHE_DAYS);
        }
        out
    }

    /// `C_e^i`: the matrix mapping ITRS (Earth-fixed) vectors into GCRS at UTC `t`, with
    /// interpolated EOP and the cached X, Y, s. Errors: `t` outside the EOP table or not a
    /// valid UTC time (e.g. 23:59:60 on a day without a leap second).
    pub fn c_e_i(&self, t: Utc) -> Result<Rotation3<f64>, Error> {
        Ok(self.state(t)?.c_e_i)
    }

    /// `C_e^i` plus the times and EOP it was computed from.
    pub fn state(&self, t: Utc) -> Result<EarthState, Error> {
        let tai = self.leaps().tai(t)?;
        let eop = self.eop.at(t)?;
        let tt = tai.tt();
        let ut1 = tai.ut1(eop.ut1_minus_tai_s);
        let mut xys = self.xys(tt)?;
        xys[0] += eop.dx;
        xys[1] += eop.dy;
        let c_e_i = Rotation3::from_matrix_unchecked(c2t(xys, tt, ut1, &eop).transpose());
        Ok(EarthState {
            c_e_i,
            tt,
            ut1,
            eop,
        })
    }
}

/// Earth orientation at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarthState {
    /// ITRS → GCRS.
    pub c_e_i: Rotation3<f64>,
    /// Terrestrial Time of the instant.
    pub tt: Tt,
    /// UT1 of the instant.
    pub ut1: Ut1,
    /// The interpolated EOP used.
    pub eop: EopSample,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn earth_is_send_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Earth>();
    }
}
