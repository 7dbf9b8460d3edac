"""Segment against axis-aligned box tests (slab method), vectorised, any dimension.

A segment is ``p + t·(q − p)`` for ``t ∈ [0, 1]``; a box is closed,
``lo ≤ x ≤ hi`` per axis. Closed means touching counts: a segment that grazes a
face, an edge or a corner, or runs along a roof, intersects the box. Infinite
bounds (``hi = +inf``) are allowed, which is how the planar "2-D" reading
(infinitely tall obstacles) is expressed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def canonical(p: FloatArray, q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Order each segment's end points lexicographically, so p→q and q→p give the same floats.

    The slab arithmetic rounds differently in the two directions; evaluating every
    segment from its lexicographically smaller end makes every test exactly symmetric.
    """
    swap = np.zeros(len(p), dtype=bool)
    undecided = np.ones(len(p), dtype=bool)
    for k in range(p.shape[1]):
        swap |= undecided & (p[:, k] > q[:, k])
        undecided &= p[:, k] == q[:, k]
    s = swap[:, None]
    return np.where(s, q, p), np.where(s, p, q)


def segments_hit_boxes(p: FloatArray, q: FloatArray, lo: FloatArray, hi: FloatArray) -> BoolArray:
    """Pairwise test: does segment ``k`` (``p[k]``→``q[k]``) meet box ``k`` (``lo[k]``, ``hi[k]``)?

    Parameters
    ----------
    p, q:
        Segment end points, shape (M, D).
    lo, hi:
        Box corners, shape (M, D), ``lo <= hi``; entries may be ±inf.

    Returns
    -------
    Boolean array of shape (M,).

    Notes
    -----
    Slab method: along each axis the segment is inside the slab for
    ``t ∈ [min(t1, t2), max(t1, t2)]`` with ``t1,2 = (lo|hi − p)/d``; an axis with
    ``d = 0`` is inside for every ``t`` or for none. The segment meets the box iff
    the intersection of those intervals with [0, 1] is non-empty. Comparisons
    are non-strict, so grazing contact is a hit.
    """
    p, q = canonical(p, q)
    d = q - p
    flat = d == 0.0
    if not flat.any():  # the common case (a UAV above a user): no axis-parallel component
        with np.errstate(over="ignore"):
            t1 = (lo - p) / d
            t2 = (hi - p) / d
        t_in = np.maximum(np.minimum(t1, t2).max(axis=1), 0.0)
        t_out = np.minimum(np.maximum(t1, t2).min(axis=1), 1.0)
        return np.asarray(t_in <= t_out)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        safe = np.where(flat, 1.0, d)
        t1 = (lo - p) / safe
        t2 = (hi - p) / safe
    tmin = np.minimum(t1, t2)
    tmax = np.maximum(t1, t2)
    inside = (lo <= p) & (p <= hi)
    tmin = np.where(flat, np.where(inside, -np.inf, np.inf), tmin)
    tmax = np.where(flat, np.where(inside, np.inf, -np.inf), tmax)
    # NaN can only come from inf - inf (an infinite box bound at an infinite coordinate).
    t_enter = np.maximum(np.nanmax(tmin, axis=1, initial=-np.inf), 0.0)
    t_exit = np.minimum(np.nanmin(tmax, axis=1, initial=np.inf), 1.0)
    return np.asarray(t_enter <= t_exit)


def points_in_boxes(x: FloatArray, lo: FloatArray, hi: FloatArray) -> BoolArray:
    """Pairwise closed containment: is point ``x[k]`` inside box ``k``? Shapes (M, D)."""
    return np.asarray(np.all((lo <= x) & (x <= hi), axis=1))
