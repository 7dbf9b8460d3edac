"""A city as a Mitsuba 3 scene for Sionna RT: triangle meshes in PLY files, grouped by
radio material, and the XML that binds them (``netsim export-scene``; docs/inputs.md).

Every building is an extruded footprint: one quad (two triangles) per edge of each ring
(outer and courtyard), facing out of the solid, and its roof, the footprint less its holes
triangulated (facing up). Walls of a building at least ``glass_above_m`` tall are glass,
others concrete; roofs are metal; the ground is a concrete plane under the whole region.
These three are ITU-R P.2040 materials that Sionna RT defines at 73 GHz (ITU's brick and
marble stop at 10 and 60 GHz, its ground types at 10 GHz). Frame: x east, y north, z up, in
metres: the region's, as netsim uses it, and Sionna RT's z-up.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from xml.sax.saxutils import quoteattr

import numpy as np
from numpy.typing import NDArray

from netsim.geometry.polygons import normalise_polygon, triangulate
from netsim.world.buildings import Buildings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MATERIALS = ("concrete", "glass", "metal")
ITU_GHZ = (1.0, 100.0)  # where ITU-R P.2040 (and Sionna RT) defines concrete and metal; glass from 0.1
THICKNESS_M = {"concrete": 0.2, "glass": 0.01, "metal": 0.01}  # of each slab: ITU's ε, σ per metre
GLASS_ABOVE_M = 40.0


@dataclass(frozen=True)
class Mesh:
    """Triangles of one material: vertices (V, 3) and faces (F, 3) into them."""

    vertices: FloatArray
    faces: IntArray

    @property
    def triangles(self) -> FloatArray:
        """(F, 3, 3): each face's three corners."""
        return self.vertices[self.faces]


def _walls(ring: FloatArray, z0: float, z1: float) -> FloatArray:
    """Two triangles per edge of a ring, normals to the right of the edge (outward for a
    counter-clockwise outer ring and for a clockwise hole)."""
    p, q = ring, np.roll(ring, -1, axis=0)
    lo_p, lo_q = np.column_stack([p, np.full(len(p), z0)]), np.column_stack([q, np.full(len(q), z0)])
    hi_p, hi_q = np.column_stack([p, np.full(len(p), z1)]), np.column_stack([q, np.full(len(q), z1)])
    first = np.stack([lo_p, lo_q, hi_q], axis=1)
    second = np.stack([lo_p, hi_q, hi_p], axis=1)
    return np.concatenate([first, second])


def _roof(outer: FloatArray, holes: tuple[FloatArray, ...], z: float) -> FloatArray:
    tri = triangulate(outer, holes)
    return np.concatenate([tri, np.full((len(tri), 3, 1), z)], axis=2)


def city_triangles(city: Buildings, glass_above_m: float = GLASS_ABOVE_M) -> dict[str, FloatArray]:
    """Every building's walls and roof as (T, 3, 3) triangles per material."""
    parts: dict[str, list[FloatArray]] = {m: [] for m in MATERIALS}
    lows = [float(b[2]) for b in city.boxes] + [0.0] * len(city.footprints)
    highs = [float(b[5]) for b in city.boxes] + [float(h) for h in city.footprint_heights]
    for outer, holes, z0, z1 in zip(city.all_footprints(), city.all_holes(), lows, highs, strict=True):
        ring = normalise_polygon(np.asarray(outer, dtype=np.float64))  # counter-clockwise
        inner = tuple(normalise_polygon(np.asarray(h, dtype=np.float64))[::-1] for h in holes)  # clockwise
        wall = "glass" if z1 >= glass_above_m else "concrete"
        parts[wall] += [_walls(ring, z0, z1), *(_walls(h, z0, z1) for h in inner)]
        parts["metal"].append(_roof(ring, inner, z1))
    return {m: np.concatenate(v) if v else np.zeros((0, 3, 3)) for m, v in parts.items()}


def ground_triangles(size_m: tuple[float, float]) -> FloatArray:
    w, h = size_m
    a, b, c, d = (0.0, 0.0, 0.0), (w, 0.0, 0.0), (w, h, 0.0), (0.0, h, 0.0)
    return np.array([[a, b, c], [a, c, d]])


def mesh_of(triangles: FloatArray) -> Mesh:
    """Shared corners merged (exactly equal ones), so that the PLY is a connected mesh."""
    corners = triangles.reshape(-1, 3)
    vertices, inverse = np.unique(corners, axis=0, return_inverse=True)
    return Mesh(vertices, inverse.reshape(-1, 3).astype(np.int64))


