"""Compiled (numba) inner loops of line of sight and planning coverage.

Everything here walks segments one at a time with early exits, where the
numpy versions in :mod:`netsim.geometry` expand every (segment, candidate
building) pair into temporaries. The arithmetic of each test is the numpy
one, operation for operation (no fast-math), so both give the same booleans:
``tests/unit/test_kernels.py`` checks the slab and prism tests against
:func:`netsim.geometry.segments_hit_boxes` and
:func:`netsim.geometry.polygons.segments_hit_prisms` bit for bit, including
grazing contacts, axis-parallel segments and infinitely tall buildings.

The point-set kernels (coverage and Algorithm 2, :class:`SetQuery`) cull the
buildings per (cell, user) pair with exact tests (a per-user shortlist by roof
height, the pair's bounding box, the building's shadow on the users' plane),
each with a margin far above rounding, so culling never changes an answer
(checked against testing every building, boxes and prisms).

Obstacles are passed as one tuple (see :func:`obstacles`): the box buildings
with their grid index, and the triangular prisms of polygon buildings with
theirs. Compiled code is cached next to this file (``cache=True``), so only
the first run after an install pays the compilation (~30 s on the reference
machine; docs/performance.md).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

_jit: Any = nb.njit(cache=True, nogil=True)
_inline: Any = nb.njit(cache=True, nogil=True, inline="always")  # small helpers in hot loops
_parallel: Any = nb.njit(cache=True, nogil=True, parallel=True)  # loops split over the threads by prange


def cached() -> bool:
    """Is compiled code for this module on disk (so a run starts without compiling)?"""
    from pathlib import Path

    return any((Path(__file__).parent / "__pycache__").glob("kernels.*.nbi"))


def ro(a: Any, dtype: Any = np.float64) -> Any:
    """A C-contiguous read-only view: every kernel input has one type, so each kernel is
    compiled once (numba specialises on layout and on writability)."""
    v = np.ascontiguousarray(a, dtype=dtype).view()
    v.setflags(write=False)
    return v


_EMPTY_TRI = ro(np.zeros((0, 3, 2)))
_EMPTY_1 = ro(np.zeros(0))
_EMPTY_6 = ro(np.zeros((0, 6)))
_EMPTY_I = ro(np.zeros(0), np.int64)
_ONE_CELL = ro(np.zeros(2), np.int64)


def _index_fields(index: Any) -> tuple[Any, ...]:
    """A grid index as the kernels read it: (cell_m, nx, ny, cell_start, items)."""
    return (
        float(index.cell_m),
        int(index.nx),
        int(index.ny),
        ro(index.cell_start, np.int64),
        ro(index.items, np.int64),
    )


def obstacles(buildings: Any) -> tuple[Any, ...]:
    """The flat tuple the kernels take: boxes + index, then prisms + index."""
    pr = buildings.prisms
    if pr is None:
        prism_part: tuple[Any, ...] = (_EMPTY_TRI, _EMPTY_1, _EMPTY_6, 1.0, 1, 1, _ONE_CELL, _EMPTY_I)
    else:
        prism_part = (ro(pr.tri), ro(pr.height), ro(pr.bounds), *_index_fields(pr.index))
    return (ro(buildings.boxes), *_index_fields(buildings.index), *prism_part)


# ---------------------------------------------------------------- exact tests


@_jit
def _canonical(px, py, pz, qx, qy, qz, use_z):
    """The lexicographically smaller end first (see netsim.geometry.segments.canonical)."""
    swap = px > qx or (px == qx and (py > qy or (py == qy and use_z and pz > qz)))
    if swap:
        return qx, qy, qz, px, py, pz
    return px, py, pz, qx, qy, qz


@_jit
def _slab(t_enter, t_exit, p, d, lo, hi):
    if d == 0.0:
        if lo <= p and p <= hi:
            return t_enter, t_exit
        return np.inf, -np.inf
    t1 = (lo - p) / d
    t2 = (hi - p) / d
    tmin = min(t1, t2)
    tmax = max(t1, t2)
    if tmin > t_enter:
        t_enter = tmin
    if tmax < t_exit:
        t_exit = tmax
    return t_enter, t_exit


@_jit
def _apart(a, b):
    """a > b by a margin far above the rounding of the slab arithmetic on them."""
    return a - b > 1e-9 * (1.0 + abs(a) + abs(b))


@_inline
def hit_box(px, py, pz, qx, qy, qz, boxes, j, use_z):
    """Closed test of the segment against box ``boxes[j]``; ``use_z = False`` is the
    footprint-only (2-D) test."""
    px, py, pz, qx, qy, qz = _canonical(px, py, pz, qx, qy, qz, use_z)
    return _hit_box_canonical(px, py, pz, qx - px, qy - py, qz - pz, boxes, j, use_z)


@_inline
def _hit_box_canonical(px, py, pz, dx, dy, dz, boxes, j, use_z):
    """:func:`hit_box` for a segment already in canonical order, from p along d = q − p."""
    if dx != 0.0 and dy != 0.0 and (dz != 0.0 or not use_z):
        # no axis-parallel component (the common case): branch-free min/max, as numpy's fast path
        a, b = (boxes[j, 0] - px) / dx, (boxes[j, 3] - px) / dx
        c, d = (boxes[j, 1] - py) / dy, (boxes[j, 4] - py) / dy
        t_in = max(min(a, b), min(c, d))
        t_out = min(max(a, b), max(c, d))
        if use_z:
            e, f = (boxes[j, 2] - pz) / dz, (boxes[j, 5] - pz) / dz
            t_in = max(t_in, min(e, f))
            t_out = min(t_out, max(e, f))
        return max(t_in, 0.0) <= min(t_out, 1.0)
    t0, t1 = _slab(0.0, 1.0, px, dx, boxes[j, 0], boxes[j, 3])
    t0, t1 = _slab(t0, t1, py, dy, boxes[j, 1], boxes[j, 4])
    if use_z:
        t0, t1 = _slab(t0, t1, pz, dz, boxes[j, 2], boxes[j, 5])
    return t0 <= t1


@_inline
def hit_prism(px, py, pz, qx, qy, qz, tris, heights, i, use_z):
    """Closed segment test against the prism ``tris[i] × [0, heights[i]]`` (counter-clockwise)."""
    px, py, pz, qx, qy, qz = _canonical(px, py, pz, qx, qy, qz, use_z)
    dx, dy = qx - px, qy - py
    t_enter, t_exit = 0.0, 1.0
    for k in range(3):
        j = (k + 1) % 3
        ex = tris[i, j, 0] - tris[i, k, 0]
        ey = tris[i, j, 1] - tris[i, k, 1]
        c = ex * (py - tris[i, k, 1]) - ey * (px - tris[i, k, 0])
        s = ex * dy - ey * dx
        if s == 0.0:
            if c < 0.0:
                return False
        else:
            t = -c / s
            if s > 0.0:
                if t > t_enter:
                    t_enter = t
            elif t < t_exit:
                t_exit = t
    if use_z:
        t_enter, t_exit = _slab(t_enter, t_exit, pz, qz - pz, 0.0, heights[i])
    return t_enter <= t_exit


@_jit
def _cell_range(lo, hi, cell_m, n):
    """The index cells from ``lo`` to ``hi`` along one axis of ``n`` cells, clipped to the
    grid. Clipped before the floor, which is the same for every finite coordinate and does
    not overflow: numba's floor of a float is an int64 (a coordinate 10¹⁹ cells out wrapped
    to cell 0)."""
    a = math.floor(min(max(lo / cell_m, 0.0), n - 1.0))
    b = math.floor(min(max(hi / cell_m, 0.0), n - 1.0))
    return int(a), int(b)


@_inline
def _cell_span(lo, hi, inv_cell, n):
    """:func:`_cell_range` by a multiplication with the reciprocal of the cell size, for a
    range widened by a margin far above rounding (``lo`` and ``hi`` at least 10⁻⁹ relative
    outside what they bound). The product can land a cell short of the quotient's or a cell
    beyond it where the quotient is within rounding of a whole number; the margin is some
    10⁶ times that rounding at any magnitude, so the cells still hold every building the
    margin-free range meets (docs/performance.md)."""
    a = math.floor(min(max(lo * inv_cell, 0.0), n - 1.0))
    b = math.floor(min(max(hi * inv_cell, 0.0), n - 1.0))
    return int(a), int(b)


@_jit
def _below(px, py, pz, qx, qy, qz, top):
    """The x and y ranges of the part of the segment at or below height ``top`` (nothing
    above it can touch a building no taller), widened by a margin far above rounding;
    (inf, -inf, ...) when the whole segment is above."""
    dz = qz - pz
    t0, t1 = 0.0, 1.0
    if dz > 0.0:
        t1 = min(1.0, (top - pz) / dz)
    elif dz < 0.0:
        t0 = max(0.0, (top - pz) / dz)
    elif pz > top:
        t1 = -1.0
    if t0 > t1 + 1e-12:
        return np.inf, -np.inf, np.inf, -np.inf
    t0, t1 = max(0.0, t0 - 1e-9), min(1.0, t1 + 1e-9)
    ax, bx = px + t0 * (qx - px), px + t1 * (qx - px)
    ay, by = py + t0 * (qy - py), py + t1 * (qy - py)
    ex = 1e-9 * (1.0 + abs(px) + abs(qx))
    ey = 1e-9 * (1.0 + abs(py) + abs(qy))
    return min(ax, bx) - ex, max(ax, bx) + ex, min(ay, by) - ey, max(ay, by) + ey


@_jit
def _widened(px, py, qx, qy):
    """The segment's x and y ranges, widened as :func:`_below` widens them."""
    ex = 1e-9 * (1.0 + abs(px) + abs(qx))
    ey = 1e-9 * (1.0 + abs(py) + abs(qy))
    return min(px, qx) - ex, max(px, qx) + ex, min(py, qy) - ey, max(py, qy) + ey


# The per-segment tests take the obstacle tuple's fields as separate arguments: passed as one
# tuple into the inlined test, the same loop ran ~30 % slower on the 500-box city of
# docs/performance.md ("Line of sight against Embree"), as did other orders of the same
# arguments: code layout. Boxes first, then prisms, each only when the city has some.


