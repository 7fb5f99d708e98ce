//! Spherical-harmonic sums and their gradients by Clenshaw summation.
//!
//! V(r, θ, λ) = Σₙ Σₘ (a/r)ⁿ⁺¹ (Cₙₘ cos mλ + Sₙₘ sin mλ) Pₙₘ(cos θ), evaluated as C. Karney's
//! GeographicLib `SphericalEngine` does (Karney, "Algorithms for geodesics" companion notes;
//! Holmes & Featherstone 2002, J Geod 76, 279–299): for each order m an inner Clenshaw sum over
//! the degree n of Pₙₘ/Pₘₘ (three-term recurrence in cos θ), then an outer Clenshaw sum over m
//! of Pₘₘ(θ)·(cos mλ, sin mλ) (recurrence in sin θ, the two trigonometric parts sharing it).
//! The Legendre functions are never formed: near the poles Pₘₘ ~ sinᵐθ underflows long before
//! degree 2190, but the outer sum multiplies by sin θ one order at a time and the inner sums,
//! which grow like 1/sinᵐθ, are carried scaled by 2⁻⁶¹⁴ (Holmes & Featherstone's remedy).
//! The gradient comes from differentiating both recurrences alongside.

/// Normalisation of the associated Legendre functions of a coefficient set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Normalization {
    /// Fully normalised: the mean of P̄ₙₘ² (cos² mλ or sin² mλ) over the sphere is 1.
    Full,
    /// Schmidt semi-normalised: P̃ₙₘ = P̄ₙₘ / √(2n+1).
    Schmidt,
}

/// The scale that keeps the inner sums finite near the poles: 2^-614, GeographicLib's choice
/// (radix^(-3·max_exponent/5)), leaving 2^614 of headroom above and below.
const SCALE: f64 = f64::from_bits(409u64 << 52);

/// The smallest sin θ used: at a pole the longitude derivative is divided by sin θ, and its
/// limit is reached at any sin θ this small (ε^1.5).
const MIN_SIN: f64 = 3.3e-24;

/// C and S of degree ≤ `n`, order ≤ `m`, stored as GeographicLib's files hold them: column
/// by column (m = 0..=M, n = m..=N); S without the m = 0 column.
#[derive(Debug, Clone, PartialEq)]
pub struct Coefficients {
    n: usize,
    m: usize,
    c: Vec<f64>,
    s: Vec<f64>,
}

/// The number of C values of a set of degree `n`, order `m` (None if it overflows).
pub(crate) fn c_len(n: usize, m: usize) -> Option<usize> {
    (m.checked_add(1)?)
        .checked_mul((2 * n.checked_add(1)?).checked_sub(m)?)
        .map(|x| x / 2)
}

impl Coefficients {
    /// A set from its columns; None unless `m ≤ n` and the lengths are (M+1)(2N−M+2)/2 and
    /// that less N+1.
    pub fn new(n: usize, m: usize, c: Vec<f64>, s: Vec<f64>) -> Option<Self> {
        let len = c_len(n, m)?;
        (m <= n && c.len() == len && s.len() == len - (n + 1)).then_some(Self { n, m, c, s })
    }

    /// Maximum degree N.
    pub fn max_degree(&self) -> usize {
        self.n
    }

    /// Maximum order M.
    pub fn max_order(&self) -> usize {
        self.m
    }

    /// Index of (n, m) in the C column (the first of column m is m(N+1) − m(m−1)/2).
    fn index(&self, n: usize, m: usize) -> usize {
        m * (self.n + 1) - m * m.saturating_sub(1) / 2 + (n - m)
    }

    /// Cₙₘ (0 outside the set).
    pub fn c(&self, n: usize, m: usize) -> f64 {
        if m > n || n > self.n || m > self.m {
            return 0.0;
        }
        self.c[self.index(n, m)]
    }

    /// Sₙₘ (0 outside the set and for m = 0).
    pub fn s(&self, n: usize, m: usize) -> f64 {
        if m == 0 || m > n || n > self.n || m > self.m {
            return 0.0;
        }
        self.s[self.index(n, m) - (self.n + 1)]
    }

    /// Adds `v` to the zonal Cₙ₀ (ignored outside the set).
    pub(crate) fn add_zonal(&mut self, n: usize, v: f64) {
        if n <= self.n {
            self.c[n] += v;
        }
    }

