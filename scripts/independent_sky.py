#!/usr/bin/env python3
"""Independent truth for fusion/tests/independent_sky.rs: what a real star tracker reports,
computed with ERFA's full astrometry (pyerfa), not with starfix's own forward model.

    pip install pyerfa numpy
    python3 scripts/independent_sky.py > fusion/tests/data/independent_sky.json

Deterministic (no randomness; floats printed with repr(), which round-trips exactly).

For every case: a rig at a known astronomical latitude, longitude and height (no deflection of
the vertical, so ERFA's geodetic site is the plumb-line site), with body attitude
C_b^n = Rz(azimuth) Ry(pitch) Rx(roll) (paper eq. 4, NED) and tracker mount
C_s^b = Rz(yaw) Ry(pitch) Rx(roll) (docs/interface.md [mount]). Per frame (a window at 5 Hz):

1. a symmetric grid of star directions in the sensor frame (tangent-plane grid, 3° spacing,
   within 10° of the boresight: the 20° field of view of starfix's Reducer) is mapped to
   observed azimuth / zenith distance through the true C_s^n = C_b^n C_s^b;
2. `erfa.atoc13` turns each observed place into a catalogue (ICRS) RA/Dec, zero proper
   motion and parallax; `erfa.atco13` maps the catalogue place forward again, and it is this
   forward observed place (the truth: light deflection by the Sun, annual + diurnal
   aberration with the observer's full velocity, IAU 2006/2000A, ERA from UT1, polar motion
   with s') that the tracker "sees", rotated into the sensor frame;
3. the tracker's attitude is the Wahba (SVD) fit taking sensor-frame directions to the
   catalogue directions: C_s^i, reported as a scalar-first Hamilton quaternion (w >= 0).

Refraction is off (phpa = 0) in every case but one (`refraction_on`), which uses ERFA's own
refraction (refco via atco13) to measure the size of the Bennett-vs-ERFA difference.

A second quaternion per frame, `q_nodefl`, is the same fit with the Sun's light deflection
switched off (astrom.em set to 1e12 au before atciqz/atioq; `ab`'s use of em changes by
2e-8 x 1e-4 rad): starfix does not model deflection, so that quaternion isolates everything
else.

A third, `q_matrix`, is ERFA's matrix route: C_e^i = c2tcio^T, `ab` with the observer's
barycentric velocity (epv00 + pvtob), with the star field spread evenly in catalogue
directions (as starfix's own virtual fields are) instead of on the detector. The two routes
differ by ~1 mas (printed per case on stderr): moving a field by 20" of aberration moves its
best-fit rotation by ~20" x 1e-4; spreading the matrix route's field evenly in apparent
directions instead closes the gap to < 0.001 mas (checked while writing this script).

EOP: either read from data/eop/finals2000A.all (Bulletin A columns per ReadMe.finals2000A,
4-point Lagrange interpolation of xp, yp, dX, dY and UT1-TAI, as IERS interp.f without its
tidal terms), or an explicit constant table whose finals2000A-format text is written into the
JSON for starfix to parse (values exaggerated so a sign error in dX/dY is visible).
"""
import json
import math
import os
import sys

import erfa
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
FINALS = os.path.join(HERE, "..", "data", "eop", "finals2000A.all")
AS2R = erfa.DAS2R
MAS2R = AS2R / 1000.0
D2R = math.pi / 180.0

STEP_S = 0.2
FRAMES = 300  # 60 s at 5 Hz
GRID_DEG = 3.0
HALF_FOV_DEG = 10.0


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def zyx(roll_deg, pitch_deg, yaw_deg):
    return rz(yaw_deg * D2R) @ ry(pitch_deg * D2R) @ rx(roll_deg * D2R)


# ---------------------------------------------------------------------------------- EOP


