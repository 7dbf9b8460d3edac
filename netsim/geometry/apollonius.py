"""The paper's "Apollonius circle" C_a: a circle internally tangent to three disks.

Solves (h − x_w)² + (k − y_w)² = (r − r_w)², w = 1, 2, 3, with r ≥ max r_w
(docs/model.md §3): subtracting equation 1 from equations 2 and 3 leaves two
equations linear in (h, k, r), whose solutions lie on a line z0 + t·n; put
back into equation 1 this is a quadratic in t. Each root is polished by
Newton steps on the full 3 × 3 system.

C_a is *not* the minimum enclosing circle: when the minimum enclosing ball of
the three disks is fixed by two of them, there may be no tangent circle at all,
or only a much larger one. :func:`~netsim.geometry.meb.min_enclosing_ball` is
the exact MEB.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netsim.geometry.disks import Disk
from netsim.tolerances import REL

FloatArray = NDArray[np.float64]

REL_TOL = REL  # netsim.tolerances: relative slack on lengths
# A tangent circle more than 1e12 times the size of the input is numerically a line:
# treated as not existing.
HUGE = 1e12


Vec3 = tuple[float, float, float]


def _solve3(m: list[list[float]], f: list[float]) -> Vec3 | None:
    """Cramer's rule for a 3 × 3 system (pure floats: this is a hot path)."""
    (a, b, c), (d, e, g), (h, i, k) = m
    det = a * (e * k - g * i) - b * (d * k - g * h) + c * (d * i - e * h)
    if det == 0.0 or not math.isfinite(det):
        return None
    f0, f1, f2 = f
    x = (f0 * (e * k - g * i) - b * (f1 * k - g * f2) + c * (f1 * i - e * f2)) / det
    y = (a * (f1 * k - g * f2) - f0 * (d * k - g * h) + c * (d * f2 - f1 * h)) / det
    z = (a * (e * f2 - f1 * i) - b * (d * f2 - f1 * h) + f0 * (d * i - e * h)) / det
    return x, y, z


def _polish(z: Vec3, c: list[tuple[float, float]], r: list[float]) -> Vec3:
    """Newton iterations on F_w(h, k, ρ) = (h−x_w)² + (k−y_w)² − (ρ−r_w)²."""
    h, k, rho = z
    for _ in range(3):
        rows, f = [], []
        for (x, y), rw in zip(c, r, strict=True):
            dx, dy, dr = h - x, k - y, rho - rw
            rows.append([2 * dx, 2 * dy, -2 * dr])
            f.append(dx * dx + dy * dy - dr * dr)
        step = _solve3(rows, f)
        if step is None or not all(math.isfinite(s) for s in step):
            break
        h, k, rho = h - step[0], k - step[1], rho - step[2]
    return h, k, rho


def _tangent(z: Vec3, c: list[tuple[float, float]], r: list[float]) -> bool:
    """Contains and is internally tangent to each disk, to 1e-9 relative."""
    h, k, rho = z
    tol = REL_TOL * max(1.0, abs(rho))
    for (x, y), rw in zip(c, r, strict=True):
        if rho - rw < -tol or abs(math.hypot(x - h, y - k) - (rho - rw)) > tol:
            return False
    return True


def _reduced(c: FloatArray, r: FloatArray, tol: float) -> list[FloatArray]:
    """Candidates when disks coincide (within ``tol``): the tangent circle of the distinct ones."""
    keep: list[int] = []
    for i in range(3):
        if not any(np.allclose(c[i], c[j], atol=tol) and abs(r[i] - r[j]) <= tol for j in keep):
            keep.append(i)
    if len(keep) == 1:
        return [np.array([c[keep[0], 0], c[keep[0], 1], r[keep[0]]])]
    if len(keep) == 2:
        i, j = keep if r[keep[0]] >= r[keep[1]] else keep[::-1]  # disk i is the larger
        d = float(np.linalg.norm(c[j] - c[i]))
        if d <= r[i] - r[j] + tol:  # j inside i: only disk i itself (if they touch)
            return [np.array([c[i, 0], c[i, 1], r[i]])]
        rad = (d + r[i] + r[j]) / 2
        centre = c[i] + (c[j] - c[i]) * ((rad - r[i]) / d)
        return [np.array([centre[0], centre[1], rad])]
    return []