@_inline
def _hits_boxes(px, py, pz, qx, qy, qz, use_z, boxes, cm, inv_cm, nx, ny, start, items, top):
    """Does the segment touch a box in the index cells of its bounding box? (With heights,
    of the bounding box of its part at or below ``top``, the tallest box.)"""
    if use_z:
        x0, x1, y0, y1 = _below(px, py, pz, qx, qy, qz, top)
        if x0 > x1:  # above every box
            return False
    else:
        x0, x1, y0, y1 = _widened(px, py, qx, qy)
    ix0, ix1 = _cell_span(x0, x1, inv_cm, nx)
    iy0, iy1 = _cell_span(y0, y1, inv_cm, ny)
    # canonical order once for all the boxes (hit_box's arithmetic, per box the same)
    cx, cy, cz, ux, uy, uz = _canonical(px, py, pz, qx, qy, qz, use_z)
    ux, uy, uz = ux - cx, uy - cy, uz - cz
    for ix in range(ix0, ix1 + 1):
        # cells (ix, iy0) … (ix, iy1) are consecutive in the index: one run of its items
        for k in range(start[ix * ny + iy0], start[ix * ny + iy1 + 1]):
            if _hit_box_canonical(cx, cy, cz, ux, uy, uz, boxes, items[k], use_z):
                return True
    return False


@_inline
def _hits_prisms(px, py, pz, qx, qy, qz, use_z, tri, height, cm, inv_cm, nx, ny, start, items):
    """Does the segment touch a prism in the index cells of its bounding box?"""
    x0, x1, y0, y1 = _widened(px, py, qx, qy)
    ix0, ix1 = _cell_span(x0, x1, inv_cm, nx)
    iy0, iy1 = _cell_span(y0, y1, inv_cm, ny)
    for ix in range(ix0, ix1 + 1):
        for k in range(start[ix * ny + iy0], start[ix * ny + iy1 + 1]):
            if hit_prism(px, py, pz, qx, qy, qz, tri, height, items[k], use_z):
                return True
    return False


@_jit
def _top(boxes):
    top = -np.inf
    for j in range(len(boxes)):
        top = max(top, boxes[j, 5])
    return top


@_jit
def _blocked_serial(p, q, obs):
    boxes, cm, nx, ny, start, items, tri, height, _b, pcm, pnx, pny, pstart, pitems = obs
    m = p.shape[0]
    use_z = p.shape[1] == 3
    out = np.zeros(m, dtype=np.bool_)
    top, inv_cm, inv_pcm = _top(boxes), 1.0 / cm, 1.0 / pcm
    some_boxes, some_prisms = len(boxes) > 0, len(tri) > 0
    for k in range(m):
        px, py, qx, qy = p[k, 0], p[k, 1], q[k, 0], q[k, 1]
        pz = p[k, 2] if use_z else 0.0
        qz = q[k, 2] if use_z else 0.0
        hit = some_boxes and _hits_boxes(
            px, py, pz, qx, qy, qz, use_z, boxes, cm, inv_cm, nx, ny, start, items, top
        )
        if some_prisms and not hit:
            hit = _hits_prisms(
                px, py, pz, qx, qy, qz, use_z, tri, height, pcm, inv_pcm, pnx, pny, pstart, pitems
            )
        out[k] = hit
    return out


@_parallel
def _blocked_parallel(p, q, obs):
    """:func:`_blocked_serial` with the segments split over the threads (its loop, line for line)."""
    boxes, cm, nx, ny, start, items, tri, height, _b, pcm, pnx, pny, pstart, pitems = obs
    m = p.shape[0]
    use_z = p.shape[1] == 3
    out = np.zeros(m, dtype=np.bool_)
    top, inv_cm, inv_pcm = _top(boxes), 1.0 / cm, 1.0 / pcm
    some_boxes, some_prisms = len(boxes) > 0, len(tri) > 0
    for k in nb.prange(m):  # each segment on its own: the same answers on any number of threads
        px, py, qx, qy = p[k, 0], p[k, 1], q[k, 0], q[k, 1]
        pz = p[k, 2] if use_z else 0.0
        qz = q[k, 2] if use_z else 0.0
        hit = some_boxes and _hits_boxes(
            px, py, pz, qx, qy, qz, use_z, boxes, cm, inv_cm, nx, ny, start, items, top
        )
        if some_prisms and not hit:
            hit = _hits_prisms(
                px, py, pz, qx, qy, qz, use_z, tri, height, pcm, inv_pcm, pnx, pny, pstart, pitems
            )
        out[k] = hit
    return out


@_inline
def _box_segment(p, q, k, boxes, cm, inv_cm, nx, ny, start, items, top):
    """:func:`_hits_boxes` for 3-D segment k of the batch (the loops below share it)."""
    return _hits_boxes(
        p[k, 0],
        p[k, 1],
        p[k, 2],
        q[k, 0],
        q[k, 1],
        q[k, 2],
        True,
        boxes,
        cm,
        inv_cm,
        nx,
        ny,
        start,
        items,
        top,
    )


@_jit
def _boxes_blocked_serial(p, q, boxes, cm, nx, ny, start, items):
    """:func:`_blocked_serial` for the common case, 3-D segments against box buildings alone:
    the same tests, with the height cut always on and no prism loop (~25 % faster)."""
    m = p.shape[0]
    out = np.zeros(m, dtype=np.bool_)
    top, inv_cm = _top(boxes), 1.0 / cm
    for k in range(m):
        out[k] = _box_segment(p, q, k, boxes, cm, inv_cm, nx, ny, start, items, top)
    return out


@_parallel
def _boxes_blocked_parallel(p, q, boxes, cm, nx, ny, start, items):
    """:func:`_boxes_blocked_serial` with the segments split over the threads."""
    m = p.shape[0]
    out = np.zeros(m, dtype=np.bool_)
    top, inv_cm = _top(boxes), 1.0 / cm
    for k in nb.prange(m):
        out[k] = _box_segment(p, q, k, boxes, cm, inv_cm, nx, ny, start, items, top)
    return out


