"""Cities from maps: GeoJSON in longitude/latitude, OpenStreetMap's height tags, courtyards."""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest

from netsim.errors import ConfigError
from netsim.kernels import ground_of
from netsim.world import inside_footprint, line_of_sight
from netsim.world.geojson import city_summary, height_of, load_geojson

SIZE = (400.0, 400.0)


def write(tmp_path, features):
    f = tmp_path / "city.geojson"
    f.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return str(f)


def feature(rings, props=None, kind="Polygon"):
    return {"type": "Feature", "properties": props or {}, "geometry": {"type": kind, "coordinates": rings}}


def square(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]


# --- WGS84: the projection against the ellipsoid's published degree lengths -------------------


def metres_per_degree(lat_deg):
    """WGS84 lengths of one degree of latitude and of longitude at a latitude (the series of
    the ellipsoid's meridian arc, and its parallel's radius a·cos φ / sqrt(1 − e² sin² φ))."""
    phi = math.radians(lat_deg)
    a, e2 = 6378137.0, 6.69437999014e-3
    lat = 111132.954 - 559.822 * math.cos(2 * phi) + 1.175 * math.cos(4 * phi)
    lon = math.pi / 180 * a * math.cos(phi) / math.sqrt(1 - e2 * math.sin(phi) ** 2)
    return lat, lon


@pytest.mark.parametrize("lat", [0.0, 47.37, -33.9, 64.1])
def test_a_square_in_degrees_becomes_metres_centred_in_the_region(tmp_path, lat, caplog):
    d = 0.001  # about 111 m north-south
    lon0 = 8.54
    ring = square(lon0, lat, lon0 + d, lat + d)
    with caplog.at_level(logging.WARNING, logger="netsim"):
        city = load_geojson(write(tmp_path, [feature([ring], {"height": 10})]), SIZE, crs="auto")
    (poly,) = city.footprints
    m_lat, m_lon = metres_per_degree(lat + d / 2)
    w, h = np.ptp(poly, axis=0)
    assert h == pytest.approx(d * m_lat, rel=2e-4)
    assert w == pytest.approx(d * m_lon, rel=2e-3)  # the parallels of the two edges differ a little
    assert poly.mean(axis=0) == pytest.approx([200.0, 200.0], abs=0.05)  # centred in the region
    assert "read as WGS84 longitude/latitude" in caplog.text  # auto says what it did


def test_auto_keeps_metres_and_wgs84_refuses_what_is_not_degrees(tmp_path, caplog):
    ring = square(10, 10, 60, 40)
    path = write(tmp_path, [feature([ring], {"height": 10})])
    with caplog.at_level(logging.WARNING, logger="netsim"):
        city = load_geojson(path, SIZE, crs="auto")
    assert np.ptp(city.footprints[0], axis=0).tolist() == [50.0, 30.0] and not caplog.text
    far = write(tmp_path, [feature([square(100, 100, 300, 200)], {"height": 10})])
    with pytest.raises(ConfigError) as exc:
        load_geojson(far, SIZE, crs="wgs84")
    assert exc.value.key == "buildings.crs" and "not a longitude/latitude" in str(exc.value)


def test_a_city_larger_than_the_region_says_how_large(tmp_path):
    ring = square(8.54, 47.37, 8.56, 47.38)  # about 1.5 km x 1.1 km
    with pytest.raises(
        ConfigError, match=r"leaves the 400.0 x 400.0 m region \(the city is 15\d\d x 11\d\d m\)"
    ):
        load_geojson(write(tmp_path, [feature([ring], {"height": 10})]), SIZE, crs="wgs84")


# --- heights ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("props", "want"),
    [
        ({"height": 12}, (12.0, "height")),
        ({"height": "12 m"}, (12.0, "height")),
        ({"height": "7.5"}, (7.5, "height")),
        ({"building:height": "21 metres", "building:levels": 2}, (21.0, "building:height")),
        ({"height": 9, "building:height": 30}, (9.0, "height")),  # height first
        ({"building:levels": 4}, (12.0, "building:levels")),  # x 3 m storeys
        ({"building:levels": "5"}, (15.0, "building:levels")),
        ({"name": "kiosk"}, (None, "")),
    ],
)
def test_heights_from_the_tags_maps_use(props, want):
    assert height_of(props, 3.0) == want


