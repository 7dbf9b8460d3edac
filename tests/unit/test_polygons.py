"""Extruded polygon footprints: triangulation, containment, prism LoS, the GeoJSON loader."""

import json

import numpy as np
import pytest

from netsim.errors import ConfigError
from netsim.geometry.polygons import normalise_polygon, signed_area, triangulate
from netsim.world import Buildings, blocked, inside_footprint, line_of_sight
from netsim.world.geojson import load_geojson

L_SHAPE = np.array([[0, 0], [60, 0], [60, 20], [20, 20], [20, 70], [0, 70]], float)
SIZE = (200.0, 200.0)
BOWTIE = [[0, 0], [10, 10], [10, 0], [0, 10]]
POINT = {
    "type": "Feature",
    "properties": {"height": 3},
    "geometry": {"type": "Point", "coordinates": [1, 1]},
}


def shifted(poly, dx=50.0, dy=50.0):
    return poly + np.array([dx, dy])


def test_triangulation_preserves_area_and_orientation():
    for poly in (L_SHAPE, L_SHAPE[::-1], np.array([[0, 0], [4, 0], [4, 4], [2, 1], [0, 4]], float)):
        p = normalise_polygon(poly)
        assert signed_area(p) > 0
        tris = triangulate(p)
        assert len(tris) == len(p) - 2
        areas = [signed_area(t) for t in tris]
        assert min(areas) > 0
        assert sum(areas) == pytest.approx(signed_area(p))


def test_collinear_vertices_are_dropped():
    square = np.array([[0, 0], [5, 0], [10, 0], [10, 10], [0, 10]], float)
    assert sum(signed_area(t) for t in triangulate(square)) == pytest.approx(100.0)


def test_l_shape_blocks_only_where_it_stands():
    city = Buildings.from_polygons([shifted(L_SHAPE)], np.array([30.0]), SIZE)
    # the notch of the L (x in (70, 110), y in (70, 120)) is open ground
    pts = np.array([[90.0, 100.0], [55.0, 60.0], [70.0, 70.0], [60.0, 110.0], [130.0, 40.0]])
    assert inside_footprint(city, pts).tolist() == [False, True, True, True, False]
    # a ground path through the notch is free, one through the leg is not
    p = np.array([[90.0, 130.0], [40.0, 100.0]])
    q = np.array([[90.0, 75.0], [80.0, 100.0]])
    assert blocked(city, p, q).tolist() == [False, True]
    # a low link across the leg is blocked, a link from high above clears it
    a = np.array([[60.0, 100.0, 25.0], [60.0, 100.0, 500.0]])
    b = np.array([[30.0, 100.0, 1.5], [130.0, 60.0, 1.5]])
    assert line_of_sight(city, a, b).tolist() == [False, True]
    assert line_of_sight(city, b, a).tolist() == [False, True]


def test_rectangle_polygon_equals_box(rng):
    box = np.array([[40.0, 60.0, 0.0, 90.0, 100.0, 25.0]])
    rect = np.array([[40, 60], [90, 60], [90, 100], [40, 100]], float)
    as_box = Buildings.from_boxes(box, SIZE)
    as_poly = Buildings.from_polygons([rect], np.array([25.0]), SIZE)
    a = np.column_stack([rng.uniform(0, 200, (5000, 2)), rng.uniform(0, 60, 5000)])
    b = np.column_stack([rng.uniform(0, 200, (5000, 2)), np.full(5000, 1.5)])
    assert np.array_equal(blocked(as_box, a, b), blocked(as_poly, a, b))
    # grazing the polygon's edge and corner blocks, like the box
    edge = (np.array([[90.0, 50.0, 10.0]]), np.array([[90.0, 120.0, 10.0]]))
    assert blocked(as_poly, *edge).tolist() == [True]
    assert blocked(as_poly, np.array([[80.0, 80.0, 40.0]]), np.array([[100.0, 80.0, 10.0]])).tolist() == [
        True
    ]  # passes (90, 80, 25): the roof edge


def test_two_d_polygons_are_infinitely_tall():
    city = Buildings.from_polygons([shifted(L_SHAPE)], np.array([10.0]), SIZE).with_height(np.inf)
    a = np.array([[60.0, 100.0, 1e5]])
    b = np.array([[30.0, 100.0, 1.5]])
    assert line_of_sight(city, a, b).tolist() == [False]


def _write(tmp_path, doc):
    f = tmp_path / "city.geojson"
    f.write_text(json.dumps(doc))
    return str(f)


def feature(coords, height=20.0, kind="Polygon"):
    return {
        "type": "Feature",
        "properties": {"height": height},
        "geometry": {"type": kind, "coordinates": coords},
    }


