"""The Foxglove scene's JSON, built as text (``netsim.record.foxglove``), against the same
message built as plain dicts here: equal bytes, on a tick small enough to write out."""

from __future__ import annotations

import json

import numpy as np
import orjson
import pytest
from log_helpers import cloud_points

from netsim.record import foxglove
from netsim.record.records import LinkState, UavState, UeState

Q = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def pose(x, y, z):
    return {"position": {"x": x, "y": y, "z": z}, "orientation": Q}


def rgba(r, g, b, a=1.0):
    return {"r": r, "g": g, "b": b, "a": a}


def tick():
    t = 1_500_000_000
    ue = UeState(
        t,
        np.arange(4),
        ("urllc", "embb", "embb", "urllc"),
        np.array([1.25, 2.0, 3.1, 1e-7]),
        np.array([10.0, 20.5, 30.0, 40.0]),
        np.full(4, 1.5),
        np.zeros(4),
        np.zeros(4),
        ("rate", "embb", "embb", "unserved"),
    )
    ones = np.ones(2)
    uav = UavState(
        t, np.arange(2), np.array([5.0, 6.0]), np.array([7.0, 8.0]), np.full(2, 40.0), ones, ones,
        ones, ones, np.array([8, 8]), np.array([2, 0]), ones, ones, ones, ("air", "returning"),
    )  # fmt: skip
    link = LinkState(
        t, np.array([0, 1]), np.array([0, 0]), np.array([True, False]), ones, ones, ones,
        np.array([False, False]), ones, ones,
    )  # fmt: skip
    return ue, uav, link


def test_the_links_are_the_dicts_they_stand_for():
    ue, uav, link = tick()
    got = orjson.dumps(foxglove.scene_update(ue, uav, link, 60.0))
    los, nlos = rgba(0.20, 0.85, 0.30, 0.9), rgba(0.60, 0.60, 0.60, 0.9)
    doc = json.loads(got)
    ents = {e["id"]: e for e in doc["entities"]}
    assert set(ents) == {"uavs", "links", "coverage"}  # the users are a point cloud of their own
    lines = ents["links"]["lines"]
    assert [(line["color"], line["colors"], line["type"]) for line in lines] == [(los, [], 2), (nlos, [], 2)]
    assert lines[0]["points"] == [
        {"x": 5.0, "y": 7.0, "z": 40.0},
        {"x": 1.25, "y": 10.0, "z": 1.5},
    ]  # UAV 0 to user 0
    assert lines[1]["points"] == [
        {"x": 5.0, "y": 7.0, "z": 40.0},
        {"x": 2.0, "y": 20.5, "z": 1.5},
    ]  # to user 1
    # the same bytes orjson writes for those dicts (numbers formatted alike)
    want = orjson.dumps({**doc, "entities": [{**e} for e in doc["entities"]]})
    assert got == want


def test_the_users_are_a_point_cloud_coloured_by_state():
    ue, _, link = tick()
    msg = json.loads(orjson.dumps(foxglove.users_cloud(ue, link)))
    assert msg["timestamp"] == {"sec": 1, "nsec": 500_000_000} and msg["frame_id"] == "city"
    assert msg["point_stride"] == 20
    assert [(f["name"], f["offset"], f["type"]) for f in msg["fields"]] == [
        ("x", 0, 7), ("y", 4, 7), ("z", 8, 7),  # FLOAT32
        ("red", 12, 1), ("green", 13, 1), ("blue", 14, 1), ("alpha", 15, 1),  # UINT8
        ("id", 16, 5),  # UINT32
    ]  # fmt: skip
    pts = cloud_points(msg)
    assert pts["x"].tolist() == np.float32([1.25, 2.0, 3.1, 1e-7]).tolist()
    assert pts["y"].tolist() == [10.0, 20.5, 30.0, 40.0] and pts["z"].tolist() == [1.5] * 4
    assert pts["id"].tolist() == [0, 1, 2, 3]
    rgba8 = np.column_stack([pts[c] for c in ("red", "green", "blue", "alpha")]).tolist()
    assert rgba8 == [
        [217, 51, 191, 255],  # URLLC, rate: magenta (0.85, 0.20, 0.75) x 255, rounded
        [38, 102, 242, 255],  # eMBB, served: blue (0.15, 0.40, 0.95)
        [140, 140, 153, 255],  # eMBB, not served: grey (0.55, 0.55, 0.60)
        [230, 26, 26, 255],  # URLLC, unserved: red (0.90, 0.10, 0.10)
    ]


