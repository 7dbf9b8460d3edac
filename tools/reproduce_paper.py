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
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CLASSES = (("mean_sum_mbps", "sum"), ("mean_urllc_mbps", "URLLC"), ("mean_embb_mbps", "eMBB"))


def mean_ci(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % confidence interval (Student t)."""
    from netsim.analysis.stats import mean_ci as interval

    m, lo, hi = interval(values)
    return m, (0.0 if lo != lo else (hi - lo) / 2)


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


LEVEL = 0.95


def direction(c) -> str:
    """The verdict of one paired comparison: the sign of its 95 % CI (Student t) or none."""
    if c.ci_low > 0:
        return "rises significantly"
    if c.ci_high < 0:
        return "falls significantly"
    return "no significant change"


def diff(c) -> str:
    d = 1 if "mbps" in c.metric else 3
    return f"{c.mean_diff:+.{d}f} [{c.ci_low:+.{d}f}, {c.ci_high:+.{d}f}]"


def axis_trend(rows, x: str, metric: str, fixed: dict[str, str], expect: str) -> str:
    """Paired by seed along the grid axis ``x``: every value against the first, the verdict from
    the last against the first, and whether it is the paper's ``expect``ed direction."""
    from netsim.analysis.compare import compare_rows

    keys = (x, *fixed)
    sel = [r for r in rows if all(r[k] == v for k, v in fixed.items())]
    firsts = sorted({float(r[x]) for r in sel})
    comps = compare_rows(sel, keys, x, baseline=f"{firsts[0]:g}", metrics=[metric], level=LEVEL)
    comps.sort(key=lambda c: float(c.value))
    last = comps[-1]
    steps = ", ".join(f"{float(c.value):g}: {diff(c)}" for c in comps)
    got = direction(last)
    mark = "**reproduced**" if got == expect else "**not reproduced**"
    return f"{got} ({steps} against {firsts[0]:g}; n = {last.n}): {mark}"


def faster_fall(rows, x: str, planner: str) -> str:
    """URLLC falls faster than eMBB: per seed, relative change of URLLC minus that of eMBB from
    the first to the last value of ``x``; paired statistics over seeds."""
    from netsim.analysis.stats import paired_stats

    sel = [r for r in rows if r["planner.kind"] == planner]
    xs = sorted({float(r[x]) for r in sel})
    by_seed: dict[str, dict[float, dict[str, str]]] = defaultdict(dict)
    for r in sel:
        by_seed[r["seed"]][float(r[x])] = r
    d = []
    for runs in by_seed.values():
        a, b = runs[xs[0]], runs[xs[-1]]
        du = float(b["mean_urllc_mbps"]) / float(a["mean_urllc_mbps"]) - 1
        de = float(b["mean_embb_mbps"]) / float(a["mean_embb_mbps"]) - 1
        d.append(du - de)
    st = paired_stats(d, LEVEL)
    ok = st["ci_high"] < 0
    return (
        f"relative change URLLC − eMBB {st['mean_diff']:+.1%} [{st['ci_low']:+.1%}, {st['ci_high']:+.1%}] "
        f"(n = {st['n']}): {'**reproduced**' if ok else '**not reproduced**'}"
    )


def steadier(rows, users: str, a: str, b: str, resamples: int = 4999) -> str:
    """Is planner ``a`` steadier across velocities than ``b``? The spread (std) of the per-velocity
    means, a minus b, with a bootstrap CI over seeds (seeds resampled jointly: paired)."""
    sel = [r for r in rows if r["users.count"] == users]
    vs = sorted({float(r["users.speed_mps"]) for r in sel})
    seeds = sorted({r["seed"] for r in sel}, key=int)
    cube = np.full((2, len(vs), len(seeds)), np.nan)
    for r in sel:
        if r["planner.kind"] in (a, b):
            k = 0 if r["planner.kind"] == a else 1
            cube[k, vs.index(float(r["users.speed_mps"])), seeds.index(r["seed"])] = float(r["mean_sum_mbps"])

    def spread(idx: np.ndarray) -> float:
        m = cube[:, :, idx].mean(axis=2)
        return float(m[0].std() - m[1].std())

    rng = np.random.default_rng(0)
    boot = np.array([spread(rng.integers(0, len(seeds), len(seeds))) for _ in range(resamples)])
    lo, hi = np.percentile(boot, [2.5, 97.5])
    est = spread(np.arange(len(seeds)))
    ok = hi < 0
    return (
        f"std of the means {a} − {b}: {est:+.1f} [{lo:+.1f}, {hi:+.1f}] Mbit/s (bootstrap over "
        f"{len(seeds)} seeds): {'**reproduced**' if ok else '**not reproduced**'}"
    )


def planners(rows) -> list[str]:
    order = ("paper", "exact", "benchmark")
    have = {r["planner.kind"] for r in rows}
    return [p for p in order if p in have]


def trends(a_rows, b_rows, c_rows) -> list[str]:
    from netsim.analysis.compare import compare_rows

    out = [
        "# Trends of the paper's Fig. 3 in netsim's reproduction",
        "",
        "Generated by `python tools/reproduce_paper.py`. Every verdict is a paired comparison over",
        "seeds (common random numbers: runs of one seed share users, shadowing and fading): the mean",
        "difference and its 95 % Student-t confidence interval, in Mbit/s unless said. A trend along",
        "an axis compares every grid value with the first; its verdict is the sign of the CI of the",
        'last against the first ("rises significantly", "falls significantly" or "no significant',
        "change\"), and it is **reproduced** only when that is the paper's direction.",
        "",
    ]
    r = "uavs.coverage_radius_m"
    out += ["## Fig. 3(a): coverage radius R", ""]
    for planner in planners(a_rows):
        fixed = {"planner.kind": planner}
        out += [f"- `{planner}`:"]
        for metric, label, expect in (
            ("mean_urllc_mbps", "URLLC throughput rises with R", "rises significantly"),
            ("mean_embb_mbps", "eMBB throughput falls with R", "falls significantly"),
            ("mean_sum_mbps", "Sum throughput rises with R", "rises significantly"),
        ):
            out.append(f"  - {label}: {axis_trend(a_rows, r, metric, fixed, expect)}.")
    out += ["", "## Fig. 3(b): number of obstacles (35 users)", ""]
    b = "buildings.count"
    for planner in planners(b_rows):
        fixed = {"planner.kind": planner}
        out += [f"- `{planner}`:"]
        for metric, label in (
            ("mean_urllc_mbps", "URLLC throughput falls"),
            ("mean_embb_mbps", "eMBB throughput falls"),
            ("mean_sum_mbps", "Sum throughput falls"),
        ):
            out.append(f"  - {label}: {axis_trend(b_rows, b, metric, fixed, 'falls significantly')}.")
        out.append(f"  - URLLC falls faster than eMBB: {faster_fall(b_rows, b, planner)}.")
    out += ["", "## Fig. 3(c): proposed against the benchmark, against user velocity", ""]
    keys = ("planner.kind", "users.count", "users.speed_mps")
    for users in sorted({r["users.count"] for r in c_rows}, key=int):
        sel = [r for r in c_rows if r["users.count"] == users]
        comps = [
            c
            for c in compare_rows(sel, keys, "planner.kind", baseline="benchmark", metrics=["mean_sum_mbps"])
            if c.value == "paper"
        ]
        comps.sort(key=lambda c: float(dict(c.fixed)["users.speed_mps"]))
        above = all(c.ci_low > 0 for c in comps)
        cells = "; ".join(f"{float(dict(c.fixed)['users.speed_mps']):g} m/s: {diff(c)}" for c in comps)
        out += [
            f"- {users} users, proposed (`paper`) minus benchmark, sum throughput: {cells}.",
            "  - proposed significantly above the benchmark at every velocity: "
            + ("**reproduced**" if above else "**not reproduced**")
            + f" ({sum(c.ci_low > 0 for c in comps)} of {len(comps)} velocities significantly above, "
            + f"{sum(c.ci_high < 0 for c in comps)} significantly below).",
            f"  - proposed steadier across velocities: {steadier(c_rows, users, 'paper', 'benchmark')}.",
        ]
        for planner in planners(sel):
            fixed = {"planner.kind": planner, "users.count": users}
            out.append(
                f"  - `{planner}` sum throughput against velocity (the paper reports no trend): "
                + axis_trend(c_rows, "users.speed_mps", "mean_sum_mbps", fixed, "no significant change")
                + "; served fraction: "
                + axis_trend(c_rows, "users.speed_mps", "served_fraction", fixed, "no significant change")
            )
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
