"""Buildings as closed 3-D boxes, their generators, and a uniform-grid spatial index.

A building is a row ``[xmin, ymin, zmin, xmax, ymax, zmax]`` (metres, ground at
z = 0). In the planar "2-D" reading of the paper, ``zmax = +inf``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, TypeVar, assert_never

import numpy as np
from numpy.typing import NDArray

from netsim.config.schema import BuildingsSection
from netsim.errors import ConfigError
from netsim.geometry.polygons import (
    holes_problem,
    normalise_polygon,
    signed_area,
    simple_problem,
    triangulate,
)
from netsim.world.cells import Cells, clash_nearby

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
            return cls((0.0, 0.0), cell_m, nx, ny, np.zeros(nx * ny + 1, np.int64), np.zeros(0, np.int64))
        ix0, iy0 = cls._cell(boxes[:, 0], boxes[:, 1], cell_m, nx, ny)
        ix1, iy1 = cls._cell(boxes[:, 3], boxes[:, 4], cell_m, nx, ny)
        owner, cx, cy = _expand_ranges(ix0, ix1, iy0, iy1)
        cell = cx * ny + cy
        order = np.lexsort((owner, cell))
        counts = np.bincount(cell, minlength=nx * ny)
        start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls((0.0, 0.0), cell_m, nx, ny, _frozen(start), _frozen(owner[order].astype(np.int64)))

    @staticmethod
    def _cell(x: FloatArray, y: FloatArray, cell_m: float, nx: int, ny: int) -> tuple[IntArray, IntArray]:
        ix = np.clip(np.floor(x / cell_m), 0, nx - 1).astype(np.int64)
        iy = np.clip(np.floor(y / cell_m), 0, ny - 1).astype(np.int64)
        return ix, iy

    def candidates(self, p: FloatArray, q: FloatArray) -> tuple[IntArray, IntArray]:
        """Pairs (segment index, building index) whose grid cells the segment's bbox touches.

        ``p`` and ``q`` are (M, ≥2) end points; only x and y are used. A pair may
        repeat; callers reduce with "any".
        """
        return self.candidates_in_boxes(np.minimum(p[:, :2], q[:, :2]), np.maximum(p[:, :2], q[:, :2]))

    def candidates_in_boxes(self, lo: FloatArray, hi: FloatArray) -> tuple[IntArray, IntArray]:
        """Pairs (query index, building index) for axis-aligned query boxes ``lo``–``hi`` (M, 2)."""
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
class Prisms:
    """Extruded polygon footprints, as the triangles of their triangulations.

    ``tri[k]`` (counter-clockwise) × ``[0, height[k]]`` is a convex piece of
    building ``owner[k]``; ``bounds`` are the pieces' boxes (for the index).
    """

    tri: FloatArray  # (T, 3, 2)
    height: FloatArray  # (T,)
    owner: IntArray  # (T,) polygon index
    bounds: FloatArray  # (T, 6)
    index: GridIndex = field(repr=False)

    @classmethod
    def build(
        cls, tris: FloatArray, height: FloatArray, owner: IntArray, size_m: tuple[float, float]
    ) -> Prisms:
        tris = np.asarray(tris, dtype=np.float64).reshape(-1, 3, 2)
        lo, hi = tris.min(axis=1), tris.max(axis=1)
        z = np.zeros(len(tris))
        bounds = np.column_stack([lo, z, hi, height]).astype(np.float64)
        index = GridIndex.build(bounds, size_m, _auto_cell(bounds, size_m))
        return cls(
            _frozen(tris),
            _frozen(np.asarray(height, np.float64)),
            _frozen(np.asarray(owner, np.int64)),
            _frozen(bounds),
            index,
        )


@dataclass(frozen=True)
class Buildings:
    """An immutable city: box buildings and (optionally) extruded polygons, indexed.

    ``boxes`` are the exact box buildings; ``footprints`` / ``footprint_heights``
    the polygon buildings (counter-clockwise vertex arrays), whose triangular
    pieces are in ``prisms``.
    """

    boxes: FloatArray
    size_m: tuple[float, float]
    index: GridIndex = field(repr=False)
    footprints: tuple[FloatArray, ...] = ()
    footprint_heights: FloatArray = field(default_factory=lambda: np.zeros(0))
    prisms: Prisms | None = field(default=None, repr=False)
    # per polygon building, its holes (courtyards: open to the sky, walkable), clockwise rings
    holes: tuple[tuple[FloatArray, ...], ...] = ()

    @classmethod
    def from_boxes(
        cls, boxes: FloatArray, size_m: tuple[float, float], cell_m: float | None = None
    ) -> Buildings:
        boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 6)
        if cell_m is None:
            cell_m = _auto_cell(boxes, size_m)
        return cls(_frozen(boxes), size_m, GridIndex.build(boxes, size_m, cell_m))

    @classmethod
    def from_polygons(
        cls,
        polygons: list[FloatArray],
        heights: FloatArray,
        size_m: tuple[float, float],
        holes: list[tuple[FloatArray, ...]] | None = None,
    ) -> Buildings:
        """Extruded simple polygons (any vertex order), each with its holes if given (rings
        inside it); raises ValueError if one is not simple or a hole is not inside."""
        polys = [normalise_polygon(p) for p in polygons]
        rings = [tuple(normalise_polygon(h)[::-1].copy() for h in hs) for hs in holes] if holes else []
        rings += [()] * (len(polys) - len(rings))
        tris, owner = [], []
        for i, (p, hs) in enumerate(zip(polys, rings, strict=True)):
            problem = simple_problem(p) if len(p) >= 3 else "fewer than 3 distinct vertices"
            if problem:
                raise ValueError(f"polygon {i} is not simple: {problem}")
            problem = holes_problem(p, hs)
            if problem:
                raise ValueError(f"polygon {i}: its holes are not valid: {problem}")
            t = triangulate(p, hs)
            tris.append(t)
            owner.append(np.full(len(t), i))
        h = np.asarray(heights, dtype=np.float64)
        all_tris = np.concatenate(tris) if tris else np.zeros((0, 3, 2))
        all_owner = np.concatenate(owner) if owner else np.zeros(0, np.int64)
        prisms = Prisms.build(all_tris, h[all_owner], all_owner, size_m)
        empty = np.zeros((0, 6))
        return cls(
            _frozen(empty),
            size_m,
            GridIndex.build(empty, size_m, max(size_m)),
            tuple(_frozen(p) for p in polys),
            _frozen(h),
            prisms,
            tuple(tuple(_frozen(r) for r in hs) for hs in rings) if any(rings) else (),
        )

    def with_height(self, height: float) -> Buildings:
        """The same footprints, every building ``height`` tall (``inf``: the planar reading)."""
        boxes = np.array(self.boxes)
        boxes[:, 5] = height
        out = Buildings.from_boxes(boxes, self.size_m)
        if self.prisms is None:
            return out
        heights = np.full(len(self.footprints), height)
        poly = Buildings.from_polygons(
            list(self.footprints), heights, self.size_m, list(self.all_holes()[len(self.boxes) :])
        )
        return replace(
            out,
            footprints=poly.footprints,
            footprint_heights=poly.footprint_heights,
            prisms=poly.prisms,
            holes=poly.holes,
        )

    def __len__(self) -> int:
        return len(self.boxes) + len(self.footprints)

    @cached_property
    def ground(self) -> Any:
        """The footprints as convex pieces and the walls of their union, for exact coverage
        (:class:`netsim.kernels.Ground`; built once per city)."""
        from netsim.kernels import ground_of

        return ground_of(self)

    @property
    def max_height(self) -> float:
        hs = [float(self.boxes[:, 5].max())] if len(self.boxes) else []
        if len(self.footprint_heights):
            hs.append(float(self.footprint_heights.max()))
        return max(hs, default=0.0)

    @property
    def footprint_area(self) -> float:
        b = self.boxes
        boxes = float(np.sum((b[:, 3] - b[:, 0]) * (b[:, 4] - b[:, 1])))
        polys = sum(signed_area(p) for p in self.footprints)
        return boxes + polys + sum(signed_area(r) for hs in self.holes for r in hs)  # holes: clockwise

    def all_footprints(self) -> tuple[FloatArray, ...]:
        """Every building's footprint, boxes first (their rectangles), then polygons."""
        b = self.boxes
        rects = tuple(np.array([[r[0], r[1]], [r[3], r[1]], [r[3], r[4]], [r[0], r[4]]]) for r in b)
        return rects + tuple(np.array(p) for p in self.footprints)

    def all_holes(self) -> tuple[tuple[FloatArray, ...], ...]:
        """Every building's holes, in the order of :meth:`all_footprints` (boxes: none)."""
        polys = self.holes if self.holes else ((),) * len(self.footprints)
        return ((),) * len(self.boxes) + tuple(polys)

    def bounding_boxes(self) -> FloatArray:
        """Every building as ``[xmin, ymin, zmin, xmax, ymax, zmax]`` (polygons: their bounds)."""
        rows = [np.asarray(self.boxes)]
        for p, h in zip(self.footprints, self.footprint_heights, strict=True):
            lo, hi = p.min(axis=0), p.max(axis=0)
            rows.append(np.array([[lo[0], lo[1], 0.0, hi[0], hi[1], h]]))
        return np.concatenate(rows).reshape(-1, 6)


