"""``netsim export-scene --sionna``: the PLY meshes parse, their triangles and bounds are the
city's, and ray–triangle LoS over the exported meshes (Möller–Trumbore, plain numpy, written
here) agrees with netsim's own LoS on 10,000 random links; Sionna RT's LoS where it is
installed (``tests/integration/test_sionna.py``)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely

from netsim.config import load_scenario
from netsim.engine import build_world
from netsim.world import line_of_sight
from netsim.world.sionna import read_ply
from tests.cli_helpers import ROOT
from tests.cli_helpers import netsim_here as netsim


def export(tmp_path, scenario, *extra):
    out = tmp_path / "scene"
    r = netsim("export-scene", str(ROOT / "scenarios" / scenario), "--sionna", str(out), *extra)
    assert r.returncode == 0, r.stderr
    return out


def meshes(folder):
    """Every shape of scene.xml: its material type and its mesh read from the PLY bytes."""
    root = ET.parse(folder / "scene.xml").getroot()
    kinds = {b.get("id"): b.find("string[@name='type']").get("value") for b in root.iter("bsdf")}
    assert all(b.get("type") == "itu-radio-material" for b in root.iter("bsdf"))
    out = {}
    for shape in root.iter("shape"):
        assert shape.get("type") == "ply"
        path = shape.find("string[@name='filename']").get("value")
        out[shape.get("id")] = (kinds[shape.find("ref").get("id")], read_ply((folder / path).read_bytes()))
    return out


def city(scenario):
    return build_world(load_scenario(ROOT / "scenarios" / scenario).config).buildings


def shapely_city(c):
    return [
        (shapely.Polygon(np.asarray(p), [np.asarray(h) for h in hs]), lo, hi)
        for p, hs, lo, hi in zip(
            c.all_footprints(),
            c.all_holes(),
            [b[2] for b in c.boxes] + [0.0] * len(c.footprints),
            [b[5] for b in c.boxes] + list(c.footprint_heights),
            strict=True,
        )
    ]


@pytest.mark.parametrize("scenario", ["urban.toml", "oldtown.toml", "campus.toml"])
def test_the_meshes_are_the_city(tmp_path, scenario):
    folder = export(tmp_path, scenario, "--glass-above-m", "20")
    shapes = meshes(folder)
    c = city(scenario)
    polys = shapely_city(c)
    assert {kind for kind, _ in shapes.values()} <= {"concrete", "glass", "metal"}  # ITU at 73 GHz
    tri = {name: m.triangles for name, (_, m) in shapes.items()}
    # roofs: the footprints less their courtyards, by area (shapely's, not the exporter's)
    area = (
        0.5
        * np.abs(
            np.cross(*(tri["mesh-roofs"][:, 1:] - tri["mesh-roofs"][:, :1]).transpose(1, 0, 2))[:, 2]
        ).sum()
    )
    assert area == pytest.approx(sum(p.area for p, _, _ in polys), rel=1e-6)
    # walls: two triangles per ring edge; their area is the perimeter times the height
    walls = np.concatenate([tri[k] for k in tri if k.startswith("mesh-walls")])
    edges = sum(len(p.exterior.coords) - 1 + sum(len(r.coords) - 1 for r in p.interiors) for p, _, _ in polys)
    assert len(walls) == 2 * edges
    wall_area = (
        0.5 * np.linalg.norm(np.cross(walls[:, 1] - walls[:, 0], walls[:, 2] - walls[:, 0]), axis=1).sum()
    )
    want = sum((p.exterior.length + sum(r.length for r in p.interiors)) * (hi - lo) for p, lo, hi in polys)
    assert wall_area == pytest.approx(want, rel=1e-5)
    # glass: walls of buildings >= 20 m
    tall = sum(1 for _, _, hi in polys if hi >= 20)
    assert ("mesh-walls-glass" in tri) == (tall > 0)
    # the bounds: the buildings' box (float32 in the PLY: within a millimetre), the ground the region's
    lo = np.min([p.bounds[:2] for p, _, _ in polys], axis=0)
    hi = np.max([p.bounds[2:] for p, _, _ in polys], axis=0)
    everything = np.concatenate([walls, tri["mesh-roofs"]]).reshape(-1, 3)
    assert everything.min(axis=0) == pytest.approx([*lo, 0.0], abs=1e-3)
    assert everything.max(axis=0) == pytest.approx([*hi, c.max_height], abs=1e-3)
    ground = tri["mesh-ground"].reshape(-1, 3)
    assert ground.min(axis=0).tolist() == [0, 0, 0] and ground.max(axis=0).tolist() == [*c.size_m, 0]
    # faces point out of the solid: the roofs up, each wall away from its building's inside
    n = np.cross(
        tri["mesh-roofs"][:, 1] - tri["mesh-roofs"][:, 0], tri["mesh-roofs"][:, 2] - tri["mesh-roofs"][:, 0]
    )
    assert np.all(n[:, 2] > 0)
    centre = walls.mean(axis=1)
    nw = np.cross(walls[:, 1] - walls[:, 0], walls[:, 2] - walls[:, 0])
    probe = centre[:, :2] + 0.01 * nw[:, :2] / np.linalg.norm(nw[:, :2], axis=1)[:, None]
    solid = shapely.union_all([p for p, _, _ in polys])
    assert not np.any(shapely.contains_xy(solid, probe[:, 0], probe[:, 1]))


def segment_hits(tri, a, b, eps=1e-9):
    """Does the segment a→b meet any triangle (Möller–Trumbore, closed triangles)?"""
    hit = np.zeros(len(a), dtype=bool)
    d = b - a
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    for s in range(0, len(a), 256):
        dd, aa = d[s : s + 256, None], a[s : s + 256, None]
        p = np.cross(dd, e2[None])
        det = np.einsum("sij,sij->si", np.broadcast_to(e1[None], p.shape), p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        t0 = aa - v0[None]
        u = np.einsum("sij,sij->si", t0, p) * inv
        q = np.cross(t0, e1[None])
        v = np.einsum("sij,sij->si", np.broadcast_to(dd, q.shape), q) * inv
        t = np.einsum("sij,sij->si", np.broadcast_to(e2[None], q.shape), q) * inv
        inside = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t >= 0) & (t <= 1)
        hit[s : s + 256] = inside.any(axis=1)
    return hit


@pytest.mark.parametrize("scenario", ["urban.toml", "oldtown.toml"])
def test_ray_triangle_los_over_the_exported_meshes_agrees_with_netsim(tmp_path, scenario):
    folder = export(tmp_path, scenario)
    shapes = meshes(folder)
    tri = np.concatenate([m.triangles for name, (_, m) in shapes.items() if name != "mesh-ground"])
    c = city(scenario)
    sc = load_scenario(ROOT / "scenarios" / scenario).config
    rng = np.random.default_rng(7)
    n = 10_000
    w, h = c.size_m
    # UAVs at their altitude over the region, users at their height within 120 m of them
    a = np.column_stack([rng.uniform(0, w, n), rng.uniform(0, h, n), np.full(n, sc.uavs.altitude_m)])
    off = rng.uniform(-120, 120, (n, 2))
    b = np.column_stack([np.clip(a[:, :2] + off, 0, [w, h]), np.full(n, sc.users.height_m)])
    ours = line_of_sight(c, a, b)
    theirs = ~segment_hits(tri, a, b)
    assert 0.1 < ours.mean() < 0.99  # both kinds of link are there
    assert np.array_equal(ours, theirs), f"{np.count_nonzero(ours != theirs)} of {n} links differ"


def test_positions_come_from_a_runs_log(tmp_path):
    log = tmp_path / "r.mcap"
    r = netsim("run", str(ROOT / "scenarios/urban.toml"), "--duration", "6", "--out", str(log), "-q")
    assert r.returncode == 0, r.stderr
    folder = export(tmp_path, "urban.toml", "--log", str(log))
    doc = json.loads((folder / "positions.json").read_text())
    assert len(doc["times_s"]) == 12 and doc["times_s"][1] == 0.5
    assert np.array(doc["uavs"]).shape == (12, 3, 3) and np.array(doc["users"]).shape == (12, 35, 3)
    assert doc["frequency_hz"] == 73e9


def test_export_scene_never_replaces_a_folder_unless_forced(tmp_path):
    out = export(tmp_path, "urban.toml")
    r = netsim("export-scene", str(ROOT / "scenarios/oldtown.toml"), "--sionna", str(out))
    assert r.returncode == 2 and "--force" in r.stderr
    assert "old town" not in (out / "positions.json").read_text()
    r = netsim("export-scene", str(ROOT / "scenarios/oldtown.toml"), "--sionna", str(out), "--force")
    assert r.returncode == 0, r.stderr  # an earlier export is replaced
    assert "oldtown.toml" in json.loads((out / "positions.json").read_text())["source"]
    assert not list(tmp_path.glob(".scene.*"))  # no partial or old folder left behind
    # never a folder that holds an input
    sc = out / "s.toml"
    sc.write_text((ROOT / "scenarios/urban.toml").read_text())
    r = netsim("export-scene", str(sc), "--sionna", str(out), "--force")
    assert r.returncode == 2 and "holds an input" in r.stderr and sc.exists()


def test_a_log_of_another_city_is_refused(tmp_path):
    log = tmp_path / "r.mcap"
    assert (
        netsim(
            "run", str(ROOT / "scenarios/urban.toml"), "--duration", "3", "--out", str(log), "-q"
        ).returncode
        == 0
    )
    r = netsim(
        "export-scene",
        str(ROOT / "scenarios/urban.toml"),
        "--seed",
        "5",
        "--sionna",
        str(tmp_path / "s"),
        "--log",
        str(log),
    )
    assert r.returncode == 2 and "the run's city is not urban.toml's" in r.stderr
    assert not (tmp_path / "s").exists()


def test_force_never_replaces_a_folder_of_other_files_or_the_working_directory(tmp_path):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    r = netsim("export-scene", str(ROOT / "scenarios/urban.toml"), "--sionna", str(mine), "--force")
    assert r.returncode == 2 and "holds files this command did not write (thesis.tex)" in r.stderr
    assert (mine / "thesis.tex").read_text() == "years of work"
    export(tmp_path, "urban.toml")  # tmp_path/scene: an export
    r = netsim(
        "export-scene", str(ROOT / "scenarios/urban.toml"), "--sionna", ".", "--force", cwd=tmp_path / "scene"
    )
    assert r.returncode == 2 and "is the working directory" in r.stderr
    assert (tmp_path / "scene" / "scene.xml").exists()


def test_the_trace_and_the_city_are_inputs_too(tmp_path):
    (tmp_path / "tr").mkdir()
    (tmp_path / "tr" / "t.csv").write_text("id,t,x,y\n0,0,10,10\n0,10,20,10\n")
    sc = tmp_path / "s.toml"
    sc.write_text(
        "[users]\nmobility = 'trace'\n[users.trace]\nfile = 'tr/t.csv'\nformat = 'csv'\n"
        "[buildings]\nkind = 'none'\n"
    )
    r = netsim("export-scene", str(sc), "--sionna", str(tmp_path / "tr"), "--force")
    assert r.returncode == 2 and "holds an input" in r.stderr and (tmp_path / "tr" / "t.csv").exists()


def test_a_frequency_sionna_cannot_evaluate_is_a_warning(tmp_path):
    r = netsim(
        "export-scene",
        str(ROOT / "scenarios/urban.toml"),
        "--sionna",
        str(tmp_path / "s"),
        "--set",
        "radio.model=al_hourani",
        "--set",
        "radio.frequency_ghz=150",
    )
    assert r.returncode == 0, r.stderr
    assert "defined at 1–100 GHz" in r.stderr
