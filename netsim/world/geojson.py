"""Buildings from a GeoJSON FeatureCollection of extruded polygon footprints.

Each feature is a ``Polygon`` or ``MultiPolygon`` (each polygon a building). Coordinates are
either metres of the region's frame (``buildings.crs = "local"``: x east, y north, origin at
the region's corner) or WGS84 longitude/latitude in degrees (``"wgs84"``, RFC 7946's default,
what OpenStreetMap exports), projected to metres on a transverse Mercator centred on the
city, the city's centre put at the region's centre. ``"auto"`` (the default) reads degrees
when every coordinate is a longitude/latitude and the city spans less than half a degree
(in metres that would be a city smaller than a metre), and says so.

Heights, in order: ``height``, ``building:height`` (a number, or a string such as ``"12"``
or ``"12 m"``), ``building:levels`` × ``buildings.storey_m``; a building with none of them is
``buildings.default_height_m`` tall, and the loader says how many were. A value that is there
but not a positive number of metres is an error naming the feature. Interior rings are holes
(courtyards): open to the sky, walkable, seen through. A ring that is not simple, or a hole
not inside its polygon, is refused with the feature's index.
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from netsim.errors import ConfigError, printable
from netsim.geometry.polygons import holes_problem, normalise_polygon, simple_problem
from netsim.inputs import CITY_LIMIT, InputError, read_capped
from netsim.world.buildings import Buildings

KEY = "buildings.file"
DEGREE_SPAN = 0.5  # auto: a city under half a degree across, in longitude/latitude, is in degrees
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Footprint:
    outer: np.ndarray  # (n, 2), as read
    holes: tuple[np.ndarray, ...]
    height: float
    feature: int


def _fail(path: str, msg: str, key: str = KEY) -> ConfigError:
    return ConfigError(key, f"{path}: {msg}")


def _polygons(geom: Any, where: str, path: str) -> list[list[Any]]:
    """The polygons of a geometry, each a list of rings (outer first)."""
    if not isinstance(geom, dict) or geom.get("type") not in ("Polygon", "MultiPolygon"):
        raise _fail(path, f"{where}: geometry must be a Polygon or MultiPolygon")
    coords = geom.get("coordinates")
    if not isinstance(coords, list) or not coords:
        raise _fail(path, f"{where}: no coordinates")
    polygons = [coords] if geom["type"] == "Polygon" else coords
    for j, poly in enumerate(polygons):
        if not isinstance(poly, list) or not poly or not all(isinstance(r, list) for r in poly):
            part = f"polygon {j}" if geom["type"] == "MultiPolygon" else "the polygon"
            raise _fail(path, f"{where}: {part} must be a list of rings (lists of [x, y] points)")
    return polygons


def _ring(ring: Any, where: str, path: str) -> np.ndarray:
    try:
        arr = np.array(ring, dtype=np.float64)
    except (ValueError, TypeError, OverflowError):
        raise _fail(path, f"{where}: coordinates must be [x, y] pairs") from None
    if arr.ndim != 2 or arr.shape[1] not in (2, 3) or len(arr) < 3:
        raise _fail(path, f"{where}: a ring must be at least 3 [x, y] pairs")
    pts = arr[:, :2]
    if not np.all(np.isfinite(pts)):
        raise _fail(path, f"{where}: coordinates must be finite")
    return pts


_METRES = re.compile(r"^\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*(m|metres|meters)?\s*$")


def _metres(v: Any) -> float | None:
    """A height as OpenStreetMap writes it: a number, or a string "12", "12.5 m"; None if not."""
    if isinstance(v, bool):
        return None
    if isinstance(v, int):
        return math.inf if abs(v) > 10**6 else float(v)  # a 400-digit integer does not fit a float
    if isinstance(v, float):
        return v
    if isinstance(v, str):
        m = _METRES.match(v)
        return float(m.group(1)) if m else None
    return None


def height_of(props: dict[str, Any], storey_m: float) -> tuple[float | None, str]:
    """(height in metres or None when the feature has no height, the property it came from);
    :class:`ValueError` naming the property when one is there but is not a positive height."""
    for name in ("height", "building:height"):
        if name in props and props[name] is not None:
            h = _metres(props[name])
            if h is None or not math.isfinite(h) or h <= 0:
                raise ValueError(f"properties.{name} must be a positive number of metres")
            return h, name
    if "building:levels" in props and props["building:levels"] is not None:
        n = _metres(props["building:levels"])
        if n is None or not math.isfinite(n) or n <= 0:
            raise ValueError("properties.building:levels must be a positive number of storeys")
        return n * storey_m, "building:levels"
    return None, ""


def _is_degrees(points: np.ndarray) -> bool:
    lon, lat = points[:, 0], points[:, 1]
    in_range = bool(np.all(np.abs(lon) <= 180.0) and np.all(np.abs(lat) <= 90.0))
    span = max(float(np.ptp(lon)), float(np.ptp(lat))) if len(points) else 0.0
    return in_range and span < DEGREE_SPAN


def projector(points: np.ndarray) -> Any:
    """A function from WGS84 (lon, lat) arrays to metres on a transverse Mercator centred on
    the middle of ``points``' bounding box (pyproj)."""
    from pyproj import Transformer

    lon0 = float(points[:, 0].min() + points[:, 0].max()) / 2.0
    lat0 = float(points[:, 1].min() + points[:, 1].max()) / 2.0
    local = f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
    t = Transformer.from_crs("EPSG:4326", local, always_xy=True)

    def project(xy: np.ndarray) -> np.ndarray:
        x, y = t.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])

    return project


