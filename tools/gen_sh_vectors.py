#!/usr/bin/env python3
"""Reference values of the real spherical harmonics used by crates/fvr-sh.

Writes crates/fvr-sh/tests/data/real_sh_vectors.txt (run from the repository root):

    python3 tools/gen_sh_vectors.py

The values are computed independently of the Rust code: mpmath's complex spherical
harmonic `spherharm` (which includes the Condon-Shortley phase) is evaluated at high
precision and converted to the real, phase-free basis of fvr-sh:

    Y_l0          = Re Y_l^0
    Y_lm  (m > 0) = sqrt(2) (-1)^m Re Y_l^m
    Y_l-m (m > 0) = sqrt(2) (-1)^m Im Y_l^m

so that Y_11 = +sqrt(3/4pi) x and Y_1-1 = +sqrt(3/4pi) y. Every value is computed twice,
at 40 and at 70 significant digits, and the two must agree to 1e-30 (guards against a
precision loss inside mpmath at high degree). The low-degree values are checked against
the explicit Cartesian polynomials as a convention check.

File format (whitespace separated, '#' starts a comment):

    D <index> <x> <y> <z>        a direction; x, y, z are exact f64 literals (repr)
    Y <l> <m> <index> <value>    Y_lm at direction <index>, 25 significant digits

Each direction is "snapped": one coordinate is re-solved so that the exact squared norm
of the f64 triple is 1 to within ~1e-19 (see `snap_unit`). This matters: the evaluated
polynomials have radial derivatives of order l^2 |Y| at the poles, so an ordinary
f64-rounded unit vector (|n|^2 - 1 ~ 1e-16) would by itself move Y_l0 by ~1e-11 at
l = 256 and hide the algorithm's real error. The reference is then Y at the triple
normalised in high precision.
"""

import math
import os
import random
import sys

from fractions import Fraction

import mpmath as mp

OUT = os.path.join("crates", "fvr-sh", "tests", "data", "real_sh_vectors.txt")


def _norm2_err(v):
    return abs(sum(Fraction(c) ** 2 for c in v) - 1)


def _next(c, k):
    """c moved by k ulps."""
    for _ in range(abs(k)):
        c = math.nextafter(c, math.inf if k > 0 else -math.inf)
    return c


def snap_unit(v):
    """Re-solve one coordinate (the best of the three, ±4 ulps) so that the exact squared
    norm of the f64 triple is as close to 1 as f64 allows."""
    best = (_norm2_err(v), tuple(v))
    for i in range(3):
        if v[i] == 0.0:
            continue
        rest = sum(mp.mpf(v[j]) ** 2 for j in range(3) if j != i)
        if rest >= 1:
            continue
        c0 = math.copysign(float(mp.sqrt(1 - rest)), v[i])
        for k in range(-4, 5):
            w = list(v)
            w[i] = _next(c0, k)
            e = _norm2_err(w)
            if e < best[0]:
                best = (e, tuple(w))
    return best[1]


def directions():
    rng = random.Random(20240607)
    dirs = [
        (0.0, 0.0, 1.0),  # north pole
        (0.0, 0.0, -1.0),  # south pole
        (1.0, 0.0, 0.0),  # equator, +x
        (0.0, 1.0, 0.0),  # equator, +y
        (-0.6, 0.8, 0.0),  # equator, second quadrant
        # ~1.5e-8 rad from the north pole: z = 1 - 2^-53 is the closest f64 below 1.
        (1.5e-8, -2e-9, 1.0 - 2.0**-53),
        (3e-4, 4e-4, -float(mp.sqrt(1 - mp.mpf("25e-8")))),  # 5e-4 rad from the south pole
    ]
    for _ in range(9):
        # Uniform on the sphere: z uniform in [-1, 1], phi uniform.
        z = mp.mpf(rng.uniform(-1.0, 1.0))
        phi = mp.mpf(rng.uniform(0.0, 6.283185307179586))
        s = mp.sqrt(1 - z * z)
        dirs.append((float(s * mp.cos(phi)), float(s * mp.sin(phi)), float(z)))
    return [snap_unit(d) for d in dirs]