def test_no_users_no_links():
    ue, uav, link = tick()
    none = UeState(
        ue.time_ns, *(np.zeros(0, int) if k == 0 else () if k in (1, 7) else np.zeros(0) for k in range(8))
    )
    empty = LinkState(link.time_ns, *(np.zeros(0, int) if k < 2 else np.zeros(0) for k in range(9)))
    doc = json.loads(orjson.dumps(foxglove.scene_update(none, uav, empty, 60.0)))
    ents = {e["id"]: e for e in doc["entities"]}
    assert [line["points"] for line in ents["links"]["lines"]] == [[], []]
    cloud = json.loads(orjson.dumps(foxglove.users_cloud(none, empty)))
    assert cloud["data"] == "" and len(cloud_points(cloud)) == 0


def test_the_text_is_the_same_built_a_block_at_a_time(monkeypatch):
    ue, uav, link = tick()
    whole = orjson.dumps(foxglove.scene_update(ue, uav, link, 60.0))
    monkeypatch.setattr(foxglove, "BLOCK", 3)  # 4 users and 4 link ends: two blocks each
    assert orjson.dumps(foxglove.scene_update(ue, uav, link, 60.0)) == whole


def buildings_one_by_one(rec, cap_m):
    """The city's triangles and colours built building by building, as plain dicts."""
    from netsim.geometry import triangulate

    tops = [min(float(b[5]), cap_m) for b in rec.boxes]
    tallest = max(tops, default=1.0) or 1.0
    points, colors = [], []
    for foot, box, top, hs in zip(
        rec.footprints, rec.boxes, tops, rec.holes or ((),) * len(rec.boxes), strict=True
    ):
        faces = [[(x, y, top) for x, y in t] for t in triangulate(np.asarray(foot, float), hs).tolist()]
        for ring in (foot, *hs):
            ring = np.asarray(ring, float).tolist()
            for k, (x, y) in enumerate(ring):  # the lower triangle of every wall, then the upper
                u, v = ring[(k + 1) % len(ring)]
                faces.append([(x, y, float(box[2])), (u, v, float(box[2])), (u, v, top)])
            for k, (x, y) in enumerate(ring):
                u, v = ring[(k + 1) % len(ring)]
                faces.append([(x, y, float(box[2])), (u, v, top), (x, y, top)])
        g = 0.35 + 0.5 * top / tallest
        for face in faces:
            points += [{"x": x, "y": y, "z": z} for x, y, z in face]
            colors += [rgba(g, g, g + 0.05)] * 3
    return points, colors


@pytest.mark.parametrize("scenario", ["urban.toml", "oldtown.toml", "campus.toml", "planar.toml"])
def test_the_city_is_the_triangles_built_building_by_building(scenario):
    # boxes, GeoJSON footprints, courtyards (campus) and infinitely tall buildings (planar)
    from pathlib import Path

    from netsim.config import load_scenario
    from netsim.engine import build_world
    from netsim.record.records import BuildingsRecord

    root = Path(__file__).resolve().parents[2]
    c = build_world(load_scenario(root / "scenarios" / scenario).config).buildings
    rec = BuildingsRecord(0, c.bounding_boxes(), c.all_footprints(), c.all_holes())
    points, colors = buildings_one_by_one(rec, 120.0)
    tri = foxglove.buildings_update(rec, 120.0)["entities"][0]["triangles"][0]
    assert orjson.dumps(tri["points"]) == orjson.dumps(points)
    assert orjson.dumps(tri["colors"]) == orjson.dumps(colors)
