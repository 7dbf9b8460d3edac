"""Random cities and an independent LoS oracle (shapely's predicates), shared by the exact
coverage and the exact LoS area tests."""

from __future__ import annotations

import numpy as np
import shapely

from netsim.world.buildings import Buildings

H, HU = 40.0, 1.5  # UAV altitude and the users' plane


def blocked_by_prisms(points, src, shapes, heights):
    """Independent LoS oracle: the segment from (p, HU) up to (src, H) is at or below a roof of
    height h over the first (h − HU)/(H − HU) of its horizontal run (all of it if h ≥ H); it is
    blocked where that part meets the (closed) footprint. Shapely's predicates, not netsim's."""
    hit = np.zeros(len(points), bool)
    for shape, h in zip(shapes, heights, strict=True):
        if h <= HU:
            continue
        frac = 1.0 if h >= H else (h - HU) / (H - HU)
        tip = points + frac * (np.asarray(src) - points)
        hit |= shapely.intersects(shapely.linestrings(np.stack([points, tip], axis=1)), shape)
    return hit


def disk_samples(rng, c, r, m, union):
    """m uniform points of disk(c, r) and 2,000 of its circle, outside every footprint."""
    ang = rng.uniform(0, 2 * np.pi, m)
    rr = r * np.sqrt(rng.uniform(0, 1, m))
    th = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    pts = np.vstack(
        [
            c + np.column_stack([rr * np.cos(ang), rr * np.sin(ang)]),
            c + r * np.column_stack([np.cos(th), np.sin(th)]),
        ]
    )
    return pts[~shapely.intersects_xy(union, pts[:, 0], pts[:, 1])] if union is not None else pts


def random_city(rng, polygons: bool):
    if polygons:
        x0, y0 = rng.uniform(10, 30, 2)
        w = rng.uniform(3, 8)
        shapes = [
            np.array(
                [[x0 + k * w, y0], [x0 + (k + 1) * w, y0], [x0 + (k + 1) * w, y0 + 6], [x0 + k * w, y0 + 6]]
            )
            for k in range(3)
        ]
        lx, ly = rng.uniform(50, 70, 2)
        shapes.append(
            np.array(
                [
                    [lx, ly],
                    [lx + 12, ly],
                    [lx + 12, ly + 4],
                    [lx + 4, ly + 4],
                    [lx + 4, ly + 12],
                    [lx, ly + 12],
                ]
            )
        )
        tx, ty = rng.uniform(20, 60), rng.uniform(60, 80)
        shapes.append(np.array([[tx, ty], [tx + 9, ty + 1], [tx + 3, ty + 8]]))
        heights = rng.uniform(2, 50, len(shapes))
        return Buildings.from_polygons(shapes, heights, (100.0, 100.0)), shapes, heights
    nb = int(rng.integers(1, 12))
    lo = rng.uniform(0, 80, (nb, 2))
    size = np.where(rng.random((nb, 2)) < 0.3, rng.uniform(0.1, 0.6, (nb, 2)), rng.uniform(1, 15, (nb, 2)))
    heights = np.where(rng.random(nb) < 0.15, rng.uniform(40, 60, nb), rng.uniform(1.0, 38, nb))
    boxes = np.column_stack([lo, np.zeros(nb), lo + size, heights])
    keep: list[int] = []
    for i in range(nb):
        if all(
            boxes[i, 0] > boxes[j, 3]
            or boxes[j, 0] > boxes[i, 3]
            or boxes[i, 1] > boxes[j, 4]
            or boxes[j, 1] > boxes[i, 4]
            for j in keep
        ):
            keep.append(i)
    boxes = boxes[keep]
    shapes = [np.array([[b[0], b[1]], [b[3], b[1]], [b[3], b[4]], [b[0], b[4]]]) for b in boxes]
    return Buildings.from_boxes(boxes, (100.0, 100.0)), shapes, boxes[:, 5]
