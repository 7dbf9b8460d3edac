"""``netsim analyze``: summaries, tidy CSV tables and plots, from logs alone."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from netsim.analysis.entities import Breakdown, BreakdownBuilder, breakdown
from netsim.analysis.summary import RunSummary, Summarizer
from netsim.log.reader import RunLog
from netsim.outputs import check_output, write_atomic
from netsim.radio.channel import snr_needed
from netsim.record.records import URLLC_STATES


def summarize_log(run: RunLog) -> RunSummary:
    """The run's summary recomputed from its records (equal to what ``netsim run`` printed)."""
    s = Summarizer(run.scenario.scenario.tick_s, run.scenario.scenario.warmup_s)
    for rec in run.records(Summarizer.topics):
        s.emit(rec)
    return s.summary()


def summary_and_breakdown(run: RunLog) -> tuple[RunSummary, Breakdown]:
    """:func:`summarize_log` and :func:`breakdown_of` in one read of the log (each record
    built once, for both)."""
    sc = run.scenario.scenario
    s = Summarizer(sc.tick_s, sc.warmup_s)
    b = BreakdownBuilder(sc.tick_s, sc.warmup_s)
    for rec in run.records(Summarizer.topics | BreakdownBuilder.topics):
        s.emit(rec)
        b.emit(rec)
    return s.summary(), b.result()


def _write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    keys = list(columns)
    n = len(columns[keys[0]]) if keys else 0
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        cols = [columns[k].tolist() for k in keys]
        for i in range(n):
            w.writerow([c[i] for c in cols])


def user_table(run: RunLog) -> dict[str, np.ndarray]:
    """One row per user per tick: state, serving UAV and link (empty link fields if unserved)."""
    ue = run.table("/ue/state")
    if not ue:
        return {}
    times = np.round(ue["time_s"] * 1e9).astype(np.int64)
    n_rows = len(times)
    uav = np.full(n_rows, -1)
    los = np.zeros(n_rows, dtype=bool)
    dist = np.full(n_rows, np.nan)
    snr = np.full(n_rows, np.nan)
    rate = np.zeros(n_rows)
    ok = np.zeros(n_rows, dtype=bool)
    shadow = np.full(n_rows, np.nan)
    fading = np.full(n_rows, np.nan)
    # rows are (tick, id) in order; a link row maps to tick index * users + ue
    n_users = int(ue["id"].max()) + 1 if n_rows else 0
    tick_of = {t: k for k, t in enumerate(np.unique(times))}
    for msg in run.messages.get("/link/state", []):
        k = tick_of.get(msg["time_ns"])
        if k is None:
            continue
        rows = k * n_users + np.array(msg["ue"], dtype=np.int64)
        uav[rows] = msg["uav"]
        los[rows] = msg["los"]
        dist[rows] = msg["distance_m"]
        snr[rows] = msg["snr_db"]
        rate[rows] = msg["rate_bps"]
        ok[rows] = msg["urllc_ok"]
        shadow[rows] = msg["shadowing_db"]
        fading[rows] = msg["fading_db"]
    out = {("ue" if k == "id" else k): v for k, v in ue.items()}
    # LoS is known for a served user's link only: None (an empty CSV cell) for the others, so
    # that counting False never counts the unserved
    los_col = np.array(
        [v if u >= 0 else None for u, v in zip(uav.tolist(), los.tolist(), strict=True)], dtype=object
    )
    out.update(uav=uav, los=los_col, distance_m=dist, snr_db=snr, rate_bps=rate, urllc_ok=ok)
    out.update(shadowing_db=shadow, fading_db=fading, warmup=in_warmup(run, ue["time_s"]))
    return out


def in_warmup(run: RunLog, time_s: np.ndarray) -> np.ndarray:
    """True for samples of the warm-up (``scenario.warmup_s``), which no metric counts."""
    return np.asarray(time_s < run.scenario.scenario.warmup_s - 1e-9)


