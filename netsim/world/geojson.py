"""Buildings from a GeoJSON FeatureCollection of extruded polygon footprints.

Each feature is a ``Polygon`` or ``MultiPolygon`` whose coordinates are metres
in the region's frame (x east, y north, origin at the region's corner; no
geodetic projection is applied) with a numeric ``height`` property in metres.
Interior rings (courtyards) are filled: the outer ring is the footprint.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from netsim.errors import ConfigError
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
    return [poly[0] for poly in polygons if isinstance(poly, list) and poly]


def load_geojson(file: str, size_m: tuple[float, float]) -> Buildings:
    """Read, check and triangulate the footprints; every problem is a one-line ConfigError."""
    path = str(file)
    try:
        doc = json.loads(Path(file).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise _fail(path, "no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _fail(path, f"not a readable GeoJSON file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise _fail(path, "expected a GeoJSON FeatureCollection")
    polygons: list[np.ndarray] = []
    heights: list[float] = []
    for i, feat in enumerate(doc.get("features") or []):
        where = f"feature {i}"
        props = (feat or {}).get("properties") or {}
        h = props.get("height")
        if isinstance(h, bool) or not isinstance(h, int | float) or not math.isfinite(h) or h <= 0:
            raise _fail(path, f"{where}: properties.height must be a positive number of metres")
        for ring in _rings((feat or {}).get("geometry"), where, path):
            try:
                pts = np.array(ring, dtype=np.float64)[:, :2]
            except (ValueError, IndexError, TypeError):
                raise _fail(path, f"{where}: coordinates must be [x, y] pairs") from None
            if not np.all(np.isfinite(pts)):
                raise _fail(path, f"{where}: coordinates must be finite")
            if (
                pts[:, 0].min() < 0
                or pts[:, 1].min() < 0
                or pts[:, 0].max() > size_m[0]
                or (pts[:, 1].max() > size_m[1])
            ):
                raise _fail(path, f"{where}: footprint leaves the {size_m[0]} x {size_m[1]} m region")
            polygons.append(pts)
            heights.append(float(h))
    try:
        return Buildings.from_polygons(polygons, np.array(heights), size_m)
    except ValueError as exc:
        raise _fail(path, str(exc)) from None
