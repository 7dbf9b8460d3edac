"""Writes scenarios/data/old-town.geojson: a small old town in WGS84 longitude/latitude.

Footprints are drawn in local metres (x east, y north, origin at the town's south-west corner)
and converted to degrees on the transverse Mercator that netsim itself projects them back
with, centred on 8.5417 E, 47.3717 N. Heights use every tag netsim reads: ``height`` (number
or string), ``building:height``, ``building:levels``, and two buildings have none (netsim's
default then, with a warning). One block has a courtyard (an interior ring), one building is
a MultiPolygon of two wings.

    python tools/make_old_town.py        # rewrites the file
"""

from __future__ import annotations

import json
from pathlib import Path

from pyproj import Transformer

LON0, LAT0 = 8.5417, 47.3717
SIDE = 300.0  # m: the town fits a 300 m square; the scenario's region is 400 m
OUT = Path(__file__).resolve().parents[1] / "scenarios" / "data" / "old-town.geojson"


def rect(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]


BUILDINGS: list[tuple[str, dict[str, object], str, list[object]]] = [
    # name, tags, geometry type, rings (metres)
    (
        "church",
        {"height": 38.0},
        "Polygon",
        [[[130, 140], [170, 140], [170, 170], [150, 185], [130, 170], [130, 140]]],
    ),
    ("town hall", {"height": "21 m"}, "Polygon", [rect(60, 200, 110, 240)]),
    (
        "perimeter block",
        {"building:levels": 5},
        "Polygon",
        [rect(190, 190, 270, 270), [[210, 210], [210, 250], [250, 250], [250, 210], [210, 210]]],
    ),
    (
        "guild house",
        {"building:height": "17.5"},
        "Polygon",
        [[[30, 40], [90, 40], [90, 60], [55, 60], [55, 110], [30, 110], [30, 40]]],
    ),
    ("market hall", {"building:levels": "2"}, "Polygon", [rect(120, 40, 180, 90)]),
    ("twin wings", {"height": 14}, "MultiPolygon", [[rect(200, 40, 230, 120)], [rect(245, 40, 275, 120)]]),
    ("townhouse row", {"building:levels": 4}, "Polygon", [rect(20, 150, 100, 175)]),
    ("shed", {}, "Polygon", [rect(115, 230, 135, 250)]),
    ("kiosk", {"name": "no height tag"}, "Polygon", [rect(150, 110, 160, 120)]),
]


def main() -> None:
    local = f"+proj=tmerc +lat_0={LAT0!r} +lon_0={LON0!r} +k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
    to_deg = Transformer.from_crs(local, "EPSG:4326", always_xy=True)

    def ring(points: list[list[float]]) -> list[list[float]]:
        out = []
        for x, y in points:  # the town's centre at the projection's centre
            lon, lat = to_deg.transform(x - SIDE / 2, y - SIDE / 2)
            out.append([round(lon, 7), round(lat, 7)])  # 7 decimals: about 1 cm
        return out

    features = []
    for name, tags, kind, rings in BUILDINGS:
        if kind == "Polygon":
            coords: list[object] = [ring(r) for r in rings]  # type: ignore[arg-type]
        else:
            coords = [[ring(r) for r in poly] for poly in rings]  # type: ignore[attr-defined]
        features.append(
            {
                "type": "Feature",
                "properties": {"name": name, "building": "yes", **tags},
                "geometry": {"type": kind, "coordinates": coords},
            }
        )
    OUT.write_text(json.dumps({"type": "FeatureCollection", "features": features}, indent=1) + "\n")
    print(f"wrote {OUT} ({len(features)} features)")


if __name__ == "__main__":
    main()
