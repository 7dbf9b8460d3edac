"""The paper's "Apollonius circle" C_a: a circle internally tangent to three disks.

Solves (h − x_w)² + (k − y_w)² = (r − r_w)², w = 1, 2, 3, with r ≥ max r_w
(MODEL.md §3): subtracting equation 1 from equations 2 and 3 leaves two
equations linear in (h, k, r), whose solutions lie on a line z0 + t·n; put
back into equation 1 this is a quadratic in t. Each root is polished by
Newton steps on the full 3 × 3 system.

C_a is *not* the minimum enclosing circle: when the minimum enclosing ball of
the three disks is fixed by two of them, there may be no tangent circle at all,
or only a much larger one. :func:`~netsim.geometry.meb.min_enclosing_ball` is
the exact MEB.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netsim.geometry.disks import Disk

FloatArray = NDArray[np.float64]

REL_TOL = 1e-9


def _polish(z: FloatArray, c: FloatArray, r: FloatArray) -> FloatArray:
    """Newton iterations on F_w(h, k, ρ) = (h−x_w)² + (k−y_w)² − (ρ−r_w)²."""
    for _ in range(3):
        dx = z[0] - c[:, 0]
        dy = z[1] - c[:, 1]
        dr = z[2] - r
        f = dx * dx + dy * dy - dr * dr
        jac = np.column_stack([2 * dx, 2 * dy, -2 * dr])
        try:
            step = np.linalg.solve(jac, f)
        except np.linalg.LinAlgError:
            return z
        if not np.all(np.isfinite(step)):
            return z
        z = z - step
    return z


def _tangent(z: FloatArray, c: FloatArray, r: FloatArray) -> bool:
    """Contains and is internally tangent to each disk, to 1e-9 relative."""
    tol = REL_TOL * max(1.0, abs(float(z[2])))
    dist = np.hypot(c[:, 0] - z[0], c[:, 1] - z[1])
    return bool(np.all(z[2] - r >= -tol) and np.all(np.abs(dist - (z[2] - r)) <= tol))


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


def _general(c: FloatArray, r: FloatArray) -> list[FloatArray] | None:
    """Roots of the tangency system on its solution line; ``None`` if the line is undefined."""
    x, y = c[:, 0], c[:, 1]
    a = np.column_stack([2 * (x[1:] - x[0]), 2 * (y[1:] - y[0]), -2 * (r[1:] - r[0])])
    p = x * x + y * y - r * r
    b = p[1:] - p[0]
    n = np.cross(a[0], a[1])
    nn = float(np.linalg.norm(n))
    if nn <= 1e-12 * max(1.0, float(np.linalg.norm(a)) ** 2):
        return None  # the two linear equations are (nearly) dependent
    n = n / nn
    z0 = np.linalg.lstsq(a, b, rcond=None)[0]
    # Equation 1 on the line z0 + t n: |(h, k) − c1|² − (ρ − r1)² = 0
    u = z0 - np.array([x[0], y[0], r[0]])
    qa = n[0] ** 2 + n[1] ** 2 - n[2] ** 2
    qb = 2 * (u[0] * n[0] + u[1] * n[1] - u[2] * n[2])
    qc = u[0] ** 2 + u[1] ** 2 - u[2] ** 2
    if abs(qa) <= 1e-14:
        ts = [-qc / qb] if abs(qb) > 1e-300 else []
    else:
        disc = qb * qb - 4 * qa * qc
        if disc < -1e-12 * max(1.0, qb * qb):
            return []
        sq = np.sqrt(max(disc, 0.0))
        qq = -0.5 * (qb + np.copysign(sq, qb))  # numerically stable pair of roots
        ts = [qq / qa] + ([qc / qq] if qq != 0 else [])
    return [_polish(z0 + t * n, c, r) for t in ts]


def apollonius_solutions(centers: ArrayLike, radii: ArrayLike) -> list[Disk]:
    """Every circle internally tangent to the three disks and containing them, smallest first.

    There are 0, 1 or 2 (MODEL.md §3). Each returned circle satisfies the three
    tangency equations to 1e-9 relative. When disks coincide the problem reduces
    to the distinct ones (two disks: their smallest internally tangent circle;
    one: the disk itself).
    """
    c = np.asarray(centers, dtype=np.float64).reshape(3, 2)
    r = np.asarray(radii, dtype=np.float64).reshape(3)
    scale = max(1.0, float(np.abs(c).max()), float(np.abs(r).max()))
    with np.errstate(over="ignore", invalid="ignore"):
        cands = _general(c, r)
        if cands is None:
            cands = _reduced(c, r, REL_TOL * scale)
        out: list[Disk] = []
        for z in cands:
            if not np.all(np.isfinite(z)) or not _tangent(z, c, r):
                continue
            dup = any(
                abs(z[2] - o.radius) <= REL_TOL * scale
                and np.allclose(z[:2], o.center, atol=REL_TOL * scale)
                for o in out
            )
            if not dup:
                out.append(Disk(z[:2], z[2]))
    return sorted(out, key=lambda d: d.radius)


def apollonius_circle(centers: ArrayLike, radii: ArrayLike) -> Disk | None:
    """The paper's C_a: the smallest circle containing the three disks and internally
    tangent to each; ``None`` when there is none (e.g. one disk strictly inside another,
    or the minimum enclosing ball is fixed by two disks and no tangent circle exists)."""
    sols = apollonius_solutions(centers, radii)
    return sols[0] if sols else None