def read_finals(path):
    """{mjd: (xp", yp", ut1-utc s, dX mas, dY mas)} from the Bulletin A columns."""
    rows = {}
    with open(path) as fh:
        for line in fh:
            def col(a, b):
                s = line[a - 1:b].strip()
                return float(s) if s else None
            mjd = col(8, 15)
            xp, yp, dut = col(19, 27), col(38, 46), col(59, 68)
            if mjd is None or xp is None or yp is None or dut is None:
                continue
            dx, dy = col(98, 106), col(117, 125)
            rows[int(mjd)] = (xp, yp, dut, dx or 0.0, dy or 0.0)
    return rows


def tai_minus_utc(mjd):
    y, m, d, _ = erfa.jd2cal(2400000.5, float(mjd))
    return erfa.dat(int(y), int(m), int(d), 0.0)


def lagrange(xs, ys, x):
    out = 0.0
    for i, (xi, yi) in enumerate(zip(xs, ys)):
        w = 1.0
        for j, xj in enumerate(xs):
            if j != i:
                w *= (x - xj) / (xi - xj)
        out += w * yi
    return out


def eop_from_finals(rows, mjd_utc, dat_now):
    """xp, yp (rad), dut1 (s), dX, dY (rad) at a fractional UTC MJD."""
    i = math.floor(mjd_utc)
    days = [i - 1, i, i + 1, i + 2]
    vals = []
    for k in range(5):
        ys = []
        for d in days:
            r = rows[d]
            v = r[k]
            if k == 2:  # UT1-TAI: continuous across leap seconds
                v = r[2] - tai_minus_utc(d)
            ys.append(v)
        vals.append(lagrange(days, ys, mjd_utc))
    xp, yp, ut1_tai, dx, dy = vals
    return xp * AS2R, yp * AS2R, ut1_tai + dat_now, dx * MAS2R, dy * MAS2R


def finals_line(mjd, xp, yp, dut1, dx_mas, dy_mas):
    """One finals2000A row (Bulletin A columns only), flagged I."""
    y, m, d, _ = erfa.jd2cal(2400000.5, float(mjd))
    line = [" "] * 185

    def put(a, b, text):
        text = text.rjust(b - a + 1)
        assert len(text) == b - a + 1, text
        line[a - 1:b] = list(text)

    put(1, 2, "%02d" % (y % 100))
    put(3, 4, "%2d" % m)
    put(5, 6, "%2d" % d)
    put(8, 15, "%8.2f" % mjd)
    put(17, 17, "I")
    put(19, 27, "%9.6f" % xp)
    put(28, 36, "%9.6f" % 0.0001)
    put(38, 46, "%9.6f" % yp)
    put(47, 55, "%9.6f" % 0.0001)
    put(58, 58, "I")
    put(59, 68, "%10.7f" % dut1)
    put(69, 78, "%10.7f" % 0.00001)
    put(96, 96, "I")
    put(98, 106, "%9.3f" % dx_mas)
    put(107, 115, "%9.3f" % 0.1)
    put(117, 125, "%9.3f" % dy_mas)
    put(126, 134, "%9.3f" % 0.1)
    return "".join(line).rstrip()


# --------------------------------------------------------------------------------- cases

# Sites: (name, latitude deg, east longitude deg, height m).
MID = ("mid-latitude", 35.0, 50.0, 1200.0)
NORTH = ("high-latitude", 69.65, 18.96, 100.0)
SOUTH = ("southern", -30.2407, -70.7366, 2200.0)

# Explicit EOP for the synthetic-table case: exaggerated (real |dX|, |dY| < 1 mas) so that a
# sign or transpose error in every term is far above the tolerance.
SYNTH = dict(xp=0.45, yp=-0.38, dut1=-0.65, dx_mas=60.0, dy_mas=-45.0)