def ply_bytes(mesh: Mesh) -> bytes:
    """Binary little-endian PLY: float32 x, y, z per vertex; a uchar count and int32 indices
    per face (what Mitsuba's PLY loader and Blender read)."""
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment netsim export-scene\n"
        f"element vertex {len(mesh.vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {len(mesh.faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode("ascii")
    verts = np.ascontiguousarray(mesh.vertices, dtype="<f4").tobytes()
    faces = np.zeros(len(mesh.faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
    faces["n"] = 3
    faces["v"] = mesh.faces
    return header + verts + faces.tobytes()


def read_ply(data: bytes) -> Mesh:
    """The meshes :func:`ply_bytes` writes (binary little-endian, triangles), read back."""
    end = data.index(b"end_header\n") + len(b"end_header\n")
    counts = {}
    for row in data[:end].decode("ascii").splitlines():
        parts = row.split()
        if parts[:1] == ["element"]:
            counts[parts[1]] = int(parts[2])
    nv, nf = counts["vertex"], counts["face"]
    verts = np.frombuffer(data, dtype="<f4", count=3 * nv, offset=end).reshape(nv, 3)
    rec = np.frombuffer(data, dtype=[("n", "u1"), ("v", "<i4", (3,))], count=nf, offset=end + 12 * nv)
    if np.any(rec["n"] != 3):
        raise ValueError("not a triangle mesh")
    return Mesh(verts.astype(np.float64), rec["v"].astype(np.int64))


def scene_xml(shapes: dict[str, str]) -> str:
    """The Mitsuba 3 scene: one ``itu-radio-material`` BSDF per material and one PLY shape per
    mesh file (``shapes``: mesh name → (material, file))."""
    used = sorted({m.split(":")[0] for m in shapes.values()})
    lines = [
        '<scene version="2.1.0">',
        "    <!-- written by netsim export-scene; x east, y north, z up, metres -->",
    ]
    for m in used:
        lines += [
            f'    <bsdf type="itu-radio-material" id={quoteattr("mat-itu_" + m)}>',
            f'        <string name="type" value={quoteattr(m)}/>',
            f'        <float name="thickness" value="{THICKNESS_M[m]}"/>',
            "    </bsdf>",
        ]
    for name, spec in shapes.items():
        material, path = spec.split(":", 1)
        lines += [
            f'    <shape type="ply" id={quoteattr("mesh-" + name)}>',
            f'        <string name="filename" value={quoteattr(path)}/>',
            '        <boolean name="face_normals" value="true"/>',
            f'        <ref id={quoteattr("mat-itu_" + material)} name="bsdf"/>',
            "    </shape>",
        ]
    lines.append("</scene>")
    return "\n".join(lines) + "\n"


def scene_files(city: Buildings, glass_above_m: float = GLASS_ABOVE_M) -> dict[str, bytes]:
    """Every file of the scene, by its path inside the scene folder."""
    files: dict[str, bytes] = {}
    shapes: dict[str, str] = {}
    tris = city_triangles(city, glass_above_m)
    for material in MATERIALS:
        if len(tris[material]):
            part = "roofs" if material == "metal" else f"walls-{material}"
            files[f"meshes/{part}.ply"] = ply_bytes(mesh_of(tris[material]))
            shapes[part] = f"{material}:meshes/{part}.ply"
    files["meshes/ground.ply"] = ply_bytes(mesh_of(ground_triangles(city.size_m)))
    shapes["ground"] = "concrete:meshes/ground.ply"
    files["scene.xml"] = scene_xml(shapes).encode()
    return files


def positions_json(
    times_s: FloatArray, uavs: FloatArray, users: FloatArray, frequency_ghz: float, source: str
) -> bytes:
    """UAV and user positions, (T, K, 3) and (T, N, 3), at each time: transmitters and
    receivers for Sionna RT in the scene's frame."""
    doc = {
        "frame": "x east, y north, z up, metres (the scene's)",
        "source": source,
        "frequency_hz": frequency_ghz * 1e9,
        "times_s": [float(t) for t in times_s],
        "uavs": np.round(uavs, 6).tolist(),
        "users": np.round(users, 6).tolist(),
    }
    return json.dumps(doc, separators=(",", ":")).encode()


def scene_file(rel: str) -> bool:
    """Whether a path inside a scene folder is one :func:`scene_files` writes (a folder may be
    replaced only if it holds nothing else)."""
    return rel in ("scene.xml", "positions.json") or (rel.startswith("meshes/") and rel.endswith(".ply"))


def sionna_frequency_caveat(frequency_ghz: float) -> str | None:
    lo, hi = ITU_GHZ
    if lo <= frequency_ghz <= hi:
        return None
    return (
        f"radio.frequency_ghz = {frequency_ghz:g}: the scene's ITU materials are defined at "
        f"{lo:g}–{hi:g} GHz; Sionna RT refuses to evaluate them at this frequency"
    )
