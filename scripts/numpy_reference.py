#!/usr/bin/env python3
"""The throughput reference: starfix's window reduction written with numpy +
pyerfa, from arrays, vectorised the way one would write it in numpy.

One hour of a static rig: 18 000 tracker attitudes (5 Hz), 72 000 tilt samples (20 Hz),
windows of 300 frames. Per frame, per pass:

- C_e^i from ERFA `c2t06a` (IAU 2006/2000A, CIO based; UT1-UTC and polar motion constant);
- the tracker correction rebuilt as starfix does it (fusion/src/correct.rs, over
  fusion/src/sky.rs and fusion/src/wahba.rs): a 48-star virtual field (6 rings x 8 over a
  20 deg field of view) pushed through ERFA `ab` (annual aberration from `epv00`; in the
  second pass plus the site's diurnal velocity) and, in the second pass, Bennett refraction
  (paper eq. 2, fixed point along the vertical circle); the rotation refitted by SVD
  (Wahba), twice, and applied: C_s^e = c2t Q C_s^i.

Per window: chordal mean (eigh of sum q q^T), a Karcher refinement (eq. 24/30) with the
8 x median outlier gate, the tilt mean, the solve of eq. 12. Pass 1 has no site (annual
aberration only), pass 2 reduces at the pass-1 position (`position_passes = 1`, as the
pipeline runs).

What it does NOT do, against the Rust figure (`cargo bench -p starfix-pipeline --bench
pipeline`): no decoding of bytes, no time-ordered merge, no clock model, no motion trends,
no covariance propagation, no chi-square, no JSON (all of which the Rust figure includes).
What it does MORE: `c2t06a` evaluates the full nutation series per frame, where starfix
interpolates X, Y, s on a 3-hour grid and the corrections on 60-s knots — the printed
breakdown shows that share separately, so a reader can take the ratio either way.

The synthetic attitudes are made with the same forward model (true attitude, then the
reported one a tracker would give), so the printed position error checks the reduction.

Usage: python3 scripts/numpy_reference.py [--noise-free]   (numpy >= 1.20, pyerfa >= 2.0)
Noise-free, the fixes agree with the simulated position within 0.01 arcsec (one position
pass with a 0.5 deg tilt leaves ~0.006 arcsec east).
"""

import sys
import time

import erfa
import numpy as np

