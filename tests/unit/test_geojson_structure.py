"""Structurally malformed GeoJSON: each case one ConfigError naming buildings.file and the feature."""

from __future__ import annotations

import json

import pytest

from netsim.errors import ConfigError
from netsim.world.geojson import load_geojson

RING = [[100, 100], [130, 100], [130, 120], [100, 120], [100, 100]]


def feature(**kw):
    f = {
        "type": "Feature",
        "properties": {"height": 20},
        "geometry": {"type": "Polygon", "coordinates": [RING]},
    }
    f.update(kw)
    return f


def collection(*features):
    return json.dumps({"type": "FeatureCollection", "features": list(features)})


CASES = {
    "a feature that is a number": (collection(5), "feature 0: must be a Feature object, not int"),
    "a feature that is a string": (collection("x"), "feature 0: must be a Feature object, not str"),
    "features an object": ('{"type": "FeatureCollection", "features": {"a": 1}}', "features must be a list"),
    "properties a list": (collection(feature(properties=[1, 2])), "feature 0: properties must be an object"),
    "coordinates [[[]]]": (
        collection(feature(geometry={"type": "Polygon", "coordinates": [[[]]]})),
        "feature 0: a ring must be at least 3",
    ),
    "a MultiPolygon of numbers": (
        collection(feature(geometry={"type": "MultiPolygon", "coordinates": [1, 2]})),
        "feature 0: polygon 0 must be a list of rings",
    ),
    "nested points": (
        collection(feature(geometry={"type": "Polygon", "coordinates": [[[[[[1]]]]]]})),
        "feature 0: a ring must be at least 3",
    ),
    "a 400-digit height": (
        collection(feature(properties={"height": 10**400})),
        "feature 0: properties.height must be a positive number",
    ),
    "JSON nested 100,000 deep": ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_malformed_structure_is_one_line(tmp_path, case):
    text, words = CASES[case]
    path = tmp_path / "city.geojson"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_geojson(str(path), (400.0, 400.0))
    assert err.value.key == "buildings.file"
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_well_formed_city_still_loads(tmp_path):
    path = tmp_path / "city.geojson"
    path.write_text(collection(feature()))
    assert load_geojson(str(path), (400.0, 400.0)).max_height == 20.0