def _with_warmup(run: RunLog, table: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {**table, "warmup": in_warmup(run, table["time_s"])} if table else table


def _shade_warmup(ax: object, run: RunLog) -> None:
    w = run.scenario.scenario.warmup_s
    if w > 0:
        ax.axvspan(0, w, color="0.9", zorder=0, label="warm-up (not measured)")  # type: ignore[attr-defined]


def output_stems(runs: Sequence[RunLog]) -> list[str]:
    """A distinct file-name stem per log: its own stem, else its folder and stem (a/run,
    b/run give a-run, b-run), else a number after it."""
    stems = [r.path.stem for r in runs]
    if len(set(stems)) == len(stems):
        return stems
    out: list[str] = []
    for r, stem in zip(runs, stems, strict=True):
        name = f"{r.path.resolve().parent.name}-{stem}" if stems.count(stem) > 1 else stem
        base, k = name, 2
        while name in out:
            name, k = f"{base}-{k}", k + 1
        out.append(name)
    return out


def csv_text(columns: dict[str, np.ndarray]) -> bytes:
    """A table as CSV (a header row, then one row per entity; NaN and None as empty)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    keys = list(columns)
    w.writerow(keys)
    cols = [columns[k].tolist() for k in keys]
    for row in zip(*cols, strict=True):
        w.writerow(["" if v is None or (isinstance(v, float) and v != v) else v for v in row])
    return buf.getvalue().encode()


def csv_tables(run: RunLog, parts: Breakdown | None = None) -> Iterator[tuple[str, dict[str, np.ndarray]]]:
    """(name, table) of every CSV table of a run: per tick, per user and tick, per UAV and
    tick, and the per-user, per-class and per-UAV summaries."""
    yield "ticks", _with_warmup(run, run.table("/metrics"))
    yield "users", user_table(run)
    uavs = {("uav" if k == "id" else k): v for k, v in run.table("/uav/state").items()}
    yield "uavs", _with_warmup(run, uavs)
    parts = parts or breakdown_of(run)
    yield "per-user", parts.users
    yield "per-class", parts.classes
    yield "per-uav", parts.uavs


def breakdown_of(run: RunLog) -> Breakdown:
    sc = run.scenario.scenario
    return breakdown(run.records(BreakdownBuilder.topics), sc.tick_s, sc.warmup_s)


def write_csv(
    run: RunLog, folder: Path, stem: str | None = None, force: bool = False, parts: Breakdown | None = None
) -> list[Path]:
    """``<stem>-<table>.csv`` for every table of :func:`csv_tables`, each written whole."""
    stem = stem or run.path.stem
    tables = list(csv_tables(run, parts))
    paths = [folder / f"{stem}-{name}.csv" for name, _ in tables]
    for path in paths:  # refuse before writing anything
        check_output(path, [run.path], force, "table")
    for path, (_, table) in zip(paths, tables, strict=True):
        write_atomic(path, csv_text(table), [run.path], force, "table")
    return paths


def plot_names(runs: Sequence[RunLog], stems: Sequence[str] | None = None) -> list[str]:
    """The files :func:`write_plots` writes, in its order."""
    stems = list(stems or output_stems(runs))
    names = list(COMBINED)
    for run, stem in zip(runs, stems, strict=True):
        names += [f"{stem}-{kind}.png" for kind in PER_RUN]
        if math.isfinite(run.scenario.uavs.battery_wh):
            names.append(f"{stem}-battery.png")
    return names


def write_plots(
    runs: Sequence[RunLog], folder: Path, stems: Sequence[str] | None = None, force: bool = False
) -> list[Path]:
    """Every plot of :func:`figures` as a PNG file in ``folder``, each written whole."""
    stems = list(stems or output_stems(runs))
    inputs = [r.path for r in runs]
    paths = [folder / name for name in plot_names(runs, stems)]
    for path in paths:
        check_output(path, inputs, force, "plot")
    out = []
    for path, (name, fig) in zip(paths, figures(runs, stems), strict=True):
        assert path.name == name
        _save(fig, path, inputs, force)
        out.append(path)
    return out


COMBINED = (
    "throughput.png",
    "user_throughput_cdf.png",
    "urllc_satisfaction.png",
    "urllc_outage_causes.png",
    "snr_cdf.png",
    "planner_time.png",
)
PER_RUN = ("trajectories", "uav_load", "los_coverage")


def figures(runs: Sequence[RunLog], stems: Sequence[str] | None = None) -> Iterator[tuple[str, Any]]:
    """(file name, matplotlib figure) for every plot of :func:`write_plots`, in its order,
    one at a time (each is saved and closed before the next is drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    stems = list(stems or output_stems(runs))
    labels = dict(zip((id(r) for r in runs), stems, strict=True))
    yield "throughput.png", _throughput_figure(runs, labels)
    yield "user_throughput_cdf.png", _user_cdf_figure(runs, labels)
    yield "urllc_satisfaction.png", _satisfaction_figure(runs, labels)
    yield "urllc_outage_causes.png", _causes_figure(runs, labels)
    yield "snr_cdf.png", _snr_figure(runs, labels)
    yield "planner_time.png", _planner_time_figure(runs, labels)
    for run, stem in zip(runs, stems, strict=True):
        yield f"{stem}-trajectories.png", _trajectory_figure(run, stem)
        yield f"{stem}-uav_load.png", _load_figure(run, stem)
        yield f"{stem}-los_coverage.png", _coverage_figure(run, stem)
        if math.isfinite(run.scenario.uavs.battery_wh):
            yield f"{stem}-battery.png", _battery_figure(run, stem)


def per_user_mean_bps(run: RunLog) -> np.ndarray:
    """Each user's mean throughput over the measured ticks (the warm-up left out) [bit/s]."""
    users = user_table(run)
    if not users or len(users["ue"]) == 0:
        return np.zeros(0)
    n = int(users["ue"].max()) + 1
    measured = ~users["warmup"]
    ticks = int(measured.sum()) // n  # every tick holds every user
    sums = np.bincount(users["ue"][measured], weights=users["rate_bps"][measured], minlength=n)
    return sums / max(ticks, 1)


def _rolling(y: np.ndarray, win: int) -> np.ndarray:
    """The trailing mean over ``win`` samples (fewer at the start)."""
    c = np.cumsum(np.concatenate([[0.0], y]))
    k = np.arange(1, len(y) + 1)
    lo = np.maximum(k - win, 0)
    return (c[k] - c[lo]) / (k - lo)


def _window(run: RunLog) -> tuple[int, float]:
    """The rolling-mean window: 10 s or two planning slots, whichever is longer."""
    sc = run.scenario.scenario
    seconds = max(10.0, 2 * sc.epoch_s)
    return max(1, round(seconds / sc.tick_s)), seconds


def _throughput_figure(runs: Sequence[RunLog], labels: dict[int, str]) -> Any:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    seconds = 10.0
    for k, run in enumerate(runs):
        m = run.table("/metrics")
        if not m:
            continue
        if k == 0:
            for ax in axes:
                _shade_warmup(ax, run)
        win, seconds = _window(run)
        color = f"C{k % 10}"
        for ax, key in zip(axes, ("sum_bps", "urllc_bps", "embb_bps"), strict=True):
            y = m[key] / 1e6
            ax.plot(m["time_s"], y, lw=0.6, alpha=0.35, color=color)
            ax.plot(m["time_s"], _rolling(y, win), lw=1.8, color=color, label=labels[id(run)])
    for ax, name in zip(axes, ("all users", "URLLC users", "eMBB users"), strict=True):
        ax.set_ylabel(f"{name} [Mbit/s]")
        ax.set_ylim(bottom=0)
    axes[-1].set_xlabel("simulation time [s]")
    _legend(axes[0])
    axes[0].set_title(f"Sum throughput by class: per tick (faint) and {seconds:g} s rolling mean (bold)")
    return fig


def _ecdf(ax: Any, x: np.ndarray, **kw: Any) -> None:
    """The empirical CDF as a step from 0 (left of the smallest value) to 1."""
    xs = np.sort(x)
    n = len(xs)
    ax.step(np.concatenate([[xs[0]], xs]), np.arange(n + 1) / n, where="post", **kw)


def _user_cdf_figure(runs: Sequence[RunLog], labels: dict[int, str]) -> Any:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    req = runs[0].scenario.traffic.urllc_rate_bps / 1e6 if runs else 0.0
    for k, run in enumerate(runs):
        per_user = per_user_mean_bps(run) / 1e6
        kinds = _kinds(run)
        for ax, kind in zip(axes, ("urllc", "embb"), strict=True):
            x = per_user[kinds == kind] if len(kinds) == len(per_user) else np.zeros(0)
            if len(x):
                _ecdf(ax, x, color=f"C{k % 10}", label=f"{labels[id(run)]} ({len(x)} users)")
    for ax, name in zip(axes, ("URLLC", "eMBB"), strict=True):
        ax.axvline(req, color="k", ls="--", lw=1, label=f"R_req = {req:g} Mbit/s")
        ax.set_xlabel(f"{name} user's mean rate after the warm-up [Mbit/s]")
        ax.set_xlim(left=0)
        ax.set_ylim(0, 1.02)
        ax.set_title(f"{name} users")
        _legend(ax, loc="lower right")
    axes[0].set_ylabel("fraction of users with at most this rate")
    fig.suptitle("Per-user mean rate, CDF by class (unserved ticks count as 0)")
    return fig


def _kinds(run: RunLog) -> np.ndarray:
    ue = run.messages.get("/ue/state", [])
    return np.array(ue[0]["kind"]) if ue else np.zeros(0, dtype=str)


def _satisfaction_figure(runs: Sequence[RunLog], labels: dict[int, str]) -> Any:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4))
    for k, run in enumerate(runs):
        m = run.table("/metrics")
        if not m or not np.any(m["urllc_total"]):
            continue
        if k == 0:
            _shade_warmup(ax, run)
        frac = m["urllc_satisfied"] / np.maximum(m["urllc_total"], 1)
        win, seconds = _window(run)
        color = f"C{k % 10}"
        ax.plot(m["time_s"], frac, lw=0.6, alpha=0.35, color=color)
        ax.plot(
            m["time_s"],
            _rolling(frac, win),
            lw=1.8,
            color=color,
            label=f"{labels[id(run)]} ({seconds:g} s mean)",
        )
    ax.axhline(1.0, color="k", ls="--", lw=1, label="target: every URLLC user satisfied")
    ax.set_xlabel("simulation time [s]")
    ax.set_ylabel("URLLC users satisfied (fraction)")
    ax.set_ylim(0, 1.05)
    ax.set_title("URLLC satisfaction (LoS and rate >= R_req) over time")
    _legend(ax, loc="lower left")
    return fig


