"""An upper bound on the users a fleet can serve in a slot: K disks of radius R placed anywhere.

If the K UAVs could jump anywhere (no reach, no region, no separation, no LoS), the most
users they could serve at once is the optimum of a capacitated maximum coverage: choose K
disks of radius R, each serving at most l of the users it holds, each user at most once.
No planner serves more (every planner's UAVs are K such disks), so served / bound measures
how much of what is reachable at all a planner reaches.

Exact: an optimal disk can be slid, keeping its users, until its circle passes through two of
them (or it is centred on its only user), so the centres worth trying are the users and the
crossings of the circles of radius R about every two users. Only the maximal user sets they
hold matter (a disk serves any subset of what it holds). The choice of K of them and the
assignment is a small MILP (HiGHS through :func:`scipy.optimize.milp`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from netsim.planning.milp import Rows, add_assignment, solve
from netsim.tolerances import within

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def candidate_sets(pos: FloatArray, radius: float) -> tuple[BoolArray, FloatArray]:
    """The maximal sets of users one disk of radius ``radius`` can hold, (S, N) rows, and a
    centre of a disk holding each, (S, 2)."""
    pos = np.asarray(pos, np.float64).reshape(-1, 2)
    n = len(pos)
    if n == 0:
        return np.zeros((0, 0), dtype=bool), np.zeros((0, 2))
    i, j = np.triu_indices(n, k=1)
    delta = pos[j] - pos[i]
    d = np.hypot(delta[:, 0], delta[:, 1])
    meet = (d > 0) & (d <= 2 * radius)
    i, j, delta, d = i[meet], j[meet], delta[meet], d[meet]
    h = np.sqrt(np.maximum(radius * radius - (d / 2) ** 2, 0.0))
    u = delta / d[:, None]
    mid = (pos[i] + pos[j]) / 2
    perp = np.column_stack([-u[:, 1], u[:, 0]]) * h[:, None]
    centres = np.vstack([pos, mid + perp, mid - perp])
    dist = np.hypot(centres[:, None, 0] - pos[None, :, 0], centres[:, None, 1] - pos[None, :, 1])
    sets, first = np.unique(within(dist, radius), axis=0, return_index=True)
    centres = centres[first]
    # drop every set contained in another (largest first: a set is only inside a larger one)
    order = np.argsort(-sets.sum(axis=1), kind="stable")
    sets, centres = sets[order], centres[order]
    keep = np.ones(len(sets), dtype=bool)
    as_int = sets.astype(np.int32)
    for start in range(0, len(sets), 1024):
        block = slice(start, start + 1024)
        outside = as_int[block] @ (1 - as_int).T  # users of a not in b
        inside = outside == 0
        np.fill_diagonal(inside[:, start:], False)
        sizes = sets.sum(axis=1)
        bigger = sizes[None, :] > sizes[block, None]
        keep[block] &= ~np.any(inside & bigger, axis=1)
    return sets[keep], centres[keep]


def served_bound(pos: FloatArray, uavs: int, antennas: int, radius: float) -> int:
    """The most users ``uavs`` disks of radius ``radius``, at most ``antennas`` users each, can
    serve at once (exact)."""
    return best_disks(pos, uavs, antennas, radius)[0]


def best_disks(pos: FloatArray, uavs: int, antennas: int, radius: float) -> tuple[int, FloatArray, IntArray]:
    """The bound, the centres of disks that reach it (at most ``uavs``, (m, 2); a set may hold
    several), and the users each serves at the optimum ((m,) counts)."""
    sets, centres = candidate_sets(pos, radius)
    n = sets.shape[1] if sets.size else 0
    if n == 0 or uavs == 0:
        return 0, np.zeros((0, 2)), np.zeros(0, np.int64)
    s_count = len(sets)
    si, ui = np.nonzero(sets)
    ny = len(si)
    y = s_count + np.arange(ny)
    # x_s: how many disks hold set s (several may, each with its own l antennas); y_is: user i
    # served by a disk of set s
    rows = Rows()
    rows.add(np.zeros(s_count), np.arange(s_count), np.ones(s_count), 1, float(uavs))  # Σ x ≤ K
    add_assignment(rows, si, s_count, antennas)  # y_is ≤ x_s, Σ_i y_is ≤ l·x_s
    rows.add(ui, y, np.ones(ny), n, 1.0)  # Σ_s y_is ≤ 1
    upper = np.concatenate([np.full(s_count, float(uavs)), np.ones(ny)])
    x = solve(np.concatenate([np.zeros(s_count), -np.ones(ny)]), rows, s_count, upper, "served bound")
    copies = np.rint(x[:s_count]).astype(np.int64)
    chosen = np.repeat(np.arange(s_count), copies)
    load = np.bincount(si, weights=x[s_count:], minlength=s_count)
    total = np.rint(load).astype(np.int64)
    # per disk of a set held by several: its users shared out, the first disks one more
    share = np.concatenate(
        [np.zeros(0, np.int64)]
        + [
            total[s_] // copies[s_] + (np.arange(copies[s_]) < total[s_] % copies[s_])
            for s_ in np.flatnonzero(copies)
        ]
    ).astype(np.int64)
    served = float(x[s_count:].sum())
    return round(served), centres[chosen], share