N, NT, W = 18_000, 72_000, 300  # frames, tilt samples, frames per window
LAT, LON, AZ = np.radians(35.0), np.radians(50.0), np.radians(30.0)
P_KPA, T_C = 101.0, 10.0
JD0 = 2460477.5 + 20 / 24  # 2024-06-15T20:00:00 UTC
DUT1, XP, YP = 0.0, 1e-6, 1e-6
OM = 1.00273781191135448 * 2 * np.pi / 86400.0  # rad/s (ERFA pvtob)


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def ring_field():
    half = np.radians(10.0)
    pts = []
    for k in range(6):
        # equal-area rings out to the half field of view
        th = np.arccos(1 - (k + 0.5) / 6 * (1 - np.cos(half)))
        for j in range(8):
            ph = 2 * np.pi * j / 8 + k * np.pi / 8
            pts.append([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
    return np.array(pts)


FIELD = ring_field()  # (48, 3), sensor frame


def bennett_deg(el_app_deg):
    """Paper eq. 2: R in degrees for apparent elevation in degrees."""
    return (P_KPA / 101) * (283 / (273 + T_C)) / 60 / np.tan(
        np.radians(el_app_deg + 7.31 / (el_app_deg + 4.4)))


def apparent(u, v, s, bm1, up):
    """Catalogue directions u (N,48,3) -> apparent: ab, then refraction when up is given."""
    a = erfa.ab(u, v[:, None, :], s[:, None], bm1[:, None])
    if up is None:
        return a
    sin_el = np.clip(np.einsum("nsi,ni->ns", a, up), -1, 1)
    el = np.degrees(np.arcsin(sin_el))
    el_app = el.copy()
    for _ in range(6):
        el_app = el + bennett_deg(el_app)
    dr = np.radians(el_app - el)
    tz = up[:, None, :] - a * sin_el[..., None]
    n = np.linalg.norm(tz, axis=-1, keepdims=True)
    return a * np.cos(dr)[..., None] + tz / np.maximum(n, 1e-300) * np.sin(dr)[..., None]


def wahba(p, u):
    """Best rotation R with p ~ R u, batched (N,48,3)."""
    b = np.einsum("nsi,nsj->nij", p, u)
    uu, _, vt = np.linalg.svd(b)
    d = np.sign(np.linalg.det(uu @ vt))
    uu[:, :, 2] *= d[:, None]
    return uu @ vt


def correction(c_s_i, sky, up):
    """Q with C_true = Q C_reported, fitted twice around the estimate (correct.rs `fit`)."""
    v, s, bm1 = sky
    q = np.broadcast_to(np.eye(3), c_s_i.shape).copy()
    for _ in range(2):
        u = np.einsum("nij,sj->nsi", q @ c_s_i, FIELD)
        q = wahba(apparent(u, v, s, bm1, up), u)
    return q


def quat(r):
    """Rotation matrices (N,3,3) -> unit quaternions (N,4) [w,x,y,z], up to sign, as the
    top eigenvector of Bar-Itzhack's symmetric 4x4 (robust for any attitude; the chordal
    mean below is sign-invariant)."""
    m = np.zeros(r.shape[:-2] + (4, 4))
    m[..., 0, 0] = r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2]
    m[..., 1, 1] = r[..., 0, 0] - r[..., 1, 1] - r[..., 2, 2]
    m[..., 2, 2] = -r[..., 0, 0] + r[..., 1, 1] - r[..., 2, 2]
    m[..., 3, 3] = -r[..., 0, 0] - r[..., 1, 1] + r[..., 2, 2]
    m[..., 0, 1] = m[..., 1, 0] = r[..., 2, 1] - r[..., 1, 2]
    m[..., 0, 2] = m[..., 2, 0] = r[..., 0, 2] - r[..., 2, 0]
    m[..., 0, 3] = m[..., 3, 0] = r[..., 1, 0] - r[..., 0, 1]
    m[..., 1, 2] = m[..., 2, 1] = r[..., 1, 0] + r[..., 0, 1]
    m[..., 1, 3] = m[..., 3, 1] = r[..., 0, 2] + r[..., 2, 0]
    m[..., 2, 3] = m[..., 3, 2] = r[..., 2, 1] + r[..., 1, 2]
    return np.linalg.eigh(m)[1][..., -1]


def qmat(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def log_so3(r):
    """Rotation vectors of (N,3,3)."""
    c = np.clip((np.trace(r, axis1=1, axis2=2) - 1) / 2, -1, 1)
    th = np.arccos(c)
    v = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], -1)
    f = np.where(th < 1e-8, 0.5, th / (2 * np.sin(np.maximum(th, 1e-300))))
    return v * f[:, None]


def exp_so3(w):
    th = np.linalg.norm(w)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(th) / th * k + (1 - np.cos(th)) / th**2 * (k @ k)


def karcher(r):
    """Chordal start, geodesic mean iterations, 8 x median gate (fusion/src/karcher.rs)."""
    keep = np.ones(len(r), bool)
    for _ in range(5):
        qs = quat(r[keep])
        m = qmat(np.linalg.eigh(qs.T @ qs)[1][:, -1])
        for _ in range(100):
            step = log_so3(np.einsum("ji,njk->nik", m, r[keep])).mean(0)
            m = m @ exp_so3(step)
            if np.linalg.norm(step) < 1e-13:
                break
        dist = np.linalg.norm(log_so3(np.einsum("ji,njk->nik", m, r)), axis=1)
        new = dist <= max(8 * np.median(dist[keep]), np.radians(10 / 3600))
        if (new == keep).all():
            break
        keep = new
    return m


def solve12(c_s_e, roll, pitch, mount):
    """Eq. 12: C* = C_s^e C_b^s Rx(roll)^T Ry(pitch)^T = Rz(lon) Ry(-lat - pi/2) Rz(az)."""
    c = c_s_e @ mount @ rx(roll).T @ ry(pitch).T
    lat = np.arcsin(-c[2, 2])
    lon = np.arctan2(-c[1, 2], -c[0, 2])
    az = np.arctan2(-c[2, 1], c[2, 0])
    return lat, lon, az


