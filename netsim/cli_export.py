"""Bodies of ``netsim export-trace`` (a run's user paths as a mobility trace) and
``netsim export-scene`` (a scenario's city as a Sionna RT / Mitsuba 3 scene)."""

from __future__ import annotations

import gzip
import hashlib
import json
import logging
from pathlib import Path
from typing import Any

import click
import numpy as np

from netsim.errors import NetsimError
from netsim.log import open_log
from netsim.outputs import check_output, write_atomic, write_folder
from netsim.signals import critical
from netsim.world.traces import SUFFIXES, WRITERS, Paths, bonnmotion_params, params_path


def log_paths(log: Path) -> Paths:
    """The users' positions at every tick of a run, from its log's ``/ue/state``."""
    run = open_log(log)
    msgs = run.messages.get("/ue/state", [])
    if not msgs:
        raise NetsimError(f"{log}: the log has no /ue/state messages: no user paths to export")
    n = run.scenario.users.count
    t = np.array([m["time_ns"] for m in msgs], dtype=np.float64) / 1e9
    x = np.empty((len(msgs), n))
    y = np.empty((len(msgs), n))
    for k, m in enumerate(msgs):
        ids = np.asarray(m["id"], dtype=np.int64)
        x[k, ids] = m["x"]
        y[k, ids] = m["y"]
    kinds = msgs[0]["kind"]
    urllc = np.zeros(n, dtype=bool)
    urllc[np.asarray(msgs[0]["id"], dtype=np.int64)] = [k == "urllc" for k in kinds]
    return Paths(t, x, y, urllc, run.scenario.region.size_m)


def export_trace_command(
    log: Path, fmt: str, out: Path | None, force: bool, digits: int | None = None
) -> None:
    paths = log_paths(log)
    if digits is not None:  # rounded positions: a smaller file, no longer the run's exact paths
        paths = Paths(
            paths.t, np.round(paths.x, digits), np.round(paths.y, digits), paths.urllc, paths.size_m
        )
    target = out if out is not None else log.with_name(log.name.removesuffix(".mcap") + SUFFIXES[fmt])
    files = {target: WRITERS[fmt](paths)}
    if fmt == "bonnmotion":  # BonnMotion's pair: NAME.movements[.gz] and NAME.params
        files[params_path(target)] = bonnmotion_params(paths)
    for path in files:  # both refused before either is written
        check_output(path, [log], force, "trace")
    done = []
    with critical():  # BonnMotion's pair: a signal waits until both are written
        for path, data in files.items():
            if path.name.endswith(".gz"):  # a .gz name is gzip, as BonnMotion and SUMO write it
                data = gzip.compress(data, mtime=0)
            done.append((path, write_atomic(path, data, inputs=[log], force=force, what="trace")))
    for path, written in done:
        what = (
            f"{fmt}, {paths.x.shape[1]} users x {len(paths.t)} ticks"
            if path == target
            else "BonnMotion's parameters"
        )
        click.echo(f"trace: {written} ({what})")


def _city_of(sc: Any) -> tuple[Any, ...]:
    """What decides a scenario's city: the seed, the region and the buildings section (a city
    file by its content, wherever it lives)."""
    b = sc.buildings.model_dump(mode="json")
    if b.get("file"):
        try:
            b["file"] = hashlib.sha256(Path(b["file"]).read_bytes()).hexdigest()
        except OSError:
            pass
    return sc.scenario.seed, tuple(sc.region.size_m), json.dumps(b, sort_keys=True)


def export_scene_command(
    scenario: Path,
    overrides: tuple[str, ...],
    seed: int | None,
    out: Path,
    log: Path | None,
    glass_above_m: float,
    force: bool,
) -> None:
    from netsim.config import load_scenario
    from netsim.engine import build_world
    from netsim.world.sionna import positions_json, scene_file, scene_files, sionna_frequency_caveat

    loaded = load_scenario(scenario, overrides, seed=seed)
    sc = loaded.config
    world = build_world(sc)
    files = scene_files(world.buildings, glass_above_m)
    if log is not None:
        run = open_log(log)
        if _city_of(run.scenario) != _city_of(sc):
            raise NetsimError(
                f"{log}: the run's city is not {scenario.name}'s (another seed, region or buildings "
                "section): export the scenario the run was made from"
            )
        ue = run.messages.get("/ue/state", [])
        uav = run.messages.get("/uav/state", [])
        if not ue or not uav:
            raise NetsimError(f"{log}: the log has no /ue/state or /uav/state messages")
        times = np.array([m["time_ns"] for m in ue], dtype=np.float64) / 1e9
        users = np.array([np.column_stack([m["x"], m["y"], m["z"]]) for m in ue])
        uavs = np.array([np.column_stack([m["x"], m["y"], m["z"]]) for m in uav])
        source = f"every tick of {log.name}"
    else:
        times = np.zeros(1)
        users = np.column_stack([world.ue_pos, np.full(len(world.ue_pos), sc.users.height_m)])[None]
        uavs = np.column_stack([world.uav_pos, np.full(len(world.uav_pos), sc.uavs.altitude_m)])[None]
        source = f"the start of {scenario.name} (seed {sc.scenario.seed})"
    files["positions.json"] = positions_json(times, uavs, users, sc.radio.frequency_ghz, source)
    from netsim.record.mcap_sink import scenario_inputs

    inputs = [*scenario_inputs(loaded), *([log] if log is not None else [])]
    caveat = sionna_frequency_caveat(sc.radio.frequency_ghz)
    if caveat:
        logging.getLogger("netsim").warning("%s", caveat)
    written = write_folder(out, files, inputs=inputs, force=force, what="scene", ours=scene_file)
    meshes = sorted(k for k in files if k.endswith(".ply"))
    click.echo(f"scene: {written}/scene.xml ({len(world.buildings)} buildings; {', '.join(meshes)})")
    click.echo(
        f"       {written}/positions.json ({uavs.shape[1]} UAVs, {users.shape[1]} users, {len(times)} times)"
    )
