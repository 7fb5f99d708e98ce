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

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion};
use sofars::erst::era00;
use sofars::pnp::{c2ixys, c2tcio, pom00, sp00, xys06a};

use crate::eop::{EopSample, EopTable};
use crate::time::{LeapTable, Tai, Tt, TwoPartJd, Ut1, Utc};
use crate::Error;

/// Grid spacing of the X, Y, s cache, days (3 h).
const GRID_H: f64 = 0.125;
/// Nodes per cached day: one before, eight in the day, two after (for the 4-point stencil).
const NODES: usize = 11;
/// Days kept in the cache.
const CACHE_DAYS: usize = 8;
const DJM0: f64 = 2_400_000.5;

/// A day's nodes, each computed when first needed.
type Segment = [Option<[f64; 3]>; NODES];

/// Spacing of the per-frame nodes of [`Earth::state`], TAI seconds.
const NODE_S: f64 = 60.0;
/// Nodes kept (a window spans two or three).
const CACHE_NODES: usize = 8;
const DAY_S: f64 = 86_400.0;
/// d ERA / d UT1, radians per day (`era00`: 2π × 1.00273781191135448).
const ERA_RATE_PER_DAY: f64 = std::f64::consts::TAU * 1.002_737_811_911_354_5;

/// The slow parts of the chain at one node: ERFA's `c2ixys` (with dX, dY) and `pom00`
/// matrices, and the EOP.
#[derive(Debug, Clone, Copy)]
struct Node {
    n: i64,
    q: Matrix3<f64>,
    w: Matrix3<f64>,
    /// `q` and `w` as unit quaternions (w > 0: both are within arcseconds of the identity).
    qq: Quaternion<f64>,
    qw: Quaternion<f64>,
    /// The node's TAI (two-part JD) and (sin, cos) of half its Earth rotation angle.
    tai: (f64, f64),
    half_era: (f64, f64),
    eop: EopSample,
}

/// Earth orientation: EOP and leap seconds, with a lazily filled X, Y, s grid.
#[derive(Debug)]
pub struct Earth {
    eop: EopTable,
    cache: Mutex<Vec<(i64, Segment)>>,
    nodes: Mutex<Vec<Node>>,
}

/// Converts an ERFA row-major matrix into nalgebra's.
pub(crate) fn mat(m: &[[f64; 3]; 3]) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| m[i][j])
}