def _general(c: list[tuple[float, float]], r: list[float]) -> list[Vec3] | None:
    """Roots of the tangency system on its solution line; ``None`` if the line is undefined."""
    (x1, y1), (x2, y2), (x3, y3) = c
    r1, r2, r3 = r
    p1, p2, p3 = (
        x1 * x1 + y1 * y1 - r1 * r1,
        x2 * x2 + y2 * y2 - r2 * r2,
        x3 * x3 + y3 * y3 - r3 * r3,
    )
    a1 = (2 * (x2 - x1), 2 * (y2 - y1), -2 * (r2 - r1))
    a2 = (2 * (x3 - x1), 2 * (y3 - y1), -2 * (r3 - r1))
    b1, b2 = p2 - p1, p3 - p1
    n = (
        a1[1] * a2[2] - a1[2] * a2[1],
        a1[2] * a2[0] - a1[0] * a2[2],
        a1[0] * a2[1] - a1[1] * a2[0],
    )
    nn = math.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
    g11 = a1[0] ** 2 + a1[1] ** 2 + a1[2] ** 2
    g22 = a2[0] ** 2 + a2[1] ** 2 + a2[2] ** 2
    if nn <= 1e-12 * max(1.0, g11 + g22):
        return None  # the two linear equations are (nearly) dependent
    g12 = a1[0] * a2[0] + a1[1] * a2[1] + a1[2] * a2[2]
    det = g11 * g22 - g12 * g12
    w1, w2 = (g22 * b1 - g12 * b2) / det, (g11 * b2 - g12 * b1) / det
    z0 = tuple(w1 * a1[i] + w2 * a2[i] for i in range(3))  # minimum-norm particular solution
    nx, ny, nr = n[0] / nn, n[1] / nn, n[2] / nn
    # Equation 1 on the line z0 + t n: |(h, k) − c1|² − (ρ − r1)² = 0
    ux, uy, ur = z0[0] - x1, z0[1] - y1, z0[2] - r1
    qa = nx * nx + ny * ny - nr * nr
    qb = 2 * (ux * nx + uy * ny - ur * nr)
    qc = ux * ux + uy * uy - ur * ur
    if abs(qa) <= 1e-14:
        ts = [-qc / qb] if abs(qb) > 1e-300 else []
    else:
        disc = qb * qb - 4 * qa * qc
        if disc < -1e-12 * max(1.0, qb * qb):
            return []
        sq = math.sqrt(max(disc, 0.0))
        qq = -0.5 * (qb + math.copysign(sq, qb))  # numerically stable pair of roots
        ts = [qq / qa] + ([qc / qq] if qq != 0 else [])
    return [_polish((z0[0] + t * nx, z0[1] + t * ny, z0[2] + t * nr), c, r) for t in ts]


def apollonius_solutions(centers: ArrayLike, radii: ArrayLike) -> list[Disk]:
    """Every circle internally tangent to the three disks and containing them, smallest first.

    There are 0, 1 or 2 (docs/model.md §3). Each returned circle satisfies the three
    tangency equations to 1e-9 relative. When disks coincide the problem reduces
    to the distinct ones (two disks: their smallest internally tangent circle;
    one: the disk itself).
    """
    arr = np.asarray(centers, dtype=np.float64).reshape(3, 2)
    rad = np.asarray(radii, dtype=np.float64).reshape(3)
    c = [(float(x), float(y)) for x, y in arr]
    r = [float(v) for v in rad]
    scale = max(1.0, *(abs(v) for xy in c for v in xy), *(abs(v) for v in r))
    tol = REL_TOL * scale
    try:
        cands = _general(c, r)
    except (OverflowError, ZeroDivisionError):
        cands = []
    if cands is None:
        cands = [(float(z[0]), float(z[1]), float(z[2])) for z in _reduced(arr, rad, tol)]
    found: list[Vec3] = []
    for z in cands:
        if not all(math.isfinite(v) for v in z) or abs(z[2]) > HUGE * scale or not _tangent(z, c, r):
            continue
        if not any(max(abs(z[i] - o[i]) for i in range(3)) <= tol for o in found):
            found.append(z)
    return [Disk((h, k), rho) for h, k, rho in sorted(found, key=lambda z: z[2])]


def apollonius_circle(centers: ArrayLike, radii: ArrayLike) -> Disk | None:
    """The paper's C_a: the smallest circle containing the three disks and internally
    tangent to each; ``None`` when there is none (e.g. one disk strictly inside another,
    or the minimum enclosing ball is fixed by two disks and no tangent circle exists)."""
    sols = apollonius_solutions(centers, radii)
    return sols[0] if sols else None
