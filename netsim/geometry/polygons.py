"""Simple polygons: orientation, ear-clipping triangulation, and segment-vs-prism tests.

A non-convex extruded footprint is handled as the union of the closed
triangular prisms of its triangulation: a point or segment meets the building
iff it meets one of them. Each prism test is Cyrus–Beck clipping of the
segment against the triangle's three edge half-planes (and the z slab
``[0, h]`` in 3-D), with non-strict comparisons, so grazing contact counts.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from netsim.geometry.segments import canonical

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def signed_area(poly: FloatArray) -> float:
    """Shoelace area; positive for counter-clockwise vertex order."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _cross(o: FloatArray, a: FloatArray, b: FloatArray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _segments_cross(a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray) -> bool:
    """Proper crossing of segments ab and cd (shared end points do not count)."""
    d1, d2 = _cross(c, d, a), _cross(c, d, b)
    d3, d4 = _cross(a, b, c), _cross(a, b, d)
    return (d1 * d2 < 0) and (d3 * d4 < 0)


def is_simple(poly: FloatArray) -> bool:
    """No two non-adjacent edges cross (O(n²), fine for building footprints)."""
    n = len(poly)
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_cross(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                return False
    return True


def normalise_polygon(poly: FloatArray) -> FloatArray:
    """Drop a closing duplicate vertex and repeated vertices; return counter-clockwise order."""
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    if len(p) > 1 and np.array_equal(p[0], p[-1]):
        p = p[:-1]
    keep = np.any(p != np.roll(p, 1, axis=0), axis=1) if len(p) > 1 else np.ones(len(p), bool)
    p = p[keep]
    if len(p) >= 3 and signed_area(p) < 0:
        p = p[::-1].copy()
    return p


def triangulate(poly: FloatArray) -> FloatArray:
    """Ear-clipping triangulation of a simple counter-clockwise polygon: (n − 2, 3, 2).

    Collinear vertices are removed first. O(n²) per polygon.
    """
    pts = [np.asarray(v, dtype=np.float64) for v in poly]
    idx = list(range(len(pts)))
    tris: list[FloatArray] = []
    guard = 0
    while len(idx) > 3 and guard < 10 * len(pts) ** 2:
        guard += 1
        n = len(idx)
        for k in range(n):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % n]
            a, b, c = pts[i0], pts[i1], pts[i2]
            turn = _cross(a, b, c)
            if turn == 0:  # collinear vertex: drop it, the shape is unchanged
                idx.pop(k)
                break
            if turn < 0:
                continue  # reflex
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                p = pts[j]
                if _cross(a, b, p) >= 0 and _cross(b, c, p) >= 0 and _cross(c, a, p) >= 0:
                    inside = True
                    break
            if inside:
                continue
            tris.append(np.array([a, b, c]))
            idx.pop(k)
            break
        else:
            raise ValueError("polygon is not simple (no ear found)")
    if len(idx) == 3:
        a, b, c = (pts[i] for i in idx)
        if _cross(a, b, c) > 0:
            tris.append(np.array([a, b, c]))
    return np.array(tris, dtype=np.float64).reshape(-1, 3, 2)


def _edge_terms(tri: FloatArray, p: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """For the 3 edges of each CCW triangle: c_k + t·s_k ≥ 0 is "inside edge k" along p + t·d."""
    v0 = tri
    e = np.roll(tri, -1, axis=1) - tri  # (M, 3, 2) edge vectors
    rel = p[:, None, :2] - v0
    c = e[..., 0] * rel[..., 1] - e[..., 1] * rel[..., 0]
    s = e[..., 0] * d[:, None, 1] - e[..., 1] * d[:, None, 0]
    return c, s


def segments_hit_prisms(p: FloatArray, q: FloatArray, tri: FloatArray, height: FloatArray) -> BoolArray:
    """Pairwise: does segment k meet the closed prism ``tri[k] × [0, height[k]]``?

    ``p``, ``q`` are (M, 3), or (M, 2) for footprint-only tests; ``tri`` is
    (M, 3, 2) counter-clockwise; ``height`` (M,) may be +inf.
    """
    p, q = canonical(p, q)
    d = q - p
    c, s = _edge_terms(tri, p, d[:, :2])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t = -c / np.where(s == 0, 1.0, s)
    lo = np.where(s > 0, t, -np.inf)
    hi = np.where(s < 0, t, np.inf)
    parallel_out = (s == 0) & (c < 0)
    t_enter = np.maximum(lo.max(axis=1), 0.0)
    t_exit = np.minimum(hi.min(axis=1), 1.0)
    if p.shape[1] == 3:
        dz = d[:, 2]
        z0 = p[:, 2]
        flat = dz == 0
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            safe = np.where(flat, 1.0, dz)
            ta = (0.0 - z0) / safe
            tb = (height - z0) / safe
        zin = (z0 >= 0) & (z0 <= height)
        zlo = np.where(flat, np.where(zin, -np.inf, np.inf), np.minimum(ta, tb))
        zhi = np.where(flat, np.where(zin, np.inf, -np.inf), np.maximum(ta, tb))
        t_enter = np.maximum(t_enter, np.nan_to_num(zlo, nan=-np.inf))
        t_exit = np.minimum(t_exit, np.nan_to_num(zhi, nan=np.inf))
    return np.asarray((t_enter <= t_exit) & ~parallel_out.any(axis=1))


def points_in_triangles(x: FloatArray, tri: FloatArray) -> BoolArray:
    """Pairwise closed containment of point ``x[k]`` (M, 2) in CCW triangle ``tri[k]``."""
    c, _ = _edge_terms(tri, x, np.zeros_like(x))
    return np.asarray(np.all(c >= 0, axis=1))
