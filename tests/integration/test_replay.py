"""netsim replay: a real run to an .rrd, read back with rerun.chunk.RrdReader (no window opened)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import killed_run, netsim
from rerun.chunk import RrdReader

from netsim.log import open_log

ROOT = Path(__file__).resolve().parents[2]
URBAN = ROOT / "scenarios" / "urban.toml"
CAMPUS = ROOT / "scenarios" / "campus.toml"


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    log, rrd = d / "urban.mcap", d / "urban.rrd"
    assert netsim("run", str(URBAN), "--duration", "30", "--out", str(log), "-q").returncode == 0
    r = netsim("replay", str(log), "--save", str(rrd))
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout
    return open_log(log), RrdReader(str(rrd))


def chunks(reader: RrdReader, entity: str):
    return [c for c in reader.stream().to_chunks() if c.entity_path == entity]


def column(chunk, suffix: str):
    rb = chunk.to_record_batch()
    name = next(n for n in rb.schema.names if n.endswith(suffix))
    return rb.column(rb.schema.names.index(name)).to_pylist()


def test_buildings_are_static_boxes(replayed):
    run, reader = replayed
    (c,) = chunks(reader, "/world/buildings")
    assert c.is_static
    assert len(column(c, "half_sizes")[0]) == run.scenario.buildings.count


@pytest.mark.parametrize(("entity", "topic"), [("/world/users", "/ue/state"), ("/world/uavs", "/uav/state")])
def test_entities_have_one_row_per_tick_with_the_logged_positions(replayed, entity, topic):
    run, reader = replayed
    msgs = run.messages[topic]
    rows = [p for c in chunks(reader, entity) for p in column(c, "positions")]
    assert len(rows) == len(msgs) == 60
    for got, m in zip(rows, msgs, strict=True):
        want = np.column_stack([m["x"], m["y"], m["z"]])
        assert np.allclose(np.array(got), want, atol=1e-4 * max(1.0, np.abs(want).max()))


def test_throughput_series_equals_metrics(replayed):
    run, reader = replayed
    for name, key in (("sum", "sum_bps"), ("urllc", "urllc_bps"), ("embb", "embb_bps")):
        series = [
            v
            for c in chunks(reader, f"/metrics/throughput/{name}")
            if not c.is_static
            for v in column(c, "scalars")
        ]
        want = [m[key] / 1e6 for m in run.messages["/metrics"]]
        assert np.allclose(np.ravel(series), want)


def test_power_series_equals_the_logged_power_per_uav(replayed):
    run, reader = replayed
    uav = run.messages["/uav/state"]
    for j in range(len(uav[0]["id"])):
        series = [
            v
            for c in chunks(reader, f"/metrics/power/uav_{j}")
            if not c.is_static
            for v in column(c, "scalars")
        ]
        assert np.allclose(np.ravel(series), [m["power_w"][j] for m in uav])


def test_the_warmup_is_replayed_and_its_end_marked(replayed):
    run, reader = replayed
    assert run.scenario.scenario.warmup_s == 15.0  # the default for a 30 s run
    texts = [t for c in chunks(reader, "/events") for t in column(c, "text")]
    (mark,) = [t for t in np.ravel(texts) if str(t).startswith("measurement starts")]
    assert "first 15 s" in str(mark)


def test_blueprint_and_timelines_are_present(replayed):
    _, reader = replayed
    assert reader.blueprints()
    (c,) = [c for c in chunks(reader, "/world/users")][:1]
    assert {"sim_time", "tick"} <= set(c.timeline_names)


def test_polygon_city_and_killed_run_replay(tmp_path):
    log = killed_run(CAMPUS, tmp_path / "campus.mcap", 200_000)  # campus.mcap.partial
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    r = netsim("replay", str(log), env=env)  # no display: saves next to the log
    assert r.returncode == 0, r.stderr
    assert "no display" in r.stdout and "incomplete log" in r.stderr
    run = open_log(log)
    reader = RrdReader(str(tmp_path / "campus.mcap.rrd"))
    rows = sum(c.num_rows for c in chunks(reader, "/world/users"))
    assert rows == len(run.messages["/ue/state"]) > 0
    assert chunks(reader, "/world/footprints")


def test_bad_log_is_one_line(tmp_path):
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file at all")
    r = netsim("replay", str(bad), "--save", str(tmp_path / "x.rrd"))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_serving(run_path, tmp_path):
    port, web = _free_port(), _free_port()
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "cache"), "TMPDIR": str(scratch)}
    cmd = [sys.executable, "-m", "netsim", "replay", str(run_path), "--serve"]
    proc = subprocess.Popen(
        [*cmd, "--port", str(port), "--web-port", str(web)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
        env=env,
    )
    return proc, port, web, scratch


def _listening(ports, timeout=30.0):
    import psutil

    deadline, found = time.time() + timeout, []
    while time.time() < deadline:
        found = [
            c.laddr
            for c in psutil.net_connections("tcp")
            if c.status == psutil.CONN_LISTEN and c.laddr.port in ports
        ]
        if len(found) >= len(ports):
            break
        time.sleep(0.2)
    return found


def _servers(web):
    import psutil

    return [
        p
        for p in psutil.process_iter(["cmdline"])
        if f"--web-viewer-port {web}" in " ".join(p.info["cmdline"] or [])
    ]


def test_serve_binds_loopback_only_and_stops_on_sigint(replayed, tmp_path):
    import urllib.request

    run, _ = replayed
    proc, port, web, scratch = _start_serving(run.path, tmp_path)
    try:
        line = proc.stdout.readline()
        assert f"http://127.0.0.1:{web}/" in line
        listening = _listening((port, web))
        assert listening and all(a.ip == "127.0.0.1" for a in listening), listening
        with urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10) as resp:
            assert resp.status == 200
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert proc.returncode == 130
    time.sleep(0.5)
    assert not _servers(web), "the Rerun server outlived netsim replay --serve"
    assert not list(scratch.glob("netsim-replay-*")), "the served recording's folder was left behind"


def test_a_killed_replay_takes_its_server_and_folder_with_it(replayed, tmp_path):
    run, _ = replayed
    proc, port, web, scratch = _start_serving(run.path, tmp_path)
    try:
        assert f"http://127.0.0.1:{web}/" in proc.stdout.readline()
        assert len(_listening((port, web))) == 2
        assert list(scratch.glob("netsim-replay-*"))
    finally:
        proc.kill()  # SIGKILL: no handler of netsim runs
        proc.communicate(timeout=30)
    deadline = time.time() + 15
    while time.time() < deadline and (_servers(web) or list(scratch.glob("netsim-replay-*"))):
        time.sleep(0.2)
    assert not _servers(web), "a SIGKILLed netsim replay --serve left its Rerun server running"
    assert not _listening((port, web), timeout=0.5), "the ports are still held"
    assert not list(scratch.glob("netsim-replay-*")), "the served recording's folder was left behind"


def test_trails_are_a_window_of_recent_epochs(tmp_path):
    from netsim.config import load_scenario
    from netsim.engine import Simulation, build_world
    from netsim.record.mcap_sink import McapSink
    from replay.convert import TRAIL_EPOCHS, save_rrd

    loaded = load_scenario(URBAN, ["scenario.duration_s=150.0", "users.count=5"])
    log = tmp_path / "long.mcap"
    Simulation(build_world(loaded.config), McapSink.open(log, loaded)).run()
    run = open_log(log)
    save_rrd(run, tmp_path / "long.rrd")
    rows = [
        r for c in chunks(RrdReader(str(tmp_path / "long.rrd")), "/world/trails") for r in column(c, "strips")
    ]
    uav = run.messages["/uav/state"]
    assert len(rows) == len(uav) == 300
    per_epoch = 6  # 3 s epochs of 0.5 s ticks
    for k in (0, 7, 150, 299):
        first = max(0, (k // per_epoch - TRAIL_EPOCHS) * per_epoch)
        ticks = [*range(first, k, per_epoch), k]
        for j, strip in enumerate(rows[k]):
            want = [[uav[t]["x"][j], uav[t]["y"][j], uav[t]["z"][j]] for t in ticks]
            assert np.allclose(np.array(strip), want, atol=1e-3)
    # the window caps every trail: the recording grows linearly with the ticks
    assert max(len(s) for r in rows for s in r) == TRAIL_EPOCHS + 2


def test_a_battery_run_shows_charge_colours_series_and_its_events(tmp_path):
    """A battery that runs low inside the run: UAVs coloured by charge (green full, then
    toward red; grey on the ground), a battery series per UAV equal to the log, and the
    return, landing and take-off in the event log."""
    log, rrd = tmp_path / "b.mcap", tmp_path / "b.rrd"
    sets = [
        "--set",
        "uavs.battery_wh=1.5",
        "--set",
        "uavs.reserve_fraction=0.4",
        "--set",
        "uavs.base=[200.0, 200.0]",
        "--set",
        "uavs.swap_s=1.5",
        "--set",
        'planner.kind="hover"',
    ]
    assert netsim("run", str(URBAN), "--duration", "60", "--out", str(log), "-q", *sets).returncode == 0
    assert netsim("replay", str(log), "--save", str(rrd)).returncode == 0
    run, reader = open_log(log), RrdReader(str(rrd))
    uav = run.messages["/uav/state"]
    colours = [np.array(c) for ch in chunks(reader, "/world/uavs") for c in column(ch, "colors")]
    first, packed = colours[0], np.array([c for row in colours for c in row], dtype=np.uint64)
    rgb = np.column_stack([(packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255])
    assert len(first) == 3
    assert np.all(np.abs(rgb[0].astype(int) - (46, 204, 64)) <= 8)  # nearly full (98 %): green
    modes = np.array([m for msg in uav for m in msg["mode"]])
    assert np.all(rgb[modes == "landed"] == (150, 150, 150))
    low = np.array([b for msg in uav for b in msg["battery_fraction"]]) < 0.5
    assert np.all(
        rgb[low & (modes != "landed"), 0] > rgb[low & (modes != "landed"), 1]
    )  # more red than green
    for j in range(3):
        series = [
            v
            for c in chunks(reader, f"/metrics/battery/uav_{j}")
            if not c.is_static
            for v in column(c, "scalars")
        ]
        assert np.allclose(np.ravel(series), [m["battery_fraction"][j] for m in uav])
    texts = " ".join(str(t) for c in chunks(reader, "/events") for t in np.ravel(column(c, "text")))
    assert "UAV 0 at its reserve" in texts and "UAV 0 landed at the base" in texts
    assert "UAV 0 takes off with a full battery" in texts


def test_spawn_without_a_display_fails_in_one_line(replayed, tmp_path):
    """The native viewer cannot open a window here: netsim waits for it, sees it exit and says
    so (exit 1), instead of printing that it opened."""
    run, _ = replayed
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run(
        [sys.executable, "-m", "netsim", "replay", str(run.path), "--spawn", "--port", "9893"],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        env=env,
        timeout=120,
        cwd=tmp_path,
    )
    assert r.returncode == 1, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("netsim: the Rerun viewer did not start (exit ")
    assert "opened" not in r.stdout and "Traceback" not in r.stderr


def _content(path: Path) -> dict:
    """A recording's rows per entity, whatever its chunking: each row's columns (its times
    and components, Rerun's row ids left out), sorted; a static entity's last row."""
    out: dict = {}
    for c in RrdReader(str(path)).stream().to_chunks():
        if c.entity_path == "/__properties":  # the recording's own properties (its start time)
            continue
        rb = c.to_record_batch()
        cols = {n: rb.column(i).to_pylist() for i, n in enumerate(rb.schema.names) if "RowId" not in n}
        rows = [
            repr(sorted((k, v[r]) for k, v in cols.items() if v[r] is not None)) for r in range(rb.num_rows)
        ]
        key = (c.entity_path, c.is_static)
        out[key] = rows[-1:] if c.is_static else sorted(out.get(key, []) + rows)
    return out


def test_a_recording_is_the_same_whatever_its_batches(tmp_path):
    """The log is streamed a batch of ticks at a time: batches of 1 and of 7 ticks give the
    recording one batch gives, trails past their window, outages, handovers, battery events
    and the warm-up's end included (a state carried wrongly from batch to batch differs)."""
    from netsim.config import load_scenario
    from netsim.engine import Simulation, build_world
    from netsim.record.mcap_sink import McapSink
    from replay.convert import save_rrd

    sets = ["scenario.duration_s=60.0", "scenario.epoch_s=1.0", "scenario.warmup_s=5.0", "users.count=30"]
    sets += [
        "uavs.battery_wh=1.5",
        "uavs.reserve_fraction=0.4",
        "uavs.base=[200.0, 200.0]",
        "uavs.swap_s=1.5",
    ]
    loaded = load_scenario(URBAN, sets)
    log = tmp_path / "b.mcap"
    Simulation(build_world(loaded.config), McapSink.open(log, loaded)).run()
    whole = _content(save_rrd(open_log(log, stream=True), tmp_path / "whole.rrd", 10_000))
    texts = " ".join(r for (e, _), rows in whole.items() if e == "/events" for r in rows)
    assert "outage" in texts and "handover" in texts and "landed" in texts and "measurement starts" in texts
    assert len([r for (e, _), rows in whole.items() if e == "/world/trails" for r in rows]) == 120
    for size in (1, 7):
        assert _content(save_rrd(open_log(log, stream=True), tmp_path / f"b{size}.rrd", size)) == whole, size


def test_a_log_cut_between_a_ticks_users_and_its_uavs_replays(tmp_path):
    """A killed run's log often ends inside a tick (its /ue/state written, not its /uav/state):
    the replay keeps the whole ticks and says the log is incomplete, no traceback."""
    from log_helpers import rewrite_log

    src = tmp_path / "run.mcap"
    assert netsim("run", str(URBAN), "--duration", "6", "--out", str(src), "-q").returncode == 0
    cut = tmp_path / "cut.mcap"
    ticks = {"n": 0}

    def tamper(meta=None, topic_=None, index_=None, msg=None):  # the last tick loses its UAVs
        if topic_ == "/uav/state" and index_ == 11:
            ticks["n"] += 1
            return {**msg, "time_ns": msg["time_ns"] + 1}  # not the users' tick any more
        return msg

    rewrite_log(src, cut, tamper)
    r = netsim("replay", str(cut), "--save", str(tmp_path / "cut.rrd"))
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    rows = sum(c.num_rows for c in chunks(RrdReader(str(tmp_path / "cut.rrd")), "/world/users"))
    assert ticks["n"] == 1 and rows == 11  # 12 ticks, the last without its UAVs' state