    /// The set cut at degree `n` and order `m` (each no more than the set's own).
    pub fn truncate(&self, n: usize, m: usize) -> Self {
        let n = n.min(self.n);
        let m = m.min(self.m).min(n);
        let mut c = Vec::with_capacity(c_len(n, m).unwrap_or(0));
        let mut s = Vec::with_capacity(c_len(n, m).unwrap_or(0).saturating_sub(n + 1));
        for j in 0..=m {
            let k = self.index(j, j);
            c.extend_from_slice(&self.c[k..k + (n - j + 1)]);
            if j > 0 {
                let k = k - (self.n + 1);
                s.extend_from_slice(&self.s[k..k + (n - j + 1)]);
            }
        }
        Self { n, m, c, s }
    }

    /// The set × `k`.
    pub(crate) fn scaled(&self, k: f64) -> Self {
        let mul = |v: &[f64]| v.iter().map(|x| x * k).collect();
        Self {
            n: self.n,
            m: self.m,
            c: mul(&self.c),
            s: mul(&self.s),
        }
    }

    /// The C and S columns, as stored (for writing a file).
    pub fn columns(&self) -> (&[f64], &[f64]) {
        (&self.c, &self.s)
    }

    /// √k for k = 0..=2N+5 (and at least to 15, read by the last outer step), the table the
    /// recurrences read.
    pub(crate) fn roots(n: usize) -> Vec<f64> {
        (0..(2 * n + 6).max(16))
            .map(|k| (k as f64).sqrt())
            .collect()
    }

    /// V at the Cartesian point (x, y, z) for reference radius `a` (dimensionless:
    /// Σ (a/r)ⁿ⁺¹ …). `root` is [`Coefficients::roots`] of at least this degree.
    pub(crate) fn value(&self, norm: Normalization, root: &[f64], a: f64, p: [f64; 3]) -> f64 {
        self.sum::<false>(norm, root, a, p).0
    }

    /// V and its Cartesian gradient (per metre) at (x, y, z).
    pub(crate) fn gradient(
        &self,
        norm: Normalization,
        root: &[f64],
        a: f64,
        p: [f64; 3],
    ) -> (f64, [f64; 3]) {
        self.sum::<true>(norm, root, a, p)
    }

