//! The Karcher (geodesic) mean of attitudes on SO(3), paper §4 (equations 24–32), with robust
//! gating of outliers.
//!
//! Residuals are right perturbations in the sensor frame, `C̄ᵀ Ĉ_k ≈ I + [Δe_k×]` (eq. 25),
//! the frame of the tracker error model (eq. 1). The iteration `C̄ ← C̄ exp(Δē)`,
//! `Δē = (1/N) Σ log(C̄ᵀ Ĉ_k)` (eqs. 24, 30) stops when `Σ log(C̄ᵀ Ĉ_k) = 0` (eqs. 31–32).
//! With one weight `W = diag(σc², σc², σb²)` for every frame the weighted minimiser of
//! `Σ Δe_kᵀ W⁻¹ Δe_k` is the same plain mean, so `W` enters only the consistency statistic.
//!
//! It starts from the chordal mean, the dominant eigenvector of `Σ q_k q_kᵀ`, which does not
//! care about the sign of each quaternion (`q` and `−q` are the same attitude). Gating: a
//! misidentified star field is degrees off while tracker noise is arcseconds, so a frame whose
//! geodesic distance to the mean exceeds `k ×` the median distance (and an absolute floor) is
//! rejected, the mean recomputed from the rest, and the test repeated until nothing changes.
//!
//! Quaternions here are scalar-first Hamilton of `C_s^e` (or any common frame pair).

use nalgebra::{Matrix4, SymmetricEigen, UnitQuaternion, Vector3, Vector4};

use crate::rotation::{exp_quat, log_quat};
use crate::Error;

/// Outlier gate: median-based, on the geodesic distance to the mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gate {
    /// A frame is an outlier beyond `k ×` the median distance of all frames to the mean.
    /// 8 keeps honest frames: for noise dominated by one axis (roll about the boresight) the
    /// distance is half-normal, median 0.67σ, so the gate is 5.4σ (one false rejection in
    /// ~10⁷ frames).
    pub k: f64,
    /// Never reject closer than this, radians (noise-free data has a median near 0).
    pub floor_rad: f64,
    /// Gate-and-re-mean passes at most.
    pub max_passes: usize,
}

impl Default for Gate {
    fn default() -> Self {
        Self {
            k: 8.0,
            floor_rad: (10.0f64 / 3600.0).to_radians(),
            max_passes: 5,
        }
    }
}

/// How to average.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// 1σ white noise per sensor axis, radians, `(σc, σc, σb)`: the paper's `W` for the
    /// consistency statistic. `None`: no statistic.
    pub sigma: Option<Vector3<f64>>,
    /// Outlier gate; `None` keeps every frame.
    pub gate: Option<Gate>,
    /// Stop when the geodesic step is below this, radians.
    pub tolerance_rad: f64,
    /// Geodesic steps at most per pass.
    pub max_iterations: usize,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            sigma: None,
            gate: Some(Gate::default()),
            tolerance_rad: 1e-13,
            max_iterations: 100,
        }
    }
}

/// Why a frame was left out of the mean.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum RejectReason {
    /// Its geodesic distance to the mean exceeded the gate.
    Outlier {
        /// Distance to the final mean, radians.
        distance_rad: f64,
        /// The gate it exceeded, radians.
        threshold_rad: f64,
    },
}

impl std::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RejectReason::Outlier {
                distance_rad,
                threshold_rad,
            } => write!(
                f,
                "outlier: {:.1}\" from the mean, gate {:.1}\"",
                distance_rad.to_degrees() * 3600.0,
                threshold_rad.to_degrees() * 3600.0
            ),
        }
    }
}

/// A rejected frame: its index in the input and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rejection {
    /// Index into the input slice.
    pub index: usize,
    /// Why.
    pub reason: RejectReason,
}

