"""The Foxglove 3-D scene in a real log, checked against Foxglove's published definitions.

The oracle is the ``foxglove-schemas-protobuf`` package (Foxglove's own message definitions):
from its descriptors this file derives the JSON schema the way Foxglove's published JSON
schemas are made (every field required, repeated fields as arrays, time and duration as
``{sec, nsec}``, enums as their integer values), independently of netsim's own generator, and
every scene message read back by the stock ``mcap`` reader must validate against it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from cli_helpers import netsim
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.descriptor import Descriptor, FieldDescriptor
from log_helpers import cloud_points
from mcap.reader import make_reader

from netsim.config import load_scenario
from netsim.engine import build_world
from netsim.log import open_log

ROOT = Path(__file__).resolve().parents[2]
CAMPUS = ROOT / "scenarios" / "campus.toml"

_SCALARS = {
    FieldDescriptor.TYPE_DOUBLE: "number",
    FieldDescriptor.TYPE_FLOAT: "number",
    FieldDescriptor.TYPE_INT32: "integer",
    FieldDescriptor.TYPE_INT64: "integer",
    FieldDescriptor.TYPE_UINT32: "integer",
    FieldDescriptor.TYPE_UINT64: "integer",
    FieldDescriptor.TYPE_FIXED32: "integer",
    FieldDescriptor.TYPE_BOOL: "boolean",
    FieldDescriptor.TYPE_STRING: "string",
    FieldDescriptor.TYPE_BYTES: "string",
}


def published(desc: Descriptor) -> dict[str, Any]:
    """The JSON schema of a Foxglove message, from its published protobuf descriptor."""

    def one(f: FieldDescriptor) -> dict[str, Any]:
        if f.message_type is not None:
            name = f.message_type.full_name
            if name in ("google.protobuf.Timestamp", "google.protobuf.Duration"):
                time = {"type": "integer", "minimum": 0}
                return {
                    "type": "object",
                    "properties": {"sec": {"type": "integer"}, "nsec": time},
                    "required": ["sec", "nsec"],
                    "additionalProperties": False,
                }
            return published(f.message_type)
        if f.enum_type is not None:
            return {"type": "integer", "enum": [v.number for v in f.enum_type.values]}
        return {"type": _SCALARS[f.type]}

    def field(f: FieldDescriptor) -> dict[str, Any]:
        return {"type": "array", "items": one(f)} if f.is_repeated else one(f)

    return {
        "type": "object",
        "properties": {f.name: field(f) for f in desc.fields},
        "required": [f.name for f in desc.fields],
        "additionalProperties": False,
    }


@pytest.fixture(scope="module")
def campus_log(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fox") / "campus.mcap"
    r = netsim("run", str(CAMPUS), "--duration", "6", "--out", str(out), "-q")
    assert r.returncode == 0, r.stderr
    return out


SCHEMAS = {
    "/foxglove/buildings": "foxglove.SceneUpdate",
    "/foxglove/scene": "foxglove.SceneUpdate",
    "/foxglove/users": "foxglove.PointCloud",
}
DESCRIPTORS = {"foxglove.SceneUpdate": SceneUpdate.DESCRIPTOR, "foxglove.PointCloud": PointCloud.DESCRIPTOR}


def read(path: Path) -> tuple[dict[str, Any], dict[str, list[dict[str, Any]]]]:
    schemas: dict[str, Any] = {}
    msgs: dict[str, list[dict[str, Any]]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.topic.startswith("/foxglove/"):
                assert channel.message_encoding == "json" and schema is not None
                assert schema.encoding == "jsonschema" and schema.name == SCHEMAS[channel.topic]
                schemas[channel.topic] = json.loads(schema.data)
            msgs.setdefault(channel.topic, []).append(json.loads(message.data))
    return schemas, msgs


def test_every_scene_message_validates_against_foxglove_published_schema(campus_log):
    schemas, msgs = read(campus_log)
    assert set(schemas) == set(SCHEMAS)
    for topic in schemas:
        oracle = published(DESCRIPTORS[SCHEMAS[topic]])
        assert schemas[topic]["title"] == SCHEMAS[topic]
        for m in msgs[topic]:
            jsonschema.validate(m, oracle)
            jsonschema.validate(m, schemas[topic])  # the schema the file itself carries
    assert len(msgs["/foxglove/buildings"]) == 1
    assert len(msgs["/foxglove/scene"]) == len(msgs["/ue/state"])  # one scene per tick
    assert len(msgs["/foxglove/users"]) == len(msgs["/ue/state"])  # and one cloud of users


def test_the_scene_shows_what_the_records_say(campus_log):
    _, msgs = read(campus_log)
    colors = {"ok": (0.10, 0.70, 0.25), "rate": (0.85, 0.20, 0.75), "nlos": (1.00, 0.55, 0.00)}
    colors["unserved"] = (0.90, 0.10, 0.10)
    as8 = {k: [round(255 * c) for c in v] + [255] for k, v in colors.items()}
    served_blue, grey = [38, 102, 242, 255], [140, 140, 153, 255]  # (0.15, 0.40, 0.95), (0.55, 0.55, 0.60)
    for scene, cloud, ue, uav, link in zip(
        msgs["/foxglove/scene"],
        msgs["/foxglove/users"],
        msgs["/ue/state"],
        msgs["/uav/state"],
        msgs["/link/state"],
        strict=True,
    ):
        ents = {e["id"]: e for e in scene["entities"]}
        stamp = {"sec": ue["time_ns"] // 10**9, "nsec": ue["time_ns"] % 10**9}
        assert ents["uavs"]["timestamp"] == cloud["timestamp"] == stamp
        assert cloud["frame_id"] == "city"
        users = cloud_points(cloud)
        assert users["id"].tolist() == ue["id"]
        for axis in "xyz":
            assert users[axis].tolist() == np.float32(ue[axis]).tolist()
        served = set(link["ue"])
        rgba = np.column_stack([users[c] for c in ("red", "green", "blue", "alpha")]).tolist()
        for i, (c, state) in enumerate(zip(rgba, ue["outage"], strict=True)):
            # URLLC: by state; eMBB: blue served, grey not
            assert c == as8[state] if state in colors else c == (served_blue if i in served else grey)
        los_line, nlos_line = ents["links"]["lines"]
        assert los_line["color"] == {"r": 0.20, "g": 0.85, "b": 0.30, "a": 0.9}
        assert nlos_line["color"] == {"r": 0.60, "g": 0.60, "b": 0.60, "a": 0.9}
        for line, want in ((los_line, True), (nlos_line, False)):
            pairs = [
                (i, j) for i, j, v in zip(link["ue"], link["uav"], link["los"], strict=True) if v == want
            ]
            segs = line["points"]
            assert len(segs) == 2 * len(pairs)
            for k, (i, j) in enumerate(pairs):
                assert segs[2 * k] == {"x": uav["x"][j], "y": uav["y"][j], "z": uav["z"][j]}
                assert segs[2 * k + 1] == {"x": ue["x"][i], "y": ue["y"][i], "z": ue["z"][i]}
        assert len(ents["uavs"]["cubes"]) == len(uav["id"])
        disks = ents["coverage"]["cylinders"]
        assert len(disks) == uav["mode"].count("air")


def test_the_city_is_every_footprint_extruded(campus_log):
    """A roof of n + m − 2 + 2h triangles for an n-corner footprint with h courtyards of m
    corners in all (Euler), and two per wall, the courtyards' walls too, from the building's
    base to its top: the triangle list covers exactly the city's boxes."""
    _, msgs = read(campus_log)
    tri = msgs["/foxglove/buildings"][0]["entities"][0]["triangles"][0]
    pts = np.array([[p["x"], p["y"], p["z"]] for p in tri["points"]])
    city = msgs["/world/buildings"][0]
    corners = [len(f) for f in city["footprints"]]
    yards = [(len(hs), sum(len(r) for r in hs)) for hs in city["holes"]]
    assert sum(h for h, _ in yards) == 1  # the campus's courtyard block
    want = sum((n + m - 2 + 2 * h) + 2 * (n + m) for n, (h, m) in zip(corners, yards, strict=True))
    assert len(pts) == 3 * want
    assert len(tri["colors"]) == len(pts)
    boxes = np.array(city["boxes"], dtype=float)
    assert np.allclose(pts.min(axis=0), boxes[:, :3].min(axis=0))
    assert np.allclose(pts.max(axis=0), boxes[:, 3:].max(axis=0))
    city_built = build_world(load_scenario(CAMPUS).config).buildings
    assert len(city_built.footprints) == len(corners)
    assert set(np.unique(pts[:, 2])) == {0.0, *city_built.footprint_heights.tolist()}


def test_the_scene_can_be_left_out_and_netsim_reads_its_own_topics_only(tmp_path, campus_log):
    out = tmp_path / "plain.mcap"
    r = netsim("run", str(CAMPUS), "--duration", "6", "--out", str(out), "-q", "--set", "log.foxglove=false")
    assert r.returncode == 0, r.stderr
    _, msgs = read(out)
    assert not any(t.startswith("/foxglove/") for t in msgs)
    run = open_log(campus_log)
    assert not any(t.startswith("/foxglove/") for t in run.messages)
