"""The exact minimum enclosing ball of a set of balls (the paper's C_MB), any dimension.

Algorithm (an exact active-set iteration on support sets):

1. Start from the support set {the largest ball}.
2. B = MEB(support) exactly, by enumerating every subset of ≤ d + 1 balls of
   the (≤ d + 2) support balls and solving its tangency system in closed form
   (below); the smallest candidate that contains the support wins.
3. If some input ball sticks out of B by more than the tolerance, add the one
   that sticks out most to the support, shrink the support to the balls that
   touch the new B, and go to 2. Otherwise B is the answer.

Why it is exact: every step's B is the MEB of a subset, so its radius is a lower
bound of the answer; the radius strictly increases (the MEB of a set is unique
and the old B did not contain the added ball), so no support set repeats and
the loop ends, after finitely many steps, with a ball that is the MEB of a subset
and contains every ball, i.e. the MEB. Welzl's move-to-front recursion is not
used: it is not correct for balls in general (Fischer & Gärtner, 2004).

Tangency system of a support set {(c_i, r_i)}: the centre lies in the affine
hull of the support centres (the optimality condition puts it in their convex
hull), c = c_0 + U·λ with U = [c_i − c_0]. Subtracting |c − c_0|² = (ρ − r_0)² from
|c − c_i|² = (ρ − r_i)² gives 2·UᵀU·λ − 2(r − r_0)·ρ = |u_i|² − r_i² + r_0², linear in
(λ, ρ): λ = λ_0 + ρ·λ_1; putting that back gives a quadratic in ρ, of which we
keep the smallest root with ρ ≥ max r_i. Affinely dependent support centres are
skipped (a smaller support then describes the same ball).

Complexity: O(n·d) per iteration (one vectorised pass to find the worst ball)
plus O(1) for the small exact solve (≤ 2^{d+2} subsets); the number of
iterations k is small in practice (3–5 for 10 to 10,000 random disks in the
plane; timings in ``tools/bench.py geometry``), so the whole is O(n·d·k).
"""

from __future__ import annotations

import math
from itertools import combinations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netsim.geometry.apollonius import apollonius_solutions
from netsim.geometry.disks import Disk
from netsim.tolerances import REL

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

REL_TOL = REL  # netsim.tolerances: relative slack on lengths


def _tangent_ball(c: FloatArray, r: FloatArray) -> tuple[FloatArray, float] | None:
    """The smallest ball internally tangent to every ball of a support set, centre in its hull."""
    k = len(c)
    if k == 1:
        return c[0].copy(), float(r[0])
    u = (c[1:] - c[0]).T  # (d, k-1)
    g = 2.0 * (u.T @ u)
    e = 2.0 * (r[1:] - r[0])
    b = np.sum(u * u, axis=0) - (r[1:] ** 2 - r[0] ** 2)
    try:
        cond = np.linalg.cond(g)
        if not np.isfinite(cond) or cond > 1e12:
            return None
        lam0 = np.linalg.solve(g, b)
        lam1 = np.linalg.solve(g, e)
    except np.linalg.LinAlgError:
        return None
    p0, p1 = u @ lam0, u @ lam1
    qa = float(p1 @ p1) - 1.0
    qb = 2.0 * (float(p0 @ p1) + r[0])
    qc = float(p0 @ p0) - r[0] ** 2
    if abs(qa) < 1e-14:
        roots = [-qc / qb] if qb != 0 else []
    else:
        disc = qb * qb - 4 * qa * qc
        if disc < 0:
            if disc < -1e-9 * max(1.0, qb * qb):
                return None
            disc = 0.0
        sq = np.sqrt(disc)
        qq = -0.5 * (qb + np.copysign(sq, qb))
        roots = [qq / qa] + ([qc / qq] if qq != 0 else [])
    best: tuple[FloatArray, float] | None = None
    rmax = float(r.max())
    for rho in roots:
        if not np.isfinite(rho) or rho < rmax - REL_TOL * max(1.0, abs(rho)):
            continue
        if best is None or rho < best[1]:
            best = (c[0] + p0 + rho * p1, float(rho))
    return best


