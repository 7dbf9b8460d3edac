"""Line of sight and walking-path queries against the buildings, batched.

Both are one vectorised call for many segments: a broad phase on the grid
index (only buildings in the cells a segment's bounding box touches), then the
exact closed slab test of :func:`netsim.geometry.segments_hit_boxes`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from netsim.geometry.polygons import points_in_triangles, segments_hit_prisms
from netsim.geometry.segments import points_in_boxes, segments_hit_boxes
from netsim.world.buildings import Buildings

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def blocked(buildings: Buildings, p: FloatArray, q: FloatArray) -> BoolArray:
    """Does segment k from ``p[k]`` to ``q[k]`` touch any building?

    ``p`` and ``q`` are (M, 3) for the 3-D line-of-sight test or (M, 2) for a
    ground path (footprints only). Grazing contact blocks.
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    m, dim = p.shape
    out = np.zeros(m, dtype=bool)
    if m == 0 or len(buildings) == 0:
        return out
    seg, bld = buildings.index.candidates(p, q)
    if len(seg):
        box = buildings.boxes[bld]
        lo, hi = (box[:, :3], box[:, 3:]) if dim == 3 else (box[:, [0, 1]], box[:, [3, 4]])
        hit = segments_hit_boxes(p[seg], q[seg], lo, hi)
        out[seg[hit]] = True
    prisms = buildings.prisms
    if prisms is not None:
        seg, piece = prisms.index.candidates(p, q)
        if len(seg):
            hit = segments_hit_prisms(p[seg], q[seg], prisms.tri[piece], prisms.height[piece])
            out[seg[hit]] = True
    return out


def line_of_sight(buildings: Buildings, a: FloatArray, b: FloatArray) -> BoolArray:
    """LoS between 3-D points ``a[k]`` and ``b[k]``: True where no building is touched.

    Symmetric in ``a`` and ``b``.
    """
    return ~blocked(buildings, a, b)


def inside_footprint(buildings: Buildings, xy: FloatArray) -> BoolArray:
    """Is each ground point (M, 2) inside (or on the edge of) a building footprint?"""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(xy), dtype=bool)
    if len(xy) == 0 or len(buildings) == 0:
        return out
    seg, bld = buildings.index.candidates(xy, xy)
    if len(seg):
        boxes = buildings.boxes[bld]
        hit = points_in_boxes(xy[seg], boxes[:, [0, 1]], boxes[:, [3, 4]])
        out[seg[hit]] = True
    prisms = buildings.prisms
    if prisms is not None:
        seg, piece = prisms.index.candidates(xy, xy)
        if len(seg):
            out[seg[points_in_triangles(xy[seg], prisms.tri[piece])]] = True
    return out