CAUSE_COLORS = {"ok": "#1b9e4b", "rate": "#d633bf", "nlos": "#ff8c00", "unserved": "#e31a1c"}
CAUSE_LABELS = {
    "ok": "ok: LoS and rate >= R_req",
    "rate": "rate: LoS, rate < R_req",
    "nlos": "nlos: served, link blocked",
    "unserved": "unserved: no UAV in range / no antenna",
}


def _causes_figure(runs: Sequence[RunLog], labels: dict[int, str]) -> Any:
    """Per run, the URLLC users in each state over time, stacked (fractions of the URLLC
    users, a rolling mean so that a tick's flicker does not hide the trend)."""
    import matplotlib.pyplot as plt

    shown = list(runs[:6])
    fig, axes = plt.subplots(
        max(len(shown), 1), 1, figsize=(10, 2.6 * max(len(shown), 1) + 0.8), squeeze=False
    )
    for ax, run in zip(axes[:, 0], shown, strict=False):
        t, counts = outage_counts(run)
        total = counts.sum(axis=0)
        win, seconds = _window(run)
        if len(t) and total.max() > 0:
            frac = [_rolling(counts[k] / np.maximum(total, 1), win) for k in range(len(URLLC_STATES))]
            ax.stackplot(
                t,
                *frac,
                colors=[CAUSE_COLORS[s] for s in URLLC_STATES],
                labels=[CAUSE_LABELS[s] for s in URLLC_STATES],
            )
            _shade_warmup(ax, run)
        else:
            ax.text(0.5, 0.5, "no URLLC users", transform=ax.transAxes, ha="center")
        ax.set_ylim(0, 1)
        ax.set_ylabel("URLLC users")
        ax.set_title(f"{labels[id(run)]}: URLLC users by state ({seconds:g} s rolling mean)", fontsize=10)
    axes[-1, 0].set_xlabel("simulation time [s]")
    _legend(axes[0, 0], loc="lower left")
    if len(runs) > len(shown):
        fig.suptitle(f"first {len(shown)} of {len(runs)} runs", fontsize=9)
    return fig