CASES = [
    dict(name="level_zenith_2026", date=(2026, 12, 13), sod=15 * 3600.0, site=MID,
         tilt=(0.0, 0.0), azimuth=0.0, mount=(180.0, 0.0, 0.0), eop="finals"),
    dict(name="tilted_az137_2026", date=(2026, 3, 20), sod=4 * 3600.0 + 1800.0, site=MID,
         tilt=(12.0, -10.0), azimuth=137.0, mount=(180.0, 0.0, 0.0), eop="finals"),
    dict(name="high_latitude_off_zenith_mount_2024", date=(2024, 6, 15), sod=22 * 3600.0 + 600.0,
         site=NORTH, tilt=(0.0, 10.0), azimuth=0.0, mount=(180.0, 30.0, 0.0), eop="finals"),
    dict(name="southern_tilted_mount_2019", date=(2019, 9, 1), sod=2 * 3600.0, site=SOUTH,
         tilt=(-14.0, 8.0), azimuth=250.0, mount=(150.0, 0.0, 45.0), eop="finals"),
    dict(name="synthetic_eop_2026", date=(2026, 5, 4), sod=19 * 3600.0 + 123.0, site=MID,
         tilt=(5.0, 11.0), azimuth=300.0, mount=(180.0, 0.0, 0.0), eop="synthetic"),
    dict(name="across_the_2016_leap_second", date=(2016, 12, 31), sod=86370.0, site=SOUTH,
         tilt=(10.0, 4.0), azimuth=45.0, mount=(180.0, 0.0, 0.0), eop="finals"),
    dict(name="refraction_on", date=(2026, 12, 13), sod=15 * 3600.0, site=MID,
         tilt=(0.0, 0.0), azimuth=137.0, mount=(180.0, 30.0, 0.0), eop="finals",
         refraction=dict(pressure_hpa=1010.0, temperature_c=10.0, humidity=0.0, wl_um=0.55)),
]


def sensor_grid():
    """Tangent-plane grid, 4-fold symmetric about +z, within HALF_FOV_DEG."""
    n = int(HALF_FOV_DEG // GRID_DEG)
    out = []
    for i in range(-n, n + 1):
        for j in range(-n, n + 1):
            x, y = math.tan(i * GRID_DEG * D2R), math.tan(j * GRID_DEG * D2R)
            v = np.array([x, y, 1.0])
            v /= np.linalg.norm(v)
            if math.acos(v[2]) <= HALF_FOV_DEG * D2R + 1e-12:
                out.append(v)
    return np.array(out)


def wahba(frm, to):
    """R minimising sum |to_k - R frm_k|^2 (Markley's SVD solution)."""
    b = sum(np.outer(t, f) for f, t in zip(frm, to))
    u, _, vt = np.linalg.svd(b)
    d = np.linalg.det(u) * np.linalg.det(vt)
    return u @ np.diag([1.0, 1.0, d]) @ vt


def quat(r):
    """Scalar-first Hamilton quaternion of a rotation matrix (w >= 0), Shepperd's method."""
    t = np.trace(r)
    cands = [t, r[0, 0], r[1, 1], r[2, 2]]
    k = int(np.argmax(cands))
    if k == 0:
        w = 0.5 * math.sqrt(1 + t)
        q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
             (r[1, 0] - r[0, 1]) / (4 * w)]
    elif k == 1:
        x = 0.5 * math.sqrt(1 + 2 * r[0, 0] - t)
        q = [(r[2, 1] - r[1, 2]) / (4 * x), x, (r[0, 1] + r[1, 0]) / (4 * x),
             (r[0, 2] + r[2, 0]) / (4 * x)]
    elif k == 2:
        y = 0.5 * math.sqrt(1 + 2 * r[1, 1] - t)
        q = [(r[0, 2] - r[2, 0]) / (4 * y), (r[0, 1] + r[1, 0]) / (4 * y), y,
             (r[1, 2] + r[2, 1]) / (4 * y)]
    else:
        z = 0.5 * math.sqrt(1 + 2 * r[2, 2] - t)
        q = [(r[1, 0] - r[0, 1]) / (4 * z), (r[0, 2] + r[2, 0]) / (4 * z),
             (r[1, 2] + r[2, 1]) / (4 * z), z]
    q = np.array(q)
    q /= np.linalg.norm(q)
    if q[0] < 0:
        q = -q
    # The Hamilton formula must give r back: the convention check of this script.
    w, x, y, z = q
    h = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    assert np.abs(h - r).max() < 1e-13
    return q


