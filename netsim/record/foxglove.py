"""The run as a Foxglove 3-D scene: ``foxglove.SceneUpdate`` and ``foxglove.PointCloud``
messages, JSON-encoded.

Three channels of the log carry it (docs/log-format.md#foxglove): ``/foxglove/buildings`` once
at t = 0 (the city as one triangle list, shaded by height), ``/foxglove/scene`` every tick
(UAVs, serving links, coverage disks of radius R) and ``/foxglove/users`` every tick (the
users as one ``foxglove.PointCloud``, coloured by class and URLLC state: 20 bytes a user,
where a sphere apiece took 230 bytes of JSON and most of the log's time in a city of 20,000).
Foxglove's 3-D panel recognises them by their schema's title, ``foxglove.SceneUpdate`` and
``foxglove.PointCloud``, and draws them as they are: no extension, no layout to install.

The JSON schema written into the log is generated here from :data:`MESSAGES`, the message
definitions Foxglove publishes (every field required, as in its own JSON schemas; time and
duration as ``{sec, nsec}``; enums as integers). The tests check every message against the
published definitions of the ``foxglove-schemas-protobuf`` package.
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np
import orjson

from netsim.record.records import BuildingsRecord, LinkState, UavState, UeState

SCHEMA_NAME = "foxglove.SceneUpdate"
CLOUD_SCHEMA_NAME = "foxglove.PointCloud"
BUILDINGS_TOPIC = "/foxglove/buildings"
SCENE_TOPIC = "/foxglove/scene"
USERS_TOPIC = "/foxglove/users"
FRAME = "city"  # one frame: the scenario's metres, z up

_VEC = [("x", "number"), ("y", "number"), ("z", "number")]
# type -> its fields, as Foxglove defines them: "[T]" a list of T, "enum:a,b" an enum, "uint32"
# an integer of at least 0
MESSAGES: dict[str, list[tuple[str, str]]] = {
    "foxglove.SceneUpdate": [
        ("deletions", "[foxglove.SceneEntityDeletion]"),
        ("entities", "[foxglove.SceneEntity]"),
    ],
    "foxglove.SceneEntityDeletion": [("timestamp", "time"), ("type", "enum:0,1"), ("id", "string")],
    "foxglove.SceneEntity": [
        ("timestamp", "time"),
        ("frame_id", "string"),
        ("id", "string"),
        ("lifetime", "duration"),
        ("frame_locked", "boolean"),
        ("metadata", "[foxglove.KeyValuePair]"),
        ("arrows", "[foxglove.ArrowPrimitive]"),
        ("cubes", "[foxglove.CubePrimitive]"),
        ("spheres", "[foxglove.SpherePrimitive]"),
        ("cylinders", "[foxglove.CylinderPrimitive]"),
        ("lines", "[foxglove.LinePrimitive]"),
        ("triangles", "[foxglove.TriangleListPrimitive]"),
        ("texts", "[foxglove.TextPrimitive]"),
        ("models", "[foxglove.ModelPrimitive]"),
    ],
    "foxglove.KeyValuePair": [("key", "string"), ("value", "string")],
    "foxglove.Pose": [("position", "foxglove.Vector3"), ("orientation", "foxglove.Quaternion")],
    "foxglove.Vector3": _VEC,
    "foxglove.Point3": _VEC,
    "foxglove.Quaternion": [*_VEC, ("w", "number")],
    "foxglove.Color": [("r", "number"), ("g", "number"), ("b", "number"), ("a", "number")],
    "foxglove.ArrowPrimitive": [
        ("pose", "foxglove.Pose"),
        ("shaft_length", "number"),
        ("shaft_diameter", "number"),
        ("head_length", "number"),
        ("head_diameter", "number"),
        ("color", "foxglove.Color"),
    ],
    "foxglove.CubePrimitive": [
        ("pose", "foxglove.Pose"),
        ("size", "foxglove.Vector3"),
        ("color", "foxglove.Color"),
    ],
    "foxglove.SpherePrimitive": [
        ("pose", "foxglove.Pose"),
        ("size", "foxglove.Vector3"),
        ("color", "foxglove.Color"),
    ],
    "foxglove.CylinderPrimitive": [
        ("pose", "foxglove.Pose"),
        ("size", "foxglove.Vector3"),
        ("bottom_scale", "number"),
        ("top_scale", "number"),
        ("color", "foxglove.Color"),
    ],
    "foxglove.LinePrimitive": [
        ("type", "enum:0,1,2"),  # LINE_STRIP, LINE_LOOP, LINE_LIST
        ("pose", "foxglove.Pose"),
        ("thickness", "number"),
        ("scale_invariant", "boolean"),
        ("points", "[foxglove.Point3]"),
        ("color", "foxglove.Color"),
        ("colors", "[foxglove.Color]"),
        ("indices", "[uint32]"),
    ],
    "foxglove.TriangleListPrimitive": [
        ("pose", "foxglove.Pose"),
        ("points", "[foxglove.Point3]"),
        ("color", "foxglove.Color"),
        ("colors", "[foxglove.Color]"),
        ("indices", "[uint32]"),
    ],
    "foxglove.TextPrimitive": [
        ("pose", "foxglove.Pose"),
        ("billboard", "boolean"),
        ("font_size", "number"),
        ("scale_invariant", "boolean"),
        ("color", "foxglove.Color"),
        ("text", "string"),
    ],
    "foxglove.ModelPrimitive": [
        ("pose", "foxglove.Pose"),
        ("scale", "foxglove.Vector3"),
        ("color", "foxglove.Color"),
        ("override_color", "boolean"),
        ("url", "string"),
        ("media_type", "string"),
        ("data", "bytes"),
    ],
    "foxglove.PointCloud": [
        ("timestamp", "time"),
        ("frame_id", "string"),
        ("pose", "foxglove.Pose"),
        ("point_stride", "uint32"),
        ("fields", "[foxglove.PackedElementField]"),
        ("data", "bytes"),
    ],
    # type: Foxglove's NumericType, UNKNOWN 0, UINT8 1, INT8 2, UINT16 3, INT16 4, UINT32 5,
    # INT32 6, FLOAT32 7, FLOAT64 8
    "foxglove.PackedElementField": [
        ("name", "string"),
        ("offset", "uint32"),
        ("type", "enum:0,1,2,3,4,5,6,7,8"),
    ],
}


def _field_schema(kind: str) -> dict[str, Any]:
    if kind.startswith("["):
        return {"type": "array", "items": _field_schema(kind[1:-1])}
    if kind.startswith("enum:"):
        return {"type": "integer", "enum": [int(v) for v in kind[5:].split(",")]}
    if kind in ("time", "duration"):
        sec: dict[str, Any] = {"type": "integer"} | ({"minimum": 0} if kind == "time" else {})
        nsec = {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        return {"type": "object", "title": kind, "properties": {"sec": sec, "nsec": nsec}}
    if kind == "uint32":  # protobuf's fixed32 / uint32, as Foxglove's JSON schemas have them
        return {"type": "integer", "minimum": 0}
    if kind == "bytes":
        return {"type": "string", "contentEncoding": "base64"}
    if kind in MESSAGES:
        return message_schema(kind)
    return {"type": kind}  # number, integer, string, boolean


def message_schema(name: str = SCHEMA_NAME) -> dict[str, Any]:
    """The JSON schema of one of :data:`MESSAGES` (every field required, no other field)."""
    fields = MESSAGES[name]
    return {
        "title": name,
        "type": "object",
        "properties": {f: _field_schema(kind) for f, kind in fields},
        "required": [f for f, _ in fields],
        "additionalProperties": False,
    }


def _color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


URLLC_COLORS = {  # a URLLC user by its state at the tick
    "ok": _color(0.10, 0.70, 0.25),  # green: covered
    "rate": _color(0.85, 0.20, 0.75),  # magenta: LoS, but below R_req
    "nlos": _color(1.00, 0.55, 0.00),  # orange: served over a blocked link
    "unserved": _color(0.90, 0.10, 0.10),  # red: no UAV in range, or no antenna
}
EMBB_SERVED = _color(0.15, 0.40, 0.95)  # blue
EMBB_UNSERVED = _color(0.55, 0.55, 0.60)  # grey
MODE_COLORS = {
    "air": _color(0.98, 0.80, 0.10),
    "returning": _color(0.95, 0.45, 0.10),
    "outbound": _color(0.30, 0.80, 0.90),
    "landed": _color(0.50, 0.50, 0.50),
    "lost": _color(0.10, 0.10, 0.10),
}
LOS_LINK = _color(0.20, 0.85, 0.30, 0.9)
NLOS_LINK = _color(0.60, 0.60, 0.60, 0.9)
COVERAGE = _color(0.98, 0.80, 0.10, 0.12)  # the disk of radius R, seen through
WHITE = _color(1.0, 1.0, 1.0)
UAV_SIZE = {"x": 8.0, "y": 8.0, "z": 2.0}
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY}
# a user's colour by code: a URLLC state's index, or -2 (eMBB, unserved), -1 (served); as the
# point cloud's 8-bit red, green, blue, alpha
_COLOR_CODE = {**{state: k for k, state in enumerate(URLLC_COLORS)}, "embb": -2}
_RGBA8_BY_CODE = np.array(
    [[round(255 * c[k]) for k in "rgba"] for c in (*URLLC_COLORS.values(), EMBB_UNSERVED, EMBB_SERVED)],
    dtype=np.uint8,
)
# a user in the point cloud: position (float32, m), colour (uint8 each; Foxglove's 3D panel
# colours a cloud with red, green, blue and alpha fields by them), the user's id (uint32)
_USER_LAYOUT = (
    ("x", "<f4"),
    ("y", "<f4"),
    ("z", "<f4"),
    ("red", "u1"),
    ("green", "u1"),
    ("blue", "u1"),
    ("alpha", "u1"),
    ("id", "<u4"),
)
USER_POINT = np.dtype(list(_USER_LAYOUT))  # packed: 20 bytes
_NUMERIC_TYPE = {"u1": 1, "u4": 5, "f4": 7}  # Foxglove's NumericType: UINT8, UINT32, FLOAT32
_OFFSETS: Any = USER_POINT.fields
_USER_FIELDS = [
    {"name": name, "offset": _OFFSETS[name][1], "type": _NUMERIC_TYPE[kind.lstrip("<")]}
    for name, kind in _USER_LAYOUT
]


def _time(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _entity(t_ns: int, ident: str, **primitives: list[Any] | orjson.Fragment) -> dict[str, Any]:
    out: dict[str, Any] = {
        "timestamp": _time(t_ns),
        "frame_id": FRAME,
        "id": ident,
        "lifetime": {"sec": 0, "nsec": 0},  # until the next update replaces it
        "frame_locked": False,
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        out[kind] = primitives.get(kind, [])
    return out


def _pose(x: float, y: float, z: float) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": _IDENTITY}


def _numbers(values: np.ndarray) -> list[bytes]:
    """Each number as orjson writes it (the bytes a dict holding it would get)."""
    return orjson.dumps(values.tolist())[1:-1].split(b",") if len(values) else []


BLOCK = 50_000  # objects whose text is built at a time (the city's 2 million corners too)


def _objects(parts: list[bytes | np.ndarray]) -> orjson.Fragment:
    """A JSON array of n objects, each the concatenation of ``parts``: a constant piece of
    text, n numbers (each as orjson writes it) or n pieces of text (an object array). The same
    bytes as orjson's for the list of dicts, at a fraction of the cost of building those dicts
    (20,000 users a tick); built BLOCK objects at a time, so the pieces never outweigh the text."""
    n = next((len(p) for p in parts if isinstance(p, np.ndarray)), 0)
    if n == 0:
        return orjson.Fragment(b"[]")
    width = len(parts) + 1
    blocks = []
    for lo in range(0, n, BLOCK):
        m = min(n, lo + BLOCK) - lo
        pieces: list[bytes] = [b","] * (width * m)
        for k, part in enumerate(parts):
            if isinstance(part, bytes):
                pieces[k::width] = [part] * m
            elif part.dtype == object:
                pieces[k::width] = part[lo : lo + m].tolist()
            else:
                pieces[k::width] = _numbers(part[lo : lo + m])
        blocks.append(b"".join(pieces[:-1]))
    return orjson.Fragment(b"[" + b",".join(blocks) + b"]")


def _points(xyz: np.ndarray) -> orjson.Fragment:
    """foxglove.Point3 for each row of ``xyz`` (n, 3), as JSON."""
    p = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    return _objects([b'{"x":', p[:, 0], b',"y":', p[:, 1], b',"z":', p[:, 2], b"}"])


def _colors(rgba: np.ndarray) -> orjson.Fragment:
    """foxglove.Color for each row of ``rgba`` (n, 4), as JSON."""
    c = np.asarray(rgba, dtype=np.float64).reshape(-1, 4)
    return _objects([b'{"r":', c[:, 0], b',"g":', c[:, 1], b',"b":', c[:, 2], b',"a":', c[:, 3], b"}"])


def buildings_update(rec: BuildingsRecord, cap_m: float) -> dict[str, Any]:
    """The city as one triangle list (roofs and walls of every footprint), each building
    shaded by its height; an infinitely tall building (the planar reading) is drawn ``cap_m``
    tall. Per building: its roof's triangles, then for each of its rings (the outline, then
    the courtyards) the lower and then the upper triangle of every wall."""
    from netsim.geometry.polygons import triangulate_many

    n = len(rec.footprints)
    boxes = np.asarray(rec.boxes, dtype=np.float64).reshape(-1, 6)
    tops = np.minimum(boxes[:, 5], cap_m)
    tallest = (float(tops.max()) if n else 1.0) or 1.0
    holes = rec.holes or ((),) * n
    rings = [np.asarray(f, dtype=np.float64) for f in rec.footprints]
    roof, roof_of = triangulate_many(rings, holes)  # counter-clockwise, courtyards left open
    walls = [
        np.asarray(w, dtype=np.float64).reshape(-1, 2)
        for f, hs in zip(rings, holes, strict=True)
        for w in (f, *hs)
    ]
    per_ring = np.array([1 + len(hs) for hs in holes], dtype=np.int64)
    ring_of = np.repeat(np.arange(n), per_ring)  # each ring's building and its rank in it
    rank = np.arange(len(ring_of)) - np.repeat(np.cumsum(per_ring) - per_ring, per_ring)
    size = np.array([len(w) for w in walls], dtype=np.int64)
    a = np.concatenate(walls) if walls else np.zeros((0, 2))
    nxt = np.arange(len(a)) + 1  # each corner's next along its ring, the last back to the first
    ends = np.cumsum(size)
    nxt[ends[size > 0] - 1] = (ends - size)[size > 0]
    b, owner = a[nxt], np.repeat(ring_of, size)
    lo, hi = boxes[owner, 2][:, None], tops[owner][:, None]
    pa, pb, qa, qb = np.hstack([a, lo]), np.hstack([b, lo]), np.hstack([a, hi]), np.hstack([b, hi])
    section = np.repeat(rank, size)
    faces = np.concatenate(
        [
            np.concatenate([roof, np.repeat(tops[roof_of], 3).reshape(-1, 3, 1)], axis=2),
            np.stack([pa, pb, qb], axis=1),
            np.stack([pa, qb, qa], axis=1),
        ]
    )
    building = np.concatenate([roof_of, owner, owner])
    key = np.concatenate([np.zeros(len(roof), np.int64), 1 + 2 * section, 2 + 2 * section])
    order = np.lexsort((np.arange(len(faces)), key, building))
    points = faces[order].reshape(-1, 3)
    g = 0.35 + 0.5 * tops / tallest  # taller is lighter
    shade = np.column_stack([g, g, g + 0.05, np.ones(n)])
    colors = np.repeat(shade[building[order]], 3, axis=0)
    tri = {
        "pose": _ORIGIN,
        "points": _points(points),
        "color": _color(0.6, 0.6, 0.65),
        "colors": _colors(colors),
        "indices": [],
    }
    return {"deletions": [], "entities": [_entity(rec.time_ns, "buildings", triangles=[tri])]}


def user_codes(ue: UeState, link: LinkState) -> np.ndarray:
    """Each user's colour code (see ``_RGBA8_BY_CODE``): URLLC by state, eMBB by served or not."""
    served = np.zeros(len(ue.id), dtype=bool)
    served[link.ue] = True
    code = np.fromiter(map(_COLOR_CODE.__getitem__, ue.outage), np.int64, len(ue.outage))
    embb = code < 0
    code[embb] += served[embb]  # an eMBB user: -2 unserved, -1 served
    return code