def outage_counts(run: RunLog) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and, per tick, the URLLC users in each state of URLLC_STATES: (4, ticks)."""
    msgs = run.messages.get("/ue/state", [])
    t = np.array([m["time_ns"] for m in msgs], dtype=np.float64) / 1e9
    counts = np.zeros((len(URLLC_STATES), len(msgs)), dtype=np.int64)
    for j, m in enumerate(msgs):
        for k, state in enumerate(URLLC_STATES):
            counts[k, j] = m["outage"].count(state)
    return t, counts


def _snr_figure(runs: Sequence[RunLog], labels: dict[int, str]) -> Any:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 5))
    for k, run in enumerate(runs):
        link = run.table("/link/state")
        if not link:
            continue
        keep = ~in_warmup(run, link["time_s"]) & np.isfinite(link["snr_db"])
        for los, ls, name in ((True, "-", "LoS"), (False, "--", "NLoS")):
            x = link["snr_db"][keep & (link["los"] == los)]
            if len(x):
                _ecdf(
                    ax, x, color=f"C{k % 10}", ls=ls, label=f"{labels[id(run)]}: {name} ({len(x)} link-ticks)"
                )
    if runs and not ax.get_legend_handles_labels()[0]:
        ax.text(0.5, 0.5, "no link served after the warm-up", transform=ax.transAxes, ha="center")
    if runs:
        sc = runs[0].scenario
        need = 10 * math.log10(snr_needed(sc.traffic.urllc_rate_bps, sc.radio.bandwidth_hz))
        ax.axvline(need, color="k", ls=":", lw=1, label=f"SNR for R_req ({need:.1f} dB)")
    ax.set_xlabel("instantaneous SNR of the serving link [dB]")
    ax.set_ylabel("fraction of served link-ticks")
    ax.set_ylim(0, 1.02)
    ax.set_title("SNR of served links by LoS state, after the warm-up")
    _legend(ax, loc="upper left")
    return fig


def _planner_time_figure(runs: Sequence[RunLog], labels: dict[int, str]) -> Any:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4))
    any_time = False
    for k, run in enumerate(runs):
        plans = run.messages.get("/plan", [])
        if not plans:
            continue
        t = np.array([m["time_ns"] for m in plans]) / 1e9
        ms = np.array([sum(m["wall_time_s"]) for m in plans]) * 1e3
        if np.any(ms > 0):
            any_time = True
            ax.plot(
                t,
                ms,
                "o-",
                ms=2.5,
                lw=0.8,
                color=f"C{k % 10}",
                label=f"{labels[id(run)]} (median {np.median(ms):.2g} ms)",
            )
    if any_time:
        ax.set_yscale("log")
    else:
        ax.text(
            0.5,
            0.5,
            "no planning times recorded (--reproducible logs record 0)",
            transform=ax.transAxes,
            ha="center",
        )
    ax.set_xlabel("simulation time [s]")
    ax.set_ylabel("planning wall time per epoch, all UAVs [ms]")
    ax.set_title("Planner time per epoch (this machine; the one field of the log that is not deterministic)")
    _legend(ax)
    return fig


def _uav_colors(k: int) -> list[Any]:
    import matplotlib.pyplot as plt

    if k <= 10:
        return [plt.get_cmap("tab10")(j) for j in range(k)]
    if k <= 20:
        return [plt.get_cmap("tab20")(j) for j in range(k)]
    return [plt.get_cmap("turbo")(j / max(k - 1, 1)) for j in range(k)]


def _buildings(ax: Any, run: RunLog, fig: Any) -> None:
    """Footprints filled by height (a colour bar in metres); infinitely tall ones black."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    blds = run.messages.get("/world/buildings", [])
    if not blds or not blds[0]["footprints"]:
        return
    feet = [np.array(f) for f in blds[0]["footprints"]]
    tops = np.array([np.inf if b[5] is None else b[5] for b in blds[0]["boxes"]], dtype=float)
    finite = np.isfinite(tops)
    hi = float(tops[finite].max()) if finite.any() else 1.0
    coll = PolyCollection(feet, cmap="Greys", edgecolors="0.4", linewidths=0.3, zorder=1)
    coll.set_array(np.where(finite, tops, hi))
    coll.set_clim(0, hi)
    ax.add_collection(coll)
    yards = [np.array(r) for hs in blds[0].get("holes", []) for r in hs]
    if yards:  # courtyards: open ground inside a footprint
        ax.add_collection(
            PolyCollection(yards, facecolors="white", edgecolors="0.4", linewidths=0.3, zorder=1)
        )
    bar = fig.colorbar(coll, ax=ax, shrink=0.6, pad=0.02)
    bar.set_label("building height [m]" + ("" if finite.all() else " (black: infinitely tall)"))
    plt.setp(bar.ax.get_yticklabels(), fontsize=8)


