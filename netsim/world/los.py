"""Line of sight and walking-path queries against the buildings, batched.

Both are one call for many segments: a broad phase on the grid index (only
buildings in the cells a segment's bounding box touches), then the exact closed
slab test of :func:`netsim.geometry.segments_hit_boxes` (compiled, in
:mod:`netsim.kernels`, with the same arithmetic).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from netsim import kernels
from netsim.geometry.polygons import points_in_triangles
from netsim.geometry.segments import points_in_boxes
from netsim.world.buildings import Buildings

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def blocked(buildings: Buildings, p: FloatArray, q: FloatArray) -> BoolArray:
    """Does segment k from ``p[k]`` to ``q[k]`` touch any building?

    ``p`` and ``q`` are (M, 3) for the 3-D line-of-sight test or (M, 2) for a
    ground path (footprints only). Grazing contact blocks. One compiled pass
    (:func:`netsim.kernels.blocked_segments`): each segment tests the buildings
    in the index cells of its bounding box and stops at the first hit.
    """
    p = kernels.ro(p)
    q = kernels.ro(q)
    if len(p) == 0 or len(buildings) == 0:
        return np.zeros(len(p), dtype=bool)
    return kernels.blocked_segments(p, q, kernels.obstacles(buildings))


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