def _meb_small(c: FloatArray, r: FloatArray, tol: float) -> tuple[FloatArray, float, IntArray]:
    """Exact MEB of a few balls by enumerating support subsets; returns centre, radius, support."""
    d = c.shape[1]
    best: tuple[FloatArray, float, IntArray] | None = None
    for size in range(1, min(len(c), d + 1) + 1):
        for sub in combinations(range(len(c)), size):
            idx = np.array(sub, dtype=np.int64)
            sol = _tangent_ball(c[idx], r[idx])
            if sol is None:
                continue
            centre, rho = sol
            if best is not None and rho >= best[1]:
                continue
            if np.all(np.linalg.norm(c - centre, axis=1) + r <= rho + tol):
                best = (centre, rho, idx)
    if best is None:  # cannot happen for valid input; keep the largest ball as a safe answer
        i = int(np.argmax(r))
        return c[i].copy(), float(r[i]), np.array([i], dtype=np.int64)
    return best


def _meb_planar_few(c: FloatArray, r: FloatArray, tol: float) -> tuple[Disk, IntArray]:
    """n ≤ 3 disks in the plane, in closed form: the smallest of the candidate balls of every
    support subset (a disk, a pair's ball, a tangent circle) that contains all."""
    pts = [(float(x), float(y)) for x, y in c]
    rad = [float(v) for v in r]
    n = len(rad)

    def contains(h: float, k: float, rho: float) -> bool:
        return all(math.hypot(x - h, y - k) + rw <= rho + tol for (x, y), rw in zip(pts, rad, strict=True))

    best: tuple[float, float, float, tuple[int, ...]] | None = None
    for i in range(n):
        if contains(pts[i][0], pts[i][1], rad[i]) and (best is None or rad[i] < best[2]):
            best = (pts[i][0], pts[i][1], rad[i], (i,))
    if best is None:
        for i, j in combinations(range(n), 2):
            (xi, yi), (xj, yj) = pts[i], pts[j]
            d = math.hypot(xj - xi, yj - yi)
            if d <= abs(rad[i] - rad[j]):
                continue  # one contains the other: a single covers it
            rho = (d + rad[i] + rad[j]) / 2
            f = (rho - rad[i]) / d
            h, k = xi + (xj - xi) * f, yi + (yj - yi) * f
            if contains(h, k, rho) and (best is None or rho < best[2]):
                best = (h, k, rho, (i, j))
    if best is None and n == 3:
        for sol in apollonius_solutions(c, r):
            h, k = float(sol.center[0]), float(sol.center[1])
            if contains(h, k, sol.radius) and (best is None or sol.radius < best[2]):
                best = (h, k, sol.radius, (0, 1, 2))
    if best is None:  # numerically degenerate: fall back to the general solver
        centre, rho, idx = _meb_small(c, r, tol)
        return Disk(centre, rho), idx
    return Disk((best[0], best[1]), best[2]), np.array(best[3], dtype=np.int64)


def min_enclosing_ball_support(centers: ArrayLike, radii: ArrayLike) -> tuple[Disk, IntArray]:
    """The exact MEB of balls ``(centers[i], radii[i])`` and the indices of a support set.

    ``centers`` is (n, d) (or (d,) for one ball), ``radii`` (n,), n ≥ 1, radii ≥ 0.
    The support set has at most d + 1 balls, each touching the MEB's boundary.
    """
    c = np.atleast_2d(np.asarray(centers, dtype=np.float64))
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    if len(c) != len(r) or len(r) == 0:
        raise ValueError(f"need n >= 1 balls with one radius each (got {len(c)} centres, {len(r)} radii)")
    if np.any(r < 0) or not (np.all(np.isfinite(c)) and np.all(np.isfinite(r))):
        raise ValueError("radii must be >= 0 and every value finite")
    scale = max(1.0, float(np.abs(c).max()), float(r.max()))
    tol = REL_TOL * scale
    if c.shape[1] == 2 and len(r) <= 3:
        return _meb_planar_few(c, r, tol)
    support = np.array([int(np.argmax(r))], dtype=np.int64)
    centre, rho = c[support[0]].copy(), float(r[support[0]])
    for _ in range(10 * len(r) + 100):
        excess = np.linalg.norm(c - centre, axis=1) + r - rho
        worst = int(np.argmax(excess))
        if excess[worst] <= tol:
            break
        cand = np.append(support, worst)
        centre, rho, local = _meb_small(c[cand], r[cand], tol)
        support = cand[local]
    return Disk(centre, rho), support


def min_enclosing_ball(centers: ArrayLike, radii: ArrayLike) -> Disk:
    """The exact minimum enclosing ball of n ≥ 1 balls (see the module docstring)."""
    return min_enclosing_ball_support(centers, radii)[0]