def _trajectory_figure(run: RunLog, stem: str) -> Any:
    """Buildings by height, users' paths by class, UAV paths (○ start, ■ end), and the
    coverage circles of radius R at the start of the measurement and at the end."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    fig, ax = plt.subplots(figsize=(10, 8))
    w, h = run.scenario.region.size_m
    _buildings(ax, run, fig)
    ue = run.table("/ue/state")
    for kind, color in (("urllc", "#c0392b"), ("embb", "#2e6fd8")):
        if not ue:
            break
        sel = ue["kind"] == kind
        for i in np.unique(ue["id"][sel]):
            mine = sel & (ue["id"] == i)
            ax.plot(ue["x"][mine], ue["y"][mine], lw=0.5, alpha=0.45, color=color, zorder=2)
    uav = run.table("/uav/state")
    ids = np.unique(uav["id"]) if uav else np.zeros(0, int)
    colors = _uav_colors(len(ids))
    radius = run.scenario.uavs.coverage_radius_m
    times = np.unique(uav["time_s"]) if uav else np.zeros(0)
    measured = times[times >= run.scenario.scenario.warmup_s - 1e-9] if len(times) else times
    marks = [(measured[0], ":"), (times[-1], "-")] if len(measured) else []
    handles = []
    for j, c in zip(ids, colors, strict=True):
        sel = uav["id"] == j
        x, y = uav["x"][sel], uav["y"][sel]
        (line,) = ax.plot(x, y, lw=1.4, color=c, zorder=3, label=f"UAV {j}")
        handles.append(line)
        ax.plot(x[:1], y[:1], "o", mfc="white", mec=c, ms=6, zorder=4)
        ax.plot(x[-1:], y[-1:], "s", color=c, ms=6, zorder=4)
        for t, ls in marks:
            at = sel & np.isclose(uav["time_s"], t)
            if np.any(at):
                ax.add_patch(
                    Circle(
                        (uav["x"][at][0], uav["y"][at][0]), radius, fill=False, ec=c, ls=ls, lw=0.9, zorder=3
                    )
                )
    keys = [
        Line2D([], [], color="#c0392b", lw=1, label="URLLC user path"),
        Line2D([], [], color="#2e6fd8", lw=1, label="eMBB user path"),
        Line2D([], [], ls="", marker="o", mfc="white", mec="k", label="UAV start"),
        Line2D([], [], ls="", marker="s", color="k", label="UAV end"),
    ]
    if marks:
        keys.append(
            Line2D([], [], color="k", ls=":", lw=0.9, label=f"R = {radius:g} m at t = {marks[0][0]:g} s")
        )
        keys.append(
            Line2D([], [], color="k", ls="-", lw=0.9, label=f"R = {radius:g} m at t = {marks[1][0]:g} s")
        )
    ax.set_xlim(0, w)
    ax.set_ylim(0, h)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{stem}: UAV and user paths over the city")
    ncol = 1 if len(handles) <= 16 else 2 if len(handles) <= 40 else 3
    ax.legend(
        handles=keys + handles,
        fontsize=7,
        loc="upper left",
        bbox_to_anchor=(1.18, 1.0),
        ncol=ncol,
        frameon=False,
    )
    return fig


def _load_figure(run: RunLog, stem: str) -> Any:
    """Top: the fleet's users served against its antenna slots in service. Bottom: each UAV's
    load, served / l, per tick (a row per UAV: readable for 200 UAVs)."""
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 7), sharex=True, height_ratios=[1, 2])
    uav = run.table("/uav/state")
    if uav:
        t = np.unique(uav["time_s"])
        k = len(np.unique(uav["id"]))
        served = uav["served"].reshape(len(t), k)
        cap = uav["capacity"].reshape(len(t), k)
        air = (uav["mode"] == "air").reshape(len(t), k)
        top.plot(t, served.sum(axis=1), lw=1.2, label="users served")
        top.plot(
            t, (cap * air).sum(axis=1), lw=1.2, ls="--", color="k", label="antenna slots in service (Σ l)"
        )
        top.axhline(
            run.scenario.users.count, color="0.5", lw=0.8, ls=":", label=f"users ({run.scenario.users.count})"
        )
        _shade_warmup(top, run)
        dt = run.scenario.scenario.tick_s
        im = bottom.imshow(
            (served / np.maximum(cap, 1)).T,
            aspect="auto",
            origin="lower",
            cmap="viridis",
            vmin=0,
            vmax=1,
            extent=(t[0], t[-1] + dt, -0.5, k - 0.5),
            interpolation="nearest",
        )
        bar = fig.colorbar(im, ax=bottom, pad=0.01)
        bar.set_label("served / antennas l")
        from matplotlib.ticker import MaxNLocator

        bottom.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=min(k, 12)))
    top.set_ylim(bottom=0)
    top.set_ylabel("users")
    top.set_title(f"{stem}: load against capacity (l = {run.scenario.uavs.antennas} antennas per UAV)")
    _legend(top, loc="lower right")
    bottom.set_ylabel("UAV")
    bottom.set_xlabel("simulation time [s]")
    return fig


def city_of(run: RunLog) -> Any:
    """The run's city rebuilt from its ``/world/buildings`` record: box buildings when every
    footprint is its box's rectangle, else the footprints extruded to their tops."""
    from netsim.world.buildings import Buildings

    size = tuple(run.scenario.region.size_m)
    blds = run.messages.get("/world/buildings", [])
    if not blds or not blds[0]["boxes"]:
        return Buildings.from_boxes(np.zeros((0, 6)), size)  # type: ignore[arg-type]
    boxes = np.array([[np.inf if v is None else v for v in b] for b in blds[0]["boxes"]], dtype=float)
    feet = [np.array(f, dtype=float) for f in blds[0]["footprints"]]
    rect = not any(blds[0].get("holes", [])) and all(
        len(f) == 4 and set(f[:, 0]) == {b[0], b[3]} and set(f[:, 1]) == {b[1], b[4]}
        for f, b in zip(feet, boxes, strict=True)
    )
    if rect:
        return Buildings.from_boxes(boxes, size)  # type: ignore[arg-type]
    holes = [tuple(np.array(r, dtype=float) for r in hs) for hs in blds[0].get("holes", [])]
    return Buildings.from_polygons(feet, boxes[:, 5], size, holes or None)  # type: ignore[arg-type]