def read_footprints(file: str, storey_m: float, default_height_m: float) -> tuple[list[Footprint], int]:
    """Every polygon of the file with its holes and height, and how many took the default."""
    path = str(file)
    try:
        doc = json.loads(read_capped(file, CITY_LIMIT).decode("utf-8"))
    except FileNotFoundError:
        raise _fail(path, "no such file") from None
    except InputError as exc:
        raise _fail(path, str(exc)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(path, f"not a readable GeoJSON file ({printable(str(exc), 120)})") from None
    except RecursionError:
        raise _fail(path, "not a readable GeoJSON file (nested too deeply)") from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise _fail(path, "expected a GeoJSON FeatureCollection")
    features = doc.get("features") or []
    if not isinstance(features, list):
        raise _fail(path, "features must be a list of Feature objects")
    out: list[Footprint] = []
    defaulted = 0
    for i, feat in enumerate(features):
        where = f"feature {i}"
        if not isinstance(feat, dict):
            raise _fail(path, f"{where}: must be a Feature object, not {type(feat).__name__}")
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise _fail(path, f"{where}: properties must be an object")
        try:
            h, _ = height_of(props, storey_m)
        except ValueError as exc:
            raise _fail(path, f"{where}: {exc}") from None
        if h is None:
            h, defaulted = default_height_m, defaulted + 1
        for rings in _polygons(feat.get("geometry"), where, path):
            outer = _ring(rings[0], where, path)
            holes = tuple(_ring(r, f"{where} (hole {k})", path) for k, r in enumerate(rings[1:], 1))
            out.append(Footprint(outer, holes, float(h), i))
    return out, defaulted


def load_geojson(
    file: str,
    size_m: tuple[float, float],
    crs: str = "local",
    storey_m: float = 3.0,
    default_height_m: float = 10.0,
) -> Buildings:
    """Read, project, check and triangulate the footprints; every problem is one line."""
    path = str(file)
    feet, defaulted = read_footprints(file, storey_m, default_height_m)
    if feet:
        every = np.concatenate([f.outer for f in feet])
        degrees = crs == "wgs84" or (crs == "auto" and _is_degrees(every))
        if crs == "wgs84" and not (np.all(np.abs(every[:, 0]) <= 180) and np.all(np.abs(every[:, 1]) <= 90)):
            raise _fail(
                path, "buildings.crs = 'wgs84', but a coordinate is not a longitude/latitude", "buildings.crs"
            )
        if degrees:
            project = projector(every)
            shift = np.array(size_m) / 2.0  # the city's centre at the region's centre
            feet = [
                Footprint(
                    project(f.outer) + shift, tuple(project(h) + shift for h in f.holes), f.height, f.feature
                )
                for f in feet
            ]
            if crs == "auto":
                log.warning(
                    "%s: coordinates read as WGS84 longitude/latitude (degrees) and projected to metres "
                    "(transverse Mercator, the city centred in the region); set buildings.crs = 'wgs84' "
                    "or 'local' to say which",
                    path,
                )
    if defaulted:
        log.warning(
            "%s: %d of %d features have no height, building:height or building:levels: "
            "%g m each (buildings.default_height_m)",
            path,
            defaulted,
            len({f.feature for f in feet}),
            default_height_m,
        )
    polygons, holes, heights = [], [], []
    for f in feet:
        where = f"feature {f.feature}"
        for ring in (f.outer, *f.holes):
            lo, hi = ring.min(axis=0), ring.max(axis=0)
            if lo[0] < 0 or lo[1] < 0 or hi[0] > size_m[0] or hi[1] > size_m[1]:
                extent = np.ptp(np.concatenate([g.outer for g in feet]), axis=0)
                raise _fail(
                    path,
                    f"{where}: footprint leaves the {size_m[0]} x {size_m[1]} m region (the city is "
                    f"{extent[0]:.0f} x {extent[1]:.0f} m)",
                )
        ccw = normalise_polygon(f.outer)
        if len(ccw) < 3:
            raise _fail(path, f"{where}: a footprint needs 3 distinct corners")
        problem = simple_problem(ccw)
        if problem:
            raise _fail(path, f"{where}: the footprint is not a simple polygon ({problem})")
        rings = tuple(normalise_polygon(h) for h in f.holes)
        if any(len(r) < 3 for r in rings):
            raise _fail(path, f"{where}: a hole needs 3 distinct corners")
        problem = holes_problem(ccw, rings)
        if problem:
            raise _fail(path, f"{where}: a hole is not a simple ring inside its footprint ({problem})")
        polygons.append(f.outer)
        holes.append(rings)
        heights.append(f.height)
    try:
        return Buildings.from_polygons(polygons, np.array(heights), size_m, holes)
    except ValueError as exc:
        raise _fail(path, str(exc)) from None


def city_summary(city: Buildings) -> str:
    """One line: buildings, the share of the region they cover, the tallest, a height histogram."""
    n = len(city)
    if n == 0:
        return "city: no buildings"
    w, h = city.size_m
    tops = np.concatenate([city.boxes[:, 5], city.footprint_heights])
    finite = tops[np.isfinite(tops)]
    tallest = f"{finite.max():.0f} m" if len(finite) else "infinitely tall"
    edges = [0, 10, 20, 40, 80, 160]
    bins: list[int] = np.histogram(finite, bins=[*edges, np.inf])[0].tolist() if len(finite) else []
    hist = ", ".join(
        f"{lo}–{hi} m: {c}" if hi != np.inf else f">{lo} m: {c}"
        for lo, hi, c in zip(edges, [*edges[1:], np.inf], bins, strict=False)
        if c
    )
    courtyards = sum(len(hs) for hs in city.holes)
    plural = "s" if courtyards > 1 else ""
    extra = f", {courtyards} courtyard{plural}" if courtyards else ""
    return (
        f"city: {n} buildings{extra}, footprints cover {100 * city.footprint_area / (w * h):.1f} % of the "
        f"region, tallest {tallest}; heights {hist or 'all infinite'}"
    )