def rotation_angle(qa, qb):
    """Angle between two unit quaternions, 2 atan2(|vec(qa* qb)|, |scalar|): exact near 0."""
    wa, va = qa[0], -np.asarray(qa[1:])
    wb, vb = qb[0], np.asarray(qb[1:])
    w = wa * wb - va @ vb
    v = wa * vb + wb * va + np.cross(va, vb)
    return 2.0 * math.atan2(float(np.linalg.norm(v)), abs(float(w)))


def ned(az, zd):
    """Unit NED vector of azimuth (from N through E) and zenith distance."""
    s = np.sin(zd)
    return np.stack([s * np.cos(az), s * np.sin(az), -np.cos(zd)], axis=-1)


def az_zd(n):
    return np.arctan2(n[:, 1], n[:, 0]) % (2 * math.pi), np.arccos(np.clip(-n[:, 2], -1, 1))


def day_length(y, m, d):
    """Seconds in a UTC day: 86401 when TAI-UTC steps at its end (ERFA's dat)."""
    jd1, jd2 = erfa.cal2jd(y, m, d)
    ny, nm, nd, _ = erfa.jd2cal(jd1, jd2 + 1.0)
    return 86400.0 + erfa.dat(int(ny), int(nm), int(nd), 0.0) - erfa.dat(y, m, d, 0.0)


def frame_time(case, k):
    """UTC date and second of day of frame k (a leap second reads 86400.x)."""
    y, m, d = case["date"]
    sod = case["sod"] + STEP_S * k
    n = day_length(y, m, d)
    if sod >= n:
        jd1, jd2 = erfa.cal2jd(y, m, d)
        y, m, d, _ = (int(v) for v in erfa.jd2cal(jd1, jd2 + 1.0))
        sod -= n
    return y, m, d, sod