@pytest.mark.parametrize(
    ("props", "message"),
    [
        ({"height": "tall"}, "properties.height must be a positive number of metres"),
        ({"height": -3}, "properties.height must be a positive number of metres"),
        ({"building:height": "12 ft"}, "properties.building:height must be a positive number"),
        ({"building:levels": 0}, "properties.building:levels must be a positive number of storeys"),
        ({"height": True}, "properties.height must be a positive number"),
    ],
)
def test_a_height_that_is_there_but_wrong_is_one_line_naming_the_feature(tmp_path, props, message):
    feats = [feature([square(10, 10, 20, 20)], {"height": 5}), feature([square(30, 30, 40, 40)], props)]
    with pytest.raises(ConfigError) as exc:
        load_geojson(write(tmp_path, feats), SIZE)
    assert f"feature 1: {message}" in str(exc.value) and "\n" not in str(exc.value)


def test_missing_heights_take_the_default_and_are_counted(tmp_path, caplog):
    feats = [feature([square(10, 10, 20, 20)]), feature([square(30, 30, 40, 40)], {"building:levels": 3})]
    with caplog.at_level(logging.WARNING, logger="netsim"):
        city = load_geojson(write(tmp_path, feats), SIZE, storey_m=3.5, default_height_m=6.0)
    assert city.footprint_heights.tolist() == [6.0, 10.5]
    assert "1 of 2 features have no height" in caplog.text and "6 m each" in caplog.text


# --- courtyards ------------------------------------------------------------------------------


@pytest.fixture
def courtyard(tmp_path):
    """A 100 m block, 30 m tall, around a 40 m courtyard (150..190 on both axes)."""
    hole = [[150, 150], [150, 190], [190, 190], [190, 150], [150, 150]]
    return load_geojson(write(tmp_path, [feature([square(120, 120, 220, 220), hole], {"height": 30})]), SIZE)


def test_a_courtyard_is_open_ground_seen_from_above(courtyard):
    xy = np.array([[170.0, 170.0], [130.0, 130.0], [100.0, 100.0]])
    assert inside_footprint(courtyard, xy).tolist() == [False, True, False]
    above = np.array([[170.0, 172.0, 100.0]])
    # straight down into the courtyard: LoS; to a point behind the block's wall: blocked
    assert line_of_sight(courtyard, above, np.array([[168.0, 168.0, 1.5]])).tolist() == [True]
    assert line_of_sight(courtyard, above, np.array([[100.0, 170.0, 1.5]])).tolist() == [False]
    # from the courtyard out through a wall at low angle: blocked
    low = np.array([[170.0, 170.0, 1.5]])
    assert line_of_sight(courtyard, low, np.array([[300.0, 170.0, 1.5]])).tolist() == [False]
    assert courtyard.footprint_area == pytest.approx(100 * 100 - 40 * 40)


def test_the_exact_coverage_walls_include_the_courtyard(courtyard):
    walls = ground_of(courtyard).walls
    assert len(walls) == 8  # four outer walls and four courtyard walls
    inner = walls[
        (np.abs(walls[:, [0, 2]] - 170).max(axis=1) <= 20)
        & (np.abs(walls[:, [1, 3]] - 170).max(axis=1) <= 20)
    ]
    assert len(inner) == 4


def test_a_hole_outside_its_footprint_is_refused(tmp_path):
    hole = [[300, 300], [300, 320], [320, 320], [320, 300], [300, 300]]
    with pytest.raises(ConfigError, match="feature 0: a hole is not a simple ring inside its footprint"):
        load_geojson(write(tmp_path, [feature([square(10, 10, 50, 50), hole], {"height": 5})]), SIZE)


def test_multipolygons_with_holes_and_the_summary(tmp_path):
    wing = [square(10, 10, 60, 60), [[20, 20], [20, 30], [30, 30], [30, 20], [20, 20]]]
    feats = [
        feature([wing, [square(100, 10, 120, 30)]], {"height": 12}, "MultiPolygon"),
        feature([square(200, 200, 210, 210)], {"height": 45}),
    ]
    city = load_geojson(write(tmp_path, feats), SIZE)
    assert len(city) == 3 and [len(h) for h in city.holes] == [1, 0, 0]
    share = 100 * (2500 - 100 + 400 + 100) / (400 * 400)
    assert city_summary(city) == (
        f"city: 3 buildings, 1 courtyard, footprints cover {share:.1f} % of the region, tallest 45 m; "
        "heights 10–20 m: 2, 40–80 m: 1"
    )