PARALLEL_MIN = 20_000  # segments from which a batch is split over the threads
_CORES = int(nb.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # numba's ceiling: the cores


def _from_env() -> int:
    env = os.environ.get("NETSIM_THREADS", "").strip()
    return int(env) if env.isdigit() and int(env) > 0 else _CORES


_wanted = max(1, min(_from_env(), _CORES))  # the process's setting: set_threads, else NETSIM_THREADS


def threads() -> int:
    """The threads the compiled kernels use (``set_threads``, else ``NETSIM_THREADS``, else
    every core)."""
    return _wanted


def set_threads(n: int | None = None) -> int:
    """Use ``n`` threads (default: ``NETSIM_THREADS``, else every core); returns the count.

    For the whole process: numba's own count belongs to the thread that sets it (a Dask
    worker runs its tasks on threads of its own), and setting it starts numba's threads, so
    it is set in the calling thread just before a kernel splits its work (:func:`_split`)."""
    global _wanted
    _wanted = max(1, min(int(_from_env() if n is None else n), _CORES))
    return _wanted


def _split(work: int, least: int) -> bool:
    """Should a kernel split ``work`` items over the threads (``least`` or more, and more than
    one thread)? If so, numba's count in this thread is made :func:`threads` first."""
    if work < least or _wanted < 2:
        return False
    if nb.get_num_threads() != _wanted:
        nb.set_num_threads(_wanted)
    return True


def blocked_segments(p: Any, q: Any, obs: Any) -> Any:
    """Segment k from p[k] to q[k], (M, 2) ground paths or (M, 3): does it touch a building?
    A batch of :data:`PARALLEL_MIN` segments or more is split over the threads."""
    split = _split(len(p), PARALLEL_MIN)
    if p.shape[1] == 3 and len(obs[6]) == 0:  # no prisms: the specialised loop
        return (_boxes_blocked_parallel if split else _boxes_blocked_serial)(p, q, *obs[:6])
    return (_blocked_parallel if split else _blocked_serial)(p, q, obs)


# ------------------------------------------------- culling for whole point sets


@_jit
def _point_box_distance(x, y, lo0, lo1, hi0, hi1):
    dx = max(max(lo0 - x, 0.0), x - hi0)
    dy = max(max(lo1 - y, 0.0), y - hi1)
    return math.hypot(dx, dy)


@_jit
def _point_segment_distance(x, y, ax, ay, bx, by):
    abx, aby = bx - ax, by - ay
    den = abx * abx + aby * aby
    t = ((x - ax) * abx + (y - ay) * aby) / (den if den > 0 else 1.0)
    t = min(max(t, 0.0), 1.0)
    return math.hypot(x - (ax + abx * t), y - (ay + aby * t))


@_jit
def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@_inline
def _insert_sorted(a, b, n, x, y):
    """Insert the pair (x, y) into pairs (a, b)[:n], kept in lexicographic order; returns n + 1."""
    k = n
    while k > 0 and (a[k - 1] > x or (a[k - 1] == x and b[k - 1] > y)):
        a[k] = a[k - 1]
        b[k] = b[k - 1]
        k -= 1
    a[k] = x
    b[k] = y
    return n + 1


@_inline
def shadow_misses(sx, sy, src_z, cx, cy, r, pt_z, bounds, j, work, box_out, m):
    """Does the shadow of box ``bounds[j]``, cast from (s, src_z) onto the plane z = pt_z,
    miss disk(c, r) by more than any rounding of the exact segment tests?

    The segments from the source to the plane that meet the box are those whose foot
    lies in the central projection of the box's part between pt_z and src_z: the
    convex hull of its footprint scaled about s by f(z) = (src_z − pt_z)/(src_z − z)
    at the part's bottom and top. A box reaching the source's height has an unbounded
    shadow and never misses. Used only to cull, with a margin, so it never drops a hit.
    When it does not miss, ``box_out[m]`` is the shadow's bounding box (x0, y0, x1, y1)
    grown by the margin (infinite when unbounded). ``work`` is scratch, shape (4, 17).
    """
    scale = 1.0 + abs(cx) + abs(cy) + abs(sx) + abs(sy) + r
    margin = 1e-7 * scale
    z_lo = max(bounds[j, 2], pt_z)
    z_hi = min(bounds[j, 5], src_z)
    if z_lo - z_hi > 1e-9 * (1.0 + abs(z_lo)):
        return True
    if not (src_z - z_hi > 1e-6 * (1.0 + abs(src_z))):
        box_out[m, 0], box_out[m, 1], box_out[m, 2], box_out[m, 3] = -np.inf, -np.inf, np.inf, np.inf
        return False
    f_lo = (src_z - pt_z) / (src_z - z_lo)
    f_hi = (src_z - pt_z) / (src_z - z_hi)
    x0 = min(sx + f_lo * (bounds[j, 0] - sx), sx + f_hi * (bounds[j, 0] - sx)) - margin
    x1 = max(sx + f_lo * (bounds[j, 3] - sx), sx + f_hi * (bounds[j, 3] - sx)) + margin
    y0 = min(sy + f_lo * (bounds[j, 1] - sy), sy + f_hi * (bounds[j, 1] - sy)) - margin
    y1 = max(sy + f_lo * (bounds[j, 4] - sy), sy + f_hi * (bounds[j, 4] - sy)) + margin
    if cx + r < x0 or cx - r > x1 or cy + r < y0 or cy - r > y1:
        return True
    box_out[m, 0], box_out[m, 1], box_out[m, 2], box_out[m, 3] = x0, y0, x1, y1
    px, py, hx, hy = work[0], work[1], work[2], work[3]
    n = 0
    for f in (f_lo, f_hi):
        for x in (bounds[j, 0], bounds[j, 3]):
            for y in (bounds[j, 1], bounds[j, 4]):
                # sorted by (x, y) for the monotone chain
                n = _insert_sorted(px, py, n, sx + f * (x - sx), sy + f * (y - sy))
    h = 0
    for i in range(8):  # lower hull
        while h >= 2 and _cross(hx[h - 2], hy[h - 2], hx[h - 1], hy[h - 1], px[i], py[i]) <= 0:
            h -= 1
        hx[h] = px[i]
        hy[h] = py[i]
        h += 1
    low = h + 1
    for i in range(6, -1, -1):  # upper hull
        while h >= low and _cross(hx[h - 2], hy[h - 2], hx[h - 1], hy[h - 1], px[i], py[i]) <= 0:
            h -= 1
        hx[h] = px[i]
        hy[h] = py[i]
        h += 1
    h -= 1  # the last point repeats the first; the hull is hx[0:h], counter-clockwise
    inside = h >= 3
    d = np.inf
    for i in range(max(h, 1)):
        k = (i + 1) % max(h, 1)
        if inside and _cross(hx[i], hy[i], hx[k], hy[k], cx, cy) < 0:
            inside = False
        d = min(d, _point_segment_distance(cx, cy, hx[i], hy[i], hx[k], hy[k]))
    return not inside and d > r + margin


@_inline
def _overlaps(bounds, j, lox, loy, hix, hiy):
    """Plan-view box j meets the query box, up to a margin above rounding (never culls a hit)."""
    return not (
        _apart(bounds[j, 0], hix)
        or _apart(lox, bounds[j, 3])
        or _apart(bounds[j, 1], hiy)
        or _apart(loy, bounds[j, 4])
    )


@_jit
def _near(obs, cx, cy, r, reach, src_z, pt_z, stamp, tag, out, n):
    """Append to ``out`` (from ``n``) the obstacles that can block a segment from a point at
    src_z within horizontal distance ``reach`` of a point of disk(c, r) at pt_z; returns n.

    A segment descending over a horizontal run L is at or below a roof of height H only
    within u·L of its ground end, u = (H − pt_z)/(src_z − pt_z), so the footprint must
    come within u·reach + r of c (a roof at or above src_z: reach + r)."""
    boxes, cm, nx, ny, start, items, _t, _h, bounds, pcm, pnx, pny, pstart, pitems = obs
    far = reach + r + 1e-6 * (1.0 + reach + r)
    for kind in range(2):
        geo, cell_m, gx, gy, gs, gi, base = (
            (boxes, cm, nx, ny, start, items, 0)
            if kind == 0
            else (bounds, pcm, pnx, pny, pstart, pitems, len(boxes))
        )
        if len(geo) == 0:
            continue
        ix0, ix1 = _cell_range(cx - far, cx + far, cell_m, gx)
        iy0, iy1 = _cell_range(cy - far, cy + far, cell_m, gy)
        for ix in range(ix0, ix1 + 1):
            for iy in range(iy0, iy1 + 1):
                c = ix * gy + iy
                for k in range(gs[c], gs[c + 1]):
                    j = gi[k]
                    if stamp[base + j] == tag:
                        continue
                    stamp[base + j] = tag
                    roof = geo[j, 5]
                    if roof < pt_z - 1e-9 * (1.0 + abs(pt_z)):
                        continue
                    u = 1.0 if roof >= src_z else (roof - pt_z) / (src_z - pt_z)
                    rho = u * reach + r + 1e-6 * (1.0 + reach + r)
                    if _point_box_distance(cx, cy, geo[j, 0], geo[j, 1], geo[j, 3], geo[j, 4]) <= rho:
                        if n == len(out):
                            grown = np.empty(2 * len(out), np.int64)
                            grown[:n] = out
                            out = grown
                        out[n] = j if kind == 0 else -1 - j
                        n += 1
    return out, n


@_jit
def _shortlists(src, src_z, center, radius, pt_z, pair_src, pair_set, obs):
    """Per point set, the obstacles that can block any of its pairs (see :func:`_near`),
    as CSR arrays (start, items); items are k for box k and −1 − k for prism k."""
    n_sets = len(center)
    reach = np.full(n_sets, -1.0)
    for k in range(len(pair_set)):
        i = pair_set[k]
        d = math.hypot(src[pair_src[k], 0] - center[i, 0], src[pair_src[k], 1] - center[i, 1]) + radius[i]
        reach[i] = max(reach[i], d)
    stamp = np.full(max(len(obs[0]) + len(obs[8]), 1), -1, np.int64)
    items = np.empty(64, np.int64)
    first = np.zeros(n_sets + 1, np.int64)
    n = 0
    for i in range(n_sets):
        if reach[i] >= 0:
            items, n = _near(
                obs, center[i, 0], center[i, 1], radius[i], reach[i], src_z, pt_z, stamp, i, items, n
            )
        first[i + 1] = n
    return first, items


@_inline
def _gather(sx, sy, src_z, cx, cy, r, pt_z, obs, near, a, b, buf, shadow, work):
    """Of the set's shortlist ``near[a:b]``, the obstacles that can shadow segments from s to
    disk(c, r): written to ``buf`` (same encoding), their shadows' bounding boxes to
    ``shadow``; returns how many."""
    boxes, bounds = obs[0], obs[8]
    n = 0
    lox, hix = min(sx, cx - r), max(sx, cx + r)
    loy, hiy = min(sy, cy - r), max(sy, cy + r)
    for m in range(a, b):
        j = near[m]
        geo = boxes if j >= 0 else bounds
        g = j if j >= 0 else -1 - j
        if _overlaps(geo, g, lox, loy, hix, hiy) and not shadow_misses(
            sx, sy, src_z, cx, cy, r, pt_z, geo, g, work, shadow, n
        ):
            buf[n] = j
            n += 1
    return n


@_inline
def _hits_some(px, py, pz, qx, qy, qz, boxes, tri, height, buf, shadow, n):
    """Does the segment to ground point q touch one of obstacles ``buf[:n]``? Those whose
    (grown) shadow box does not hold q cannot, and are skipped. (A test against the
    shadow's hull before the exact one was measured slower than the exact test alone.)"""
    for m in range(n):
        if qx < shadow[m, 0] or qx > shadow[m, 2] or qy < shadow[m, 1] or qy > shadow[m, 3]:
            continue
        j = buf[m]
        if j >= 0:
            if hit_box(px, py, pz, qx, qy, qz, boxes, j, True):
                return True
        elif hit_prism(px, py, pz, qx, qy, qz, tri, height, -1 - j, True):
            return True
    return False


ANY_BLOCKED, EACH_POINT, LATTICE_SUMS = 0, 1, 2  # the modes of _pairs


@_jit
def _pairs(mode, src, src_z, points, start, center, radius, pt_z, pair_src, pair_set, extra, obs, out):
    """The one kernel behind :func:`sets_blocked` (mode ANY_BLOCKED), :func:`points_blocked`
    (EACH_POINT) and :func:`lattice_sums` (LATTICE_SUMS): for every pair, the obstacles
    that can shadow its set, then its points against them. One kernel, so the culling
    chain is compiled once.

    ``extra`` = (limit2, first, cell_idx, point_idx, rate_los, rate_nlos, inside); ``out``
    = (bool per pair or per point, sums per pair, counts per pair)."""
    limit2, first, cell_idx, point_idx, rate_los, rate_nlos, inside = extra
    flags, sums, counts = out
    boxes, tri, height = obs[0], obs[6], obs[7]
    near_start, near = _shortlists(src, src_z, center, radius, pt_z, pair_src, pair_set, obs)
    size = max(len(boxes) + len(tri), 1)
    buf, shadow, work = np.zeros(size, np.int64), np.empty((size, 4)), np.empty((4, 17))
    k_r = (len(inside) - 1) // 2
    w = 2 * k_r + 1
    for k in range(len(pair_set)):
        i, z = pair_set[k], pair_src[k]
        sx, sy = src[z, 0], src[z, 1]
        if mode == ANY_BLOCKED and limit2[k] >= 0.0:  # the rate: every point within the limit
            for j in range(start[i], start[i + 1]):
                dx, dy = sx - points[j, 0], sy - points[j, 1]
                if dx * dx + dy * dy > limit2[k]:
                    flags[k] = True
                    break
            if flags[k]:
                continue
        r = radius[i] + 1e-9
        a, b = near_start[i], near_start[i + 1]
        n = _gather(sx, sy, src_z, center[i, 0], center[i, 1], r, pt_z, obs, near, a, b, buf, shadow, work)
        if n == 0 and mode != LATTICE_SUMS:
            continue
        acc = 0.0
        hits = 0
        for j in range(start[i], start[i + 1]):
            ox = oy = 0
            if mode == LATTICE_SUMS and j > start[i]:  # a lattice point: its rate by offset
                ox = point_idx[j, 0] - cell_idx[z, 0] + k_r
                oy = point_idx[j, 1] - cell_idx[z, 1] + k_r
                if ox < 0 or oy < 0 or ox >= w or oy >= w or not inside[ox, oy]:
                    continue
            hit = n > 0 and _hits_some(
                sx, sy, src_z, points[j, 0], points[j, 1], pt_z, boxes, tri, height, buf, shadow, n
            )
            if mode == ANY_BLOCKED:
                if hit:
                    flags[k] = True
                    break
            elif mode == EACH_POINT:
                flags[first[k] + j - start[i]] = hit
            elif j == start[i]:  # the user's own position, off the lattice
                flags[k] = hit
            else:
                hits += 1
                acc += rate_nlos[ox, oy] if hit else rate_los[ox, oy]
        if mode == LATTICE_SUMS:
            sums[k] = acc
            counts[k] = hits


_NO_TABLE = (ro(np.zeros((1, 1))), ro(np.zeros((1, 1))), ro(np.zeros((1, 1)), np.bool_))
_NO_INT2 = ro(np.zeros((1, 2)), np.int64)


def _extra(
    limit2: Any = None, first: Any = None, cell_idx: Any = None, point_idx: Any = None, tables: Any = None
) -> tuple[Any, ...]:
    rl, rn, inside = _NO_TABLE if tables is None else (ro(tables[0]), ro(tables[1]), ro(tables[2], np.bool_))
    return (
        ro(np.zeros(1) if limit2 is None else limit2),
        ro(np.zeros(1) if first is None else first, np.int64),
        _NO_INT2 if cell_idx is None else ro(cell_idx, np.int64),
        _NO_INT2 if point_idx is None else ro(point_idx, np.int64),
        rl,
        rn,
        inside,
    )


@dataclass(frozen=True)
class SetQuery:
    """Pairs k = (source ``pair_src[k]``, point set ``pair_set[k]``): segments from the
    source ``src[pair_src[k]]`` at height ``src_z`` to the points of set i at ``pt_z``.

    Sets are ``points[start[i]:start[i + 1]]``, each inside disk(center[i], radius[i]);
    ``obs`` is :func:`obstacles` of the city.
    """

    src: FloatArray
    src_z: float
    points: FloatArray
    start: IntArray
    center: FloatArray
    radius: FloatArray
    pt_z: float
    pair_src: IntArray
    pair_set: IntArray
    obs: tuple[Any, ...]

    def args(self) -> tuple[Any, ...]:
        """The kernels' leading arguments, as read-only contiguous arrays."""
        return (
            ro(self.src),
            float(self.src_z),
            ro(self.points),
            ro(self.start, np.int64),
            ro(self.center),
            ro(self.radius),
            float(self.pt_z),
            ro(self.pair_src, np.int64),
            ro(self.pair_set, np.int64),
        )


def sets_blocked(q: SetQuery, limit2: FloatArray | None = None) -> BoolArray:
    """Per pair: is any of its segments blocked, or, where ``limit2[k] ≥ 0``, is any point
    of the set farther than √limit2[k] horizontally from the source?"""
    k = len(q.pair_set)
    out = np.zeros(k, dtype=np.bool_)
    if k:
        lim = np.full(k, -1.0) if limit2 is None else limit2
        _pairs(ANY_BLOCKED, *q.args(), _extra(limit2=lim), q.obs, (out, np.zeros(1), np.zeros(1, np.int64)))
    return out


def points_blocked(q: SetQuery) -> BoolArray:
    """Per point of every pair's set, flat and pair-major (each set in its order): blocked?"""
    n = (q.start[1:] - q.start[:-1])[q.pair_set]
    first = np.concatenate([[0], np.cumsum(n)[:-1]]).astype(np.int64)
    out = np.zeros(int(n.sum()), dtype=np.bool_)
    if len(q.pair_set):
        _pairs(EACH_POINT, *q.args(), _extra(first=first), q.obs, (out, np.zeros(1), np.zeros(1, np.int64)))
    return out


def lattice_sums(
    q: SetQuery, cell_idx: IntArray, point_idx: IntArray, tables: tuple[FloatArray, FloatArray, BoolArray]
) -> tuple[FloatArray, IntArray, BoolArray]:
    """Algorithm 2's sums for pairs (lattice cell, user): the sources are cells whose lattice
    indices are ``cell_idx``, and every point of a set after the first lies on that lattice
    (indices ``point_idx``). ``tables`` = (LoS rate, NLoS rate, inside D_o), square, indexed
    by the lattice offset from cell to point plus k_r. Per pair: the sum of the LoS or NLoS
    rate (by the segment test) over the points with ``inside`` at their offset, how many
    those are, and whether the set's first point (the user's own position, off the
    lattice) is blocked."""
    k = len(q.pair_set)
    sums, count, own = np.zeros(k), np.zeros(k, np.int64), np.zeros(k, dtype=np.bool_)
    if k:
        extra = _extra(cell_idx=cell_idx, point_idx=point_idx, tables=tables)
        _pairs(LATTICE_SUMS, *q.args(), extra, q.obs, (own, sums, count))
    return sums, count, own


_NONE = -(1 << 62)  # "no move": far below any gain, and adding two gains never overflows int64


@_jit
def _refresh(w, j, members, load, move, mover, drop, dropper, group):
    """Row j of the move graph: for each other UAV of j's group (``group``: the UAVs any of
    j's users can reach, the only columns where a move exists), the best gain of moving one
    of j's users there (and which user), and the least loss of dropping one of them."""
    for t in group:
        move[j, t] = _NONE
        mover[j, t] = -1
    drop[j] = _NONE
    dropper[j] = -1
    for s in range(load[j]):
        m = members[j, s]
        own = w[m, j]
        if -own > drop[j]:
            drop[j] = -own
            dropper[j] = m
        for t in group:
            if t != j and w[m, t] > 0 and w[m, t] - own > move[j, t]:
                move[j, t] = w[m, t] - own
                mover[j, t] = m


@_jit
def _root(parent, j):
    while parent[j] != j:
        parent[j] = parent[parent[j]]
        j = parent[j]
    return j


@_jit
def uav_groups(w):
    """The connected components of the link graph, as groups of UAVs: (first, uavs, of), the
    UAVs of group g being ``uavs[first[g]:first[g + 1]]`` in ascending order, and ``of[j]``
    UAV j's group. Two UAVs are in one group when a chain of users links them."""
    n, k = w.shape
    parent = np.arange(k)
    for i in range(n):
        a = -1
        for j in range(k):
            if w[i, j] > 0:
                if a < 0:
                    a = _root(parent, j)
                else:
                    b = _root(parent, j)
                    if b != a:
                        parent[max(a, b)] = min(a, b)
                        a = min(a, b)
    of = np.full(k, -1, np.int64)
    count = np.zeros(k + 1, np.int64)
    groups = 0
    for j in range(k):
        r = _root(parent, j)
        if of[r] < 0:
            of[r] = groups
            groups += 1
        of[j] = of[r]
        count[of[j] + 1] += 1
    first = np.cumsum(count[: groups + 1])
    uavs = np.empty(k, np.int64)
    fill = first[:groups].copy()
    for j in range(k):  # ascending within each group
        uavs[fill[of[j]]] = j
        fill[of[j]] += 1
    return first, uavs, of


@_jit
def b_matching(w, cap):
    """Maximum-weight assignment of users (rows) to UAVs (columns) with at most ``cap`` users
    per UAV; ``w`` holds integer weights, 0 where there is no link. Returns each user's UAV
    (-1: unserved). Exact: all arithmetic is in int64 (callers keep sums below 2⁶²).

    Successive longest augmenting paths: users enter one at a time, and each is placed by the
    best chain of moves on the current (optimal) assignment — straight into a free slot, or
    into a full UAV whose user moves on to another UAV (and so on), or whose least valuable
    user is dropped, or not at all. The chain is a longest path over the UAVs (Bellman–Ford;
    an optimal assignment has no gainful cycle), so memory is the weights plus O(K·cap + K²),
    never a users × slots matrix. A chain never leaves the user's group of UAVs
    (:func:`uav_groups`), so each user's search looks at its group alone: the same
    assignment as a search over all K UAVs (in the same order), at a cost of its group's
    size squared rather than K² (a city's UAVs fall into many small groups).
    """
    n, k = w.shape
    assign = np.full(n, -1, np.int64)
    load = np.zeros(k, np.int64)
    members = np.full((k, max(cap, 1)), -1, np.int64)
    slot = np.full(n, -1, np.int64)  # a served user's index in its UAV's members
    move = np.full((k, k), _NONE, np.int64)
    mover = np.full((k, k), -1, np.int64)
    drop = np.full(k, _NONE, np.int64)
    dropper = np.full(k, -1, np.int64)
    value = np.zeros(k, np.int64)
    nxt = np.full(k, -1, np.int64)
    path = np.zeros(k + 1, np.int64)
    first, uavs, of = uav_groups(w)
    for i in range(n):
        g = -1
        for j in range(k):
            if w[i, j] > 0:
                g = of[j]
                break
        if g < 0:
            continue  # no link
        group = uavs[first[g] : first[g + 1]]
        # value[j]: the best that making room for one more user at j is worth (0 if j has room)
        for j in group:
            nxt[j] = -1
            value[j] = 0 if load[j] < cap else drop[j]
        settled = False
        for _ in range(len(group) + 1):
            changed = False
            for j in group:
                if load[j] < cap:
                    continue
                for t in group:
                    if move[j, t] != _NONE and value[t] != _NONE and move[j, t] + value[t] > value[j]:
                        value[j] = move[j, t] + value[t]
                        nxt[j] = t
                        changed = True
            if not changed:
                settled = True
                break
        if not settled:
            raise AssertionError("b_matching: a gainful cycle (the assignment was not optimal)")
        best = 0
        at = -1
        for j in group:
            if w[i, j] > 0 and value[j] != _NONE and w[i, j] + value[j] > best:
                best = w[i, j] + value[j]
                at = j
        if at < 0:
            continue
        # walk the chain: the user in hand takes a slot at j; the one it displaces moves on
        hand = i
        j = at
        steps = 0
        while True:
            path[steps] = j
            steps += 1
            if load[j] < cap:
                members[j, load[j]] = hand
                slot[hand] = load[j]
                assign[hand] = j
                load[j] += 1
                break
            out = dropper[j] if nxt[j] < 0 else mover[j, nxt[j]]
            s = slot[out]
            members[j, s] = hand
            slot[hand] = s
            assign[hand] = j
            assign[out] = -1
            slot[out] = -1
            if nxt[j] < 0:
                break
            hand = out
            j = nxt[j]
            if steps > len(group):
                raise AssertionError("b_matching: the chain revisits a UAV")
        for s in range(steps):
            if load[path[s]] == cap:  # the rows of a UAV with room are never read
                _refresh(w, path[s], members, load, move, mover, drop, dropper, group)
    return assign


@_jit
def _pairs_near(a, b, cell):
    n, k = a.shape[0], b.shape[0]
    # b's points by their cell (x then y), and the cells' keys in that order
    bx = np.empty(k, np.int64)
    by = np.empty(k, np.int64)
    for j in range(k):
        bx[j] = math.floor(b[j, 0] / cell)
        by[j] = math.floor(b[j, 1] / cell)
    order = np.argsort(bx * (1 << 31) + by, kind="mergesort")
    keys = (bx * (1 << 31) + by)[order]
    count = 0
    ui = np.empty(max(n, 16), np.int64)
    uj = np.empty(max(n, 16), np.int64)
    found = np.empty(k, np.int64)
    for i in range(n):
        cx, cy = math.floor(a[i, 0] / cell), math.floor(a[i, 1] / cell)
        m = 0
        for dx in range(-1, 2):
            for dy in range(-1, 2):
                key = (cx + dx) * (1 << 31) + (cy + dy)
                lo = np.searchsorted(keys, key, side="left")
                hi = np.searchsorted(keys, key, side="right")
                for t in range(lo, hi):
                    found[m] = order[t]
                    m += 1
        found[:m].sort()
        if count + m > len(ui):
            size = max(2 * len(ui), count + m)
            ui2, uj2 = np.empty(size, np.int64), np.empty(size, np.int64)
            ui2[:count], uj2[:count] = ui[:count], uj[:count]
            ui, uj = ui2, uj2
        for t in range(m):
            ui[count] = i
            uj[count] = found[t]
            count += 1
    return ui[:count], uj[:count]


def pairs_near(a: Any, b: Any, r: float) -> tuple[Any, Any] | None:
    """The pairs (i, j), i ascending and then j, of points a[i] and b[j] (2-D) that may be
    within r of each other: every pair within r, and some farther (a superset, by cells of
    side a little over r). ``None`` when cells cannot be used (r not finite and positive,
    coordinates not finite or too large for the cells' keys): then test every pair."""
    a = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.ascontiguousarray(b, dtype=np.float64).reshape(-1, 2)
    cell = r * (1.0 + 1e-6) + 1e-6
    if not (math.isfinite(r) and r > 0) or not (np.isfinite(a).all() and np.isfinite(b).all()):
        return None
    reach = max(float(np.abs(a).max(initial=0.0)), float(np.abs(b).max(initial=0.0))) / cell
    if reach > 1e9:  # keys are x·2³¹ + y: cell indices must stay well inside ±2³⁰
        return None
    return _pairs_near(a, b, cell)


# ------------------------------------------- exact coverage: shadows as convex pieces


@_inline
def _convex_distance(cx, cy, vx, vy, nv):
    """Distance from c to the convex polygon (vx, vy)[:nv], counter-clockwise (0 inside;
    a degenerate polygon, all on one line, is its segments)."""
    area = 0.0
    for i in range(nv):
        k = (i + 1) % nv
        area += vx[i] * vy[k] - vx[k] * vy[i]
    inside = nv >= 3 and area > 0.0
    d = np.inf
    for i in range(nv):
        k = (i + 1) % nv
        if inside and _cross(vx[i], vy[i], vx[k], vy[k], cx, cy) < 0:
            inside = False
        d = min(d, _point_segment_distance(cx, cy, vx[i], vy[i], vx[k], vy[k]))
    return 0.0 if inside else d


ON_LINE_M = 1e-10  # a point this close to a polygon's edge line is on it (rounding, ~100 × the
# float error of coordinates up to 10 km; far below the length tolerance of 1e-9 m)


@_inline
def _line_offsets(vx, vy, i, k, ax, ay, bx, by):
    """Signed distances of a and b from the line through v_i → v_k (positive on its left), and
    the edge's length (0: no line, distances 0)."""
    ex, ey = vx[k] - vx[i], vy[k] - vy[i]
    length = math.hypot(ex, ey)
    if length == 0.0:
        return 0.0, 0.0, 0.0
    s0 = (ex * (ay - vy[i]) - ey * (ax - vx[i])) / length
    s1 = (ex * (by - vy[i]) - ey * (bx - vx[i])) / length
    return s0, s1, length


@_inline
def _clip(ax, ay, bx, by, vx, vy, nv, grow):
    """The parameter interval [t0, t1] of segment a + t(b − a), t ∈ [0, 1], inside the closed
    convex polygon (vx, vy)[:nv] (counter-clockwise) grown by ``grow`` metres; t0 > t1 when
    it misses. Each edge's half-plane is met where the signed distance, linear between the
    segment's ends, is ≥ −grow; ends within :data:`ON_LINE_M` of the line count as on it
    (so a segment along an edge is inside, however nearly parallel the rounding leaves it)."""
    t0, t1 = 0.0, 1.0
    for i in range(nv):
        s0, s1, length = _line_offsets(vx, vy, i, (i + 1) % nv, ax, ay, bx, by)
        if length == 0.0:
            continue
        s0, s1 = s0 + grow, s1 + grow
        if s0 >= -ON_LINE_M and s1 >= -ON_LINE_M:
            continue
        if s0 < -ON_LINE_M and s1 < -ON_LINE_M:
            return 1.0, 0.0
        if s1 < s0:  # the distance falls along the segment: inside up to where it is −ON_LINE_M
            t1 = min(t1, (s0 + ON_LINE_M) / (s0 - s1))
        else:
            t0 = max(t0, (-ON_LINE_M - s0) / (s1 - s0))
        if t0 > t1:
            return t0, t1
    return t0, t1


@_inline
def _load_piece(pieces_v, pieces_n, p, px, py):
    n = pieces_n[p]
    for i in range(n):
        px[i] = pieces_v[p, i, 0]
        py[i] = pieces_v[p, i, 1]
    return n


@_inline
def _piece_blocks(cx, cy, r, tol, qx, qy, nq, foot, wall, work):
    """Does disk(c, r) meet the closure of (Q \\ F), Q the convex piece (qx, qy)[:nq] and F the
    footprints ``foot`` = (feet, fa, fb, pieces_v, pieces_n): the convex pieces
    ``feet[fa:fb]``, whose walls (the boundary of their union) are ``wall`` = (walls, wa, wb,
    wall_items): ``walls[wall_items[wa:wb]]``? Within ``tol``: a contact counts (closed sets).

    The closure's nearest point to c is c itself (c in Q outside F), or lies on what is left
    of Q's edges outside F, or on a wall inside Q."""
    feet, fa, fb, pieces_v, pieces_n = foot
    walls, wa, wb, wall_items = wall
    d0 = _convex_distance(cx, cy, qx, qy, nq)
    if d0 > r + tol:
        return False
    lox, hix, loy, hiy = qx[0], qx[0], qy[0], qy[0]
    for i in range(1, nq):
        lox, hix = min(lox, qx[i]), max(hix, qx[i])
        loy, hiy = min(loy, qy[i]), max(hiy, qy[i])
    px, py, t_lo, t_hi = work[0], work[1], work[2], work[3]
    # the footprints that reach Q (by bounding box)
    m = 0
    sel = work[4]
    for f in range(fa, fb):
        p = feet[f]
        n = pieces_n[p]
        x0, x1, y0, y1 = np.inf, -np.inf, np.inf, -np.inf
        for i in range(n):
            x0, x1 = min(x0, pieces_v[p, i, 0]), max(x1, pieces_v[p, i, 0])
            y0, y1 = min(y0, pieces_v[p, i, 1]), max(y1, pieces_v[p, i, 1])
        if x0 <= hix + tol and lox <= x1 + tol and y0 <= hiy + tol and loy <= y1 + tol:
            sel[m] = p
            m += 1
    if m == 0:
        return True  # no footprint on Q: the distance to Q decides
    # c itself, in Q and outside every footprint
    if d0 == 0.0:
        free = True
        for s in range(m):
            n = _load_piece(pieces_v, pieces_n, int(sel[s]), px, py)
            if _convex_distance(cx, cy, px, py, n) == 0.0:
                free = False
                break
        if free:
            return True
    # what is left of each edge of Q outside the footprints
    for e in range(nq):
        k = (e + 1) % nq
        ax, ay, bx, by = qx[e], qy[e], qx[k], qy[k]
        if _point_segment_distance(cx, cy, ax, ay, bx, by) > r + tol:
            continue
        length = math.hypot(bx - ax, by - ay)
        gap = tol / length if length > 0 else 1.0  # intervals closer than tol are one
        h = 0
        for s in range(m):
            n = _load_piece(pieces_v, pieces_n, int(sel[s]), px, py)
            t0, t1 = _clip(ax, ay, bx, by, px, py, n, 0.0)
            if t0 <= t1:
                h = _insert_sorted(t_lo, t_hi, h, t0, t1)  # sorted by start
        at = 0.0  # the start of the part not yet covered
        for j in range(h + 1):
            end = t_lo[j] if j < h else 1.0
            if end - at > gap or (j == h and h == 0):  # an uncovered part [at, end]
                sx, sy = ax + at * (bx - ax), ay + at * (by - ay)
                ex, ey = ax + end * (bx - ax), ay + end * (by - ay)
                if _point_segment_distance(cx, cy, sx, sy, ex, ey) <= r + tol:
                    return True
            if j < h:
                at = max(at, t_hi[j])
    # the walls (the footprints on their left) in Q: one along an edge of Q counts where Q is
    # on its free side; any other counts for its part inside Q shrunk by ON_LINE_M (so a
    # wall through a corner of Q, with Q on its footprint side, never does, however thin the
    # corner; a wall's last 1e-10 m inside Q is within the tolerance)
    for w in range(wa, wb):
        g = wall_items[w]
        ax, ay, bx, by = walls[g, 0], walls[g, 1], walls[g, 2], walls[g, 3]
        length = math.hypot(bx - ax, by - ay)
        if length == 0.0:
            continue
        along = False
        for e in range(nq):
            k = (e + 1) % nq
            da, db, le = _line_offsets(qx, qy, e, k, ax, ay, bx, by)
            if le == 0.0:
                continue
            ex, ey = qx[k] - qx[e], qy[k] - qy[e]
            if abs(da) > 1e3 * ON_LINE_M or abs(db) > 1e3 * ON_LINE_M:
                continue
            along = True
            # Q is on the edge's left, the wall's free side on its right: they agree when
            # the two run in opposite directions
            if ex * (bx - ax) + ey * (by - ay) >= 0.0:
                continue  # Q lies over the footprint side: no free ground of Q here
            u0 = ((ax - qx[e]) * ex + (ay - qy[e]) * ey) / (le * le)
            u1 = ((bx - qx[e]) * ex + (by - qy[e]) * ey) / (le * le)
            lo, hi = max(min(u0, u1), 0.0), min(max(u0, u1), 1.0)
            if hi >= lo:
                sx, sy = qx[e] + lo * ex, qy[e] + lo * ey
                fx, fy = qx[e] + hi * ex, qy[e] + hi * ey
                if _point_segment_distance(cx, cy, sx, sy, fx, fy) <= r + tol:
                    return True
        if along:
            continue
        t0, t1 = _clip(ax, ay, bx, by, qx, qy, nq, -10.0 * ON_LINE_M)
        if t0 <= t1:
            sx, sy = ax + t0 * (bx - ax), ay + t0 * (by - ay)
            ex, ey = ax + t1 * (bx - ax), ay + t1 * (by - ay)
            if _point_segment_distance(cx, cy, sx, sy, ex, ey) <= r + tol:
                return True
    return False


@_jit
def _disks_shadowed(
    src,
    src_z,
    center,
    radius,
    pt_z,
    pair_src,
    pair_set,
    obs,
    ground,
    foot_start,
    foot_items,
    wall_start,
    wall_items,
    out,
):
    """For every pair (cell, disk): does the disk, minus the footprints, meet a building's
    shadow cast from the cell at src_z onto the plane pt_z? (See :func:`disks_shadowed`.)"""
    near_start, near = _shortlists(src, src_z, center, radius, pt_z, pair_src, pair_set, obs)
    feet = (foot_start, foot_items, wall_start, wall_items)
    sets = (src, src_z, center, radius, pt_z, pair_src, pair_set)
    _shadowed_pairs(sets, obs, ground, feet, near_start, near, out, 0, len(pair_set))


@_parallel
def _disks_shadowed_parallel(
    src,
    src_z,
    center,
    radius,
    pt_z,
    pair_src,
    pair_set,
    obs,
    ground,
    foot_start,
    foot_items,
    wall_start,
    wall_items,
    out,
    parts,
):
    """:func:`_disks_shadowed` with the pairs cut into ``parts`` runs, over the threads: each
    pair's answer is its own, so the same answers on any number of threads or parts."""
    near_start, near = _shortlists(src, src_z, center, radius, pt_z, pair_src, pair_set, obs)
    feet = (foot_start, foot_items, wall_start, wall_items)
    sets = (src, src_z, center, radius, pt_z, pair_src, pair_set)
    n = len(pair_set)
    for c in nb.prange(parts):
        a, b = c * n // parts, (c + 1) * n // parts
        _shadowed_pairs(sets, obs, ground, feet, near_start, near, out, a, b)


@_jit
def _shadowed_pairs(sets, obs, ground, feet, near_start, near, out, k0, k1):
    """:func:`_disks_shadowed` for pairs k0 … k1 − 1, with buffers of its own."""
    src, src_z, center, radius, pt_z, pair_src, pair_set = sets
    pieces_v, pieces_n, walls = ground
    foot_start, foot_items, wall_start, wall_items = feet
    boxes, tri, bounds = obs[0], obs[6], obs[8]
    size = max(len(boxes) + len(tri), 1)
    buf, shadow, work = np.zeros(size, np.int64), np.empty((size, 4)), np.empty((4, 17))
    scratch = np.empty((5, max(len(pieces_n), 8)))
    fx, fy, qx, qy = np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    for k in range(k0, k1):
        i, z = pair_set[k], pair_src[k]
        sx, sy = src[z, 0], src[z, 1]
        cx, cy, r = center[i, 0], center[i, 1], radius[i]
        tol = 1e-9 * max(r, 1.0)
        reach = math.hypot(cx - sx, cy - sy) + r + 1.0
        a, b = near_start[i], near_start[i + 1]
        n = _gather(sx, sy, src_z, cx, cy, r + 2.0 * tol, pt_z, obs, near, a, b, buf, shadow, work)
        fa, fb, wa, wb = foot_start[i], foot_start[i + 1], wall_start[i], wall_start[i + 1]
        for m in range(n):
            j = buf[m]
            if j >= 0:
                geo, g, nf = boxes, j, 4
                fx[0], fy[0], fx[1], fy[1] = boxes[j, 0], boxes[j, 1], boxes[j, 3], boxes[j, 1]
                fx[2], fy[2], fx[3], fy[3] = boxes[j, 3], boxes[j, 4], boxes[j, 0], boxes[j, 4]
            else:
                geo, g, nf = bounds, -1 - j, 3
                for v in range(3):
                    fx[v], fy[v] = tri[g, v, 0], tri[g, v, 1]
            z_lo, z_hi = max(geo[g, 2], pt_z), min(geo[g, 5], src_z)
            if not z_hi > z_lo:
                continue  # nothing between the users' plane and the source
            f_lo = (src_z - pt_z) / (src_z - z_lo)
            bounded = src_z - z_hi > 1e-6 * (1.0 + abs(src_z))
            f_top = (src_z - pt_z) / (src_z - z_hi) if bounded else 0.0
            hit = False
            for e in range(nf + 1):  # the side faces that face away from the source, then
                if e < nf:  # (e = nf) a raised bottom's own shadow, off the footprint
                    e2 = (e + 1) % nf
                    ax, ay, bx, by = fx[e], fy[e], fx[e2], fy[e2]
                    if (sx - ax) * (by - ay) - (sy - ay) * (bx - ax) > 0.0:
                        continue  # the source sees this face: its shadow is the footprint's side
                    f_hi = f_top
                    if not bounded:  # cut the unbounded strip beyond the disk
                        near_d = _point_segment_distance(sx, sy, ax, ay, bx, by)
                        f_hi = min(reach / max(near_d, 1e-9), 1e12)
                    qx[0], qy[0] = sx + f_lo * (ax - sx), sy + f_lo * (ay - sy)
                    qx[1], qy[1] = sx + f_hi * (ax - sx), sy + f_hi * (ay - sy)
                    qx[2], qy[2] = sx + f_hi * (bx - sx), sy + f_hi * (by - sy)
                    qx[3], qy[3] = sx + f_lo * (bx - sx), sy + f_lo * (by - sy)
                    nq = 4
                else:
                    if not f_lo > 1.0:
                        break
                    for v in range(nf):
                        qx[v], qy[v] = sx + f_lo * (fx[v] - sx), sy + f_lo * (fy[v] - sy)
                    nq = nf
                foot = (foot_items, fa, fb, pieces_v, pieces_n)
                if _piece_blocks(cx, cy, r, tol, qx, qy, nq, foot, (walls, wa, wb, wall_items), scratch):
                    hit = True
                    break
            if hit:
                out[k] = True
                break


@dataclass(frozen=True)
class Ground:
    """Where users cannot be, for the exact coverage kernel: every footprint as a convex piece
    (boxes: 4 corners, polygon buildings: their triangles, counter-clockwise), and the walls,
    the segments of the boundary of the footprints' union (a wall shared by two touching
    buildings is not a wall), each directed with the footprints on its left."""

    pieces_v: FloatArray  # (P, 4, 2)
    pieces_n: IntArray  # (P,) 3 or 4
    pieces_box: FloatArray  # (P, 4) x0, y0, x1, y1
    walls: FloatArray  # (W, 4) ax, ay, bx, by
    walls_box: FloatArray  # (W, 4)
    pieces_sweep: XSweep  # the pieces' and the walls' boxes by x0
    walls_sweep: XSweep


@dataclass(frozen=True)
class XSweep:
    """Bounding boxes (x0, y0, x1, y1) by their x0: the order, the sorted x0, the widest box.
    The boxes that can meet [lo, hi] in x are among ``order`` between the x0 of lo − widest
    and of hi, found by two binary searches (:func:`_per_disk_lists`)."""

    order: IntArray
    x0: FloatArray
    widest: float

    @staticmethod
    def of(box: FloatArray) -> XSweep:
        order = np.argsort(box[:, 0], kind="stable") if len(box) else _EMPTY_I
        widest = float((box[:, 2] - box[:, 0]).max()) if len(box) else 0.0
        return XSweep(ro(order, np.int64), ro(box[order, 0]), widest)


def ground_of(buildings: Any) -> Ground:
    """The :class:`Ground` of a city (boxes first, then the prisms' triangles)."""
    import shapely

    b = np.asarray(buildings.boxes, np.float64).reshape(-1, 6)
    tri = np.zeros((0, 3, 2)) if buildings.prisms is None else np.asarray(buildings.prisms.tri)
    n_box, n_tri = len(b), len(tri)
    v = np.zeros((n_box + n_tri, 4, 2))
    v[:n_box] = np.stack([b[:, [0, 1]], b[:, [3, 1]], b[:, [3, 4]], b[:, [0, 4]]], axis=1) if n_box else v[:0]
    v[n_box:, :3] = tri
    v[n_box:, 3] = tri[:, 0] if n_tri else v[n_box:, 3]
    n = np.concatenate([np.full(n_box, 4), np.full(n_tri, 3)]).astype(np.int64)
    box = np.column_stack(
        [v[:, :, 0].min(axis=1), v[:, :, 1].min(axis=1), v[:, :, 0].max(axis=1), v[:, :, 1].max(axis=1)]
    )
    segs: list[FloatArray] = []
    shapes = [
        shapely.Polygon(f, [np.asarray(h) for h in hs])
        for f, hs in zip(buildings.all_footprints(), buildings.all_holes(), strict=True)
    ]
    if shapes:
        union = shapely.orient_polygons(shapely.union_all(shapes), exterior_cw=False)
        for ring in shapely.get_rings(shapely.get_parts(union)):  # the footprints on the left
            xy = np.asarray(shapely.get_coordinates(ring))
            segs.append(np.column_stack([xy[:-1], xy[1:]]))
    walls = np.concatenate(segs) if segs else np.zeros((0, 4))
    walls_box = (
        np.column_stack(
            [
                np.minimum(walls[:, 0], walls[:, 2]),
                np.minimum(walls[:, 1], walls[:, 3]),
                np.maximum(walls[:, 0], walls[:, 2]),
                np.maximum(walls[:, 1], walls[:, 3]),
            ]
        )
        if len(walls)
        else np.zeros((0, 4))
    )
    return Ground(
        ro(v), ro(n, np.int64), ro(box), ro(walls), ro(walls_box), XSweep.of(box), XSweep.of(walls_box)
    )


@_jit
def _per_disk_lists(box, order, x0, widest, center, reach):
    n = len(center)
    lo0, lo1, hi0, hi1 = np.inf, np.inf, -np.inf, -np.inf
    for i in range(n):
        lo0 = min(lo0, center[i, 0] - reach[i])
        lo1 = min(lo1, center[i, 1] - reach[i])
        hi0 = max(hi0, center[i, 0] + reach[i])
        hi1 = max(hi1, center[i, 1] + reach[i])
    # the items whose x0 can be in range (by the sweep's order), then those that meet the
    # box around all the disks, ascending; then the exact test of each disk against those
    pad = widest + 1e-9 * (1.0 + widest + abs(lo0))
    a = np.searchsorted(x0, lo0 - pad, side="left")
    b = np.searchsorted(x0, hi0, side="right")
    near = np.sort(order[a:b])
    m = 0
    for t in range(len(near)):
        j = near[t]
        if box[j, 0] <= hi0 and box[j, 2] >= lo0 and box[j, 1] <= hi1 and box[j, 3] >= lo1:
            near[m] = j
            m += 1
    start = np.zeros(n + 1, np.int64)
    items = np.empty(max(n * m, 1), np.int64)
    count = 0
    for i in range(n):
        cx, cy, r = center[i, 0], center[i, 1], reach[i]
        for t in range(m):
            j = near[t]
            if box[j, 0] <= cx + r and box[j, 2] >= cx - r and box[j, 1] <= cy + r and box[j, 3] >= cy - r:
                items[count] = j
                count += 1
        start[i + 1] = count
    return start, items[:count].copy()


def _per_disk(
    box: FloatArray, sweep: XSweep, center: FloatArray, radius: FloatArray, grow: FloatArray
) -> tuple[Any, Any]:
    """CSR lists: for each disk, the items whose bounding box meets the disk's (grown), in
    ascending order."""
    if len(box) == 0 or len(center) == 0:
        return ro(np.zeros(len(center) + 1), np.int64), _EMPTY_I
    start, items = _per_disk_lists(box, sweep.order, sweep.x0, sweep.widest, center, radius + grow)
    return ro(start, np.int64), ro(items, np.int64)


def disks_shadowed(q: SetQuery, ground: Ground) -> BoolArray:
    """Per pair k (source, disk i): does disk(center[i], radius[i]) minus the footprints meet
    the shadow of a building cast from the source (at ``src_z``) onto the users' plane
    (``pt_z``), contacts within the length tolerance included?

    Exact, no sampling: a building's shadow is its footprint and the central projections of
    its side faces that face away from the source (each a convex quadrilateral, closed form;
    unbounded for a building as tall as the source, then cut beyond the disk), and a raised
    bottom's projection. For each piece Q that comes within r of c, the distance from c to
    the closure of Q minus the footprints is found exactly (c itself, what is left of Q's
    edges outside the footprints, the walls inside Q) and compared with r. The same
    shortlists and shadow boxes as the lattice kernels cull the buildings first."""
    out = np.zeros(len(q.pair_set), dtype=np.bool_)
    if len(q.pair_set) == 0:
        return out
    if _split(len(out), SHADOW_PARALLEL_MIN):
        _disks_shadowed_parallel(*_shadow_inputs(q, ground), out, 4 * threads())
    else:
        _disks_shadowed(*_shadow_inputs(q, ground), out)
    return out


def _shadow_inputs(q: SetQuery, ground: Ground) -> tuple[Any, ...]:
    """The arguments of :func:`_disks_shadowed` but its output."""
    center = np.asarray(q.center, np.float64).reshape(-1, 2)
    radius = np.asarray(q.radius, np.float64).reshape(-1)
    grow = 1e-9 * np.maximum(radius, 1.0) + 1e-9
    foot = _per_disk(ground.pieces_box, ground.pieces_sweep, center, radius, grow)
    wall = _per_disk(ground.walls_box, ground.walls_sweep, center, radius, grow)
    args = q.args()
    return (
        args[0],
        args[1],
        args[4],
        args[5],
        args[6],
        args[7],
        args[8],
        q.obs,
        (ground.pieces_v, ground.pieces_n, ground.walls),
        foot[0],
        foot[1],
        wall[0],
        wall[1],
    )


SHADOW_PARALLEL_MIN = 2_000  # pairs from which disks_shadowed splits them over the threads


# ------------------------------------------- exact LoS areas for Algorithm 2 (polar quadrature)


@_inline
def _table(g, dg, step, rho):
    """G(ρ) from its samples ``g`` and derivatives ``dg`` at ρ_k = k·step: cubic Hermite."""
    x = rho / step
    k = min(int(x), len(g) - 2)
    t = x - k
    t2, t3 = t * t, t * t * t
    return (
        (2 * t3 - 3 * t2 + 1) * g[k]
        + (t3 - 2 * t2 + t) * step * dg[k]
        + (-2 * t3 + 3 * t2) * g[k + 1]
        + (t3 - t2) * step * dg[k + 1]
    )


@_jit
def _table_many(g, dg, step, rho, out):
    for i in range(len(rho)):
        out[i] = _table(g, dg, step, rho[i])


def primitive_at(tables: tuple[Any, ...], rho: FloatArray) -> FloatArray:
    """G_LoS(ρ) at every ρ (any shape) from the samples ``tables`` = (G, G', …, step) of
    :func:`netsim.planning.coverage.rate_primitives`: the kernels' own cubic Hermite."""
    rho = np.asarray(rho, np.float64)
    out = np.empty(rho.size)
    _table_many(ro(tables[0]), ro(tables[1]), float(tables[4]), ro(rho.reshape(-1)), out)
    return out.reshape(rho.shape)


@_inline
def _ray_chord(sx, sy, ux, uy, vx, vy, nv):
    """[t0, t1] of the ray s + t·u (t ≥ 0, |u| = 1) inside the closed convex polygon
    (vx, vy)[:nv], counter-clockwise; t0 > t1 when it misses."""
    t0, t1 = 0.0, np.inf
    for i in range(nv):
        k = (i + 1) % nv
        ex, ey = vx[k] - vx[i], vy[k] - vy[i]
        s0 = ex * (sy - vy[i]) - ey * (sx - vx[i])  # ≥ 0: s on the inner side of edge i
        ds = ex * uy - ey * ux
        if ds == 0.0:
            if s0 < 0.0:
                return 1.0, 0.0
            continue
        t = -s0 / ds
        if ds > 0.0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return t0, t1
    return t0, t1


@_inline
def _circle_angles(sx, sy, ax, ay, bx, by, cx, cy, r, out, n):
    """Append to ``out`` the angles, seen from s, of the points where segment ab meets the
    circle (c, r); returns the new count."""
    dx, dy = bx - ax, by - ay
    fx, fy = ax - cx, ay - cy
    qa = dx * dx + dy * dy
    if qa == 0.0:
        return n
    qb = fx * dx + fy * dy
    qc = fx * fx + fy * fy - r * r
    disc = qb * qb - qa * qc
    if disc < 0.0:
        return n
    sq = math.sqrt(disc)
    for s in ((-qb - sq) / qa, (-qb + sq) / qa):
        if 0.0 <= s <= 1.0 and n < len(out):
            out[n] = math.atan2(ay + s * dy - sy, ax + s * dx - sx)
            n += 1
    return n


@_inline
def _ray_integrals(sx, sy, ux, uy, cx, cy, r, reach, f_lo, f_top, cand, nc, pv, pn, gt, ends, kinds):
    """Along the ray s + ρu: ∫ rate·ρ dρ over the LoS and the NLoS parts of disk(c, r) ∩
    {ρ ≤ reach} minus the footprints, and ∫ ρ dρ over that set (its area density)."""
    g_los, dg_los, g_nlos, dg_nlos, step = gt
    bx, by = cx - sx, cy - sy
    b = bx * ux + by * uy
    disc = b * b - (bx * bx + by * by - r * r)
    if disc <= 0.0:
        return 0.0, 0.0, 0.0
    sq = math.sqrt(disc)
    lo, hi = max(b - sq, 0.0), min(b + sq, reach)
    if not hi > lo:
        return 0.0, 0.0, 0.0
    # intervals on the ray: footprints (kind 0) and shadows (kind 1), as (start, end) pairs
    m = 0
    for q in range(nc):
        p = cand[q]
        t0, t1 = _ray_chord(sx, sy, ux, uy, pv[p, :, 0], pv[p, :, 1], pn[p])
        if not t1 > t0:
            continue
        if t0 < hi:
            ends[m, 0], ends[m, 1], kinds[m] = t0, t1, 0
            m += 1
        if f_lo[q] > 0.0:
            b0, b1 = t0 * f_lo[q], t1 * f_top[q]
            if b0 < hi and b1 > lo:
                ends[m, 0], ends[m, 1], kinds[m] = b0, b1, 1
                m += 1
    # the elementary pieces between every interval end in (lo, hi)
    pts = ends[:, 2]
    npt = 0
    pts[npt] = lo
    npt += 1
    for k in range(m):
        for e in range(2):
            x = ends[k, e]
            if lo < x < hi:
                j = npt
                while j > 0 and pts[j - 1] > x:
                    pts[j] = pts[j - 1]
                    j -= 1
                pts[j] = x
                npt += 1
    pts[npt] = hi
    npt += 1
    los = nlos = area = 0.0
    for k in range(npt - 1):
        a, e = pts[k], pts[k + 1]
        if not e > a:
            continue
        mid = 0.5 * (a + e)
        foot = shade = False
        for q in range(m):
            if ends[q, 0] <= mid <= ends[q, 1]:
                if kinds[q] == 0:
                    foot = True
                    break
                shade = True
        if foot:
            continue
        area += 0.5 * (e * e - a * a)
        if shade:
            nlos += _table(g_nlos, dg_nlos, step, e) - _table(g_nlos, dg_nlos, step, a)
        else:
            los += _table(g_los, dg_los, step, e) - _table(g_los, dg_los, step, a)
    return los, nlos, area


CROSSINGS = 4096  # per pair, at most this many crossings of interval-end curves split panels


@_jit
def _area_integrals(
    src,
    src_z,
    center,
    radius,
    pt_z,
    reach,
    pair_src,
    pair_set,
    obs,
    pieces,
    cand_start,
    cand_items,
    gt,
    quad,
    free_marks,
    out,
):
    """Per pair (source z, disk i): ∫ rate dA over the LoS part and over the NLoS part of
    D_o = disk(c_i, r_i) ∩ disk(z, reach) minus the footprints, and |D_o| (``out[k]``).

    In polar coordinates about z the inner integral along each ray is exact (interval ends
    in closed form, ∫ rate·ρ dρ from a cubic-Hermite table of its primitive); the angle is
    integrated by Gauss–Legendre on panels split at every angle where the integrand has a
    kink (the disk's tangents, the pieces' corners, where footprint and shadow edges cross
    the disk's and the reach circle and, over the disk, each other), no panel wider than
    ``quad[2]``. A disk of radius 0 (a
    standing user) has no area: its pair gets (1, 0, 0) if its centre is in LoS, (0, 1, 0) if not,
    (0, 0, 0) if it is inside a footprint (whatever its distance: the caller applies reach).
    With ``free_marks``, a pair of a disk with r > 0 that no footprint and no shadow reaches
    gets NaN in ``out[k, 0]``: its integrals depend only on the distance (a caller's table)."""
    pv, pn, p_lo, p_hi, p_box = pieces
    nodes, weights, max_w = quad
    size = 1  # the most pieces any one disk has in play: every per-pair buffer's bound
    for i in range(len(cand_start) - 1):
        size = max(size, cand_start[i + 1] - cand_start[i])
    fl, ft = np.empty(size), np.empty(size)
    # a ray meets at most 2 intervals per piece (its footprint, its shadow): 2·size rows of
    # ends; their 4·size end points and the ray's two bounds sort in column 2
    ends = np.empty((4 * size + 2, 3))
    kinds = np.empty(4 * size + 2, np.int64)
    tmp = np.empty(64 + 64 * size + CROSSINGS)
    ang = np.empty(len(tmp) + 2)  # the panel ends 0 and the width, then every angle of tmp
    segs = np.empty((12 * size, 4))
    seg_id = np.empty(12 * size, np.int64)
    cand = np.empty(size, np.int64)
    for k in range(len(pair_set)):
        i, z = pair_set[k], pair_src[k]
        sx, sy = src[z, 0], src[z, 1]
        cx, cy, r = center[i, 0], center[i, 1], radius[i]
        d = math.hypot(cx - sx, cy - sy)
        nc = 0
        lox, hix, loy, hiy = cx - r - 1e-6, cx + r + 1e-6, cy - r - 1e-6, cy + r + 1e-6
        for q in range(cand_start[i], cand_start[i + 1]):
            p = cand_items[q]
            z_lo, z_hi = max(p_lo[p], pt_z), min(p_hi[p], src_z)
            f0 = f1 = 0.0
            if z_hi > z_lo:
                f0 = (src_z - pt_z) / (src_z - z_lo)
                f1 = (src_z - pt_z) / (src_z - z_hi) if src_z - z_hi > 1e-6 * (1.0 + abs(src_z)) else np.inf
            # this pair's cull: the footprint's box, or the shadow's (corners scaled by f0, f1)
            keep = not (p_box[p, 0] > hix or p_box[p, 2] < lox or p_box[p, 1] > hiy or p_box[p, 3] < loy)
            if not keep and f0 > 0.0:
                if f1 == np.inf:
                    keep = True
                else:
                    x0 = min(sx + f0 * (p_box[p, 0] - sx), sx + f1 * (p_box[p, 0] - sx))
                    x1 = max(sx + f0 * (p_box[p, 2] - sx), sx + f1 * (p_box[p, 2] - sx))
                    y0 = min(sy + f0 * (p_box[p, 1] - sy), sy + f1 * (p_box[p, 1] - sy))
                    y1 = max(sy + f0 * (p_box[p, 3] - sy), sy + f1 * (p_box[p, 3] - sy))
                    keep = not (x0 > hix or x1 < lox or y0 > hiy or y1 < loy)
            if keep:
                cand[nc], fl[nc], ft[nc] = p, f0, f1
                nc += 1
        if nc == 0 and free_marks and r > 0.0:
            out[k, 0] = np.nan  # nothing in play: the caller's building-free table answers
            continue
        if r == 0.0:  # a standing user: is its own position in a shadow? (flags, no area)
            ux, uy = (1.0, 0.0) if d == 0.0 else ((cx - sx) / d, (cy - sy) / d)
            shade = foot = False
            for q in range(nc):
                p = cand[q]
                t0, t1 = _ray_chord(sx, sy, ux, uy, pv[p, :, 0], pv[p, :, 1], pn[p])
                if t1 > t0 and t0 < d < t1:
                    foot = True  # inside a footprint: no ground to stand on, (0, 0, 0)
                if t1 > t0 and fl[q] > 0.0 and t0 * fl[q] <= d <= t1 * ft[q]:
                    shade = True
            if not foot:
                out[k, 1 if shade else 0] = 1.0
            continue
        if d < r:
            th0, width = -math.pi, 2.0 * math.pi
        else:
            half = math.asin(min(r / d, 1.0))
            th0, width = math.atan2(cy - sy, cx - sx) - half, 2.0 * half
        # the kinks of the angular integrand
        na = 0
        ang[na] = 0.0
        na += 1
        ang[na] = width
        na += 1
        nt = 0
        # where the reach circle crosses the disk's
        if d > 0.0 and abs(reach - r) < d < reach + r:
            x = (d * d + reach * reach - r * r) / (2 * d)
            y = math.sqrt(max(reach * reach - x * x, 0.0))
            phi = math.atan2(cy - sy, cx - sx)
            tmp[nt] = phi + math.atan2(y, x)
            tmp[nt + 1] = phi - math.atan2(y, x)
            nt += 2
        if 0.0 < d < r and r - d < 0.25 * r:
            # z inside, near the boundary: the chord's far end turns sharply, within an angle
            # ~ √((r − d)/r), about the two tangents of the nearest boundary point; grade there
            phi = math.atan2(cy - sy, cx - sx)
            delta = math.sqrt((r - d) / r)
            for side in (-0.5 * math.pi, 0.5 * math.pi):
                tmp[nt] = phi + side
                nt += 1
                x = delta
                while x < 1.0 and nt + 2 <= len(tmp):
                    tmp[nt], tmp[nt + 1] = phi + side - x, phi + side + x
                    nt += 2
                    x *= 4.0
        ns = 0
        for q in range(nc):
            p = cand[q]
            nv = pn[p]
            for v in range(nv):
                ax, ay = pv[p, v, 0], pv[p, v, 1]
                if ax != sx or ay != sy:
                    if nt < len(tmp):
                        tmp[nt] = math.atan2(ay - sy, ax - sx)
                        nt += 1
                w = (v + 1) % nv
                for f in (1.0, fl[q], ft[q]):
                    if f > 0.0 and f < np.inf:
                        ax2, ay2 = sx + f * (ax - sx), sy + f * (ay - sy)
                        bx2, by2 = sx + f * (pv[p, w, 0] - sx), sy + f * (pv[p, w, 1] - sy)
                        nt = _circle_angles(sx, sy, ax2, ay2, bx2, by2, cx, cy, r, tmp, nt)
                        nt = _circle_angles(sx, sy, ax2, ay2, bx2, by2, sx, sy, reach, tmp, nt)
                        if not (
                            max(ax2, bx2) < lox
                            or min(ax2, bx2) > hix
                            or max(ay2, by2) < loy
                            or min(ay2, by2) > hiy
                        ):  # an interval end's curve over the disk: its crossings are kinks too
                            segs[ns, 0], segs[ns, 1], segs[ns, 2], segs[ns, 3] = ax2, ay2, bx2, by2
                            seg_id[ns] = 3 * q + (0 if f == 1.0 else (1 if f == fl[q] else 2))
                            ns += 1
        # where the interval ends of two pieces (or a piece's footprint end and its own shadow's
        # start) cross over the disk: the order of the ends along the ray changes there
        for a in range(ns):
            ex, ey = segs[a, 2] - segs[a, 0], segs[a, 3] - segs[a, 1]
            for b in range(a + 1, ns):
                if seg_id[a] == seg_id[b] or nt >= len(tmp):
                    continue
                gx, gy = segs[b, 2] - segs[b, 0], segs[b, 3] - segs[b, 1]
                den = ex * gy - ey * gx
                if den == 0.0:
                    continue
                hx, hy = segs[b, 0] - segs[a, 0], segs[b, 1] - segs[a, 1]
                ta = (hx * gy - hy * gx) / den
                tb = (hx * ey - hy * ex) / den
                if 0.0 < ta < 1.0 and 0.0 < tb < 1.0:
                    tmp[nt] = math.atan2(segs[a, 1] + ta * ey - sy, segs[a, 0] + ta * ex - sx)
                    nt += 1
        # outside the disk, the chord vanishes like a square root at the tangents: integrate
        # over u ∈ [0, π] with θ = th0 + (width/2)(1 − cos u), which makes it smooth
        tangents = d >= r
        span = math.pi if tangents else width
        ang[1] = span
        for t in range(nt):  # into [0, width) from th0, then to u
            a = (tmp[t] - th0) % (2.0 * math.pi)
            if 0.0 < a < width:
                ang[na] = math.acos(min(max(1.0 - 2.0 * a / width, -1.0), 1.0)) if tangents else a
                na += 1
        ang[:na].sort()
        max_u = max_w  # in u for a disk seen from outside, else in θ
        los = nlos = area = 0.0
        for t in range(na - 1):
            a, b = ang[t], ang[t + 1]
            if not b > a:
                continue
            panels = math.ceil((b - a) / max_u)
            h = (b - a) / panels
            for s in range(panels):
                mid = a + (s + 0.5) * h
                for g in range(len(nodes)):
                    u = mid + 0.5 * h * nodes[g]
                    if tangents:
                        th, jac = th0 + 0.5 * width * (1.0 - math.cos(u)), 0.5 * width * math.sin(u)
                    else:
                        th, jac = th0 + u, 1.0
                    wl, wn, wa = _ray_integrals(
                        sx,
                        sy,
                        math.cos(th),
                        math.sin(th),
                        cx,
                        cy,
                        r,
                        reach,
                        fl,
                        ft,
                        cand,
                        nc,
                        pv,
                        pn,
                        gt,
                        ends,
                        kinds,
                    )
                    c = 0.5 * h * weights[g] * jac
                    los += c * wl
                    nlos += c * wn
                    area += c * wa
        out[k, 0], out[k, 1], out[k, 2] = los, nlos, area


def area_integrals(
    q: SetQuery,
    ground: Ground,
    reach: float,
    tables: tuple[FloatArray, FloatArray, FloatArray, FloatArray, float],
    quad: tuple[FloatArray, FloatArray, float],
    free_marks: bool = False,
) -> FloatArray:
    """Per pair k (source, disk i): (∫ LoS rate dA, ∫ NLoS rate dA, |D_o|) over D_o = the disk
    minus the footprints within ``reach`` of the source, LoS or NLoS by the building's shadow
    cast from the source (:func:`_area_integrals`); ``tables`` = (G_LoS, G'_LoS, G_NLoS,
    G'_NLoS, step), the primitive of rate(ρ)·ρ sampled every ``step`` metres of horizontal
    distance from the source; ``quad`` = (Gauss–Legendre nodes, weights, widest panel [rad]);
    ``free_marks``: see :func:`_area_integrals`."""
    out = np.zeros((len(q.pair_set), 3))
    if len(q.pair_set) == 0:
        return out
    args = q.args()
    center, radius = args[4], args[5]
    near_start, near = _shortlists(args[0], args[1], center, radius, args[6], args[7], args[8], q.obs)
    near = near[: near_start[-1]]
    n_box = len(q.obs[0])
    shadow_piece = np.where(near >= 0, near, n_box - 1 - near)
    shadow_disk = np.repeat(np.arange(len(center)), np.diff(near_start))
    grow = 1e-9 * np.maximum(radius, 1.0) + 1e-9
    f_start, f_items = _per_disk(ground.pieces_box, ground.pieces_sweep, center, radius, grow)
    foot_disk = np.repeat(np.arange(len(center)), np.diff(f_start))
    both = np.unique(
        np.concatenate(
            [
                shadow_disk * (len(ground.pieces_n) + 1) + shadow_piece,
                foot_disk * (len(ground.pieces_n) + 1) + f_items,
            ]
        )
    )
    disk, piece = np.divmod(both, len(ground.pieces_n) + 1)
    cand_start = np.concatenate([[0], np.cumsum(np.bincount(disk, minlength=len(center)))])
    boxes, bounds = np.asarray(q.obs[0]).reshape(-1, 6), np.asarray(q.obs[8]).reshape(-1, 6)
    z_lo = np.concatenate([boxes[:, 2], bounds[:, 2]])
    z_hi = np.concatenate([boxes[:, 5], bounds[:, 5]])
    pieces = (ro(ground.pieces_v), ro(ground.pieces_n, np.int64), ro(z_lo), ro(z_hi), ro(ground.pieces_box))
    g = (ro(tables[0]), ro(tables[1]), ro(tables[2]), ro(tables[3]), float(tables[4]))
    _area_integrals(
        args[0],
        args[1],
        center,
        radius,
        args[6],
        float(reach),
        args[7],
        args[8],
        q.obs,
        pieces,
        ro(cand_start, np.int64),
        ro(piece, np.int64),
        g,
        (ro(quad[0]), ro(quad[1]), float(quad[2])),
        bool(free_marks),
        out,
    )
    return out