    /// The Clenshaw summation (GeographicLib's `SphericalEngine::Value`, written anew). The
    /// gradient is accumulated in spherical components (∂/∂r, (1/r)∂/∂θ, (1/(r sin θ))∂/∂λ) and
    /// rotated to Cartesian at the end.
    fn sum<const GRAD: bool>(
        &self,
        norm: Normalization,
        root: &[f64],
        a: f64,
        [x, y, z]: [f64; 3],
    ) -> (f64, [f64; 3]) {
        let nmax = self.n;
        if root.len() < (2 * nmax + 6).max(16) {
            return (f64::NAN, [f64::NAN; 3]);
        }
        let p = x.hypot(y);
        // On the axis any longitude will do: take λ = 0.
        let (cl, sl) = if p != 0.0 { (x / p, y / p) } else { (1.0, 0.0) };
        let r = z.hypot(p);
        let t = if r != 0.0 { z / r } else { 0.0 };
        let u = if r != 0.0 { (p / r).max(MIN_SIN) } else { 1.0 };
        let q = a / r;
        let q2 = q * q;
        let uq = u * q;
        let uq2 = uq * uq;
        let tu = t / u;

        // Outer accumulators, [v[m+1], v[m+2]], for the value and the three derivatives.
        let (mut vc, mut vs) = ([0.0; 2], [0.0; 2]);
        let (mut vrc, mut vrs) = ([0.0; 2], [0.0; 2]);
        let (mut vtc, mut vts) = ([0.0; 2], [0.0; 2]);
        let (mut vlc, mut vls) = ([0.0; 2], [0.0; 2]);

        for m in (0..=self.m).rev() {
            // Inner accumulators, [y_{n+1}, y_{n+2}].
            let (mut wc, mut ws) = ([0.0; 2], [0.0; 2]);
            let (mut wrc, mut wrs) = ([0.0; 2], [0.0; 2]);
            let (mut wtc, mut wts) = ([0.0; 2], [0.0; 2]);
            let k = self.index(m, m);
            let len = nmax - m + 1;
            let cc = &self.c[k..k + len];
            let ss = if m > 0 {
                let k = k - (nmax + 1);
                &self.s[k..k + len]
            } else {
                &[][..]
            };
            // Inner sum over n = N..m: y_n = α_n y_{n+1} + β_{n+1} y_{n+2} + Cₙₘ, where
            // α_n = q·t·aₙ₊₁,ₘ and β_{n+1} = −q²·bₙ₊₂,ₘ are the Legendre recurrence's
            // coefficients (scaled by (a/r) per degree).
            for (i, &cnm) in cc.iter().enumerate().rev() {
                let n = m + i;
                let (ax, b) = match norm {
                    Normalization::Full => {
                        let w = root[2 * n + 1] / (root[n - m + 1] * root[n + m + 1]);
                        (
                            q * w * root[2 * n + 3],
                            -q2 * root[2 * n + 5] / (w * root[n - m + 2] * root[n + m + 2]),
                        )
                    }
                    Normalization::Schmidt => {
                        let w = root[n - m + 1] * root[n + m + 1];
                        (
                            q * (2 * n + 1) as f64 / w,
                            -q2 * w / (root[n - m + 2] * root[n + m + 2]),
                        )
                    }
                };
                let al = t * ax;
                let rc = cnm * SCALE;
                clenshaw(&mut wc, al, b, rc);
                if GRAD {
                    clenshaw(&mut wrc, al, b, (n + 1) as f64 * rc);
                    // d/dθ of α_n is −sin θ·q·aₙ₊₁,ₘ; wc[1] now holds y_{n+1}.
                    clenshaw(&mut wtc, al, b, -(u * ax * wc[1]));
                }
                if m > 0 {
                    let rs = ss[i] * SCALE;
                    clenshaw(&mut ws, al, b, rs);
                    if GRAD {
                        clenshaw(&mut wrs, al, b, (n + 1) as f64 * rs);
                        clenshaw(&mut wts, al, b, -(u * ax * ws[1]));
                    }
                }
            }
            if m > 0 {
                // Outer step: Pₘ₊₁,ₘ₊₁ = sₘ₊₁ sin θ Pₘₘ and cos (m+1)λ = 2 cos λ cos mλ −
                // cos (m−1)λ give α_m = 2 cos λ·uq·sₘ₊₁, β_{m+1} = −uq²·sₘ₊₂·sₘ₊₁.
                let (v, b) = match norm {
                    Normalization::Full => {
                        let v = root[2] * root[2 * m + 3] / root[m + 1];
                        (v, -v * root[2 * m + 5] / (root[8] * root[m + 2]) * uq2)
                    }
                    Normalization::Schmidt => {
                        let v = root[2] * root[2 * m + 1] / root[m + 1];
                        (v, -v * root[2 * m + 3] / (root[8] * root[m + 2]) * uq2)
                    }
                };
                let al = cl * v * uq;
                clenshaw(&mut vc, al, b, wc[0]);
                clenshaw(&mut vs, al, b, ws[0]);
                if GRAD {
                    // d/dθ sinᵐθ = m (cos θ / sin θ) sinᵐθ: the Pₘₘ factor's derivative.
                    wtc[0] += m as f64 * tu * wc[0];
                    wts[0] += m as f64 * tu * ws[0];
                    clenshaw(&mut vrc, al, b, wrc[0]);
                    clenshaw(&mut vrs, al, b, wrs[0]);
                    clenshaw(&mut vtc, al, b, wtc[0]);
                    clenshaw(&mut vts, al, b, wts[0]);
                    // d/dλ (Sc cos mλ + Ss sin mλ) = m Ss cos mλ − m Sc sin mλ.
                    clenshaw(&mut vlc, al, b, m as f64 * ws[0]);
                    clenshaw(&mut vls, al, b, -(m as f64 * wc[0]));
                }
            } else {
                // The last step: F₀ = (1, 0), F₁ = P₁₁/sin θ·uq·(cos λ, sin λ).
                let (al, b) = match norm {
                    Normalization::Full => (root[3] * uq, -root[15] / 2.0 * uq2),
                    Normalization::Schmidt => (uq, -root[3] / 2.0 * uq2),
                };
                let mut qs = q / SCALE;
                vc[0] = qs * (wc[0] + al * (cl * vc[0] + sl * vs[0]) + b * vc[1]);
                if GRAD {
                    qs /= r;
                    vrc[0] = -qs * (wrc[0] + al * (cl * vrc[0] + sl * vrs[0]) + b * vrc[1]);
                    vtc[0] = qs * (wtc[0] + al * (cl * vtc[0] + sl * vts[0]) + b * vtc[1]);
                    vlc[0] = qs / u * (al * (cl * vlc[0] + sl * vls[0]) + b * vlc[1]);
                }
            }
        }
        let (vc, vrc, vtc, vlc) = (vc[0], vrc[0], vtc[0], vlc[0]);
        if !GRAD {
            return (vc, [0.0; 3]);
        }
        // r̂ = (u cos λ, u sin λ, t), θ̂ = (t cos λ, t sin λ, −u), λ̂ = (−sin λ, cos λ, 0).
        let h = u * vrc + t * vtc;
        (
            vc,
            [cl * h - sl * vlc, sl * h + cl * vlc, t * vrc - u * vtc],
        )
    }
}

