"""``netsim analyze``'s tables from a real log, checked against the records the engine emitted."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from netsim.analysis.report import in_warmup, summarize_log, user_table, write_csv
from netsim.config import load_scenario
from netsim.engine import Simulation, build_world
from netsim.log import open_log
from netsim.record import LinkState, MemorySink, TeeSink, UeState
from netsim.record.mcap_sink import McapSink

URBAN = Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml"


@pytest.fixture  # per test: mutation testing maps tests to the code they run
def logged(tmp_path):
    loaded = load_scenario(URBAN, ["scenario.duration_s=24.0", "users.count=20"])
    mem = MemorySink()
    path = tmp_path / "run.mcap"
    result = Simulation(build_world(loaded.config), TeeSink([McapSink.open(path, loaded), mem])).run()
    return open_log(path), mem, result


def test_the_summary_from_the_log_is_the_runs(logged):
    run, _, result = logged
    assert summarize_log(run) == result.summary


def test_user_table_has_every_user_every_tick_and_its_link(logged):
    run, mem, _ = logged
    table = user_table(run)
    states, links = mem.topic(UeState.topic), mem.topic(LinkState.topic)
    n, ticks = 20, len(states)
    assert ticks == 48 and len(table["ue"]) == n * ticks
    assert table["ue"].tolist() == list(range(n)) * ticks
    for k, (st, link) in enumerate(zip(states, links, strict=True)):
        rows = slice(k * n, (k + 1) * n)
        assert np.all(table["time_s"][rows] == st.time_ns / 1e9)
        assert table["x"][rows].tolist() == st.x.tolist()
        uav = np.full(n, -1)
        uav[link.ue] = link.uav
        assert table["uav"][rows].tolist() == uav.tolist()
        for name in ("distance_m", "snr_db", "rate_bps", "shadowing_db", "fading_db"):
            col = table[name][rows]
            assert col[link.ue].tolist() == getattr(link, name).tolist(), name
            unserved = np.setdiff1d(np.arange(n), link.ue)
            if name == "rate_bps":
                assert np.all(col[unserved] == 0.0)
            else:
                assert np.all(np.isnan(col[unserved])), name
        assert table["los"][rows][link.ue].tolist() == link.los.tolist()
        assert table["urllc_ok"][rows][link.ue].tolist() == link.urllc_ok.tolist()
    # the warm-up: the default 12 s of a 24 s run (half the run, whole epochs)
    assert table["warmup"].tolist() == (table["time_s"] < 12.0).tolist()
    assert in_warmup(run, np.array([11.5, 12.0])).tolist() == [True, False]


def test_csv_files_hold_the_tables(logged, tmp_path):
    run, mem, _ = logged
    paths = write_csv(run, tmp_path / "csv")
    assert paths and all(p.exists() for p in paths)
    users = next(p for p in paths if p.name.endswith("-users.csv"))
    with open(users, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 20 * 48
    first = mem.topic(UeState.topic)[0]
    assert [float(r["x"]) for r in rows[:20]] == first.x.tolist()
