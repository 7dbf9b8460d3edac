"""Body of ``netsim compare``: paired comparison of runs by seed.

``netsim compare RESULTS... [--by KEY] [--baseline VALUE] [--metric M ...] [--json]
[--plot OUT.png] [--x KEY] [--force]``

RESULTS is a sweep's results folder (``results.csv``, always current, or ``results.parquet`` when there is
no CSV), one ``.parquet`` or ``.csv`` results file, or one or more netsim
MCAP logs. Only runs with status ``ok`` count. The keys are the sweep's grid columns, or,
for logs, the scenario keys that differ between the logs (``planner.kind`` always).

For each value of KEY (``--by``, default ``planner.kind``) other than the baseline
(``--baseline``, default the first value in sweep order, or the smallest for logs) and each
combination of the other keys, the runs are paired with the baseline's by seed, and each
metric (``--metric``, repeatable; default sum, URLLC and eMBB throughput, URLLC
satisfaction and served fraction) is compared on the differences d = value - baseline:

- ``n``: pairs (seeds); ``baseline``: the baseline's mean; ``mean diff``: mean of d;
- ``t CI``: 95 % Student-t interval of the mean of d;
- ``boot CI``: 95 % bootstrap interval of the mean of d (scipy, BCa, 9999 resamples, a fixed
  generator seed, so the same input prints the same numbers; not given below 10 pairs);
- ``p (t)``: paired t-test; ``p (W)``: Wilcoxon signed-rank (exact for small n; 1 when every
  difference is 0);
- ``d_z``: effect size, Cohen's d_z = mean(d) / sd(d).

Runs that do not pair (a seed on one side only, a seed twice), fewer than 2 pairs, an
unknown key, baseline value or metric: one line on stderr, exit code 2.

``--json`` prints a JSON list instead, one object per comparison with ``group`` (KEY's value
and the fixed keys), ``by``, ``value``, ``baseline``, ``metric``, ``n``, ``seeds``,
``mean_baseline``, ``mean_value``, ``mean_diff``, ``sd_diff``, ``ci_low``, ``ci_high``,
``boot_low``, ``boot_high``, ``boot_method``, ``p_value``, ``p_wilcoxon``, ``effect_size``
and ``level``; an undefined number is ``null``.

``--plot OUT.png`` draws the first metric against ``--x KEY`` (default: the first other key
with several numeric values): its mean with a 95 % band for every value of KEY, and below,
the paired difference from the baseline with its 95 % band. Without such a key, it draws
the differences of every group as points with their intervals. An existing OUT.png is
refused unless ``--force``; an input file never is overwritten.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from netsim.analysis.compare import (
    DEFAULT_METRICS,
    CompareError,
    Comparison,
    Loaded,
    cell_means,
    companions,
    compare_rows,
    default_x_key,
    load_rows,
)
from netsim.analysis.summary import ROWS
from netsim.errors import OutputError
from netsim.signals import critical

LEGEND = (
    "paired by seed, d = value - baseline; baseline: its mean; t CI: 95 % Student-t interval of "
    "mean d; boot CI: 95 % bootstrap interval (BCa); p (t): paired t-test; "
    "p (W): Wilcoxon signed-rank; d_z: Cohen's d_z = mean d / sd d"
)
_UNITS = {"m": "m", "mps": "m/s", "s": "s", "hz": "Hz", "ghz": "GHz", "db": "dB", "dbm": "dBm"}
_UNITS |= {"dbi": "dBi", "bps": "bit/s", "mbps": "Mbit/s", "rad": "rad"}


def compare_command(
    results: Sequence[Path],
    by: str,
    baseline: str | None,
    metrics: Sequence[str],
    as_json: bool,
    plot: Path | None,
    x_key: str | None,
    force: bool,
) -> int:
    if plot is not None:
        _check_plot_path(plot, results, force)
    loaded = load_rows(results)
    chosen = list(dict.fromkeys(metrics)) or list(DEFAULT_METRICS)
    comps = compare_rows(
        loaded.rows, loaded.keys, by, baseline, chosen, source=loaded.source, failed=loaded.failed
    )
    x = None
    if plot is not None:
        x = _x_key(loaded, by, x_key)
    if as_json:
        doc = [c.as_dict() for c in comps]
        print(json.dumps(doc, indent=2, allow_nan=False))
    else:
        console = Console()
        if not console.is_terminal:
            console.width = max(console.width, 160)
        console.print(_table(comps, loaded.source))
        console.print(LEGEND, soft_wrap=True, highlight=False)
    if plot is not None:
        _write_plot(plot, loaded, comps, by, chosen[0], x)
        print(f"wrote {plot}", file=sys.stderr if as_json else sys.stdout)
    return 0


# --- table -------------------------------------------------------------------------------


def _num(v: float) -> str:
    if not math.isfinite(v):
        return "-" if math.isnan(v) else f"{v}"
    return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.0f}"


def _p(v: float) -> str:
    if math.isnan(v):
        return "-"
    return f"{v:.3g}" if v >= 1e-4 else "<1e-4"


def _table(comps: Sequence[Comparison], source: str) -> Table:
    first = comps[0] if comps else None
    title = f"{first.by}: each value vs {first.baseline} · {source}" if first else source
    table = Table(title=escape(title), title_justify="left")
    for name, right in (
        ("value", False),
        ("fixed keys", False),
        ("metric", False),
        ("n", True),
        ("baseline", True),
        ("mean diff", True),
        ("t CI", True),
        ("boot CI", True),
        ("p (t)", True),
        ("p (W)", True),
        ("d_z", True),
    ):
        table.add_column(name, justify="right" if right else "left")
    for c in comps:
        boot = f"[{_num(c.boot_low)}, {_num(c.boot_high)}]"
        table.add_row(
            escape(c.value),
            escape(", ".join(f"{k}={v}" for k, v in c.fixed) or "-"),
            c.metric,
            str(c.n),
            _num(c.mean_baseline),
            _num(c.mean_diff),
            f"[{_num(c.ci_low)}, {_num(c.ci_high)}]",
            boot,
            _p(c.p_value),
            _p(c.p_wilcoxon),
            _num(c.effect_size),
        )
    return table


# --- plot --------------------------------------------------------------------------------


def _check_plot_path(plot: Path, inputs: Sequence[Path], force: bool) -> None:
    target = plot.resolve()
    for p in inputs:
        if target == p.resolve():
            raise OutputError(f"{plot}: is an input of this comparison; give another --plot path")
        # nothing that already exists in a results folder read here is ever overwritten
        # (results.csv, results.parquet, sweep.json, logs...), --force or not
        folder = p if p.is_dir() else p.parent
        if plot.exists() and target.parent == folder.resolve() and (p.is_dir() or p.suffix != ".mcap"):
            raise OutputError(
                f"{plot}: is a file of the results folder read here (an input); give another --plot path"
            )
    if plot.is_dir():
        raise OutputError(f"{plot}: is a folder; --plot needs a file name (OUT.png)")
    if plot.suffix.lower() != ".png":
        raise OutputError(f"{plot}: --plot writes a PNG image; name it .png")
    if not plot.parent.is_dir():
        raise OutputError(f"{plot}: no folder {plot.parent}; create it first")
    if plot.exists() and not force:
        raise OutputError(f"{plot}: exists; give --force to overwrite it")


def _x_key(loaded: Loaded, by: str, x_key: str | None) -> str | None:
    if x_key is None:
        return default_x_key(loaded.rows, loaded.keys, by)
    others = [k for k in loaded.keys if k != by]
    if x_key == by:
        raise CompareError(
            f"--x {x_key}: is the --by key; the x axis must be another key ({', '.join(others)})"
        )
    if x_key not in others:
        known = ", ".join(others) or "none"
        raise CompareError(f"{loaded.source}: unknown key {x_key!r} for --x; keys other than {by}: {known}")
    if default_x_key(loaded.rows, [x_key], by) is None:
        raise CompareError(f"{loaded.source}: --x {x_key}: needs at least two numeric values")
    return x_key


def _metric_label(metric: str) -> tuple[str, str]:
    for key, label, unit in ROWS:
        if key == metric:
            return label, unit
    return metric, ""


def _with_unit(label: str, unit: str) -> str:
    return f"{label} [{unit}]" if unit else label


def _key_unit(key: str) -> str:
    leaf = key.rsplit(".", 1)[-1]
    return _UNITS.get(leaf.rsplit("_", 1)[-1], "") if "_" in leaf else ""


def _write_plot(
    plot: Path, loaded: Loaded, comps: Sequence[Comparison], by: str, metric: str, x: str | None
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    label, unit = _metric_label(metric)
    mine = [c for c in comps if c.metric == metric]
    baseline = mine[0].baseline if mine else ""
    if x is not None:
        fig = _curves(plt, loaded, mine, by, baseline, metric, label, unit, x)
    else:
        fig = _points(plt, mine, by, baseline, label, unit)
    try:
        tmp = None
        try:
            with critical():  # a signal meanwhile waits until `tmp` is assigned: it is removed
                fd, tmp = tempfile.mkstemp(dir=plot.parent, prefix=f".{plot.name}.", suffix=".tmp")
                os.close(fd)
            fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
            os.replace(tmp, plot)
        finally:
            if tmp is not None and os.path.exists(tmp):
                os.unlink(tmp)
    except OSError as exc:
        raise OutputError(f"{plot}: cannot write the plot: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)


def _curves(
    plt: Any,
    loaded: Loaded,
    comps: Sequence[Comparison],
    by: str,
    baseline: str,
    metric: str,
    label: str,
    unit: str,
    x: str,
) -> Any:
    """Two panels against x: the metric's mean per value of ``by``, and the paired difference."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    cells = cell_means(loaded.rows, loaded.keys, by, metric)
    values = [baseline, *dict.fromkeys(c.value for c in comps)]
    colors = {v: f"C{k % 10}" for k, v in enumerate(values)}

    along = {x} | companions(loaded.rows, loaded.keys, x)  # x and its [zip] partners

    def rest_of(fixed: tuple[tuple[str, str], ...]) -> tuple[tuple[str, str], ...]:
        return tuple((k, v) for k, v in fixed if k not in along)

    rests = list(dict.fromkeys(rest_of(c.fixed) for c in cells))
    styles = {r: ("-", "--", ":", "-.")[k % 4] for k, r in enumerate(rests)}

    def name(v: str, rest: tuple[tuple[str, str], ...]) -> str:
        tail = ", ".join(f"{k}={w}" for k, w in rest)
        base = f"{v} (baseline)" if v == baseline else v
        return f"{base}, {tail}" if tail else base

    for v in values:
        for rest in rests:
            pts = sorted(
                (float(dict(c.fixed)[x]), c) for c in cells if c.value == v and rest_of(c.fixed) == rest
            )
            if not pts:
                continue
            xs = [p for p, _ in pts]
            kw = {"color": colors[v], "ls": styles[rest]}
            top.plot(xs, [c.mean for _, c in pts], marker="o", ms=4, label=name(v, rest), **kw)
            top.fill_between(xs, [c.low for _, c in pts], [c.high for _, c in pts], alpha=0.15, lw=0, **kw)
            if v == baseline:
                continue
            diffs = sorted(
                (float(dict(c.fixed)[x]), c) for c in comps if c.value == v and rest_of(c.fixed) == rest
            )
            if not diffs:
                continue
            dx = [p for p, _ in diffs]
            bottom.plot(dx, [c.mean_diff for _, c in diffs], marker="o", ms=4, label=name(v, rest), **kw)
            bottom.fill_between(
                dx, [c.ci_low for _, c in diffs], [c.ci_high for _, c in diffs], alpha=0.15, lw=0, **kw
            )
    bottom.axhline(0.0, color="0.3", lw=0.8)
    top.set_ylabel(_with_unit(label, unit))
    bottom.set_ylabel(_with_unit(f"difference vs {baseline}", unit))
    bottom.set_xlabel(_with_unit(x, _key_unit(x)))
    top.set_title(f"{label} by {by}: mean over seeds, 95 % CI band", loc="left", fontsize=10)
    bottom.set_title(f"paired by seed: {by} value - {baseline}, 95 % t CI band", loc="left", fontsize=10)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    return fig


def _points(plt: Any, comps: Sequence[Comparison], by: str, baseline: str, label: str, unit: str) -> Any:
    """One panel: the paired difference of every group, a point with its 95 % t interval."""
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(comps) + 2), 4.5))
    xs = list(range(len(comps)))
    means = [c.mean_diff for c in comps]
    lows = [c.mean_diff - c.ci_low if math.isfinite(c.ci_low) else 0.0 for c in comps]
    highs = [c.ci_high - c.mean_diff if math.isfinite(c.ci_high) else 0.0 for c in comps]
    ax.errorbar(xs, means, yerr=[lows, highs], fmt="o", capsize=4, color="C0")
    ax.axhline(0.0, color="0.3", lw=0.8)
    names = [c.value + "".join(f"\n{k}={v}" for k, v in c.fixed) for c in comps]
    ax.set_xticks(xs, names, fontsize=8)
    ax.set_xlim(-0.6, len(comps) - 0.4)
    ax.set_xlabel(by)
    ax.set_ylabel(_with_unit(f"{label}: difference vs {baseline}", unit))
    ax.set_title(f"paired by seed: {by} value - {baseline}, mean and 95 % t CI", loc="left", fontsize=10)
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    return fig
