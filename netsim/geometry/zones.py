"""Candidate zones for a UAV and the global lattice of cells (docs/model.md §5, §8).

For users with disks (c_w, r_w) and coverage radius R:

- the exact feasible set F = ∩_w disk(c_w, R − r_w): the UAV positions from which
  every user is coverable (d(p, c_w) ≤ R − r_w); non-empty iff r_MB ≤ R;
- the paper's zone D_u = disk(C, R − r_C), with (C, r_C) the Apollonius circle C_a
  (``zone="apollonius"``) or the minimum enclosing ball C_MB (``zone="meb"``). D_u ⊆ F
  (triangle inequality), usually strictly: it loses 15–40 % of F.

Lattice: one global grid of cells of side ``cell``, centres at ((i + ½)·cell,
(j + ½)·cell). Membership is closed, with the relative slack of :mod:`netsim.tolerances`.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netsim.geometry.apollonius import apollonius_circle
from netsim.geometry.disks import Disk
from netsim.geometry.meb import min_enclosing_ball
from netsim.tolerances import within, within_sq

FloatArray = NDArray[np.float64]

Zone = Literal["apollonius", "meb"]


def _as(centers: ArrayLike, radii: ArrayLike) -> tuple[FloatArray, FloatArray]:
    c = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    return c, r


def in_disks(points: ArrayLike, centers: ArrayLike, radii: ArrayLike) -> NDArray[np.bool_]:
    """Is each point in every disk? (closed; (m, 2) points, (k, 2) centres, (k,) radii)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c, r = _as(centers, radii)
    if len(c) == 0:
        return np.ones(len(p), dtype=bool)
    if np.any(r < 0):
        return np.zeros(len(p), dtype=bool)
    d2 = (p[:, None, 0] - c[None, :, 0]) ** 2 + (p[:, None, 1] - c[None, :, 1]) ** 2
    return np.asarray(np.all(within_sq(d2, r[None, :]), axis=1))


def feasible_disks(
    centers: ArrayLike, radii: ArrayLike, coverage_radius: float
) -> tuple[FloatArray, FloatArray]:
    """F as its disks: centres c_w and radii R − r_w (a negative radius means F is empty)."""
    c, r = _as(centers, radii)
    return c, coverage_radius - r


def feasible_contains(
    points: ArrayLike, centers: ArrayLike, radii: ArrayLike, coverage_radius: float
) -> NDArray[np.bool_]:
    """Membership in the exact feasible set F = ∩ disk(c_w, R − r_w)."""
    c, rf = feasible_disks(centers, radii, coverage_radius)
    return in_disks(points, c, rf)


def feasible_nonempty(centers: ArrayLike, radii: ArrayLike, coverage_radius: float) -> bool:
    """F ≠ ∅ iff the minimum enclosing ball of the user disks has radius ≤ R."""
    c, r = _as(centers, radii)
    if len(c) == 0:
        return True
    return bool(within(min_enclosing_ball(c, r).radius, coverage_radius))


def paper_zone(
    centers: ArrayLike, radii: ArrayLike, coverage_radius: float, zone: Zone = "apollonius"
) -> Disk | None:
    """The paper's conservative zone D_u = disk(C, R − r_C), or ``None``.

    ``None`` when the circle does not exist (Apollonius) or r_C > R (condition i).
    Pairs and singles have no Apollonius circle; the paper uses the MEB for them,
    and so does this function when fewer than three disks are given.
    """
    c, r = _as(centers, radii)
    circle = apollonius_circle(c, r) if zone == "apollonius" and len(c) == 3 else min_enclosing_ball(c, r)
    if circle is None or circle.radius > coverage_radius:
        return None
    return Disk(circle.center, coverage_radius - circle.radius)


def lattice_in_disks(
    centers: ArrayLike, radii: ArrayLike, cell: float = 1.0, region: tuple[float, float] | None = None
) -> FloatArray:
    """Lattice centres ((i + ½)·cell, (j + ½)·cell) in the intersection of the disks: (m, 2),
    and inside the rectangle [0, w] × [0, h] when ``region = (w, h)`` is given.

    Enumerates the cells of the smallest disk's bounding box only, cut to the region: the
    work and the memory are bounded by the region's cells however large the disks are.
    """
    c, r = _as(centers, radii)
    if len(c) == 0:
        raise ValueError("need at least one disk to bound the lattice")
    if np.any(r < 0) or cell <= 0:
        return np.zeros((0, 2))
    k = int(np.argmin(r))
    lo = np.floor((c[k] - r[k]) / cell - 0.5).astype(np.int64)
    hi = np.ceil((c[k] + r[k]) / cell - 0.5).astype(np.int64)
    if region is not None:  # centres in [0, w]: 0 <= i <= w / cell - 1/2 (one more for rounding)
        lo = np.maximum(lo, 0)
        last = np.floor(np.asarray(region, dtype=np.float64) / cell - 0.5).astype(np.int64) + 1
        hi = np.minimum(hi, last)
        if np.any(hi < lo):
            return np.zeros((0, 2))
    ix = np.arange(lo[0], hi[0] + 1)
    iy = np.arange(lo[1], hi[1] + 1)
    gx, gy = np.meshgrid((ix + 0.5) * cell, (iy + 0.5) * cell, indexing="ij")
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    return pts[in_disks(pts, c, r)]


def lattice_in_each_disk(
    centers: ArrayLike, radii: ArrayLike, cell: float = 1.0
) -> tuple[FloatArray, NDArray[np.int64]]:
    """The lattice centres of each disk k, flattened: ``points[start[k]:start[k + 1]]``.

    Disk by disk the same points, in the same order, as :func:`lattice_in_disk`; one
    vectorised pass for all disks.
    """
    c, r = _as(centers, radii)
    ok = r >= 0
    rr = np.where(ok, r, 0.0)
    lo = np.floor((c - rr[:, None]) / cell - 0.5).astype(np.int64)
    hi = np.ceil((c + rr[:, None]) / cell - 0.5).astype(np.int64)
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    n = np.where(ok, nx * ny, 0)
    k = np.repeat(np.arange(len(c)), n)
    local = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    ix = lo[k, 0] + local // ny[k]
    iy = lo[k, 1] + local % ny[k]
    pts = np.column_stack([(ix + 0.5) * cell, (iy + 0.5) * cell])
    d2 = (pts[:, 0] - c[k, 0]) ** 2 + (pts[:, 1] - c[k, 1]) ** 2
    keep = within_sq(d2, r[k])
    counts = np.bincount(k[keep], minlength=len(c))
    return pts[keep], np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)


def lattice_in_disk(
    center: ArrayLike, radius: float, cell: float = 1.0, region: tuple[float, float] | None = None
) -> FloatArray:
    """Lattice centres inside one closed disk (and the region, if given): (m, 2)."""
    c = np.asarray(center, dtype=np.float64).reshape(1, 2)
    return lattice_in_disks(c, np.array([radius], dtype=np.float64), cell, region)


def lattice_in_zone(zone: Disk, reach: Disk, cell: float = 1.0) -> FloatArray:
    """Lattice centres in D_u ∩ A (the paper's discretised candidate region)."""
    return lattice_in_disks(np.vstack([zone.center, reach.center]), [zone.radius, reach.radius], cell)
