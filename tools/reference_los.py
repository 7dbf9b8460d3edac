"""A straightforward line-of-sight reference: one Python-level segment–box test per pair.

No numpy, no index: for every segment, every building, the closed slab test in
plain floats. The yardstick of ``tools/bench.py los`` (and the same answers as
``netsim.world.line_of_sight``, checked there).
"""

from __future__ import annotations

from collections.abc import Sequence


def segment_hits_box(p: Sequence[float], q: Sequence[float], box: Sequence[float]) -> bool:
    """Closed slab test of segment p→q against box [xmin, ymin, zmin, xmax, ymax, zmax]."""
    t_enter, t_exit = 0.0, 1.0
    for k in range(3):
        d = q[k] - p[k]
        lo, hi = box[k], box[k + 3]
        if d == 0.0:
            if p[k] < lo or p[k] > hi:
                return False
            continue
        t1, t2 = (lo - p[k]) / d, (hi - p[k]) / d
        if t1 > t2:
            t1, t2 = t2, t1
        t_enter = max(t_enter, t1)
        t_exit = min(t_exit, t2)
        if t_enter > t_exit:
            return False
    return True


def line_of_sight(a: Sequence[Sequence[float]], b: Sequence[Sequence[float]], boxes) -> list[bool]:
    """LoS for each segment a[k]→b[k] against every box."""
    out = []
    for p, q in zip(a, b, strict=True):
        p, q = (p, q) if tuple(p) <= tuple(q) else (q, p)  # the same canonical order as netsim
        out.append(not any(segment_hits_box(p, q, box) for box in boxes))
    return out
