"""Buildings from a GeoJSON FeatureCollection of extruded polygon footprints.

Each feature is a ``Polygon`` or ``MultiPolygon`` whose coordinates are metres
in the region's frame (x east, y north, origin at the region's corner; no
geodetic projection is applied) with a numeric ``height`` property in metres.
Interior rings (courtyards) are filled: the outer ring is the footprint.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from netsim.errors import ConfigError, printable
from netsim.geometry.polygons import normalise_polygon, simple_problem
from netsim.inputs import CITY_LIMIT, InputError, read_capped
from netsim.world.buildings import Buildings

KEY = "buildings.file"


def _fail(path: str, msg: str) -> ConfigError:
    return ConfigError(KEY, f"{path}: {msg}")


def _rings(geom: Any, where: str, path: str) -> list[Any]:
    if not isinstance(geom, dict) or geom.get("type") not in ("Polygon", "MultiPolygon"):
        raise _fail(path, f"{where}: geometry must be a Polygon or MultiPolygon")
    coords = geom.get("coordinates")
    if not isinstance(coords, list) or not coords:
        raise _fail(path, f"{where}: no coordinates")
    polygons = [coords] if geom["type"] == "Polygon" else coords
    for j, poly in enumerate(polygons):
        if not isinstance(poly, list) or not poly or not isinstance(poly[0], list):
            part = f"polygon {j}" if geom["type"] == "MultiPolygon" else "the polygon"
            raise _fail(path, f"{where}: {part} must be a list of rings (lists of [x, y] points)")
    return [poly[0] for poly in polygons]


def load_geojson(file: str, size_m: tuple[float, float]) -> Buildings:
    """Read, check and triangulate the footprints; every problem is a one-line ConfigError."""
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
    polygons: list[np.ndarray] = []
    heights: list[float] = []
    for i, feat in enumerate(features):
        where = f"feature {i}"
        if not isinstance(feat, dict):
            raise _fail(path, f"{where}: must be a Feature object, not {type(feat).__name__}")
        props = feat.get("properties") or {}
        if not isinstance(props, dict):
            raise _fail(path, f"{where}: properties must be an object")
        h = props.get("height")
        if isinstance(h, int) and not isinstance(h, bool) and abs(h) > 10**6:
            h = math.inf  # an integer beyond any building (a 400-digit one does not fit a float)
        if isinstance(h, bool) or not isinstance(h, int | float) or not math.isfinite(h) or h <= 0:
            raise _fail(path, f"{where}: properties.height must be a positive number of metres")
        for ring in _rings(feat.get("geometry"), where, path):
            try:
                arr = np.array(ring, dtype=np.float64)
            except (ValueError, TypeError, OverflowError):
                raise _fail(path, f"{where}: coordinates must be [x, y] pairs") from None
            if arr.ndim != 2 or arr.shape[1] not in (2, 3) or len(arr) < 3:
                raise _fail(path, f"{where}: a ring must be at least 3 [x, y] pairs")
            pts = arr[:, :2]
            if not np.all(np.isfinite(pts)):
                raise _fail(path, f"{where}: coordinates must be finite")
            if (
                pts[:, 0].min() < 0
                or pts[:, 1].min() < 0
                or pts[:, 0].max() > size_m[0]
                or (pts[:, 1].max() > size_m[1])
            ):
                raise _fail(path, f"{where}: footprint leaves the {size_m[0]} x {size_m[1]} m region")
            ccw = normalise_polygon(pts)
            if len(ccw) < 3:
                raise _fail(path, f"{where}: a footprint needs 3 distinct corners")
            problem = simple_problem(ccw)
            if problem:
                raise _fail(path, f"{where}: the footprint is not a simple polygon ({problem})")
            polygons.append(pts)
            heights.append(float(h))
    try:
        return Buildings.from_polygons(polygons, np.array(heights), size_m)
    except ValueError as exc:
        raise _fail(path, str(exc)) from None