def _auto_cell(boxes: FloatArray, size_m: tuple[float, float]) -> float:
    # Cells of 0.6 × the mean spacing (about one building per three cells), never finer than
    # the mean footprint side: measured ~20 % more LoS queries per second than one building
    # per cell (`python tools/bench.py los`), the planners unchanged.
    if len(boxes) == 0:
        return max(size_m)
    side = float(np.mean(np.maximum(boxes[:, 3] - boxes[:, 0], boxes[:, 4] - boxes[:, 1])))
    per = math.sqrt(size_m[0] * size_m[1] / len(boxes))
    return max(side, 0.6 * per, 1.0)


def generate_buildings(
    cfg: BuildingsSection, size_m: tuple[float, float], rng: np.random.Generator
) -> Buildings:
    """Build the city a scenario asks for. Raises :class:`ConfigError` if it cannot fit."""
    match cfg.kind:
        case "file":
            from netsim.world.geojson import load_geojson

            city = load_geojson(cfg.file, size_m, cfg.crs, cfg.storey_m, cfg.default_height_m)
        case "none":
            city = Buildings.from_boxes(np.zeros((0, 6)), size_m)
        case "random" | "manhattan" if cfg.count == 0:
            city = Buildings.from_boxes(np.zeros((0, 6)), size_m)
        case "random":
            city = Buildings.from_boxes(_random_boxes(cfg, size_m, rng), size_m)
        case "manhattan":
            city = Buildings.from_boxes(_manhattan_boxes(cfg, size_m, rng), size_m)
        case _:
            assert_never(cfg.kind)
    return city.with_height(np.inf) if cfg.two_d else city


