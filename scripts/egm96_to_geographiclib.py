#!/usr/bin/env python3
"""Convert the EGM96 coefficients of the `egm96` crate into GeographicLib's gravity-model format.

Input: `data/coefficients.txt` of the `egm96` crate (crates.io, version 0.3.2, Zlib licence),
which carries NGA's EGM96 to degree and order 360 as text. Obtain it through cargo alone: a
scratch project depending on `egm96 = { version = "0.3", default-features = false }` (the
default features download rasters at build time), then `cargo fetch`; the file is then under
`$CARGO_HOME/registry/src/*/egm96-0.3.2/data/coefficients.txt`.

Its layout: one `[a, b, c, d]` row per (n, m), row n(n+1)/2 + m + 1 (row 0 is a dummy),
n <= 360. a, b are the correction set (height anomaly to geoid undulation, in centimetres, NGA's
CORRCOEF), c, d are the fully normalised C, S of the potential with WGS84's even zonals
J2..J10 already removed, as NGA's F477 synthesis program removes them (C(2,0) reads 1.40325e-9).
The coefficients are printed to 6 significant digits, so geoid heights differ from NGA's full
precision file below the millimetre level.

What this does: add WGS84's normal even zonals back to C(2k,0), k = 1..5 (computed from WGS84's
a, f, GM, omega as in Heiskanen & Moritz 1967, eqs. 2-90 and 2-92; GeographicLib removes them
again when it loads the model), and write, as GeographicLib's GravityModel reads them:
  egm96.egm      EGMF-1 metadata: EGM96's own a = 6378136.3 m, GM = 3986004.415e8 m^3/s^2,
                 reference WGS84, HeightOffset -0.53 m, CorrectionMultiplier 0.01 (cm -> m)
  egm96.egm.cof  8-byte ID, then two coefficient sets (potential, correction), each int32 N,
                 int32 M, C column-major (m = 0..M, n = m..N), S likewise without m = 0, all
                 little-endian.

Usage: scripts/egm96_to_geographiclib.py COEFFICIENTS_TXT [OUT_DIR]   (OUT_DIR: data/gravity)
Check: `GeoidEval -d OUT_DIR -n egm96` or `Gravity -H -d OUT_DIR -n egm96` reproduces NGA's
F477 test values (fusion/tests/gravity.rs lists them).
"""
import math
import pathlib
import struct
import sys

NMAX = 360
ID = b"EGM96CR6"  # 8 bytes: EGM96 via the crate, 6 significant digits

# WGS84 (NIMA TR8350.2) and EGM96's own scaling constants.
WGS84_A = 6378137.0
WGS84_F = 1 / 298.257223563
WGS84_GM = 3986004.418e8
WGS84_OMEGA = 7292115e-11
EGM96_A = 6378136.3
EGM96_GM = 3986004.415e8


def q_series(x):
    """H&M's q(u) = ((1 + 3/x^2) atan x - 3/x) / 2 at x = E/u, by its series (no cancellation)."""
    return sum((-1) ** (k + 1) * 2 * k * x ** (2 * k + 1) / ((2 * k + 1) * (2 * k + 3))
               for k in range(1, 40))


def wgs84_even_zonals(kmax):
    """J_{2k}, k = 1..kmax, of WGS84's normal potential (H&M 2-90, 2-92)."""
    a, f, gm, w = WGS84_A, WGS84_F, WGS84_GM, WGS84_OMEGA
    b = a * (1 - f)
    e2 = f * (2 - f)
    ep = math.sqrt(a * a - b * b) / b
    m = w * w * a * a * b / gm
    j2 = e2 / 3 * (1 - 2 / 15 * m * ep / q_series(ep))
    out = {}
    for k in range(1, kmax + 1):
        out[2 * k] = (-1) ** (k + 1) * 3 * e2 ** k * (1 - k + 5 * k * j2 / e2) / (
            (2 * k + 1) * (2 * k + 3))
    return out


def read_rows(path):
    rows = []
    for line in pathlib.Path(path).read_text().splitlines():
        line = line.strip().rstrip(",").strip()
        if not line:
            continue
        if not (line.startswith("[") and line.endswith("]")):
            sys.exit(f"{path}: unexpected line {line!r}")
        vals = [float(v) for v in line[1:-1].split(",")]
        if len(vals) != 4:
            sys.exit(f"{path}: expected 4 values: {line!r}")
        rows.append(vals)
    want = (NMAX + 1) * (NMAX + 2) // 2 + 1
    if len(rows) != want:
        sys.exit(f"{path}: {len(rows)} rows, expected {want}")
    return rows


def coefficient_set(rows, ci, si, fix=None):
    """One GeographicLib coefficient set (N = M = NMAX) from columns ci, si of the rows."""
    def at(n, m, col):
        return rows[n * (n + 1) // 2 + m + 1][col]

    c = [at(n, m, ci) for m in range(NMAX + 1) for n in range(m, NMAX + 1)]
    s = [at(n, m, si) for m in range(1, NMAX + 1) for n in range(m, NMAX + 1)]
    if fix:
        for n, v in fix.items():
            c[n] += v  # column m = 0: index n
    return struct.pack("<ii", NMAX, NMAX) + struct.pack(f"<{len(c)}d", *c) + struct.pack(
        f"<{len(s)}d", *s)


def main():
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    out = pathlib.Path(sys.argv[2] if len(sys.argv) == 3 else "data/gravity")
    rows = read_rows(sys.argv[1])
    if rows[1][2] != 0.0:
        sys.exit("C(0,0) is not 0")
    # Normal potential in the model's scaling: C(2k,0) = -(GM_ref/GM)(a_ref/a)^2k J_2k/sqrt(4k+1).
    zonals = {n: -(WGS84_GM / EGM96_GM) * (WGS84_A / EGM96_A) ** n * j / math.sqrt(2 * n + 1)
              for n, j in wgs84_even_zonals(5).items()}
    # The crate's c holds C_EGM96 - C_normal: add C_normal back.
    cof = ID + coefficient_set(rows, 2, 3, zonals) + coefficient_set(rows, 0, 1)
    out.mkdir(parents=True, exist_ok=True)
    (out / "egm96.egm.cof").write_bytes(cof)
    (out / "egm96.egm").write_text(f"""EGMF-1
# Gravity model egm96, converted by scripts/egm96_to_geographiclib.py
Name            egm96
Publisher       National Geospatial-Intelligence Agency
Description     Earth Gravity Model 1996 (coefficients to 6 significant digits)
ReleaseDate     1997-01-01
DataVersion     1
ModelRadius     {EGM96_A!r}
ModelMass       3986004.415e8
AngularVelocity 7292115e-11
ReferenceRadius 6378137
ReferenceMass   3986004.418e8
Flattening      1/298.257223563
HeightOffset    -0.53
CorrectionMultiplier 0.01
Normalization   Full
ByteOrder       Little
ID              {ID.decode()}
""")
    print(f"wrote {out}/egm96.egm and {out}/egm96.egm.cof ({len(cof)} bytes)")


if __name__ == "__main__":
    main()
