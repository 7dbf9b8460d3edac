"""Sionna RT's own LoS on a scene ``netsim export-scene`` wrote, against netsim's: run where
Sionna RT is installed (``pip install '.[sionna]'``, or a Python that has it named by
``NETSIM_SIONNA_PYTHON``), skipped otherwise. Sionna's CPU backend (Dr.Jit on LLVM) needs
libLLVM >= 16; ``DRJIT_LIBLLVM_PATH`` names it when the system's default is older."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from netsim.config import load_scenario
from netsim.engine import build_world
from netsim.world import line_of_sight
from tests.cli_helpers import ROOT, netsim

PYTHON = os.environ.get("NETSIM_SIONNA_PYTHON") or (
    sys.executable if importlib.util.find_spec("sionna") else None
)

pytestmark = pytest.mark.skipif(PYTHON is None, reason="Sionna RT is not installed (pip install '.[sionna]')")

SOLVE = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    import mitsuba as mi
    import sionna.rt as rt
    folder, links = sys.argv[1], json.load(open(sys.argv[2]))
    scene = rt.load_scene(folder + "/scene.xml")
    scene.frequency = 73e9
    scene.tx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    scene.rx_array = rt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
    for i, p in enumerate(links["tx"]):
        scene.add(rt.Transmitter(name=f"tx{i}", position=mi.Point3f(*p)))
    for j, p in enumerate(links["rx"]):
        scene.add(rt.Receiver(name=f"rx{j}", position=mi.Point3f(*p)))
    paths = rt.PathSolver()(scene, max_depth=0, los=True, specular_reflection=False,
                            diffuse_reflection=False, refraction=False, synthetic_array=True)
    valid = np.array(paths.valid).reshape(len(links["rx"]), len(links["tx"]), -1).any(axis=2)
    print(json.dumps({"los": valid.tolist(), "materials": sorted(scene.radio_materials)}))
    """
)


@pytest.mark.parametrize("scenario", ["urban.toml", "oldtown.toml"])
def test_sionna_rt_sees_the_same_los_as_netsim(tmp_path, scenario):
    folder = tmp_path / "scene"
    assert netsim("export-scene", str(ROOT / "scenarios" / scenario), "--sionna", str(folder)).returncode == 0
    sc = load_scenario(ROOT / "scenarios" / scenario).config
    city = build_world(sc).buildings
    rng = np.random.default_rng(3)
    w, h = city.size_m
    tx = np.column_stack([rng.uniform(0, w, 20), rng.uniform(0, h, 20), np.full(20, sc.uavs.altitude_m)])
    rx = np.column_stack([rng.uniform(0, w, 500), rng.uniform(0, h, 500), np.full(500, sc.users.height_m)])
    links = tmp_path / "links.json"
    links.write_text(json.dumps({"tx": tx.tolist(), "rx": rx.tolist()}))
    script = tmp_path / "solve.py"
    script.write_text(SOLVE)
    r = subprocess.run(
        [PYTHON, str(script), str(folder), str(links)], capture_output=True, text=True, timeout=900
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    theirs = np.array(out["los"])  # (rx, tx)
    ours = (
        line_of_sight(city, np.repeat(tx, len(rx), axis=0), np.tile(rx, (len(tx), 1)))
        .reshape(len(tx), len(rx))
        .T
    )
    assert set(out["materials"]) <= {"itu_concrete", "itu_glass", "itu_metal"}
    assert 0.05 < ours.mean() < 0.99
    differ = int(np.count_nonzero(ours != theirs))
    assert differ == 0, f"{differ} of {ours.size} links differ"
