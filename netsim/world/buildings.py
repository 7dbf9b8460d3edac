"""Buildings as closed 3-D boxes, their generators, and a uniform-grid spatial index.

A building is a row ``[xmin, ymin, zmin, xmax, ymax, zmax]`` (metres, ground at
z = 0). In the planar "2-D" reading of the paper, ``zmax = +inf``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from netsim.config.schema import BuildingsSection
from netsim.errors import ConfigError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


_A = TypeVar("_A", bound=np.generic)


def _frozen(a: NDArray[_A]) -> NDArray[_A]:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class GridIndex:
    """Buildings bucketed by the cells of a uniform grid their footprints overlap.

    ``cell_start[c]:cell_start[c + 1]`` slices ``items`` to the buildings in cell
    ``c = ix * ny + iy``. Queries touch only the cells a segment's bounding box
    covers, so their cost does not grow with buildings far away.
    """

    origin: tuple[float, float]
    cell_m: float
    nx: int
    ny: int
    cell_start: IntArray
    items: IntArray

    @classmethod
    def build(cls, boxes: FloatArray, size_m: tuple[float, float], cell_m: float) -> GridIndex:
        nx = max(1, math.ceil(size_m[0] / cell_m))
        ny = max(1, math.ceil(size_m[1] / cell_m))
        if len(boxes) == 0:
            return cls(
                (0.0, 0.0), cell_m, nx, ny, np.zeros(nx * ny + 1, np.int64), np.zeros(0, np.int64)
            )
        ix0, iy0 = cls._cell(boxes[:, 0], boxes[:, 1], cell_m, nx, ny)
        ix1, iy1 = cls._cell(boxes[:, 3], boxes[:, 4], cell_m, nx, ny)
        owner, cx, cy = _expand_ranges(ix0, ix1, iy0, iy1)
        cell = cx * ny + cy
        order = np.lexsort((owner, cell))
        counts = np.bincount(cell, minlength=nx * ny)
        start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(
            (0.0, 0.0), cell_m, nx, ny, _frozen(start), _frozen(owner[order].astype(np.int64))
        )

    @staticmethod
    def _cell(
        x: FloatArray, y: FloatArray, cell_m: float, nx: int, ny: int
    ) -> tuple[IntArray, IntArray]:
        ix = np.clip(np.floor(x / cell_m), 0, nx - 1).astype(np.int64)
        iy = np.clip(np.floor(y / cell_m), 0, ny - 1).astype(np.int64)
        return ix, iy

    def candidates(self, p: FloatArray, q: FloatArray) -> tuple[IntArray, IntArray]:
        """Pairs (segment index, building index) whose grid cells the segment's bbox touches.

        ``p`` and ``q`` are (M, ≥2) end points; only x and y are used. A pair may
        repeat; callers reduce with "any".
        """
        lo = np.minimum(p[:, :2], q[:, :2])
        hi = np.maximum(p[:, :2], q[:, :2])
        ix0, iy0 = self._cell(lo[:, 0], lo[:, 1], self.cell_m, self.nx, self.ny)
        ix1, iy1 = self._cell(hi[:, 0], hi[:, 1], self.cell_m, self.nx, self.ny)
        seg, cx, cy = _expand_ranges(ix0, ix1, iy0, iy1)
        cell = cx * self.ny + cy
        start = self.cell_start[cell]
        count = self.cell_start[cell + 1] - start
        total = int(count.sum())
        if total == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        seg_rep = np.repeat(seg, count)
        offs = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
        return seg_rep, self.items[np.repeat(start, count) + offs]


def _expand_ranges(
    ix0: IntArray, ix1: IntArray, iy0: IntArray, iy1: IntArray
) -> tuple[IntArray, IntArray, IntArray]:
    """For each k, every (ix, iy) in [ix0, ix1] x [iy0, iy1]: returns (k, ix, iy) flat."""
    nxk = ix1 - ix0 + 1
    nyk = iy1 - iy0 + 1
    n = nxk * nyk
    k = np.repeat(np.arange(len(ix0)), n)
    local = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
    return k, ix0[k] + local % nxk[k], iy0[k] + local // nxk[k]


@dataclass(frozen=True)
class Buildings:
    """An immutable set of box buildings with a spatial index."""

    boxes: FloatArray
    size_m: tuple[float, float]
    index: GridIndex = field(repr=False)

    @classmethod
    def from_boxes(
        cls, boxes: FloatArray, size_m: tuple[float, float], cell_m: float | None = None
    ) -> Buildings:
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 6)
        if cell_m is None:
            cell_m = _auto_cell(boxes, size_m)
        return cls(_frozen(boxes), size_m, GridIndex.build(boxes, size_m, cell_m))

    def __len__(self) -> int:
        return len(self.boxes)

    @property
    def max_height(self) -> float:
        return float(self.boxes[:, 5].max()) if len(self.boxes) else 0.0

    @property
    def footprint_area(self) -> float:
        b = self.boxes
        return float(np.sum((b[:, 3] - b[:, 0]) * (b[:, 4] - b[:, 1])))


def _auto_cell(boxes: FloatArray, size_m: tuple[float, float]) -> float:
    # About one building per cell, never finer than the mean footprint side.
    if len(boxes) == 0:
        return max(size_m)
    side = float(np.mean(np.maximum(boxes[:, 3] - boxes[:, 0], boxes[:, 4] - boxes[:, 1])))
    per = math.sqrt(size_m[0] * size_m[1] / len(boxes))
    return max(side, per, 1.0)


def generate_buildings(
    cfg: BuildingsSection, size_m: tuple[float, float], rng: np.random.Generator
) -> Buildings:
    """Build the city a scenario asks for. Raises :class:`ConfigError` if it cannot fit."""
    if cfg.kind == "none" or cfg.count == 0:
        boxes = np.zeros((0, 6))
    elif cfg.kind == "random":
        boxes = _random_boxes(cfg, size_m, rng)
    else:
        boxes = _manhattan_boxes(cfg, size_m, rng)
    if cfg.two_d and len(boxes):
        boxes[:, 5] = np.inf
    return Buildings.from_boxes(boxes, size_m)


def _random_boxes(
    cfg: BuildingsSection, size_m: tuple[float, float], rng: np.random.Generator
) -> FloatArray:
    """Non-overlapping boxes, sides ~ U(size_m), heights ~ U(height_m), ``min_gap_m`` apart."""
    width, height = size_m
    gap = cfg.min_gap_m
    placed = np.zeros((0, 4))
    out: list[list[float]] = []
    attempts = 0
    max_attempts = 200 * cfg.count + 1000
    while len(out) < cfg.count and attempts < max_attempts:
        batch = 64
        attempts += batch
        w = rng.uniform(cfg.size_m[0], cfg.size_m[1], batch)
        d = rng.uniform(cfg.size_m[0], cfg.size_m[1], batch)
        x0 = rng.uniform(0, 1, batch) * np.maximum(width - w, 0.0)
        y0 = rng.uniform(0, 1, batch) * np.maximum(height - d, 0.0)
        h = rng.uniform(cfg.height_m[0], cfg.height_m[1], batch)
        for k in range(batch):
            cand = np.array([x0[k], y0[k], x0[k] + w[k], y0[k] + d[k]])
            if cand[2] > width or cand[3] > height:
                continue
            if len(placed):
                clash = (
                    (placed[:, 0] - gap < cand[2])
                    & (cand[0] < placed[:, 2] + gap)
                    & (placed[:, 1] - gap < cand[3])
                    & (cand[1] < placed[:, 3] + gap)
                )
                if clash.any():
                    continue
            placed = np.vstack([placed, cand])
            out.append([cand[0], cand[1], 0.0, cand[2], cand[3], h[k]])
            if len(out) == cfg.count:
                break
    if len(out) < cfg.count:
        raise ConfigError(
            "buildings.count",
            f"could place only {len(out)} of {cfg.count} non-overlapping buildings of "
            f"sides {list(cfg.size_m)} m with buildings.min_gap_m={gap} in {width} x {height} m",
        )
    return np.array(out, dtype=np.float64).reshape(-1, 6)


def _manhattan_boxes(
    cfg: BuildingsSection, size_m: tuple[float, float], rng: np.random.Generator
) -> FloatArray:
    """A grid of square blocks separated by streets; ``count`` blocks are built up."""
    m = cfg.manhattan
    pitch = m.block_m + m.street_m
    nx = int((size_m[0] - m.street_m) // pitch)
    ny = int((size_m[1] - m.street_m) // pitch)
    # Centre the grid in the region.
    ox = (size_m[0] - (nx * pitch - m.street_m)) / 2
    oy = (size_m[1] - (ny * pitch - m.street_m)) / 2
    chosen = np.sort(rng.choice(nx * ny, size=cfg.count, replace=False))
    ix, iy = chosen // ny, chosen % ny
    x0 = ox + ix * pitch
    y0 = oy + iy * pitch
    h = rng.uniform(cfg.height_m[0], cfg.height_m[1], len(chosen))
    z = np.zeros(len(chosen))
    return np.column_stack([x0, y0, z, x0 + m.block_m, y0 + m.block_m, h]).astype(np.float64)