JAM_BATCHES = 1000  # this many batches in a row without a placement: the city is full


def _random_boxes(cfg: BuildingsSection, size_m: tuple[float, float], rng: np.random.Generator) -> FloatArray:
    """Non-overlapping boxes, sides ~ U(size_m), heights ~ U(height_m), ``min_gap_m`` apart.

    Random sequential placement: candidates are drawn in batches of 64 and kept when they
    clash with no building placed so far. Clashes are looked up in a grid of cells one
    largest building (plus the gap) wide, so each candidate costs O(1), not O(placed).
    A count that cannot fit by area is refused at once, and a placement that stops
    making progress (:data:`JAM_BATCHES` batches in a row) is refused where it stands.
    """
    width, height = size_m
    gap = cfg.min_gap_m
    smallest, largest = cfg.size_m
    # boxes grown by gap/2 on every side are disjoint and lie in the region grown by gap/2
    if cfg.count * (smallest + gap) ** 2 > (width + gap) * (height + gap):
        need = cfg.count * (smallest + gap) ** 2
        raise ConfigError(
            "buildings.count",
            f"{cfg.count} buildings cannot fit in {width} x {height} m: even with sides of "
            f"{smallest} m and buildings.min_gap_m={gap} they need {need:.4g} m², more than the "
            f"{(width + gap) * (height + gap):.4g} m² of the region (grown by the gap)",
        )
    cell = largest + gap if largest + gap > 0 else 1.0
    nx, ny = max(int(width // cell) + 1, 1), max(int(height // cell) + 1, 1)
    grid: Cells = {}
    out: list[list[float]] = []
    attempts = 0
    max_attempts = 200 * cfg.count + 1000
    idle = 0
    while len(out) < cfg.count and attempts < max_attempts and idle < JAM_BATCHES:
        batch = 64
        attempts += batch
        before = len(out)
        w = rng.uniform(cfg.size_m[0], cfg.size_m[1], batch)
        d = rng.uniform(cfg.size_m[0], cfg.size_m[1], batch)
        x0 = rng.uniform(0, 1, batch) * np.maximum(width - w, 0.0)
        y0 = rng.uniform(0, 1, batch) * np.maximum(height - d, 0.0)
        h = rng.uniform(cfg.height_m[0], cfg.height_m[1], batch)
        for k in range(batch):
            c0, c1, c2, c3 = float(x0[k]), float(y0[k]), float(x0[k] + w[k]), float(y0[k] + d[k])
            if c2 > width or c3 > height:
                continue
            gx, gy = min(int(c0 // cell), nx - 1), min(int(c1 // cell), ny - 1)

            def clash(j: int, c: tuple[float, float, float, float] = (c0, c1, c2, c3)) -> bool:
                p = out[j]
                return p[0] - gap < c[2] and c[0] < p[3] + gap and p[1] - gap < c[3] and c[1] < p[4] + gap

            if clash_nearby(grid, gx, gy, clash):
                continue
            grid.setdefault((gx, gy), []).append(len(out))
            out.append([c0, c1, 0.0, c2, c3, float(h[k])])
            if len(out) == cfg.count:
                break
        idle = 0 if len(out) > before else idle + 1
    if len(out) < cfg.count:
        raise _unfit(cfg, len(out), size_m)
    return np.array(out, dtype=np.float64).reshape(-1, 6)


def _unfit(cfg: BuildingsSection, placed: int, size_m: tuple[float, float]) -> ConfigError:
    return ConfigError(
        "buildings.count",
        f"could place only {placed} of {cfg.count} non-overlapping buildings of "
        f"sides {list(cfg.size_m)} m with buildings.min_gap_m={cfg.min_gap_m} in {size_m[0]} x {size_m[1]} m",
    )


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
