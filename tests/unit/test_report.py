"""``netsim analyze``'s tables from a real log, checked against the records the engine emitted."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from netsim.analysis.report import (
    figures,
    in_warmup,
    per_user_mean_bps,
    summarize_log,
    user_table,
    write_csv,
    write_plots,
)
from netsim.config import load_scenario
from netsim.engine import Simulation, build_world
from netsim.log import open_log
from netsim.record import BuildingsRecord, LinkState, MemorySink, MetricsRecord, TeeSink, UavState, UeState
from netsim.record.mcap_sink import McapSink

URBAN = Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml"


def simulate(path: Path, *overrides: str):
    loaded = load_scenario(URBAN, ["scenario.duration_s=24.0", "users.count=20", *overrides])
    mem = MemorySink()
    result = Simulation(build_world(loaded.config), TeeSink([McapSink.open(path, loaded), mem])).run()
    return open_log(path), mem, result


@pytest.fixture  # per test: mutation testing maps tests to the code they run
def logged(tmp_path):
    return simulate(tmp_path / "run.mcap")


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


# --- plots: the figures' data, labels and limits, against the records the engine emitted --


def measured_means(mem: MemorySink, n: int, warmup_s: float) -> np.ndarray:
    """Each user's mean rate over the ticks at or after the warm-up, from the link records."""
    sums, ticks = np.zeros(n), 0
    for link in mem.topic(LinkState.topic):
        if link.time_ns / 1e9 >= warmup_s:
            ticks += 1
            for u, r in zip(link.ue.tolist(), link.rate_bps.tolist(), strict=True):
                sums[u] += r
    return sums / ticks


def test_per_user_means_leave_the_warm_up_out(logged):
    run, mem, _ = logged
    got = per_user_mean_bps(run)
    assert len(got) == 20
    np.testing.assert_allclose(got, measured_means(mem, 20, 12.0), rtol=1e-12)
    assert not np.allclose(got, measured_means(mem, 20, 0.0))  # the warm-up would change them


def warmup_spans(ax) -> list[tuple[float, float]]:
    """The shaded warm-up spans of an axis, in data x (axvspan: x in data, y in axes units)."""
    return [
        (p.get_x(), p.get_x() + p.get_width())
        for p in ax.patches
        if p.get_label() == "warm-up (not measured)"
    ]


