"""``netsim analyze``'s tables from a real log, checked against the records the engine emitted."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from netsim.analysis.report import (
    csv_tables,
    figures,
    in_warmup,
    los_coverage,
    outage_counts,
    output_stems,
    per_user_mean_bps,
    plot_names,
    summarize_log,
    user_table,
    write_csv,
    write_plots,
)
from netsim.config import load_scenario
from netsim.engine import Simulation, build_world
from netsim.errors import OutputError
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
    # some tests hold every figure of a report at once (more than matplotlib's 20 before it
    # warns of a leak): they are closed here, after each test
    import matplotlib.pyplot as plt

    with plt.rc_context({"figure.max_open_warning": 0}):
        yield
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


ALL_PLOTS = [
    "throughput.png",
    "user_throughput_cdf.png",
    "urllc_satisfaction.png",
    "urllc_outage_causes.png",
    "snr_cdf.png",
    "planner_time.png",
]


def trailing_mean(y, win):
    """The oracle of the rolling mean: for each k the mean of y[max(0, k - win + 1) .. k]."""
    return [float(np.mean(y[max(0, k - win + 1) : k + 1])) for k in range(len(y))]


def test_the_plots_show_the_runs_records(tmp_path):
    a = simulate(tmp_path / "paper.mcap")
    b = simulate(tmp_path / "hover.mcap", "planner.kind=hover")
    runs = [a[0], b[0]]
    figs = dict(figures(runs))
    per_run = ["trajectories", "uav_load", "los_coverage"]
    assert list(figs) == ALL_PLOTS + [f"{n}-{k}.png" for n in ("paper", "hover") for k in per_run]

    # throughput: per run and class, the ticks (faint) and a 10 s trailing mean (bold, named),
    # on an axis from 0, the warm-up shaded once
    axes = figs["throughput.png"].axes
    assert [ax.get_ylabel() for ax in axes] == [
        "all users [Mbit/s]",
        "URLLC users [Mbit/s]",
        "eMBB users [Mbit/s]",
    ]
    assert axes[-1].get_xlabel() == "simulation time [s]"
    assert "10 s rolling mean" in axes[0].get_title()
    assert [t.get_text() for t in axes[0].get_legend().get_texts()] == [
        "warm-up (not measured)",
        "paper",
        "hover",
    ]
    for ax, field in zip(axes, ("sum_bps", "urllc_bps", "embb_bps"), strict=True):
        assert warmup_spans(ax) == [(0.0, 12.0)] and ax.get_ylim()[0] == 0.0
        lines = ax.get_lines()
        for (raw, mean), (_, mem, _) in zip(zip(lines[0::2], lines[1::2], strict=True), (a, b), strict=True):
            metrics = mem.topic(MetricsRecord.topic)
            y = [getattr(m, field) / 1e6 for m in metrics]
            assert raw.get_xdata().tolist() == [m.time_ns / 1e9 for m in metrics]
            assert raw.get_ydata().tolist() == pytest.approx(y, rel=1e-12)
            assert mean.get_ydata().tolist() == pytest.approx(trailing_mean(np.array(y), 20), rel=1e-9)
            assert raw.get_alpha() < 1 and mean.get_linewidth() > raw.get_linewidth()

    # the CDF of per-user means, per class: a step from 0 to 1, R_req marked on both panels
    cdf = figs["user_throughput_cdf.png"].axes
    assert [ax.get_title() for ax in cdf] == ["URLLC users", "eMBB users"]
    for ax, kind in zip(cdf, ("urllc", "embb"), strict=True):
        lines = ax.get_lines()
        req = [ln for ln in lines if ln.get_label().startswith("R_req")]
        assert len(req) == 1 and list(req[0].get_xdata()) == [10.0, 10.0]
        for line, (run, mem, _) in zip([ln for ln in lines if ln not in req], (a, b), strict=True):
            kinds = np.array(run.messages["/ue/state"][0]["kind"])
            want = np.sort(measured_means(mem, 20, 12.0)[kinds == kind]) / 1e6
            n = len(want)
            assert line.get_drawstyle() == "steps-post"
            assert line.get_xdata().tolist() == pytest.approx([want[0], *want], rel=1e-12)
            assert line.get_ydata().tolist() == pytest.approx([k / n for k in range(n + 1)])
        assert ax.get_xlim()[0] == 0.0

    # URLLC satisfaction: satisfied / total per tick, its trailing mean, and the target at 1
    ax = figs["urllc_satisfaction.png"].axes[0]
    assert ax.get_ylim() == pytest.approx((0.0, 1.05))
    assert warmup_spans(ax) == [(0.0, 12.0)]
    lines = ax.get_lines()
    assert list(lines[-1].get_ydata()) == [1.0, 1.0] and "target" in lines[-1].get_label()
    for raw, (_, mem, _) in zip(lines[0:4:2], (a, b), strict=True):
        metrics = mem.topic(MetricsRecord.topic)
        assert raw.get_ydata().tolist() == pytest.approx(
            [m.urllc_satisfied / max(m.urllc_total, 1) for m in metrics]
        )

    # outage causes: per run, the four states stacked; each tick's shares add up to 1
    for ax, (run, mem, _) in zip(figs["urllc_outage_causes.png"].axes, (a, b), strict=True):
        states = [ue.outage for ue in mem.topic(UeState.topic)]
        _, counts = outage_counts(run)
        for k, name in enumerate(("ok", "unserved", "nlos", "rate")):
            assert counts[k].tolist() == [st.count(name) for st in states]
        assert counts.sum(axis=0).tolist() == [sum(s != "embb" for s in st) for st in states]
        labels = [c.get_label() for c in ax.collections]
        assert [lab.split(":")[0] for lab in labels[:4]] == ["ok", "unserved", "nlos", "rate"]

    # SNR: one CDF per LoS state present, of the measured served links
    ax = figs["snr_cdf.png"].axes[0]
    link_ticks = sum(len(lk.ue) for lk in a[1].topic(LinkState.topic) if lk.time_ns >= 12e9)
    named = [ln.get_label() for ln in ax.get_lines()]
    counted = sum(int(lab.split("(")[1].split()[0]) for lab in named if lab.startswith("paper:"))
    assert counted == link_ticks

    # trajectories: the footprints shaded by height, each UAV's path, start (o) and end (s)
    for name, (run, mem, _) in (("paper", a), ("hover", b)):
        ax = figs[f"{name}-trajectories.png"].axes[0]
        (blds,) = mem.topic(BuildingsRecord.topic)
        (coll,) = [c for c in ax.collections if len(c.get_paths()) == len(blds.footprints)]
        assert coll.get_array().tolist() == blds.boxes[:, 5].tolist()  # colour = height
        states = mem.topic(UavState.topic)
        k = len(states[0].id)
        paths = [ln for ln in ax.get_lines() if ln.get_label().startswith("UAV ")]
        assert [ln.get_label() for ln in paths] == [f"UAV {j}" for j in range(k)]
        for j, path in enumerate(paths):
            assert path.get_xdata().tolist() == [s.x[j] for s in states]
        marks = [
            ln for ln in ax.get_lines() if ln.get_marker() in ("o", "s") and ln.get_linestyle() == "None"
        ]
        assert sorted(ln.get_marker() for ln in marks) == ["o"] * k + ["s"] * k
        w, h = run.scenario.region.size_m
        assert ax.get_xlim() == (0, w) and ax.get_ylim() == (0, h) and ax.get_aspect() == 1.0
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert legend[:4] == ["URLLC user path", "eMBB user path", "UAV start", "UAV end"]

        # per-UAV load: served / l per UAV and tick, as an image
        load = figs[f"{name}-uav_load.png"].axes[1].get_images()[0].get_array()
        want = np.array([s.served / s.capacity for s in states]).T
        assert np.asarray(load).tolist() == want.tolist()
    close_all(figs)


def test_los_coverage_by_hand(logged):
    """No buildings: every ground cell within R of an in-service UAV sees it, none beyond."""
    run, _, _ = logged
    bare = without(run, "/world/buildings")
    grid, extent = los_coverage(bare)
    assert extent == (0.0, 400.0, 0.0, 400.0) and grid.shape == (120, 120)
    assert np.all((grid >= 0) & (grid <= 1)) and not np.any(np.isnan(grid))
    cell = 400 / 120
    centres = (np.arange(120) + 0.5) * cell
    uav = bare.table("/uav/state")
    t = np.unique(uav["time_s"])
    t = t[t >= 12.0]
    picks = t[np.unique(np.linspace(0, len(t) - 1, min(60, len(t))).round().astype(int))]
    want = np.zeros((120, 120))
    for ti in picks:
        at = np.isclose(uav["time_s"], ti)
        d = np.hypot(centres[None, :, None] - uav["x"][at], centres[:, None, None] - uav["y"][at])
        want += (d <= 46.0).any(axis=2)
    np.testing.assert_allclose(grid, want / len(picks), rtol=0, atol=1e-12)
    # with the city: cells inside a building are NaN, and no cell sees more than without it
    full, _ = los_coverage(run)
    assert np.any(np.isnan(full)) and np.all(np.nan_to_num(full) <= grid + 1e-12)


def test_write_plots_writes_every_figure_as_png_and_never_over_a_file(logged, tmp_path):
    import matplotlib.pyplot as plt

    run, _, _ = logged
    before = plt.get_fignums()
    out = tmp_path / "plots" / "deeper"
    paths = write_plots([run], out)
    per_run = ["run-trajectories.png", "run-uav_load.png", "run-los_coverage.png"]
    assert [p.name for p in paths] == ALL_PLOTS + per_run
    for p in paths:
        assert p.parent == out and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert plt.get_fignums() == before  # each figure is closed once saved
    with pytest.raises(OutputError, match="exists; pass --force"):
        write_plots([run], out)
    assert write_plots([run], out, force=True) == paths


def test_two_logs_of_one_name_get_distinct_outputs(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = simulate(tmp_path / "a" / "run.mcap")[0]
    b = simulate(tmp_path / "b" / "run.mcap", "planner.kind=hover")[0]
    assert output_stems([a, b]) == ["a-run", "b-run"]
    assert output_stems([a, a]) == ["a-run", "a-run-2"]
    names = plot_names([a, b])
    assert len(names) == len(set(names))


# --- edge cases: empty logs, missing topics, one measured tick ------------------------------


def with_scenario(run, **scenario_keys):
    """The same log, its scenario section changed (as if the run had been made so)."""
    sc = run.scenario.model_copy(update={"scenario": run.scenario.scenario.model_copy(update=scenario_keys)})
    return dataclasses.replace(run, scenario=sc)


def without(run, *topics):
    """The same log without the messages of ``topics``."""
    messages = {t: m for t, m in run.messages.items() if t not in topics}
    return run.with_messages(messages, [(t, m) for t, m in run.order if t not in topics])


def test_user_table_types_and_a_link_without_its_tick(logged, tmp_path):
    run, mem, _ = logged
    table = user_table(run)
    assert table["urllc_ok"].dtype == bool
    assert table["uav"].dtype == np.int64 and table["warmup"].dtype == bool
    # LoS is known for a served user only: the CSV leaves it empty for the others
    paths = write_csv(run, tmp_path / "csv")
    with open(next(p for p in paths if p.name.endswith("-users.csv")), newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["los"] for r in rows if r["uav"] != "-1"} <= {"True", "False"}
    assert {r["los"] for r in rows if r["uav"] == "-1"} == {""}
    assert {r["outage"] for r in rows} <= {"ok", "unserved", "nlos", "rate", "embb"}
    # a link message whose tick has no user state is skipped; the later ones are kept
    states = run.messages["/ue/state"][1:]
    cut = run.with_messages({**run.messages, "/ue/state": states})
    table = user_table(cut)
    links = mem.topic(LinkState.topic)[1:]
    assert len(table["ue"]) == 20 * len(links)
    last = links[-1]
    assert table["rate_bps"][-20:][last.ue].tolist() == last.rate_bps.tolist()
    # no link messages at all: every user unserved
    none = user_table(without(run, "/link/state"))
    assert np.all(none["uav"] == -1) and np.all(none["rate_bps"] == 0.0)


def empty_log(run):
    return run.with_messages({}, [])


def test_an_empty_log_gives_empty_tables_and_plots(logged, tmp_path):
    run, _, _ = logged
    empty = empty_log(run)
    assert user_table(empty) == {}
    assert per_user_mean_bps(empty).shape == (0,)
    paths = write_csv(empty, tmp_path / "csv")
    assert [p.name for p in paths] == [
        f"run-{k}.csv" for k in ("ticks", "users", "uavs", "per-user", "per-class", "per-uav")
    ]
    # an empty first run is skipped, the others are still drawn
    figs = dict(figures([empty, run], ["empty", "run"]))
    for ax in figs["throughput.png"].axes:
        assert [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")] == [
            "run"
        ]
        assert warmup_spans(ax) == []  # the warm-up is shaded from the first run only
    # no buildings and no UAV state: an empty map of the region
    bare = without(run, "/world/buildings", "/uav/state")
    ax = dict(figures([bare]))["run-trajectories.png"].axes[0]
    assert len(ax.patches) == 0 and not [ln for ln in ax.get_lines() if ln.get_label().startswith("UAV ")]
    alone = dict(figures([empty]))
    assert set(alone) == {*ALL_PLOTS, "run-trajectories.png", "run-uav_load.png", "run-los_coverage.png"}
    close_all(figs)
    close_all(alone)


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
    single = run.with_messages({**run.messages, "/metrics": one})
    ax = dict(figures([single]))["urllc_satisfaction.png"].axes[0]
    assert ax.get_lines()[0].get_ydata().tolist() == [1.0] * len(one)


def test_the_warm_up_is_shaded_only_when_there_is_one(logged):
    run, _, _ = logged
    for warmup, spans in ((0.0, []), (1.0, [(0.0, 1.0)]), (12.0, [(0.0, 12.0)])):
        ax = dict(figures([with_scenario(run, warmup_s=warmup)]))["urllc_satisfaction.png"].axes[0]
        assert warmup_spans(ax) == spans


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
    paths = write_plots([run], out)  # an existing folder is fine
    figs = dict(figures([run]))
    for p in paths:
        fw, fh = figs[p.name].get_size_inches()
        w, h, dpi = png_size_and_dpi(p)
        assert dpi == pytest.approx(100, abs=0.01)
        assert (w, h) != (fw * 100, fh * 100)  # the tight box, not the whole canvas
    close_all(figs)


def test_csv_tables_have_their_columns(logged, tmp_path):
    run, mem, _ = logged
    folder = tmp_path / "a" / "b"
    write_csv(run, folder)
    with pytest.raises(OutputError, match="exists; pass --force"):
        write_csv(run, folder)  # never over an earlier table
    paths = write_csv(run, folder, force=True)
    assert [p.name for p in paths][:3] == ["run-ticks.csv", "run-users.csv", "run-uavs.csv"]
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
    one = with_scenario(run.with_messages(first), warmup_s=0.0)
    (link,) = mem.topic(LinkState.topic)[:1]
    assert per_user_mean_bps(one).tolist() == [float(link.rate_bps[0]) if len(link.ue) else 0.0]


def test_a_log_cut_in_its_warm_up_gives_empty_measured_tables(tmp_path):
    """No tick measured (the log was cut before its warm-up ended): every user is still a row
    of the per-user table, with its handovers, and the CSVs are written."""
    simulate(tmp_path / "run.mcap", "scenario.warmup_s=12.0")
    cut = tmp_path / "cut.mcap"
    blob = (tmp_path / "run.mcap").read_bytes()
    cut.write_bytes(blob[: len(blob) // 4])
    short = open_log(cut, stream=True)
    paths = write_csv(short, tmp_path / "csv")
    assert short.truncated and paths
    users = next(t for name, t in csv_tables(short) if name == "per-user")
    assert len(users["ue"]) == len(users["handovers"]) == 20