COVERAGE_CELLS = 120  # cells along the longer side of the region
COVERAGE_SAMPLES = 60  # ticks sampled evenly from the measured time


def los_coverage(run: RunLog) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Per ground cell (at the users' height), the fraction of sampled measured ticks with
    LoS to at least one in-service UAV within R; NaN inside buildings. Returns the grid
    (rows y, columns x) and its extent (x0, x1, y0, y1)."""
    from netsim.world.los import inside_footprint, line_of_sight

    sc = run.scenario
    w, h = sc.region.size_m
    cell = max(w, h) / COVERAGE_CELLS
    nx, ny = max(1, round(w / cell)), max(1, round(h / cell))
    gx, gy = (np.arange(nx) + 0.5) * w / nx, (np.arange(ny) + 0.5) * h / ny
    xy = np.column_stack([np.tile(gx, ny), np.repeat(gy, nx)])
    city = city_of(run)
    indoor = inside_footprint(city, xy)
    hits = np.zeros(len(xy))
    uav = run.table("/uav/state")
    samples = 0
    if uav:
        t = np.unique(uav["time_s"])
        t = t[t >= sc.scenario.warmup_s - 1e-9]
        for ti in (
            t[np.unique(np.linspace(0, len(t) - 1, min(COVERAGE_SAMPLES, len(t))).round().astype(int))]
            if len(t)
            else []
        ):
            at = np.isclose(uav["time_s"], ti) & (uav["mode"] == "air")
            samples += 1
            if not np.any(at):
                continue
            pos = np.column_stack([uav["x"][at], uav["y"][at], uav["z"][at]])
            d = np.hypot(xy[:, None, 0] - pos[None, :, 0], xy[:, None, 1] - pos[None, :, 1])
            ci, uj = np.nonzero(d <= sc.uavs.coverage_radius_m)
            if len(ci) == 0:
                continue
            ground = np.column_stack([xy[ci], np.full(len(ci), sc.users.height_m)])
            seen = line_of_sight(city, pos[uj], ground)
            covered = np.zeros(len(xy), dtype=bool)
            covered[ci[seen]] = True
            hits += covered
    frac = hits / max(samples, 1)
    frac[indoor] = np.nan
    return frac.reshape(ny, nx), (0.0, float(w), 0.0, float(h))


def _coverage_figure(run: RunLog, stem: str) -> Any:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 7.5))
    grid, extent = los_coverage(run)
    import matplotlib

    cmap = matplotlib.colormaps["magma"].with_extremes(bad="0.75")
    im = ax.imshow(grid, origin="lower", extent=extent, cmap=cmap, vmin=0, vmax=1, interpolation="nearest")
    bar = fig.colorbar(im, ax=ax, shrink=0.8)
    bar.set_label("fraction of time with LoS to an in-service UAV within R")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        f"{stem}: LoS coverage of the ground ({min(COVERAGE_SAMPLES, 10**9)} ticks sampled; grey: buildings)"
    )
    ax.set_aspect("equal")
    return fig


def _battery_figure(run: RunLog, stem: str) -> Any:
    """Users served over time (with a 60 s rolling mean) above each UAV's state of charge,
    every return (▼) and take-off (▲) marked: what the batteries cost the service."""
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    m = run.table("/metrics")
    n_users = max(run.scenario.users.count, 1)
    if m:
        frac = m["served"] / n_users
        top.plot(m["time_s"], frac, lw=0.6, color="0.6", label="per tick")
        win = max(1, round(60.0 / run.scenario.scenario.tick_s))
        if len(frac) >= win:
            rolling = np.convolve(frac, np.ones(win) / win, mode="valid")
            top.plot(m["time_s"][win - 1 :], rolling, lw=1.6, color="C0", label="60 s rolling mean")
    top.set_ylim(0, 1.02)
    top.set_ylabel("users served (fraction)")
    top.set_title(
        f"{stem}: service and batteries ({run.scenario.uavs.battery_wh:g} Wh, reserve "
        f"{100 * run.scenario.uavs.reserve_fraction:.0f} %, swap {run.scenario.uavs.swap_s:g} s)"
    )
    uav = run.table("/uav/state")
    if uav:
        for j in np.unique(uav["id"]):
            sel = uav["id"] == j
            bottom.plot(uav["time_s"][sel], uav["battery_fraction"][sel], lw=1.2, label=f"UAV {j}")
    bottom.axhline(run.scenario.uavs.reserve_fraction, color="k", ls="--", lw=0.8, label="reserve")
    ev = run.table("/uav/event")
    if ev:
        for what, mark in (("return", "v"), ("takeoff", "^"), ("depleted", "x")):
            sel = ev["event"] == what
            if np.any(sel):
                bottom.plot(ev["time_s"][sel], ev["battery_fraction"][sel], mark, color="k", ms=6, label=what)
                for t in ev["time_s"][sel]:
                    top.axvline(t, color="k", lw=0.5, alpha=0.4)
    bottom.set_ylim(0, 1.02)
    bottom.set_ylabel("state of charge")
    bottom.set_xlabel("simulation time [s]")
    _legend(top, loc="lower left")
    _legend(bottom, loc="lower left")
    return fig


def _legend(ax: Any, loc: str = "best") -> None:
    """A small legend, when something on the axes has a label (none for an empty log)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc=loc)


def _save(fig: Any, path: Path, inputs: Sequence[Path], force: bool) -> Path:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    return write_atomic(path, buf.getvalue(), inputs, force, "plot")
