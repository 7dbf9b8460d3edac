"""Reproduce the paper's Figure 3 with netsim sweeps on Dask, and check its trends.

    python tools/reproduce_paper.py [--workers 2] [--out runs/paper] [--docs docs/results]

Runs ``scenarios/paper/fig3a.toml``, ``fig3b.toml`` and ``fig3c.toml`` (resuming any
finished runs), then writes ``fig3a.png``, ``fig3b.png``, ``fig3c.png`` (means with 95 %
confidence intervals), ``table.md`` (every point) and ``trends.md`` (each trend the paper
reports, with the numbers and whether netsim reproduces it) into the docs folder.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
CLASSES = (("mean_sum_mbps", "sum"), ("mean_urllc_mbps", "URLLC"), ("mean_embb_mbps", "eMBB"))


def mean_ci(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student t)."""
    a = np.asarray(values, dtype=float)
    if len(a) < 2:
        return float(a.mean()), 0.0
    return float(a.mean()), float(stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / np.sqrt(len(a)))


def load(out: Path, fig: str) -> list[dict[str, str]]:
    with open(out / fig / "results.csv", newline="") as f:
        return [r for r in csv.DictReader(f) if r["status"] == "ok"]


def group(
    rows: list[dict[str, str]], keys: tuple[str, ...], x: str, metric: str
) -> dict[tuple, dict[float, list[float]]]:
    g: dict[tuple, dict[float, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        g[tuple(r[k] for k in keys)][float(r[x])].append(float(r[metric]))
    return g


def _errorbars(ax, series: dict[float, list[float]], **style) -> None:
    """One curve: the mean over seeds at each x, with its 95 % confidence interval."""
    xs = sorted(series)
    m = [mean_ci(series[v]) for v in xs]
    ax.errorbar(xs, [a for a, _ in m], yerr=[c for _, c in m], capsize=3, **style)


def _figure(xlabel: str, ylabel: str, title: str, path: Path, draw) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    draw(ax)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_classes(rows, x: str, xlabel: str, title: str, path: Path) -> None:
    colors = {"sum": "black", "URLLC": "tab:green", "eMBB": "tab:blue"}

    def draw(ax) -> None:
        for metric, label in CLASSES:
            for (planner,), series in sorted(group(rows, ("planner.kind",), x, metric).items()):
                paper = planner == "paper"
                _errorbars(
                    ax,
                    series,
                    color=colors[label],
                    ls="-" if paper else "--",
                    marker="o" if paper else "s",
                    label=f"{label} ({'proposed' if paper else planner})",
                )

    _figure(xlabel, "throughput [Mbit/s]", title, path, draw)


def plot_fig3c(rows, path: Path) -> None:
    names = {"paper": "proposed", "benchmark": "existing (benchmark)", "exact": "exact"}
    colors = {"paper": "tab:red", "benchmark": "tab:gray", "exact": "tab:purple"}
    keys = ("users.count", "planner.kind")

    def draw(ax) -> None:
        for (users, planner), series in sorted(group(rows, keys, "users.speed_mps", "mean_sum_mbps").items()):
            _errorbars(
                ax,
                series,
                color=colors[planner],
                ls="-" if users == "20" else ":",
                marker="o",
                label=f"{names[planner]}, {users} users",
            )

    _figure(
        "user velocity v_max [m/s]",
        "sum throughput [Mbit/s]",
        "Fig. 3(c): sum throughput against user velocity",
        path,
        draw,
    )


def fmt(m: tuple[float, float]) -> str:
    return f"{m[0]:.1f} ± {m[1]:.1f}"


def table(rows, keys: tuple[str, ...], x: str) -> list[str]:
    lines = [
        f"| {' | '.join(keys)} | {x} | sum | URLLC | eMBB | URLLC satisfaction | n |",
        "|" + " --- |" * (len(keys) + 6),
    ]
    g = defaultdict(list)
    for r in rows:
        g[(*(r[k] for k in keys), float(r[x]))].append(r)
    for k in sorted(g, key=lambda t: (*t[:-1], t[-1])):
        rs = g[k]
        cells = [fmt(mean_ci([float(r[mm]) for r in rs])) for mm, _ in CLASSES]
        sat = fmt(mean_ci([float(r["urllc_satisfaction"]) * 100 for r in rs])) + " %"
        lines.append(f"| {' | '.join(k[:-1])} | {k[-1]:g} | {' | '.join(cells)} | {sat} | {len(rs)} |")
    return lines


def verdict(ok: bool) -> str:
    return "**reproduced**" if ok else "**not reproduced**"


def means(
    rows, planner: str, x: str, metric: str, extra: dict[str, str] | None = None
) -> list[tuple[float, float]]:
    sel = [
        r for r in rows if r["planner.kind"] == planner and all(r[k] == v for k, v in (extra or {}).items())
    ]
    g = defaultdict(list)
    for r in sel:
        g[float(r[x])].append(float(r[metric]))
    return [(v, float(np.mean(g[v]))) for v in sorted(g)]


def trends(a_rows, b_rows, c_rows) -> list[str]:
    out = [
        "# Trends of the paper's Fig. 3 in netsim's reproduction",
        "",
        "Generated by `python tools/reproduce_paper.py`; means over seeds, `paper` planner unless said.",
        "",
    ]
    # Fig 3a
    u = means(a_rows, "paper", "uavs.coverage_radius_m", "mean_urllc_mbps")
    e = means(a_rows, "paper", "uavs.coverage_radius_m", "mean_embb_mbps")
    s = means(a_rows, "paper", "uavs.coverage_radius_m", "mean_sum_mbps")
    row = lambda ms: ", ".join(f"{v:g}: {m:.1f}" for v, m in ms)  # noqa: E731
    out += [
        "## Fig. 3(a): coverage radius R",
        "",
        f"- URLLC throughput rises with R ({row(u)} Mbit/s): {verdict(u[-1][1] > u[0][1])}.",
        f"- eMBB throughput falls with R ({row(e)}): {verdict(e[-1][1] < e[0][1])}"
        + ("" if e[-1][1] < e[0][1] else f"; it peaks at R = {max(e, key=lambda t: t[1])[0]:g} m")
        + ".",
        f"- Sum throughput rises with R ({row(s)}): {verdict(s[-1][1] > s[0][1])}.",
        "",
    ]
    # Fig 3b
    u = means(b_rows, "paper", "buildings.count", "mean_urllc_mbps")
    e = means(b_rows, "paper", "buildings.count", "mean_embb_mbps")
    s = means(b_rows, "paper", "buildings.count", "mean_sum_mbps")
    du, de = 1 - u[-1][1] / u[0][1], 1 - e[-1][1] / e[0][1]
    out += [
        "## Fig. 3(b): number of obstacles (35 users)",
        "",
        f"- URLLC throughput falls ({row(u)}): {verdict(u[-1][1] < u[0][1])}.",
        f"- eMBB throughput falls ({row(e)}): {verdict(e[-1][1] < e[0][1])}.",
        f"- Sum throughput falls ({row(s)}): {verdict(s[-1][1] < s[0][1])}.",
        f"- URLLC falls faster than eMBB ({du:.0%} against {de:.0%} from the fewest to the most "
        f"obstacles): {verdict(du > de)}.",
        "",
    ]
    # Fig 3c
    out += ["## Fig. 3(c): proposed against the benchmark, against user velocity", ""]
    for users in ("15", "20"):
        p = means(c_rows, "paper", "users.speed_mps", "mean_sum_mbps", {"users.count": users})
        b = means(c_rows, "benchmark", "users.speed_mps", "mean_sum_mbps", {"users.count": users})
        x = means(c_rows, "exact", "users.speed_mps", "mean_sum_mbps", {"users.count": users})
        above = all(pm > bm for (_, pm), (_, bm) in zip(p, b, strict=True))
        sp, sb = statistics.pstdev([m for _, m in p]), statistics.pstdev([m for _, m in b])
        out += [
            f"- {users} users: proposed {row(p)}; benchmark {row(b)}; exact {row(x)} Mbit/s.",
            f"  - proposed above the benchmark at every velocity: {verdict(above)}.",
            f"  - proposed steadier across velocities (std of the means {sp:.1f} against {sb:.1f}): "
            f"{verdict(sp < sb)}.",
        ]
    return out


def main() -> int:
    sys.path.insert(0, str(ROOT))
    from netsim.sweep import load_sweep, run_sweep

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "paper")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "results")
    args = ap.parse_args()
    t0 = time.monotonic()
    for fig in ("fig3a", "fig3b", "fig3c"):
        sw = load_sweep(ROOT / "scenarios" / "paper" / f"{fig}.toml")
        t1 = time.monotonic()
        ran, skipped, failed = run_sweep(sw, args.out / fig, workers=args.workers)
        print(
            f"{fig}: {ran} runs in {time.monotonic() - t1:.0f} s ({skipped} already done, {failed} failed)",
            flush=True,
        )
    took = time.monotonic() - t0
    a, b, c = (load(args.out, f) for f in ("fig3a", "fig3b", "fig3c"))
    args.docs.mkdir(parents=True, exist_ok=True)
    plot_classes(
        a,
        "uavs.coverage_radius_m",
        "UAV coverage radius R [m]",
        "Fig. 3(a): throughput against the coverage radius",
        args.docs / "fig3a.png",
    )
    plot_classes(
        b,
        "buildings.count",
        "number of obstacles",
        "Fig. 3(b): throughput against obstacles (35 users)",
        args.docs / "fig3b.png",
    )
    plot_fig3c(c, args.docs / "fig3c.png")
    lines = [
        "# Every point of the reproduction (mean ± 95 % CI over seeds, Mbit/s)",
        "",
        "## Fig. 3(a)",
        "",
        *table(a, ("planner.kind",), "uavs.coverage_radius_m"),
        "",
        "## Fig. 3(b)",
        "",
        *table(b, ("planner.kind",), "buildings.count"),
        "",
        "## Fig. 3(c)",
        "",
        *table(c, ("users.count", "planner.kind"), "users.speed_mps"),
        "",
    ]
    (args.docs / "table.md").write_text("\n".join(lines))
    (args.docs / "trends.md").write_text("\n".join(trends(a, b, c)) + "\n")
    print(
        f"reproduction: {len(a) + len(b) + len(c)} runs, sweeps took {took:.0f} s "
        f"({took / 60:.1f} min) on {args.workers} workers; wrote {args.docs}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