def frame(case, rows, k, grid, c_s_n):
    y, m, d, sod = frame_time(case, k)
    hh = min(int(sod // 3600), 23)
    mi = min(int((sod - 3600 * hh) // 60), 59)
    sec = sod - 3600 * hh - 60 * mi  # 60.x inside a leap second
    utc1, utc2 = erfa.dtf2d("UTC", y, m, d, hh, mi, sec)
    mjd_utc = (utc1 - 2400000.5) + utc2
    if case["eop"] == "finals":
        xp, yp, dut1, dx, dy = eop_from_finals(rows, mjd_utc, erfa.dat(y, m, d, 0.0))
    else:
        xp, yp = SYNTH["xp"] * AS2R, SYNTH["yp"] * AS2R
        dut1, dx, dy = SYNTH["dut1"], SYNTH["dx_mas"] * MAS2R, SYNTH["dy_mas"] * MAS2R
    _, lat, lon, h = case["site"]
    elong, phi = lon * D2R, lat * D2R
    refr = case.get("refraction")
    if refr:
        phpa, tc, rh, wl = (refr["pressure_hpa"], refr["temperature_c"], refr["humidity"],
                            refr["wl_um"])
    else:
        phpa, tc, rh, wl = 0.0, 0.0, 0.0, 0.55
    # atco13/apco13 take no CIP offsets (their doc: dX, dY neglected), so the astrometry is
    # built with apco from X + dX, Y + dY (xys06a), ERA(UT1), s' and polar motion -- the
    # same steps as apco13, with the offsets added to X, Y (IERS Conventions 2010, ch. 5).
    tt1, tt2 = erfa.taitt(*erfa.utctai(utc1, utc2))
    ut11, ut12 = erfa.utcut1(utc1, utc2, dut1)
    cx, cy, s = erfa.xys06a(tt1, tt2)
    cx, cy = cx + dx, cy + dy
    pvh, pvb = erfa.epv00(tt1, tt2)  # heliocentric, barycentric (TT for TDB, as apco13)
    ebpv, ehp = pvb, pvh["p"]
    sp = erfa.sp00(tt1, tt2)
    theta = erfa.era00(ut11, ut12)
    refa, refb = erfa.refco(phpa, tc, rh, wl)
    astrom = erfa.apco(tt1, tt2, ebpv, ehp, cx, cy, s, theta, elong, phi, h, xp, yp, sp,
                       refa, refb)
    # Stars: the sensor grid placed on the sky, to catalogue places, forward again.
    az, zd = az_zd(grid @ c_s_n.T)
    ri, di = erfa.atoiq("A", az, zd, astrom)
    rc, dc = erfa.aticq(ri, di, astrom)
    u = erfa.s2c(rc, dc)
    out = {}
    for label, em in (("q", None), ("q_nodefl", 1e12)):
        a = astrom.copy()
        if em is not None:
            a["em"] = em
        ri2, di2 = erfa.atciqz(rc, dc, a)
        aob, zob, _, _, _ = erfa.atioq(ri2, di2, a)
        seen = ned(aob, zob) @ c_s_n  # rows: C_n^s n = (C_s^n)^T n
        r = wahba(seen, u)
        out[label] = quat(r)
        if em is None:
            # How far the forward observed places are from the grid (atoc inversion error).
            out["roundtrip_rad"] = float(np.max(np.linalg.norm(seen - grid, axis=1)))
    # Cross-check: erfa.atco13's own path (no dX/dY input) agrees with apco up to dX, dY.
    if k == 0:
        aob, zob, _, _, _, _ = erfa.atco13(rc, dc, 0.0, 0.0, 0.0, 0.0, utc1, utc2, dut1,
                                           elong, phi, h, xp, yp, phpa, tc, rh, wl)
        seen13 = ned(aob, zob) @ c_s_n
        out["atco13_vs_apco_rad"] = float(np.max(np.linalg.norm(
            seen13 - ned(*erfa.atioq(*erfa.atciqz(rc, dc, astrom), astrom)[:2]) @ c_s_n,
            axis=1)))
        # The only difference between the two paths is the CIP offset (apco13 neglects it).
        assert out["atco13_vs_apco_rad"] <= 1.1 * math.hypot(dx, dy) + 1e-11, out
    if k == 0:
        # Sun elongation of the boresight and the deflection there, SRS/em cot(E/2) (the
        # gradient field's rigid part is its value at the centre): what q - q_nodefl must be.
        bore = wahba(ned(*erfa.atioq(*erfa.atciqz(rc, dc, astrom), astrom)[:2]) @ c_s_n, u) @ [0, 0, 1]
        sun = -np.asarray(ehp) / np.linalg.norm(ehp)
        e = math.acos(float(np.clip(bore @ sun, -1, 1)))
        out["sun_elongation_deg"] = math.degrees(e)
        out["deflection_rad"] = erfa.SRS / float(np.linalg.norm(ehp)) / math.tan(e / 2)
    # The same sky by ERFA's matrix route: C_e^i = c2tcio^T (X + dX, Y + dY, s, ERA, polar
    # motion with s'), then `ab` with the observer's barycentric velocity (epv00 + pvtob, whose
    # velocity is in CIRS). It differs from the observed-place route above by <= 1 mas (the
    # script's stderr), and is what starfix's model should match most closely.
    c2i = erfa.c2ixys(cx, cy, s)
    c_e_i = erfa.c2tcio(c2i, theta, erfa.pom00(xp, yp, sp)).T
    lat_r, lon_r = phi, elong
    c_n_e = rz(lon_r) @ ry(-lat_r - math.pi / 2)
    c_s_i = c_e_i @ c_n_e @ c_s_n
    pv = erfa.pvtob(elong, phi, h, xp, yp, sp, theta)
    vel = (np.asarray(pvb["v"]) * (erfa.DAU / erfa.DAYSEC) + c2i.T @ pv["v"]) / erfa.CMPS
    bm1 = math.sqrt(1.0 - vel @ vel)
    cat = grid @ c_s_i.T
    app = erfa.ab(cat, vel, float(np.linalg.norm(ehp)), bm1)
    out["q_matrix"] = quat(wahba(app @ c_s_i, cat))
    out["matrix_vs_observed_rad"] = rotation_angle(out["q_matrix"], out["q_nodefl"])
    out["eop"] = dict(xp_rad=xp, yp_rad=yp, dut1_s=dut1, dx_rad=dx, dy_rad=dy)
    out["time"] = [y, m, d, sod]
    return out


def main():
    rows = read_finals(FINALS)
    grid = sensor_grid()
    out_cases = []
    for case in CASES:
        c_b_n = rz(case["azimuth"] * D2R) @ ry(case["tilt"][1] * D2R) @ rx(case["tilt"][0] * D2R)
        c_s_b = zyx(*case["mount"])
        c_s_n = c_b_n @ c_s_b
        boresight_zd = math.degrees(math.acos(-(c_s_n @ [0, 0, 1])[2]))
        frames = [frame(case, rows, k, grid, c_s_n) for k in range(FRAMES)]
        y, m, d = case["date"]
        entry = dict(
            name=case["name"],
            date=[y, m, d],
            start_sod=case["sod"],
            step_s=STEP_S,
            lat_deg=case["site"][1],
            lon_deg=case["site"][2],
            height_m=case["site"][3],
            site=case["site"][0],
            tilt_roll_deg=case["tilt"][0],
            tilt_pitch_deg=case["tilt"][1],
            azimuth_deg=case["azimuth"],
            mount_roll_deg=case["mount"][0],
            mount_pitch_deg=case["mount"][1],
            mount_yaw_deg=case["mount"][2],
            boresight_zenith_distance_deg=boresight_zd,
            eop_source=case["eop"],
            refraction=case.get("refraction"),
            stars=len(grid),
            eop_first_frame=frames[0]["eop"],
            roundtrip_max_rad=max(f["roundtrip_rad"] for f in frames),
            atco13_vs_apco_rad=frames[0]["atco13_vs_apco_rad"],
            sun_elongation_deg=frames[0]["sun_elongation_deg"],
            deflection_rad=frames[0]["deflection_rad"],
            matrix_vs_observed_max_rad=max(f["matrix_vs_observed_rad"] for f in frames),
            times=[f["time"] for f in frames],
            q=[[float(v) for v in f["q"]] for f in frames],
            q_nodefl=[[float(v) for v in f["q_nodefl"]] for f in frames],
            q_matrix=[[float(v) for v in f["q_matrix"]] for f in frames],
        )
        if case["eop"] == "synthetic":
            mjd = int(erfa.cal2jd(y, m, d)[1])
            entry["eop_table"] = "\n".join(
                finals_line(j, SYNTH["xp"], SYNTH["yp"], SYNTH["dut1"], SYNTH["dx_mas"],
                            SYNTH["dy_mas"]) for j in range(mjd - 5, mjd + 6)) + "\n"
        out_cases.append(entry)
        print("%s: boresight zd %.2f°, %d stars, round trip %.2e rad, atco13-apco %.2e rad, "
              "Sun %.1f° away, deflection %.2f mas, matrix vs observed-place route %.2f mas"
              % (case["name"], boresight_zd, len(grid), entry["roundtrip_max_rad"],
                 entry["atco13_vs_apco_rad"], entry["sun_elongation_deg"],
                 entry["deflection_rad"] / MAS2R, entry["matrix_vs_observed_max_rad"] / MAS2R),
              file=sys.stderr)
    doc = dict(
        generator="scripts/independent_sky.py",
        pyerfa=erfa.__version__,
        erfa=erfa.version.erfa_version,
        frames_per_case=FRAMES,
        grid_deg=GRID_DEG,
        half_fov_deg=HALF_FOV_DEG,
        synthetic_eop=SYNTH,
        cases=out_cases,
    )
    json.dump(doc, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
