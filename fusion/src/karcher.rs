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

use crate::rotation::log_quat;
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
pub fn chordal(frames: &[UnitQuaternion<f64>]) -> Result<UnitQuaternion<f64>, Error> {
    if frames.is_empty() {
        return Err(Error::EmptyWindow("no attitudes to average"));
    }
    let mut m = Matrix4::<f64>::zeros();
    for q in frames {
        let v = q.coords; // (i, j, k, w): the order does not matter for the eigenvector
        m += v * v.transpose();
    }
    let eig = SymmetricEigen::new(m);
    let best = eig.eigenvalues.imax();
    let v: Vector4<f64> = eig.eigenvectors.column(best).into_owned();
    if !v.iter().all(|c| c.is_finite()) || v.norm() < 0.5 {
        return Err(Error::NoConvergence("chordal mean eigen-decomposition"));
    }
    Ok(UnitQuaternion::new_normalize(nalgebra::Quaternion::from(v)))
}

/// Karcher iteration from `start` over the frames selected by `keep`.
fn karcher(
    frames: &[UnitQuaternion<f64>],
    keep: &[bool],
    start: UnitQuaternion<f64>,
    cfg: &Config,
) -> Result<(UnitQuaternion<f64>, usize), Error> {
    let n = keep.iter().filter(|k| **k).count();
    if n == 0 {
        return Err(Error::EmptyWindow("every attitude was rejected"));
    }
    let mut mean = start;
    for it in 1..=cfg.max_iterations {
        let inv = mean.inverse();
        let mut sum = Vector3::zeros();
        for (q, k) in frames.iter().zip(keep) {
            if *k {
                sum += log_quat(&(inv * q));
            }
        }
        let step = sum / n as f64;
        mean = UnitQuaternion::new_normalize(
            (mean * UnitQuaternion::from_scaled_axis(step)).into_inner(),
        );
        if step.norm() <= cfg.tolerance_rad {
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
    let (mut m, mut iterations) = karcher(frames, &keep, start, cfg)?;
    let mut dist = vec![0.0; frames.len()];
    let mut scratch = Vec::with_capacity(frames.len());
    let mut threshold = f64::INFINITY;
    if let Some(gate) = cfg.gate {
        for _ in 0..gate.max_passes {
            let inv = m.inverse();
            for (d, q) in dist.iter_mut().zip(frames) {
                *d = (inv * q).angle();
            }
            scratch.clear();
            scratch.extend_from_slice(&dist);
            let mid = scratch.len() / 2;
            let (_, median, _) = scratch.select_nth_unstable_by(mid, f64::total_cmp);
            threshold = (gate.k * *median).max(gate.floor_rad);
            let mut changed = false;
            for (k, d) in keep.iter_mut().zip(&dist) {
                let in_gate = *d <= threshold;
                changed |= in_gate != *k;
                *k = in_gate;
            }
            if !changed {
                break;
            }
            (m, iterations) = karcher(frames, &keep, m, cfg)?;
        }
    }
    // Residual statistics of the frames kept, against the final mean.
    let inv = m.inverse();
    let mut sq = Vector3::zeros();
    let mut chi2 = 0.0;
    let mut rejected = Vec::new();
    for (i, (q, k)) in frames.iter().zip(&keep).enumerate() {
        let r = log_quat(&(inv * q));
        if *k {
            sq += r.component_mul(&r);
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
