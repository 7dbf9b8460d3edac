"""``netsim analyze``'s tables from a real log, checked against the records the engine emitted."""

from __future__ import annotations

import csv
import dataclasses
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


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import matplotlib.pyplot as plt

    plt.close("all")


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
            assert line.get_ydata().tolist() == pytest.approx(
                [getattr(m, field) / 1e6 for m in metrics], rel=1e-12
            )
            assert line.get_linewidth() == 1

    # the CDF of per-user means: a step from 1/n to 1 at the sorted means
    ax = figs["user_throughput_cdf.png"].axes[0]
    assert ax.get_xlabel() == "per-user mean throughput after the warm-up [Mbit/s]"
    assert ax.get_ylabel() == "CDF"
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["paper", "hover"]
    for line, (_, mem, _) in zip(ax.get_lines(), (a, b), strict=True):
        assert line.get_drawstyle() == "steps-post"
        assert line.get_xdata().tolist() == pytest.approx(
            np.sort(measured_means(mem, 20, 12.0)) / 1e6, rel=1e-12
        )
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


# --- edge cases: empty logs, missing topics, one measured tick, the plots' style ----------


def with_scenario(run, **scenario_keys):
    """The same log, its scenario section changed (as if the run had been made so)."""
    sc = run.scenario.model_copy(update={"scenario": run.scenario.scenario.model_copy(update=scenario_keys)})
    return dataclasses.replace(run, scenario=sc)


def without(run, *topics):
    """The same log without the messages of ``topics``."""
    messages = {t: m for t, m in run.messages.items() if t not in topics}
    return dataclasses.replace(
        run, messages=messages, order=[(t, m) for t, m in run.order if t not in topics]
    )


def test_user_table_types_and_a_link_without_its_tick(logged, tmp_path):
    run, mem, _ = logged
    table = user_table(run)
    assert table["los"].dtype == bool and table["urllc_ok"].dtype == bool
    assert table["uav"].dtype == np.int64 and table["warmup"].dtype == bool
    # the users' CSV says True/False for the flags, not 1.0/0.0
    paths = write_csv(run, tmp_path / "csv")
    with open(next(p for p in paths if p.name.endswith("-users.csv")), newline="") as f:
        flags = {r["los"] for r in csv.DictReader(f)}
    assert flags == {"True", "False"}
    # a link message whose tick has no user state is skipped; the later ones are kept
    states = run.messages["/ue/state"][1:]
    cut = dataclasses.replace(run, messages={**run.messages, "/ue/state": states})
    table = user_table(cut)
    links = mem.topic(LinkState.topic)[1:]
    assert len(table["ue"]) == 20 * len(links)
    last = links[-1]
    assert table["rate_bps"][-20:][last.ue].tolist() == last.rate_bps.tolist()
    # no link messages at all: every user unserved
    none = user_table(without(run, "/link/state"))
    assert np.all(none["uav"] == -1) and np.all(none["rate_bps"] == 0.0)


def empty_log(run):
    return dataclasses.replace(run, messages={}, order=[])


def test_an_empty_log_gives_empty_tables_and_plots(logged, tmp_path):
    run, _, _ = logged
    empty = empty_log(run)
    assert user_table(empty) == {}
    assert per_user_mean_bps(empty).shape == (0,)
    paths = write_csv(empty, tmp_path / "csv")
    assert [p.name for p in paths] == ["run-ticks.csv", "run-users.csv", "run-uavs.csv"]
    assert [p.read_bytes() for p in paths] == [b"\r\n"] * 3  # a header of no columns, no rows
    # an empty first run is skipped, the others are still drawn
    figs = dict(figures([empty, run]))
    for ax in figs["throughput.png"].axes:
        assert [line.get_label() for line in ax.get_lines()] == ["run"]
        assert warmup_spans(ax) == []  # the warm-up is shaded from the first run only
    assert [line.get_label() for line in figs["urllc_satisfaction.png"].axes[0].get_lines()] == ["run"]
    assert [line.get_label() for line in figs["user_throughput_cdf.png"].axes[0].get_lines()] == ["run"]
    # no buildings and no UAV state: an empty map of the region
    bare = without(run, "/world/buildings", "/uav/state")
    ax = dict(figures([bare]))["run-trajectories.png"].axes[0]
    assert len(ax.patches) == 0 and len(ax.get_lines()) == 0
    alone = dict(figures([empty]))
    assert all(fig.axes[0].get_legend() is None for fig in alone.values())  # nothing to name
    close_all(figs)


def close_all(figs):
    import matplotlib.pyplot as plt

    for fig in figs.values():
        plt.close(fig)


def test_one_measured_tick_and_one_urllc_user(logged):
    run, mem, _ = logged
    last = with_scenario(run, warmup_s=23.5)  # only the tick at 23.5 s is measured
    link = mem.topic(LinkState.topic)[-1]
    want = np.zeros(20)
    want[link.ue] = link.rate_bps
    assert per_user_mean_bps(last).tolist() == want.tolist()
    everything = with_scenario(run, warmup_s=24.0)  # no tick measured: every mean is 0
    assert per_user_mean_bps(everything).tolist() == [0.0] * 20
    one = [{**m, "urllc_total": 1, "urllc_satisfied": 1} for m in run.messages["/metrics"]]
    single = dataclasses.replace(run, messages={**run.messages, "/metrics": one})
    ax = dict(figures([single]))["urllc_satisfaction.png"].axes[0]
    assert ax.get_lines()[0].get_ydata().tolist() == [1.0] * len(one)


