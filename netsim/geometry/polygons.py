"""Simple polygons: orientation, validity, triangulation, and segment-vs-prism tests.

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
IntArray = NDArray[np.int64]


def signed_area(poly: FloatArray) -> float:
    """Shoelace area; positive for counter-clockwise vertex order."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def simple_problem(poly: FloatArray) -> str:
    """Why the ring is not a simple polygon ("" if it is): GEOS's validity test through
    shapely, O(n log n) in the vertices (a self-intersection, a self-touching ring, a
    ring too short or of no area), naming the place."""
    import shapely

    reason = shapely.is_valid_reason(shapely.Polygon(poly))
    return "" if reason == "Valid Geometry" else str(reason)


def holes_problem(poly: FloatArray, holes: tuple[FloatArray, ...]) -> str:
    """Why a polygon with holes is not valid ("" if it is): each hole a simple ring strictly
    inside the outer one, no two holes overlapping (GEOS's validity test), naming the place."""
    import shapely

    if not holes:
        return ""
    reason = shapely.is_valid_reason(shapely.Polygon(poly, [np.asarray(h) for h in holes]))
    return "" if reason == "Valid Geometry" else str(reason)


def is_simple(poly: FloatArray) -> bool:
    """No two edges of the ring cross or touch except neighbours at their shared vertex."""
    return not simple_problem(poly)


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


def triangulate(poly: FloatArray, holes: tuple[FloatArray, ...] = ()) -> FloatArray:
    """Triangles of a simple polygon, counter-clockwise: (n − 2, 3, 2) for n vertices, no
    vertex added (GEOS's constrained Delaunay triangulation through shapely, O(n log n));
    triangles of no area (collinear vertices) are left out, the union is unchanged. With
    ``holes`` (rings inside it: courtyards) the triangles cover the polygon less the holes."""
    import shapely

    shape = shapely.Polygon(poly, [np.asarray(h) for h in holes]) if holes else shapely.Polygon(poly)
    parts = shapely.get_parts(shapely.constrained_delaunay_triangles(shape))
    if len(parts) == 0:
        return np.zeros((0, 3, 2))
    tri = shapely.get_coordinates(parts).reshape(len(parts), 4, 2)[:, :3].copy()
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    turn = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    tri[turn < 0] = tri[turn < 0][:, ::-1]
    return np.ascontiguousarray(tri[turn != 0], dtype=np.float64)


def triangulate_many(
    polys: list[FloatArray] | tuple[FloatArray, ...], holes: tuple[tuple[FloatArray, ...], ...] = ()
) -> tuple[FloatArray, IntArray]:
    """:func:`triangulate` of every polygon (with its holes, if given) in one pass through
    GEOS: the triangles of polygon 0, then of polygon 1, ... (T, 3, 2), each exactly as
    :func:`triangulate` gives them, and the polygon each belongs to (T,)."""
    import shapely

    shapes = [
        shapely.Polygon(p, [np.asarray(h) for h in hs]) if hs else shapely.Polygon(p)
        for p, hs in zip(polys, holes or ((),) * len(polys), strict=True)
    ]
    parts, owner = shapely.get_parts(shapely.constrained_delaunay_triangles(shapes), return_index=True)
    if len(parts) == 0:
        return np.zeros((0, 3, 2)), np.zeros(0, np.int64)
    tri = shapely.get_coordinates(parts).reshape(len(parts), 4, 2)[:, :3].copy()
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    turn = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    tri[turn < 0] = tri[turn < 0][:, ::-1]
    keep = turn != 0
    return np.ascontiguousarray(tri[keep], dtype=np.float64), np.asarray(owner[keep], np.int64)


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