def real_sh(l, m, x, y, z):
    x, y, z = mp.mpf(x), mp.mpf(y), mp.mpf(z)
    r = mp.sqrt(x * x + y * y + z * z)
    x, y, z = x / r, y / r, z / r
    theta = mp.atan2(mp.sqrt(x * x + y * y), z)
    phi = mp.atan2(y, x)
    am = abs(m)
    c = mp.spherharm(l, am, theta, phi)
    if m == 0:
        return mp.re(c)
    sign = -1 if am % 2 else 1
    part = mp.re(c) if m > 0 else mp.im(c)
    return mp.sqrt(2) * sign * part


def cartesian_check():
    """Convention check against the explicit low-degree polynomials."""
    mp.mp.dps = 40
    pi = mp.pi
    rng = random.Random(7)
    for _ in range(5):
        v = [mp.mpf(rng.uniform(-1, 1)) for _ in range(3)]
        r = mp.sqrt(sum(t * t for t in v))
        x, y, z = (t / r for t in v)
        expect = {
            (0, 0): 1 / mp.sqrt(4 * pi),
            (1, -1): mp.sqrt(3 / (4 * pi)) * y,
            (1, 0): mp.sqrt(3 / (4 * pi)) * z,
            (1, 1): mp.sqrt(3 / (4 * pi)) * x,
            (2, -2): mp.sqrt(15 / (4 * pi)) * x * y,
            (2, -1): mp.sqrt(15 / (4 * pi)) * y * z,
            (2, 0): mp.sqrt(5 / (16 * pi)) * (3 * z * z - 1),
            (2, 1): mp.sqrt(15 / (4 * pi)) * x * z,
            (2, 2): mp.sqrt(15 / (16 * pi)) * (x * x - y * y),
            (3, -3): mp.sqrt(35 / (32 * pi)) * y * (3 * x * x - y * y),
            (3, 3): mp.sqrt(35 / (32 * pi)) * x * (x * x - 3 * y * y),
        }
        for (l, m), e in expect.items():
            got = real_sh(l, m, x, y, z)
            assert abs(got - e) < mp.mpf("1e-35"), (l, m, got, e)


def m_samples(l, rng):
    if l <= 12 or l == 64:
        return list(range(-l, l + 1))
    ms = {0, 1, -1, 2, -2, l, -l, l - 1, -(l - 1), l // 2, -(l // 2)}
    while len(ms) < min(2 * l + 1, 19):
        ms.add(rng.randint(-l, l))
    return sorted(ms)


def main():
    cartesian_check()
    rng = random.Random(99)
    ls = list(range(0, 13)) + [13, 16, 20, 31, 32, 47, 48, 63, 64, 100, 128, 200, 255, 256]
    dirs = directions()
    lines = [
        "# Real spherical harmonics (orthonormal, no Condon-Shortley phase) at high precision.",
        "# Generated by tools/gen_sh_vectors.py with mpmath %s; do not edit." % mp.__version__,
        "# D <index> <x> <y> <z> | Y <l> <m> <index> <value>",
    ]
    for i, (x, y, z) in enumerate(dirs):
        lines.append("# |n|^2 - 1 = %.3g" % float(sum(Fraction(c) ** 2 for c in (x, y, z)) - 1))
        lines.append("D %d %r %r %r" % (i, x, y, z))
    plan = [(l, m_samples(l, rng)) for l in ls]
    for i, (x, y, z) in enumerate(dirs):
        for l, ms in plan:
            for m in ms:
                mp.mp.dps = 40
                a = real_sh(l, m, x, y, z)
                mp.mp.dps = 70
                b = real_sh(l, m, x, y, z)
                assert abs(a - b) < mp.mpf("1e-30"), (l, m, i, a, b)
                lines.append("Y %d %d %d %s" % (l, m, i, mp.nstr(b, 25, min_fixed=-4, max_fixed=4)))
        print("direction %d done" % i, file=sys.stderr)
    with open(OUT, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("wrote %s (%d values)" % (OUT, len(lines) - 3 - len(dirs)), file=sys.stderr)


if __name__ == "__main__":
    main()