def test_geojson_loads_polygons_multipolygons_and_keeps_holes(tmp_path):
    ring = [[10, 10], [50, 10], [50, 50], [10, 50], [10, 10]]
    hole = [[20, 20], [40, 20], [40, 40], [20, 40], [20, 20]]
    multi = [[[[60, 60], [70, 60], [70, 70], [60, 60]]], [[[80, 80], [90, 80], [90, 90], [80, 80]]]]
    features = [feature([ring, hole]), feature(multi, 5.0, "MultiPolygon")]
    path = _write(tmp_path, {"type": "FeatureCollection", "features": features})
    city = load_geojson(path, SIZE)
    assert len(city) == 3
    assert city.max_height == 20.0
    # the courtyard is open ground: not inside, and its area is not built on
    assert inside_footprint(city, np.array([[30.0, 30.0], [15.0, 15.0]])).tolist() == [False, True]
    assert city.footprint_area == pytest.approx(1600 - 400 + 50 + 50)


@pytest.mark.parametrize(
    ("doc", "expected"),
    [
        ({"type": "Feature"}, "expected a GeoJSON FeatureCollection"),
        (
            {"type": "FeatureCollection", "features": [feature([[[0, 0], [1, 0], [1, 1]]], -2.0)]},
            "feature 0: properties.height must be a positive number",
        ),
        (
            {"type": "FeatureCollection", "features": [feature([[[0, 0], [500, 0], [1, 1]]])]},
            "feature 0: footprint leaves",
        ),
        (
            {"type": "FeatureCollection", "features": [feature([BOWTIE])]},
            "feature 0: the footprint is not a simple polygon (Self-intersection[5 5])",
        ),
        ({"type": "FeatureCollection", "features": [POINT]}, "Polygon or MultiPolygon"),
    ],
)
def test_geojson_errors_are_one_line(tmp_path, doc, expected):
    with pytest.raises(ConfigError) as exc:
        load_geojson(_write(tmp_path, doc), SIZE)
    assert exc.value.key == "buildings.file"
    assert expected in str(exc.value) and "\n" not in str(exc.value)


def test_geojson_missing_and_corrupt(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_geojson(str(tmp_path / "none.geojson"), SIZE)
    bad = tmp_path / "bad.geojson"
    bad.write_bytes(b"{not json")
    with pytest.raises(ConfigError, match="not a readable GeoJSON"):
        load_geojson(str(bad), SIZE)


def _proper_crossings(poly: np.ndarray) -> int:
    """Pairs of non-adjacent edges that cross properly, by brute force over every pair."""
    a, b = poly, np.roll(poly, -1, axis=0)

    def cross(o, p, q):
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (
            q[..., 0] - o[..., 0]
        )

    A, B, C, D = a[:, None], b[:, None], a[None, :], b[None, :]
    hit = (cross(C, D, A) * cross(C, D, B) < 0) & (cross(A, B, C) * cross(A, B, D) < 0)
    hit = np.triu(hit, 2)  # i < j - 1: neighbours share a vertex
    hit[0, -1] = False  # the last edge and the first share one too
    return int(hit.sum())


def test_simple_rings_against_brute_force(rng):
    from netsim.geometry.polygons import is_simple, simple_problem

    for _ in range(60):
        n = int(rng.integers(4, 12))
        angles = 2 * np.pi * (np.arange(n) + rng.uniform(0, 0.8, n)) / n  # gaps below π: simple
        radii = rng.uniform(5, 50, n)
        star = np.c_[100 + radii * np.cos(angles), 100 + radii * np.sin(angles)]
        assert _proper_crossings(star) == 0 and is_simple(star)
        shuffled = star[rng.permutation(n)]
        if _proper_crossings(shuffled):
            assert not is_simple(shuffled)
            assert simple_problem(shuffled).startswith("Self-intersection")


def test_a_4000_vertex_footprint_is_checked_and_triangulated():
    # a wavy ring of 4,000 vertices (validation and triangulation are O(n log n): ear clipping
    # and the pairwise crossing test took 45 s on such rings)
    t = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    r = 50 + 20 * np.sin(7 * t) * np.cos(3 * t)
    ring = np.c_[100 + r * np.cos(t), 100 + r * np.sin(t)]
    tris = triangulate(normalise_polygon(ring))
    assert len(tris) == 3998
    areas = [signed_area(x) for x in tris]
    assert min(areas) > 0 and sum(areas) == pytest.approx(signed_area(ring), rel=1e-9)
    city = Buildings.from_polygons([ring], np.array([20.0]), SIZE)
    assert inside_footprint(city, np.array([[100.0, 100.0], [199.0, 199.0]])).tolist() == [True, False]
    ring[10], ring[2010] = ring[2010].copy(), ring[10].copy()  # two far vertices swapped: crossings
    with pytest.raises(ValueError, match="polygon 0 is not simple: Self-intersection"):
        Buildings.from_polygons([ring], np.array([20.0]), SIZE)