def users_cloud(ue: UeState, link: LinkState) -> dict[str, Any]:
    """One tick's users as a ``foxglove.PointCloud``: a :data:`USER_POINT` per user, in the
    records' order, the bytes base64 in JSON (as Foxglove's JSON schemas have bytes)."""
    points = np.empty(len(ue.id), dtype=USER_POINT)
    points["x"], points["y"], points["z"] = ue.x, ue.y, ue.z
    rgba = _RGBA8_BY_CODE[user_codes(ue, link)]
    for k, name in enumerate(("red", "green", "blue", "alpha")):
        points[name] = rgba[:, k]
    points["id"] = ue.id
    return {
        "timestamp": _time(ue.time_ns),
        "frame_id": FRAME,
        "pose": _ORIGIN,
        "point_stride": USER_POINT.itemsize,
        "fields": _USER_FIELDS,
        "data": orjson.Fragment(b'"' + base64.b64encode(points.tobytes()) + b'"'),
    }


def scene_update(ue: UeState, uav: UavState, link: LinkState, radius_m: float) -> dict[str, Any]:
    """One tick: UAVs (boxes coloured by mode, labelled with their load), serving links (a
    line list for the LoS links, green, and one for the NLoS links, grey) and each in-service
    UAV's coverage disk of radius R on the ground. The users are :func:`users_cloud`."""
    t = ue.time_ns
    ground = float(ue.z[0]) if len(ue.z) else 0.0
    disk = {"x": 2.0 * radius_m, "y": 2.0 * radius_m, "z": 0.2}
    cubes, texts, disks = [], [], []
    for j, x, y, z, mode, n, cap in zip(
        uav.id.tolist(),
        uav.x.tolist(),
        uav.y.tolist(),
        uav.z.tolist(),
        uav.mode,
        uav.served.tolist(),
        uav.capacity.tolist(),
        strict=True,
    ):
        cubes.append({"pose": _pose(x, y, z), "size": UAV_SIZE, "color": MODE_COLORS[mode]})
        label = f"UAV {j} · {n}/{cap}" + ("" if mode == "air" else f" · {mode}")
        texts.append(
            {
                "pose": _pose(x, y, z + 6.0),
                "billboard": True,
                "font_size": 14.0,
                "scale_invariant": True,
                "color": WHITE,
                "text": label,
            }
        )
        if mode == "air":
            disks.append(
                {
                    "pose": _pose(x, y, ground),
                    "size": disk,
                    "bottom_scale": 1.0,
                    "top_scale": 1.0,
                    "color": COVERAGE,
                }
            )
    row = np.searchsorted(uav.id, link.uav)  # ids are 0..K-1 in order
    lines = []
    for los, color in ((True, LOS_LINK), (False, NLOS_LINK)):
        k = np.flatnonzero(link.los == los)
        ends = np.empty((2 * len(k), 3))
        ends[0::2] = np.column_stack([uav.x[row[k]], uav.y[row[k]], uav.z[row[k]]])
        ends[1::2] = np.column_stack([ue.x[link.ue[k]], ue.y[link.ue[k]], ue.z[link.ue[k]]])
        lines.append(
            {
                "type": 2,  # LINE_LIST: one segment per served user
                "pose": _ORIGIN,
                "thickness": 1.5,
                "scale_invariant": True,
                "points": _points(ends),
                "color": color,
                "colors": [],
                "indices": [],
            }
        )
    return {
        "deletions": [],
        "entities": [
            _entity(t, "uavs", cubes=cubes, texts=texts),
            _entity(t, "links", lines=lines),
            _entity(t, "coverage", cylinders=disks),
        ],
    }


class SceneBuilder:
    """Turns the engine's records into scene messages: :meth:`take` returns the (topic,
    message) pairs to write, if the record completes any (the buildings; a tick's scene and
    users, once its links are known)."""

    def __init__(self, radius_m: float, cap_m: float) -> None:
        self.radius_m = radius_m
        self.cap_m = cap_m
        self.ue: UeState | None = None
        self.uav: UavState | None = None

    def take(self, record: Any) -> list[tuple[str, dict[str, Any]]]:
        if isinstance(record, BuildingsRecord):
            return [(BUILDINGS_TOPIC, buildings_update(record, self.cap_m))]
        if isinstance(record, UeState):
            self.ue = record
        elif isinstance(record, UavState):
            self.uav = record
        elif isinstance(record, LinkState) and self.ue is not None and self.uav is not None:
            if self.ue.time_ns == record.time_ns == self.uav.time_ns:
                return [
                    (SCENE_TOPIC, scene_update(self.ue, self.uav, record, self.radius_m)),
                    (USERS_TOPIC, users_cloud(self.ue, record)),
                ]
        return []