def test_the_plots_show_the_runs_records(tmp_path):
    a = simulate(tmp_path / "paper.mcap")
    b = simulate(tmp_path / "hover.mcap", "planner.kind=hover")
    runs = [a[0], b[0]]
    figs = dict(figures(runs))
    assert list(figs) == [
        "throughput.png",
        "user_throughput_cdf.png",
        "urllc_satisfaction.png",
        "paper-trajectories.png",
        "hover-trajectories.png",
    ]

    # throughput: one line per run on each class's axis, in Mbit/s, the warm-up shaded once
    axes = figs["throughput.png"].axes
    assert [ax.get_ylabel() for ax in axes] == ["sum [Mbit/s]", "urllc [Mbit/s]", "embb [Mbit/s]"]
    assert axes[-1].get_xlabel() == "simulation time [s]" and axes[0].get_title() == "throughput by class"
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == [
        "warm-up (not measured)",
        "paper",
        "hover",
    ]
    for ax, field in zip(axes, ("sum_bps", "urllc_bps", "embb_bps"), strict=True):
        assert warmup_spans(ax) == [(0.0, 12.0)]
        assert [line.get_label() for line in ax.get_lines()] == ["paper", "hover"]
        for line, (_, mem, _) in zip(ax.get_lines(), (a, b), strict=True):
            metrics = mem.topic(MetricsRecord.topic)
            assert line.get_xdata().tolist() == [m.time_ns / 1e9 for m in metrics]
            assert line.get_ydata().tolist() == pytest.approx([getattr(m, field) / 1e6 for m in metrics])
            assert line.get_linewidth() == 1

    # the CDF of per-user means: a step from 1/n to 1 at the sorted means
    ax = figs["user_throughput_cdf.png"].axes[0]
    assert ax.get_xlabel() == "per-user mean throughput after the warm-up [Mbit/s]"
    assert ax.get_ylabel() == "CDF"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["paper", "hover"]
    for line, (_, mem, _) in zip(ax.get_lines(), (a, b), strict=True):
        assert line.get_drawstyle() == "steps-post"
        assert line.get_xdata().tolist() == pytest.approx(np.sort(measured_means(mem, 20, 12.0)) / 1e6)
        assert line.get_ydata().tolist() == pytest.approx([k / 20 for k in range(1, 21)])

    # URLLC satisfaction: satisfied / total per tick, in [0, 1] with a margin
    ax = figs["urllc_satisfaction.png"].axes[0]
    assert ax.get_ylim() == pytest.approx((-0.02, 1.02))
    assert ax.get_xlabel() == "simulation time [s]"
    assert ax.get_ylabel() == "URLLC users satisfied (fraction)"
    assert warmup_spans(ax) == [(0.0, 12.0)]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["warm-up (not measured)", "paper", "hover"]
    for line, (_, mem, _) in zip(ax.get_lines(), (a, b), strict=True):
        metrics = mem.topic(MetricsRecord.topic)
        want = [m.urllc_satisfied / max(m.urllc_total, 1) for m in metrics]
        assert line.get_ydata().tolist() == pytest.approx(want)
        assert line.get_xdata().tolist() == [m.time_ns / 1e9 for m in metrics]

    # trajectories: the footprints, each UAV's path from its first logged position, the region
    for name, (run, mem, _) in (("paper", a), ("hover", b)):
        ax = figs[f"{name}-trajectories.png"].axes[0]
        (blds,) = mem.topic(BuildingsRecord.topic)
        polygons = [p for p in ax.patches if p.get_label() != "warm-up (not measured)"]
        assert len(polygons) == len(blds.footprints) > 0
        for poly, foot in zip(polygons, blds.footprints, strict=True):
            np.testing.assert_allclose(poly.get_xy()[: len(foot)], foot)
        states = mem.topic(UavState.topic)
        k = len(states[0].id)
        paths, starts = ax.get_lines()[0::2], ax.get_lines()[1::2]
        assert [line.get_label() for line in paths] == [f"UAV {j}" for j in range(k)]
        for j, (path, start) in enumerate(zip(paths, starts, strict=True)):
            assert path.get_xdata().tolist() == [s.x[j] for s in states]
            assert path.get_ydata().tolist() == [s.y[j] for s in states]
            assert (start.get_xdata().tolist(), start.get_ydata().tolist()) == (
                [states[0].x[j]],
                [states[0].y[j]],
            )
            assert start.get_marker() == "o" and start.get_linestyle() == "None"
        w, h = run.scenario.region.size_m
        assert ax.get_xlim() == (0, w) and ax.get_ylim() == (0, h)
        assert ax.get_aspect() == 1.0
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [m]", "y [m]")
        assert ax.get_title() == f"UAV trajectories: {name}"
        assert [t.get_text() for t in ax.get_legend().get_texts()] == [f"UAV {j}" for j in range(k)]
    import matplotlib.pyplot as plt

    for fig in figs.values():
        plt.close(fig)


def test_write_plots_writes_every_figure_as_png(logged, tmp_path):
    import matplotlib.pyplot as plt

    run, _, _ = logged
    before = plt.get_fignums()
    out = tmp_path / "plots" / "deeper"
    paths = write_plots([run], out)
    assert [p.name for p in paths] == [
        "throughput.png",
        "user_throughput_cdf.png",
        "urllc_satisfaction.png",
        "run-trajectories.png",
    ]
    for p in paths:
        assert p.parent == out and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plt.get_fignums() == before  # each figure is closed once saved