def sky_of(tt, c_e_i, site):
    pvh, pvb = erfa.epv00(tt, 0.0)
    v = pvb["v"] * (erfa.DAU / erfa.DAYSEC) / erfa.CMPS
    s = np.linalg.norm(pvh["p"], axis=-1)
    up = None
    if site is not None:
        lat, lon = site
        r = erfa.gd2gc(1, lon, lat, 0.0)
        v = v + np.einsum("nij,j->ni", c_e_i, np.cross([0, 0, OM], r)) / erfa.CMPS
        up = np.einsum("nij,j->ni", c_e_i,
                       [np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    bm1 = np.sqrt(1 - np.sum(v * v, -1))
    return (v, s, bm1), up


def main():
    rng = np.random.default_rng(1)
    utc = JD0 + np.arange(N) * 0.2 / 86400.0
    tt = utc + (37 + 32.184) / 86400.0
    mount = rx(np.pi)  # C_b^s: 180 deg about x (tracker at the zenith)
    roll0, pitch0 = np.radians(0.5), np.radians(-0.25)
    c_s_e_true = rz(LON) @ ry(-LAT - np.pi / 2) @ rz(AZ) @ ry(pitch0) @ rx(roll0) @ mount.T

    # Synthetic input (not timed): the attitude a tracker reports, with the paper's noise.
    c2t = erfa.c2t06a(tt, 0.0, utc + DUT1 / 86400, 0.0, XP, YP)
    c_e_i = np.transpose(c2t, (0, 2, 1))
    c_true_i = np.einsum("nij,jk->nik", c_e_i, c_s_e_true)
    sky, up = sky_of(tt, c_e_i, (LAT, LON))
    q_true = correction(c_true_i, sky, up)
    as2r = np.radians(1 / 3600)
    g = 0.0 if "--noise-free" in sys.argv else 1.0
    noise = g * np.stack([rng.normal(0, 15 * as2r, N), rng.normal(0, 15 * as2r, N),
                          rng.normal(0, 100 * as2r, N)], -1)
    c_rep = np.einsum("nji,njk->nik", q_true, c_true_i) @ np.array([exp_so3(w) for w in noise])
    tilt = np.array([roll0, pitch0]) + g * rng.normal(0, 100e-6, (NT, 2))

    # The timed reduction, from arrays.
    t = {}
    t0 = time.perf_counter()
    c2t = erfa.c2t06a(tt, 0.0, utc + DUT1 / 86400, 0.0, XP, YP)
    c_e_i = np.transpose(c2t, (0, 2, 1))
    t["c2t06a"] = time.perf_counter() - t0
    fixes = []
    t1 = time.perf_counter()
    for k in range(0, N, W):
        sl = slice(k, k + W)
        tm = tilt[4 * k:4 * (k + W)].mean(0)
        site = None
        for _ in range(2):
            sky, up = sky_of(tt[sl], c_e_i[sl], site)
            q = correction(c_rep[sl], sky, up)
            c_s_e = np.einsum("nij,njk,nkl->nil", c2t[sl], q, c_rep[sl])
            lat, lon, az = solve12(karcher(c_s_e), tm[0], tm[1], mount)
            site = (lat, lon)
        fixes.append((lat, lon, az))
    t["windows"] = time.perf_counter() - t1
    total = time.perf_counter() - t0
    f = np.array(fixes)
    err_n = (f[:, 0] - LAT) * 6371e3
    err_e = (f[:, 1] - LON) * 6371e3 * np.cos(LAT)
    print(f"numpy+pyerfa one hour ({N} frames, {NT} tilt samples, {len(fixes)} windows): "
          f"{total:.3f} s  (c2t06a {t['c2t06a']:.3f} s, windows {t['windows']:.3f} s)")
    # Expected with noise: ~33 m per axis (solve_noise's 56 m per 100 frames over sqrt 3).
    print(f"position error rms: north {np.sqrt(np.mean(err_n**2)):.3f} m, "
          f"east {np.sqrt(np.mean(err_e**2)):.3f} m, max |az| "
          f"{np.degrees(np.abs(f[:, 2] - AZ).max()) * 3600:.4f} arcsec")


if __name__ == "__main__":
    main()