/// The mean of a window of attitudes.
#[derive(Debug, Clone, PartialEq)]
pub struct Mean {
    /// The Karcher mean.
    pub mean: UnitQuaternion<f64>,
    /// Frames in the mean.
    pub used: usize,
    /// Frames left out, in input order.
    pub rejected: Vec<Rejection>,
    /// Geodesic steps taken in the final pass.
    pub iterations: usize,
    /// Per sensor axis, sample standard deviation of the residuals of the used frames,
    /// radians (`sqrt(Σ r²/(n−1))`; 0 for one frame).
    pub scatter: Vector3<f64>,
    /// `Σ r_kᵀ W⁻¹ r_k` over the used frames, when `Config::sigma` is set: χ² with
    /// `3(n − 1)` degrees of freedom if the noise is as configured.
    pub chi2: Option<f64>,
}

/// The chordal mean: the unit eigenvector of `Σ q qᵀ` with the largest eigenvalue.
///
/// Power iteration from the first frame (the eigenvalue gap is ~1/σ² for a window of one
/// attitude, so two or three products converge); a full symmetric eigen-decomposition when it
/// does not converge (spreads of tens of degrees, or a start orthogonal to the answer).
pub fn chordal(frames: &[UnitQuaternion<f64>]) -> Result<UnitQuaternion<f64>, Error> {
    let Some(first) = frames.first() else {
        return Err(Error::EmptyWindow("no attitudes to average"));
    };
    // Upper triangle of Σ q qᵀ, components (i, j, k, w).
    let mut u = [0.0f64; 10];
    for q in frames {
        let c = &q.coords;
        let (a, b, d, e) = (c[0], c[1], c[2], c[3]);
        u[0] += a * a;
        u[1] += a * b;
        u[2] += a * d;
        u[3] += a * e;
        u[4] += b * b;
        u[5] += b * d;
        u[6] += b * e;
        u[7] += d * d;
        u[8] += d * e;
        u[9] += e * e;
    }
    let m = Matrix4::new(
        u[0], u[1], u[2], u[3], u[1], u[4], u[5], u[6], u[2], u[5], u[7], u[8], u[3], u[6], u[8],
        u[9],
    );
    let mut v: Vector4<f64> = first.coords;
    for _ in 0..64 {
        let w = m * v;
        let n = w.norm();
        if !(n.is_finite() && n > 0.0) {
            break;
        }
        let w = w / n;
        let done = (w - v).norm() < 1e-15;
        v = w;
        if done {
            return Ok(UnitQuaternion::new_normalize(nalgebra::Quaternion::from(v)));
        }
    }
    let eig = SymmetricEigen::new(m);
    let best = eig.eigenvalues.imax();
    let v: Vector4<f64> = eig.eigenvectors.column(best).into_owned();
    if !v.iter().all(|c| c.is_finite()) || v.norm() < 0.5 {
        return Err(Error::NoConvergence("chordal mean eigen-decomposition"));
    }
    Ok(UnitQuaternion::new_normalize(nalgebra::Quaternion::from(v)))
}

/// `log(q̄⁻¹ q)`: the residual of frame `q` against the mean `q̄` (`log_quat` takes the
/// series for residuals this small).
#[inline]
fn residual(inv: &UnitQuaternion<f64>, q: &UnitQuaternion<f64>) -> Vector3<f64> {
    log_quat(&(inv * q))
}