/// Converts an nalgebra matrix into ERFA's row-major array.
fn arr(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// ERFA `era00` with its three `fmod`s taken without `fmod`'s bit-by-bit division loop
/// (per frame, a fifth of the cached chain's cost): the same operations otherwise, so the
/// same bits (tested against `era00`). The remainders are exact either way: `x mod 1` is
/// `x − trunc(x)`, the fraction bits of `x`; `a mod 2π` is `a − n·2π` for the right `n`,
/// representable, hence exact when a fused multiply-add rounds it once.
fn era(dj1: f64, dj2: f64) -> f64 {
    use sofars::consts::{D2PI, DJ00};
    let (d1, d2) = if dj1 < dj2 { (dj1, dj2) } else { (dj2, dj1) };
    let t = d1 + (d2 - DJ00);
    let f = rem_exact(d1, 1.0) + rem_exact(d2, 1.0);
    // `anp`.
    let mut w = rem_exact(D2PI * (f + 0.7790572732640 + 0.00273781191135448 * t), D2PI);
    if w < 0.0 {
        w += D2PI;
    }
    w
}

/// `x % y` (C `fmod`: the sign of `x`, `|r| < y`) for `y > 0`, through one to three fused
/// multiply-adds; quotients past 2⁵² and non-finite `x` take `%` itself.
fn rem_exact(x: f64, y: f64) -> f64 {
    let n = (x / y).trunc();
    if n.is_nan() || n.abs() >= 4_503_599_627_370_496.0 {
        return x % y;
    }
    // The quotient rounded up to the next integer (rounding is monotonic, so never down
    // past one) leaves a remainder of the wrong sign; the integer below is the one.
    let mut r = (-n).mul_add(y, x);
    if x >= 0.0 && r < 0.0 {
        r = (-(n - 1.0)).mul_add(y, x);
    } else if x < 0.0 && r > 0.0 {
        r = (-(n + 1.0)).mul_add(y, x);
    }
    // An exact multiple: `fmod` gives a zero of the sign of `x`.
    if r == 0.0 {
        0.0f64.copysign(x)
    } else {
        r
    }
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
            nodes: Mutex::new(Vec::with_capacity(CACHE_NODES)),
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

    /// The four grid nodes j-1..=j+2 of TT day `day`, computing those not cached (each node
    /// on its own: an hour of frames needs four or five of a day's eleven).
    fn segment_nodes(&self, day: i64, j: usize) -> [[f64; 3]; 4] {
        let node = |k: usize| {
            let (x, y, s) = xys06a(DJM0 + day as f64, (k as f64 - 1.0) * GRID_H);
            [x, y, s]
        };
        // A poisoned lock only means another thread panicked mid-insert: the data are
        // plain numbers written whole, so keep using them.
        let lock = || self.cache.lock().unwrap_or_else(|e| e.into_inner());
        let cached = |cache: &[(i64, Segment)]| -> [Option<[f64; 3]>; 4] {
            let seg = cache.iter().find(|(d, _)| *d == day).map(|(_, s)| s);
            std::array::from_fn(|i| seg.and_then(|s| s[j + i]))
        };
        let have = cached(&lock());
        // Computed outside the lock (a node is 0.4 ms of nutation series).
        let out: [[f64; 3]; 4] = std::array::from_fn(|i| have[i].unwrap_or_else(|| node(j + i)));
        let mut cache = lock();
        let pos = match cache.iter().position(|(d, _)| *d == day) {
            Some(pos) => pos,
            None => {
                cache.insert(0, (day, [None; NODES]));
                cache.truncate(CACHE_DAYS);
                0
            }
        };
        if pos != 0 {
            let e = cache.remove(pos);
            cache.insert(0, e);
        }
        for (i, o) in out.iter().enumerate() {
            cache[0].1[j + i].get_or_insert(*o);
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
    ///
    /// Per frame only the Earth rotation angle is evaluated at `t`: the slow parts — `Q`
    /// (X, Y, s with dX, dY), `W` (polar motion) and the EOP — are taken at nodes
    /// `NODE_S` (60) TAI seconds apart and interpolated linearly. Over 60 s their curvature
    /// (nutation's fastest terms, ~0.1″ at 5–14 days) leaves < 3e-14 rad; across a UTC
    /// midnight, where the daily EOP polynomial changes stencil and its slope has a kink, the
    /// line differs from it by ≲ 2e-9 s of UT1, 1.5e-13 rad (test
    /// `node_interpolation_matches_the_exact_chain`). A node past the end of the EOP table
    /// falls back to evaluating everything at `t`.
    pub fn state(&self, t: Utc) -> Result<EarthState, Error> {
        let tai = self.leaps().tai(t)?;
        let tai_s = (tai.0.hi - DJM0) * DAY_S + tai.0.lo * DAY_S;
        let x = tai_s / NODE_S;
        let n = x.floor();
        let f = x - n;
        let between = |a: &Node, b: &Node| {
            let lerp = |u: f64, v: f64| u + (v - u) * f;
            let eop = EopSample {
                xp: lerp(a.eop.xp, b.eop.xp),
                yp: lerp(a.eop.yp, b.eop.yp),
                dx: lerp(a.eop.dx, b.eop.dx),
                dy: lerp(a.eop.dy, b.eop.dy),
                ut1_minus_tai_s: lerp(a.eop.ut1_minus_tai_s, b.eop.ut1_minus_tai_s),
                predicted: a.eop.predicted || b.eop.predicted,
                age_days: lerp(a.eop.age_days, b.eop.age_days),
            };
            (eop, a.q + (b.q - a.q) * f, a.w + (b.w - a.w) * f)
        };
        // Interpolated under the lock when both nodes are there (every frame but a node's
        // first): a node is ~200 bytes, not worth copying out twice.
        let hit = {
            let nodes = self.nodes.lock().unwrap_or_else(|e| e.into_inner());
            let find = |n| nodes.iter().find(|m: &&Node| m.n == n);
            match (find(n as i64), find(n as i64 + 1)) {
                (Some(a), Some(b)) => Some(between(a, b)),
                _ => None,
            }
        };
        let (eop, q, w) = match hit {
            Some(x) => x,
            None => match self.nodes(n as i64) {
                Ok((a, b)) => between(&a, &b),
                Err(Error::OutsideEop { .. }) => return self.state_exact(t),
                Err(e) => return Err(e),
            },
        };
        let tt = tai.tt();
        let ut1 = tai.ut1(eop.ut1_minus_tai_s);
        let era = era(ut1.0.hi, ut1.0.lo);
        let c2t = mat(&c2tcio(&arr(&q), era, &arr(&w)));
        Ok(EarthState {
            c_e_i: Rotation3::from_matrix_unchecked(c2t.transpose()),
            tt,
            ut1,
            eop,
        })
    }

    /// `C_e^i(t)ᵀ` (GCRS → ITRS, ERFA's `c2t`) as a unit quaternion, and the TT of `t`: the
    /// chain of [`Earth::state`], `W R(ERA) Q`, with W and Q interpolated between the same
    /// nodes as quaternions instead of matrices and composed as quaternion products. Both
    /// interpolants are the chord between the nodes' values, so the curvature bound of
    /// `state` holds for this one too (test `quaternion_chain_matches_the_exact_chain`); a
    /// frame costs a third of the matrices'.
    ///
    /// Errors: as [`Earth::state`].
    pub fn c2t_quaternion(&self, t: Utc) -> Result<(UnitQuaternion<f64>, Tt), Error> {
        self.c2t_quaternion_near(t, &mut Cursor::default())
    }

    /// [`Earth::c2t_quaternion`] with what the previous call (a frame before this one)
    /// looked up kept in `cursor`: the two nodes, and the UTC day's TAI − UTC and length.
    /// The same results.
    pub fn c2t_quaternion_near(
        &self,
        t: Utc,
        cursor: &mut Cursor,
    ) -> Result<(UnitQuaternion<f64>, Tt), Error> {
        let tai = match cursor.day {
            // `LeapTable::tai` of a valid second of the day it has seen.
            Some((mjd, dat, len)) if mjd == t.mjd && t.sod >= 0.0 && t.sod < len => {
                Tai(TwoPartJd {
                    hi: DJM0 + t.mjd as f64,
                    lo: (t.sod + dat) / DAY_S,
                })
            }
            _ => {
                let leaps = self.leaps();
                let tai = leaps.tai(t)?;
                let day = (leaps.tai_minus_utc(t.mjd)?, leaps.day_length(t.mjd)?);
                cursor.day = Some((t.mjd, day.0, day.1));
                tai
            }
        };
        let tai_s = (tai.0.hi - DJM0) * DAY_S + tai.0.lo * DAY_S;
        let x = tai_s / NODE_S;
        let n = x.floor();
        let f = x - n;
        let (a, b) = match &mut cursor.nodes {
            Some(pair) if pair.0.n == n as i64 => &*pair,
            slot => match self.nodes(n as i64) {
                Ok(pair) => &*slot.insert(pair),
                Err(Error::OutsideEop { .. }) => {
                    let st = self.state_exact(t)?;
                    let c2t = st.c_e_i.inverse();
                    return Ok((UnitQuaternion::from_rotation_matrix(&c2t), st.tt));
                }
                Err(e) => return Err(e),
            },
        };
        // ERA is linear in UT1: from node a's angle, the rate times the UT1 elapsed since it
        // (TAI's two parts differenced, exact to 1e-16 d, plus the change of UT1 − TAI), and
        // half of it by the angle-sum formulas: `era00` to its own rounding (test
        // `quaternion_chain_matches_the_exact_chain`).
        let ddut = (b.eop.ut1_minus_tai_s - a.eop.ut1_minus_tai_s) * f;
        let days = (tai.0.hi - a.tai.0) + (tai.0.lo - a.tai.1) + ddut / DAY_S;
        let (sd, cd) = crate::sky::small_sin_cos(0.5 * ERA_RATE_PER_DAY * days);
        let (sa, ca) = a.half_era;
        let (s, c) = (sa * cd + ca * sd, ca * cd - sa * sd);
        let (qw, qq) = (a.qw + (b.qw - a.qw) * f, a.qq + (b.qq - a.qq) * f);
        // ERFA's `rz(era)` turns the axes by ERA: the rotation by −ERA about z.
        let e = Quaternion::new(c, 0.0, 0.0, -s);
        Ok((UnitQuaternion::new_normalize(qw * e * qq), tai.tt()))
    }

    /// Nodes `n` and `n + 1`, from the cache when there (one lock for both).
    fn nodes(&self, n: i64) -> Result<(Node, Node), Error> {
        let hit = {
            let nodes = self.nodes.lock().unwrap_or_else(|e| e.into_inner());
            let find = |n| nodes.iter().find(|m| m.n == n).copied();
            (find(n), find(n + 1))
        };
        Ok(match hit {
            (Some(a), Some(b)) => (a, b),
            (a, b) => (
                a.map_or_else(|| self.node(n), Ok)?,
                b.map_or_else(|| self.node(n + 1), Ok)?,
            ),
        })
    }

    /// Computes the slow parts of the chain at TAI node `n` (`n · NODE_S` TAI seconds from
    /// MJD 0, exactly) and caches them. A node is a function of `n` alone, whichever frame or
    /// knot asks first: threads sharing a reducer get the same values in any order.
    fn node(&self, n: i64) -> Result<Node, Error> {
        let tn = self.leaps().utc_of_tai_seconds(n as f64 * NODE_S)?;
        let tai = self.leaps().tai(tn)?;
        let eop = self.eop.at(tn)?;
        let tt = tai.tt();
        let mut xys = self.xys(tt)?;
        xys[0] += eop.dx;
        xys[1] += eop.dy;
        let q = mat(&c2ixys(xys[0], xys[1], xys[2]));
        let w = mat(&pom00(eop.xp, eop.yp, sp00(tt.0.hi, tt.0.lo)));
        let quat = |m: &Matrix3<f64>| {
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*m)).into_inner()
        };
        let node = Node {
            n,
            q,
            w,
            qq: quat(&q),
            qw: quat(&w),
            tai: (tai.0.hi, tai.0.lo),
            half_era: {
                let ut1 = tai.ut1(eop.ut1_minus_tai_s);
                (0.5 * era(ut1.0.hi, ut1.0.lo)).sin_cos()
            },
            eop,
        };
        let mut nodes = self.nodes.lock().unwrap_or_else(|e| e.into_inner());
        if !nodes.iter().any(|m| m.n == n) {
            nodes.insert(0, node);
            nodes.truncate(CACHE_NODES);
        }
        Ok(node)
    }

    /// [`Earth::state`] with everything evaluated at `t` (the EOP and X, Y, s still from
    /// their tables): near the end of the EOP table, and the reference of the node cache.
    pub fn state_exact(&self, t: Utc) -> Result<EarthState, Error> {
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

/// What a run of [`Earth::c2t_quaternion_near`] calls shares: the nodes last used and the
/// UTC day last converted (day, TAI − UTC, length in s).
#[derive(Debug, Clone, Default)]
pub struct Cursor {
    nodes: Option<(Node, Node)>,
    day: Option<(i64, f64, f64)>,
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
    /// The Earth rotation angle of the cached chain is ERFA's `era00`, bit for bit: UT1 as
    /// the chain splits it (day + fraction), the other way round, JD-zero splits, and days
    /// across two centuries; and the remainder at the edges (multiples of 2π, negatives).
    #[test]
    fn era_is_era00_bit_for_bit() {
        use sofars::consts::D2PI;
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            // xorshift64*: deterministic, no dependency.
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..200_000 {
            let day = 2_415_020.5 + (next() * 73_050.0).floor();
            let frac = next() - 0.25;
            for (a, b) in [
                (day, frac),
                (frac, day),
                (day + frac, 0.0),
                (0.0, day + frac),
            ] {
                assert_eq!(era(a, b).to_bits(), era00(a, b).to_bits(), "{a} {b}");
            }
        }
        for k in -5..=300i32 {
            let m = f64::from(k) * D2PI;
            for x in [
                m,
                m.next_up(),
                m.next_down(),
                -m,
                -m.next_up(),
                0.5 * m,
                -0.0,
            ] {
                assert_eq!(rem_exact(x, D2PI).to_bits(), (x % D2PI).to_bits(), "{x}");
                assert_eq!(rem_exact(x, 1.0).to_bits(), (x % 1.0).to_bits(), "{x}");
            }
        }
        for x in [
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            1e300,
            -1e300,
            4.5e15,
            1e-310,
        ] {
            assert_eq!(rem_exact(x, D2PI).to_bits(), (x % D2PI).to_bits(), "{x}");
        }
    }

    use super::*;
    use crate::fixtures;

    #[test]
    fn node_interpolation_matches_the_exact_chain() {
        // Every 7.3 s over an hour, within a UTC day and across the 2016-12-31 leap second
        // (TAI nodes, UTC frames inside 23:59:60, the EOP stencil changing at midnight): the
        // node-interpolated matrix and EOP against the same chain evaluated at each instant.
        // Bounds of `state`: 3e-14 rad within a day, 1.5e-13 rad and 2e-9 s of UT1 across
        // midnight.
        let earth = Earth::new(fixtures::eop());
        let leaps = earth.leaps().clone();
        for (start, bound, bound_ut1) in [
            (
                Utc::from_calendar(2024, 6, 15, 20.0 * 3600.0).unwrap(),
                3e-14,
                1e-10,
            ),
            (
                Utc::from_calendar(2016, 12, 31, 86_400.0 - 1800.0).unwrap(),
                1.5e-13,
                2e-9,
            ),
        ] {
            let mut worst = 0.0f64;
            let mut worst_ut1 = 0.0f64;
            for i in 0..500 {
                let t = leaps.add_seconds(start, i as f64 * 7.3).unwrap();
                let a = earth.state(t).unwrap();
                let b = earth.state_exact(t).unwrap();
                worst = worst.max((a.c_e_i.matrix() - b.c_e_i.matrix()).amax());
                worst_ut1 = worst_ut1.max((a.eop.ut1_minus_tai_s - b.eop.ut1_minus_tai_s).abs());
                assert_eq!(a.tt, b.tt);
            }
            assert!(worst < bound, "from {start:?}: {worst:e} rad");
            assert!(worst_ut1 < bound_ut1, "from {start:?}: {worst_ut1:e} s");
        }
    }

    /// The quaternion chain against the exact chain (and the matrix chain of `state`), as
    /// `node_interpolation_matches_the_exact_chain` tests `state`: within 1 µas (4.85e-12
    /// rad) by far. The bounds are `state`'s (3e-14 within a day, 1.5e-13 across a UTC
    /// midnight: the same chords) plus `era00`'s rounding, which the chain takes once a node
    /// and the matrices once a frame: 2π(f + 0.779… + 0.0027… t) is ~166 rad before the
    /// modulo (half an ulp, 1.4e-14) and its sum, with t's own rounding, ~6e-15 turns
    /// (3.8e-14 rad): 5.2e-14 an evaluation, 1.1e-13 between the two.
    #[test]
    fn quaternion_chain_matches_the_exact_chain() {
        let earth = Earth::new(fixtures::eop());
        let leaps = earth.leaps().clone();
        for (start, bound) in [
            (
                Utc::from_calendar(2024, 6, 15, 20.0 * 3600.0).unwrap(),
                3e-14 + 1.1e-13,
            ),
            (
                Utc::from_calendar(2016, 12, 31, 86_400.0 - 1800.0).unwrap(),
                1.5e-13 + 1.1e-13,
            ),
        ] {
            let (mut exact, mut matrices) = (0.0f64, 0.0f64);
            let mut cursor = Cursor::default();
            for i in 0..500 {
                let t = leaps.add_seconds(start, i as f64 * 7.3).unwrap();
                let (q, tt) = earth.c2t_quaternion(t).unwrap();
                // Carried from frame to frame (across the leap second too), the same bits.
                assert_eq!(earth.c2t_quaternion_near(t, &mut cursor).unwrap(), (q, tt));
                let m = q.to_rotation_matrix();
                let a = earth.state(t).unwrap();
                let b = earth.state_exact(t).unwrap();
                assert_eq!(tt, b.tt);
                exact = exact.max((m.matrix() - b.c_e_i.inverse().matrix()).amax());
                matrices = matrices.max((m.matrix() - a.c_e_i.inverse().matrix()).amax());
            }
            assert!(exact < bound, "from {start:?}: {exact:e} rad");
            assert!(matrices < 1.1e-13, "from {start:?}: {matrices:e} rad");
        }
    }

    /// A node is a function of its index alone: frames asked for in time order, in reverse
    /// and interleaved from both ends (the pipeline preparing ahead of the solver's knots)
    /// give the same bits, across the 2016-12-31 leap second too.
    #[test]
    fn states_do_not_depend_on_the_order_they_are_asked_in() {
        let leaps = Earth::new(fixtures::eop()).leaps().clone();
        let start = Utc::from_calendar(2016, 12, 31, 86_400.0 - 600.0).unwrap();
        let times: Vec<Utc> = (0..400)
            .map(|i| leaps.add_seconds(start, f64::from(i) * 3.1).unwrap())
            .collect();
        let run = |order: &[usize]| {
            let earth = Earth::new(fixtures::eop());
            let mut out = vec![None; times.len()];
            for &i in order {
                let st = earth.state(times[i]).unwrap();
                out[i] = Some(st.c_e_i.matrix().map(f64::to_bits));
            }
            out
        };
        let forward: Vec<usize> = (0..times.len()).collect();
        let reverse: Vec<usize> = forward.iter().rev().copied().collect();
        let mixed: Vec<usize> = (0..times.len() / 2)
            .flat_map(|i| [times.len() - 1 - i, i])
            .collect();
        let a = run(&forward);
        assert_eq!(a, run(&reverse));
        assert_eq!(a, run(&mixed));
    }

    #[test]
    fn leap_second_nodes_are_exact_instants() {
        let leaps = Earth::new(fixtures::eop()).leaps().clone();
        // 2017-01-01T00:00:00 UTC is MJD 57754 with TAI − UTC = 37 s; the second before it
        // is 2016-12-31T23:59:60.
        let s = 57_754.0 * 86_400.0 + 37.0;
        assert_eq!(
            leaps.utc_of_tai_seconds(s).unwrap(),
            Utc {
                mjd: 57_754,
                sod: 0.0
            }
        );
        assert_eq!(
            leaps.utc_of_tai_seconds(s - 1.0).unwrap(),
            Utc {
                mjd: 57_753,
                sod: 86_400.0
            }
        );
    }

    #[test]
    fn earth_is_send_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Earth>();
    }
}
