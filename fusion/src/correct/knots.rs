//! The reducer's knots: computed, cached, and blended into each frame's correction.

use std::sync::atomic::Ordering;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::{to_inertial, FitMode, Prepared, Reducer, CACHE_KNOTS};
use crate::knot::{self, Stars};
use crate::rotation;
use crate::sky::{Effects, Site};
use crate::time::Utc;
use crate::Error;

/// An attitude's offset from a knot's reference as a rotation vector, 2·vec(q q_ref⁻¹):
/// exact to |δ|³/24, 1e-9 of 600″, far below what `jac` needs.
#[inline]
fn knot_offset(q_raw_e: &UnitQuaternion<f64>, n: &Knot) -> Vector3<f64> {
    let d = q_raw_e * n.q_ref.inverse();
    let v = d.imag() * 2.0;
    if d.w < 0.0 {
        -v
    } else {
        v
    }
}

/// A site as the knot cache tells sites apart: by its exact bits.
pub(super) fn site_key(s: &Site) -> [u64; 3] {
    [
        s.lat_rad.to_bits(),
        s.lon_rad.to_bits(),
        s.height_m.to_bits(),
    ]
}

/// The correction at one knot instant for one uncorrected attitude, with its first-order
/// change with the attitude; cached by the reducer.
#[derive(Debug, Clone, Copy)]
pub(super) struct Knot {
    pub(super) site: Option<[u64; 3]>,
    /// The grid the knot is on: its origin's bits, TAI seconds ([`Reducer::reduce_many`]).
    pub(super) grid: u64,
    pub(super) k: i64,
    /// The knot's instant, TAI seconds (the knot clock), for seeding across grids.
    pub(super) tai_s: f64,
    /// The uncorrected Earth-fixed attitude the knot was computed for.
    pub(super) q_ref: UnitQuaternion<f64>,
    /// Rotation vector of the Earth-frame correction `Q_e` (C_s^e = Q_e C_raw^e) at `r_ref`.
    pub(super) q_e: Vector3<f64>,
    /// ∂q_e/∂δ for an attitude exp(δ) r_ref: the first-order change of the correction with
    /// the attitude (refraction's gradient, aberration's field dependence).
    pub(super) jac: Matrix3<f64>,
}

impl Knot {
    /// Whether this is knot `k` of the grid `grid` (an origin's bits) at the site `key`.
    fn is(&self, k: i64, key: Option<[u64; 3]>, grid: u64) -> bool {
        self.k == k && self.site == key && self.grid == grid
    }
}