/// Karcher iteration from `start` over the frames selected by `keep`. Leaves in `res` the
/// residual of every frame (kept or not) against the returned mean.
fn karcher(
    frames: &[UnitQuaternion<f64>],
    keep: &[bool],
    start: UnitQuaternion<f64>,
    cfg: &Config,
    res: &mut [Vector3<f64>],
) -> Result<(UnitQuaternion<f64>, usize), Error> {
    let n = keep.iter().filter(|k| **k).count();
    if n == 0 {
        return Err(Error::EmptyWindow("every attitude was rejected"));
    }
    let mut mean = start;
    for it in 1..=cfg.max_iterations {
        let inv = mean.inverse();
        let mut sum = Vector3::zeros();
        let mut r2_max = 0.0f64;
        for ((q, k), r) in frames.iter().zip(keep).zip(res.iter_mut()) {
            *r = residual(&inv, q);
            if *k {
                sum += *r;
                let r2 = r.norm_squared();
                if r2 > r2_max {
                    r2_max = r2;
                }
            }
        }
        let step = sum / n as f64;
        mean = UnitQuaternion::new_normalize((mean * exp_quat(&step)).into_inner());
        let s = step.norm();
        if s <= cfg.tolerance_rad {
            // The residuals against the stepped mean, to first order in a step ≤ 1e-13 rad.
            for r in res.iter_mut() {
                *r -= step;
            }
            return Ok((mean, it));
        }
        // The step the next iteration would take: by the Baker–Campbell–Hausdorff series,
        // log(exp(−s) exp(r)) = r − s + ½ r × s + (s × (s × r) − r × (r × s))/12 + …, so over
        // the kept frames (Σ r = n s) the residuals sum to −Σ r × (r × s)/12: at most
        // max|r|² |s|/12 (twice that, for the series' tail, below 0.1 rad). When that is
        // within the tolerance the next iteration would end it, changing the mean by less:
        // end here, the residuals moved to the stepped mean to second order.
        if r2_max < 0.01 && r2_max * s / 6.0 <= cfg.tolerance_rad {
            for r in res.iter_mut() {
                *r += r.cross(&step) * 0.5 - step;
            }
            return Ok((mean, it));
        }
    }
    Err(Error::NoConvergence("Karcher mean"))
}

/// The robust Karcher mean of `frames` (see the module doc).
pub fn mean(frames: &[UnitQuaternion<f64>], cfg: &Config) -> Result<Mean, Error> {
    if let Some(bad) = frames
        .iter()
        .position(|q| !q.coords.iter().all(|c| c.is_finite()))
    {
        return Err(Error::InvalidInput {
            what: "attitude",
            reason: format!("frame {bad} is not finite"),
        });
    }
    let start = chordal(frames)?;
    let mut keep = vec![true; frames.len()];
    let mut res = vec![Vector3::zeros(); frames.len()];
    let (mut m, mut iterations) = karcher(frames, &keep, start, cfg, &mut res)?;
    let mut threshold = f64::INFINITY;
    if let Some(gate) = cfg.gate {
        let mut dist = Vec::with_capacity(frames.len());
        for _ in 0..gate.max_passes {
            // Distances are ≥ 0, whose bits order as their values (`total_cmp`'s order):
            // selected as integers, one instruction a comparison.
            dist.clear();
            dist.extend(res.iter().map(|r| r.norm().to_bits()));
            let mid = dist.len() / 2;
            let (_, median, _) = dist.select_nth_unstable(mid);
            threshold = (gate.k * f64::from_bits(*median)).max(gate.floor_rad);
            let mut changed = false;
            for (k, r) in keep.iter_mut().zip(&res) {
                let in_gate = r.norm() <= threshold;
                changed |= in_gate != *k;
                *k = in_gate;
            }
            if !changed {
                break;
            }
            (m, iterations) = karcher(frames, &keep, m, cfg, &mut res)?;
        }
    }
    // Residual statistics of the frames kept, against the final mean.
    let mut sq = Vector3::zeros();
    let mut chi2 = 0.0;
    let mut rejected = Vec::new();
    for (i, (r, k)) in res.iter().zip(&keep).enumerate() {
        if *k {
            sq += r.component_mul(r);
            if let Some(s) = cfg.sigma {
                chi2 += (r.x / s.x).powi(2) + (r.y / s.y).powi(2) + (r.z / s.z).powi(2);
            }
        } else {
            rejected.push(Rejection {
                index: i,
                reason: RejectReason::Outlier {
                    distance_rad: r.norm(),
                    threshold_rad: threshold,
                },
            });
        }
    }
    let used = frames.len() - rejected.len();
    let scatter = if used > 1 {
        (sq / (used - 1) as f64).map(f64::sqrt)
    } else {
        Vector3::zeros()
    };
    Ok(Mean {
        mean: m,
        used,
        rejected,
        iterations,
        scatter,
        chi2: cfg.sigma.map(|_| chi2),
    })
}