def test_the_warm_up_is_shaded_only_when_there_is_one(logged):
    run, _, _ = logged
    for warmup, spans in ((0.0, []), (1.0, [(0.0, 1.0)]), (12.0, [(0.0, 12.0)])):
        ax = dict(figures([with_scenario(run, warmup_s=warmup)]))["urllc_satisfaction.png"].axes[0]
        assert warmup_spans(ax) == spans


def test_the_plots_style(logged, tmp_path):
    from matplotlib.colors import to_rgba

    run, _, _ = logged
    figs = dict(figures([run]))
    sizes = {name: tuple(fig.get_size_inches()) for name, fig in figs.items()}
    assert sizes == {
        "throughput.png": (9, 8),
        "user_throughput_cdf.png": (7, 5),
        "urllc_satisfaction.png": (9, 4),
        "run-trajectories.png": (7, 7),
    }
    axes = figs["throughput.png"].axes
    assert all(axes[0].get_shared_x_axes().joined(axes[0], ax) for ax in axes)
    for name in (
        "throughput.png",
        "user_throughput_cdf.png",
        "urllc_satisfaction.png",
        "run-trajectories.png",
    ):
        legend = figs[name].axes[0].get_legend()
        assert {t.get_fontsize() for t in legend.get_texts()} == {8.0}, name
    assert figs["run-trajectories.png"].axes[0].get_legend()._loc == 1  # "upper right"
    assert figs["throughput.png"].axes[0].get_legend()._loc == 0  # "best"
    for name in ("throughput.png", "urllc_satisfaction.png"):
        for ax in figs[name].axes:
            (span,) = [p for p in ax.patches if p.get_label() == "warm-up (not measured)"]
            assert span.get_facecolor() == to_rgba("0.9") and span.get_zorder() == 0
            assert {line.get_linewidth() for line in ax.get_lines()} == {1.0}
    ax = figs["run-trajectories.png"].axes[0]
    assert all(p.get_closed() and p.get_facecolor() == to_rgba("0.75") for p in ax.patches)
    paths, starts = ax.get_lines()[0::2], ax.get_lines()[1::2]
    assert {line.get_linewidth() for line in paths} == {1.2}
    assert {(line.get_markersize(), line.get_color()) for line in starts} == {(3.0, "k")}
    close_all(figs)


def png_size_and_dpi(path: Path) -> tuple[int, int, float]:
    """Width and height [px] from IHDR, and the resolution [dots per inch] from pHYs."""
    import struct

    data = path.read_bytes()
    w, h = struct.unpack(">II", data[16:24])
    at = data.index(b"pHYs")
    ppm_x, _, unit = struct.unpack(">IIB", data[at + 4 : at + 13])
    assert unit == 1  # metres
    return w, h, ppm_x * 0.0254


def test_saved_plots_are_100_dpi_and_cropped_to_their_contents(logged, tmp_path):
    run, _, _ = logged
    out = tmp_path / "plots"
    out.mkdir()
    write_plots([run], out)  # an existing folder is fine
    paths = write_plots([run], out)  # and writing again into it too
    for p, (fw, fh) in zip(paths, ((9, 8), (7, 5), (9, 4), (7, 7)), strict=True):
        w, h, dpi = png_size_and_dpi(p)
        assert dpi == pytest.approx(100, abs=0.01)
        assert (w, h) != (fw * 100, fh * 100)  # the tight box, not the whole canvas
        assert abs(w - fw * 100) < 150 and abs(h - fh * 100) < 150


def test_csv_tables_have_their_columns(logged, tmp_path):
    run, mem, _ = logged
    folder = tmp_path / "a" / "b"
    write_csv(run, folder)
    paths = write_csv(run, folder)  # again, into the existing folder
    assert [p.name for p in paths] == ["run-ticks.csv", "run-users.csv", "run-uavs.csv"]
    headers = []
    for p in paths:
        with open(p, newline="") as f:
            headers.append(next(csv.reader(f)))
    assert headers[0] == [
        "time_s",
        "sum_bps",
        "urllc_bps",
        "embb_bps",
        "urllc_satisfied",
        "urllc_total",
        "served",
        "min_uav_distance_m",
        "served_bound",
        "warmup",
    ]
    assert headers[2][:2] == ["time_s", "uav"] and headers[2][-1] == "warmup"
    with open(paths[0], newline="") as f:
        ticks = list(csv.DictReader(f))
    metrics = mem.topic(MetricsRecord.topic)
    assert [float(r["sum_bps"]) for r in ticks] == [m.sum_bps for m in metrics]
    assert [r["warmup"] for r in ticks] == [str(m.time_ns < 12e9) for m in metrics]


def test_no_users_and_one_user_one_tick(tmp_path):
    run, _, _ = simulate(tmp_path / "none.mcap", "users.count=0")
    table = user_table(run)
    assert len(table["ue"]) == 0 and per_user_mean_bps(run).shape == (0,)
    run, mem, _ = simulate(tmp_path / "one.mcap", "users.count=1")
    first = {t: m[:1] for t, m in run.messages.items()}  # the first tick only, measured
    one = with_scenario(dataclasses.replace(run, messages=first), warmup_s=0.0)
    (link,) = mem.topic(LinkState.topic)[:1]
    assert per_user_mean_bps(one).tolist() == [float(link.rate_bps[0]) if len(link.ue) else 0.0]