impl Reducer {
    /// Computes the correction at knot `k` of the grid from `origin` (at `t0 + t_k_offset`)
    /// for the uncorrected Earth-fixed attitude `c_raw_e`, with its first-order dependence on
    /// the attitude.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn knot(
        &self,
        origin: f64,
        k: i64,
        t0: Utc,
        t_k_offset: f64,
        c_raw_e: &Rotation3<f64>,
        site: Option<&Site>,
        moved: bool,
    ) -> Result<Knot, Error> {
        self.knots_computed.fetch_add(1, Ordering::Relaxed);
        let t_k = self.earth.leaps().add_seconds(t0, t_k_offset)?;
        // A knot moved to the frame's own time (past the end of the EOP table) is not the
        // knot's instant, so it does not enter the shared cache.
        let sky = if moved {
            self.interpolated_sky(t_k)?
        } else {
            self.knot_sky(origin + k as f64 * self.knot_s, t_k)?
        }
        .at(site)?;
        let main = if site.is_some() {
            Effects::All
        } else {
            Effects::Annual
        };
        let c_rep = sky.c_e_i * c_raw_e;
        let q_ref = UnitQuaternion::from_rotation_matrix(c_raw_e);
        let tai_s = origin + k as f64 * self.knot_s;
        let start = self
            .seed(tai_s, site.map(site_key), origin.to_bits(), &q_ref)
            .map_or_else(Rotation3::identity, |q_e| to_inertial(&sky, &q_e));
        let mut stars = Stars::new();
        let q = self.fit(&sky, &c_rep, main, start, &mut stars, FitMode::Converge)?;
        let q_e = rotation::log(&(sky.c_e_i.inverse() * q * sky.c_e_i));
        let jac = knot::jacobian(&sky, main, &q, &stars)?;
        Ok(Knot {
            site: site.map(site_key),
            grid: origin.to_bits(),
            k,
            tai_s,
            q_ref,
            q_e,
            jac,
        })
    }

    /// Where the fit of a knot at `tai_s` starts: the correction a cached knot of the same
    /// effects at that instant (the previous pass) or one knot spacing from it (the previous
    /// knot) predicts for `q_ref` (as `Knot::q_e`), if any, the nearest in time; at a site,
    /// only a knot of the same grid and site (the same window's). The fit stops when an
    /// iteration moves it by less than [`FIT_CONVERGED_RAD`], and each iteration shrinks the
    /// error by ≲ 1e-3: what it converges to depends on the start by < 1e-3 of that
    /// (1e-10″), and through the point the stars' refraction is linearised about by its
    /// R″Δ²/2 < 1e-15 rad.
    pub(super) fn seed(
        &self,
        tai_s: f64,
        key: Option<[u64; 3]>,
        grid: u64,
        q_ref: &UnitQuaternion<f64>,
    ) -> Option<Vector3<f64>> {
        let cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        // Instants a knot spacing apart, to rounding (a grid's origin is a frame's time).
        let near = self.knot_s * (1.0 + 1e-9);
        // A knot at a site is seeded by its own grid's only (its window's): so a window's
        // solve does not depend on which windows were solved before it, and windows may be
        // solved in any order, on any thread, to the same bits.
        let best = cache
            .iter()
            .filter(|n| n.site.is_some() == key.is_some() && (n.tai_s - tai_s).abs() <= near)
            .filter(|n| key.is_none() || (n.grid == grid && n.site == key))
            .min_by(|a, b| {
                let by = |n: &Knot| ((n.tai_s - tai_s).abs(), n.site != key);
                by(a)
                    .partial_cmp(&by(b))
                    .unwrap_or(std::cmp::Ordering::Equal)
            });
        let n = best?;
        let d = knot_offset(q_ref, n);
        Some(if d.norm() <= self.reuse_tol_rad {
            n.q_e + n.jac * d
        } else {
            n.q_e
        })
    }

    /// Completes the reduction of a [`Prepared`] frame at `site` (see [`Reducer::reduce`]).
    ///
    /// Errors: a site off the Earth, a field of view reaching below the horizon (with
    /// refraction), a knot outside the EOP table.
    pub fn reduce_prepared(
        &self,
        p: &Prepared,
        site: Option<&Site>,
    ) -> Result<UnitQuaternion<f64>, Error> {
        self.reduce_on(p, site, 0.0)
    }

    /// [`Reducer::reduce_prepared`] with the knots on the grid from `origin` (TAI seconds).
    pub(super) fn reduce_on(
        &self,
        p: &Prepared,
        site: Option<&Site>,
        origin: f64,
    ) -> Result<UnitQuaternion<f64>, Error> {
        let t = p.t;
        let x = (p.tai_s - origin) / self.knot_s;
        let kf = x.floor();
        let k0 = kf as i64;
        let alpha = x - kf;
        let key = site.map(site_key);
        let grid = origin.to_bits();
        // Each knot's contribution (its correction at this attitude), computed under the
        // lock: a knot is ~200 bytes, not worth copying out.
        let near = |cache: &[Knot], k: i64| {
            self.first_serving(cache.iter().filter(|n| n.is(k, key, grid)), &p.q_raw_e)
        };
        let found = {
            let cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
            [near(&cache, k0), near(&cache, k0 + 1)]
        };
        // Knot k0 + i, computed at its instant and cached, when none serves the frame.
        let computed = |i: usize| -> Result<Vector3<f64>, Error> {
            let offset = (i as f64 - alpha) * self.knot_s;
            let c_raw_e = p.q_raw_e.to_rotation_matrix();
            let k = k0 + i as i64;
            let n = match self.knot(origin, k, t, offset, &c_raw_e, site, false) {
                // A knot just past the end of the EOP table: use the frame's own time (t
                // itself is inside, or `state` above would have failed).
                Err(Error::OutsideEop { .. }) => {
                    self.knot(origin, k, t, 0.0, &c_raw_e, site, true)?
                }
                r => r?,
            };
            let x = n.q_e;
            let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
            cache.insert(0, n);
            cache.truncate(CACHE_KNOTS);
            Ok(x)
        };
        let q0 = match found[0] {
            Some(x) => x,
            None => computed(0)?,
        };
        let q1 = match found[1] {
            Some(x) => x,
            None => computed(1)?,
        };
        let q = Vector3::zeros() + q0 * (1.0 - alpha) + q1 * alpha;
        Ok(crate::rotation::exp_quat(&q) * p.q_raw_e)
    }

    /// The origin of the knot grid a window's reduction at `site` uses: at a site, the first
    /// frame's instant, so that a window of one knot spacing needs two knots, not three
    /// (its knots serve it alone: the site is the window's own); without one, the shared
    /// grid from TAI 0 (site-less knots serve every window).
    pub(super) fn grid_of(frames: &[Prepared], site: Option<&Site>) -> f64 {
        match (site, frames.first()) {
            (Some(_), Some(p)) => p.tai_s,
            _ => 0.0,
        }
    }

    /// The reduction of every frame of `frames` at `site` into `out`, in order, with the knots
    /// on the window's grid ([`Reducer::grid_of`]): frame by frame what `reduce_prepared` on
    /// that grid gives. The knots that may serve a frame (those of its two knot indices and
    /// `site`, in cache order) are looked up once per knot interval instead of per frame,
    /// and again after a knot is computed; each frame still takes the first within the
    /// reuse tolerance.
    ///
    /// Errors: as [`Reducer::reduce_prepared`]; `out` then holds the frames before it.
    pub fn reduce_many(
        &self,
        frames: &[Prepared],
        site: Option<&Site>,
        out: &mut Vec<UnitQuaternion<f64>>,
    ) -> Result<(), Error> {
        out.clear();
        let key = site.map(site_key);
        let origin = Self::grid_of(frames, site);
        let grid = origin.to_bits();
        // The candidates of knots k0 and k0 + 1, in cache order; `None`: to be looked up.
        let mut memo: Option<(i64, [Vec<Knot>; 2])> = None;
        for p in frames {
            let x = (p.tai_s - origin) / self.knot_s;
            let kf = x.floor();
            let k0 = kf as i64;
            if memo.as_ref().is_none_or(|(k, _)| *k != k0) {
                let cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
                let of = |k: i64| -> Vec<Knot> {
                    cache
                        .iter()
                        .filter(|n| n.is(k, key, grid))
                        .copied()
                        .collect()
                };
                memo = Some((k0, [of(k0), of(k0 + 1)]));
            }
            let Some((_, candidates)) = &memo else {
                unreachable!("the memo was filled above");
            };
            let found = [
                self.first_serving(&candidates[0], &p.q_raw_e),
                self.first_serving(&candidates[1], &p.q_raw_e),
            ];
            if found.iter().all(Option::is_some) {
                let alpha = x - kf;
                let (q0, q1) = (found[0].unwrap_or_default(), found[1].unwrap_or_default());
                let q = Vector3::zeros() + q0 * (1.0 - alpha) + q1 * alpha;
                out.push(crate::rotation::exp_quat(&q) * p.q_raw_e);
            } else {
                // A knot to compute: the frame's own path, which caches it; then look again.
                out.push(self.reduce_on(p, site, origin)?);
                memo = None;
            }
        }
        Ok(())
    }

    /// The correction the first of `knots` within the reuse tolerance of `q_raw_e` gives it
    /// (what every reduction takes from the cached knots).
    #[inline]
    fn first_serving<'a>(
        &self,
        knots: impl IntoIterator<Item = &'a Knot>,
        q_raw_e: &UnitQuaternion<f64>,
    ) -> Option<Vector3<f64>> {
        knots.into_iter().find_map(|n| {
            let d = knot_offset(q_raw_e, n);
            (d.norm() <= self.reuse_tol_rad).then(|| n.q_e + n.jac * d)
        })
    }
}
