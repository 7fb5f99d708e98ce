#!/usr/bin/env python3
"""The minimal numpy + pyerfa baseline of docs/performance.md's ratio: the least a numpy
user would write to turn an hour of tracker attitudes into per-window Earth-fixed
attitudes, timed as a whole process (`hyperfine 'python3 scripts/numpy_minimal.py'`)
against `starfix solve`.

One hour of a static rig at 5 Hz (18 000 frames), 60 windows of 300 frames:
- per frame, C_e^i from ERFA `c2t06a` (IAU 2006/2000A, CIO based; UT1 - UTC and polar
  motion constant);
- per frame, annual aberration of the boresight only (ERFA `epv00` + `ab`), applied as the
  small rotation that takes the catalogue boresight to the apparent one;
- per window, the Karcher mean on SO(3) (chordal start, geodesic steps to 1e-13 rad).
Nothing else: no decoding, no merge, no clock model, no tilt, no refraction, no diurnal
aberration, no outlier gate, no solve, no covariance, no JSON (all of which starfix does).

The input attitudes are synthetic (a static rig turned by the Earth rotation angle alone,
ERFA `era00`, plus the paper's tracker noise); making them is a small part of the run.
Usage: python3 scripts/numpy_minimal.py   (numpy >= 1.20, pyerfa >= 2.0)
"""

import erfa
import numpy as np

N, W = 18_000, 300  # frames, frames per window
JD0 = 2460477.5 + 20 / 24  # 2024-06-15T20:00:00 UTC
DUT1, XP, YP = 0.0, 1e-6, 1e-6
AS2R = np.radians(1 / 3600)


def rz(a):
    """Rotations about z, batched over a."""
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def skew(w):
    z = np.zeros(w.shape[:-1])
    return np.stack([np.stack([z, -w[..., 2], w[..., 1]], -1),
                     np.stack([w[..., 2], z, -w[..., 0]], -1),
                     np.stack([-w[..., 1], w[..., 0], z], -1)], -2)


def exp_so3(w):
    """Rodrigues, batched."""
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    k = skew(w)
    safe = np.maximum(th, 1e-300)
    a = np.where(th < 1e-12, 1.0, np.sin(th) / safe)
    b = np.where(th < 1e-12, 0.5, (1 - np.cos(th)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


def log_so3(r):
    """Rotation vectors, batched."""
    c = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    th = np.arccos(c)
    v = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0],
                  r[..., 1, 0] - r[..., 0, 1]], -1)
    f = np.where(th < 1e-8, 0.5, th / (2 * np.sin(np.maximum(th, 1e-300))))
    return v * f[..., None]


def karcher(r):
    """Chordal start (SVD projection of the sum), then geodesic mean steps."""
    u, _, vt = np.linalg.svd(r.sum(0))
    m = u @ np.diag([1, 1, np.linalg.det(u @ vt)]) @ vt
    for _ in range(100):
        step = log_so3(m.T @ r).mean(0)
        m = m @ exp_so3(step)
        if np.linalg.norm(step) < 1e-13:
            break
    return m


def main():
    rng = np.random.default_rng(1)
    utc = JD0 + np.arange(N) * 0.2 / 86400.0
    tt = utc + (37 + 32.184) / 86400.0
    # Synthetic reported attitudes C_s^i: a fixed Earth-fixed attitude turned back by the
    # Earth rotation angle, with 15" / 15" / 100" of noise.
    c_s_e_true = exp_so3(np.array([0.3, -0.2, 1.1]))
    noise = rng.normal(0, 1, (N, 3)) * np.array([15, 15, 100]) * AS2R
    era = erfa.era00(utc, 0.0)
    c_s_i = rz(era) @ c_s_e_true @ exp_so3(noise)  # c2t06a is R3(ERA)·… = rz(-ERA)·…

    # The reduction.
    c2t = erfa.c2t06a(tt, 0.0, utc + DUT1 / 86400, 0.0, XP, YP)  # C_e^i's transpose, per frame
    pvh, pvb = erfa.epv00(tt, 0.0)
    v = pvb["v"] * (erfa.DAU / erfa.DAYSEC) / erfa.CMPS
    s = np.linalg.norm(pvh["p"], axis=-1)
    bm1 = np.sqrt(1 - np.sum(v * v, -1))
    b = c_s_i[:, :, 2]  # the boresight (sensor z) in the celestial frame
    a = erfa.ab(b, v, s, bm1)
    axis = np.cross(b, a)  # small rotation b -> a: angle ~ |b x a|
    c_s_e = c2t @ exp_so3(np.arcsin(np.clip(np.linalg.norm(axis, axis=-1), 0, 1))[:, None]
                          * axis / np.maximum(np.linalg.norm(axis, axis=-1), 1e-300)[:, None]) @ c_s_i
    means = [karcher(c_s_e[k:k + W]) for k in range(0, N, W)]
    spread = max(np.linalg.norm(log_so3(m.T @ c_s_e_true)) for m in means) / AS2R
    # A sanity check, not a test: against the ERA-only truth the means are off by the CIP's
    # offset from the GCRS pole (X grows 2004"/century: ~490" in 2024) and the aberration
    # (< 21"); 477" here.
    print(f"numpy+pyerfa minimal: {N} frames, {len(means)} windows, "
          f"largest offset from the ERA-only truth {spread:.0f} arcsec")


if __name__ == "__main__":
    main()