/// One Clenshaw step on `y = [y_{k+1}, y_{k+2}]`: y_k = α y_{k+1} + β y_{k+2} + r, shifted in.
#[inline(always)]
fn clenshaw(y: &mut [f64; 2], al: f64, b: f64, r: f64) {
    let w = al * y[0] + b * y[1] + r;
    y[1] = y[0];
    y[0] = w;
}

#[cfg(test)]
// Index loops read as the formulas they check.
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    /// Fully normalised P̄ₙₘ(cos θ) for all n, m ≤ nmax by the standard column recurrences.
    fn legendre(nmax: usize, th: f64) -> Vec<Vec<f64>> {
        let (t, u) = (th.cos(), th.sin());
        let mut p = vec![vec![0.0; nmax + 1]; nmax + 1];
        p[0][0] = 1.0;
        for m in 1..=nmax {
            let f = if m == 1 {
                3f64.sqrt()
            } else {
                ((2 * m + 1) as f64 / (2 * m) as f64).sqrt()
            };
            p[m][m] = f * u * p[m - 1][m - 1];
        }
        for m in 0..=nmax {
            for n in m + 1..=nmax {
                let (nf, mf) = (n as f64, m as f64);
                let an = ((2.0 * nf - 1.0) * (2.0 * nf + 1.0) / ((nf - mf) * (nf + mf))).sqrt();
                let bn = ((2.0 * nf + 1.0) * (nf + mf - 1.0) * (nf - mf - 1.0)
                    / ((nf - mf) * (nf + mf) * (2.0 * nf - 3.0)))
                    .sqrt();
                p[n][m] = an * t * p[n - 1][m] - if n >= m + 2 { bn * p[n - 2][m] } else { 0.0 };
            }
        }
        p
    }

    fn sample(n: usize, m: usize) -> Coefficients {
        let mut k = 1u64;
        let mut next = || {
            k = k
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((k >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let len = c_len(n, m).unwrap();
        let c: Vec<f64> = (0..len).map(|_| next()).collect();
        let s: Vec<f64> = (0..len - (n + 1)).map(|_| next()).collect();
        Coefficients::new(n, m, c, s).unwrap()
    }

    fn direct(cf: &Coefficients, a: f64, r: f64, th: f64, la: f64) -> f64 {
        let p = legendre(cf.n, th);
        let mut v = 0.0;
        for n in 0..=cf.n {
            for m in 0..=n.min(cf.m) {
                let ml = m as f64 * la;
                v += (a / r).powi(n as i32 + 1)
                    * (cf.c(n, m) * ml.cos() + cf.s(n, m) * ml.sin())
                    * p[n][m];
            }
        }
        v
    }

    fn cart(r: f64, th: f64, la: f64) -> [f64; 3] {
        [
            r * th.sin() * la.cos(),
            r * th.sin() * la.sin(),
            r * th.cos(),
        ]
    }

    #[test]
    fn clenshaw_matches_the_direct_sum_and_its_gradient() {
        let cf = sample(12, 9);
        let root = Coefficients::roots(12);
        for &(th, la) in &[(0.3, 1.1), (1.5, -2.9), (2.9, 0.2), (1e-3, 0.7)] {
            let r = 1.1;
            let v = cf.value(Normalization::Full, &root, 1.0, cart(r, th, la));
            let want = direct(&cf, 1.0, r, th, la);
            assert!((v - want).abs() < 1e-12 * want.abs().max(1.0), "{v} {want}");
            let (_, g) = cf.gradient(Normalization::Full, &root, 1.0, cart(r, th, la));
            let x = cart(r, th, la);
            for (i, gi) in g.iter().enumerate() {
                let hstep = 1e-6;
                let (mut xp, mut xm) = (x, x);
                xp[i] += hstep;
                xm[i] -= hstep;
                let num = (cf.value(Normalization::Full, &root, 1.0, xp)
                    - cf.value(Normalization::Full, &root, 1.0, xm))
                    / (2.0 * hstep);
                assert!((gi - num).abs() < 1e-7, "component {i}: {gi} {num}");
            }
        }
    }

    #[test]
    fn truncation_keeps_the_lower_coefficients() {
        let cf = sample(10, 10);
        let t = cf.truncate(6, 4);
        assert_eq!((t.max_degree(), t.max_order()), (6, 4));
        for n in 0..=6 {
            for m in 0..=n.min(4) {
                assert_eq!(t.c(n, m), cf.c(n, m));
                assert_eq!(t.s(n, m), cf.s(n, m));
            }
        }
        assert_eq!(t.c(7, 0), 0.0);
        assert_eq!(t.c(5, 5), 0.0);
    }
}
