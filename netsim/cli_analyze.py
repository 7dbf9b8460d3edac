"""Body of ``netsim analyze``: the results of runs recomputed from their logs alone.

For each log: the results table (the numbers ``netsim run`` printed), then per class
(URLLC, eMBB, all) the URLLC users' time in each state, LoS share, rates, handovers and
outage episodes, and per UAV its load against l, distance flown and planner time
(``netsim.analysis.entities``). With several logs that pair by seed across planners, the
paired comparison of ``netsim compare`` follows (and ``compare.png`` with ``--plots``).
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click
import numpy as np
from rich.console import Console
from rich.table import Table

from netsim.analysis.entities import Breakdown
from netsim.analysis.report import output_stems, summary_and_breakdown, write_csv, write_plots
from netsim.cli_run import format_value, results_table
from netsim.errors import NetsimError, OutputError
from netsim.log import open_log

UAV_ROWS_SHOWN = 24  # more UAVs than this: the per-UAV table is summarised (all rows in the CSV)

CLASS_ROWS = (  # (column of the per-class table, label, unit): one printed row each
    ("users", "users", "count"),
    ("ok_share", "URLLC ok: LoS, rate >= R_req", "fraction"),
    ("unserved_share", "URLLC unserved: no UAV/antenna", "fraction"),
    ("nlos_share", "URLLC nlos: served, blocked", "fraction"),
    ("rate_share", "URLLC rate: LoS, < R_req", "fraction"),
    ("served_share", "served", "fraction"),
    ("los_share", "served links with LoS", "fraction"),
    ("rate_mean_mbps", "mean rate per user", "Mbit/s"),
    ("rate_p5_user_mbps", "5th-percentile user's mean rate", "Mbit/s"),
    ("rate_p5_mbps", "a user's 5th-percentile rate, mean", "Mbit/s"),
    ("handovers_per_user", "handovers per user", "count"),
    ("outage_episodes_per_user", "URLLC outage episodes per user", "count"),
    ("longest_outage_s", "URLLC outage episode, longest", "s"),
)
UAV_COLUMNS = (
    ("uav", "UAV", ""),
    ("capacity", "l", ""),
    ("served_mean", "served", "mean"),
    ("load_mean", "load", "served/l"),
    ("served_peak", "peak", ""),
    ("full_share", "full", "frac"),
    ("flown_m", "flown", "m"),
    ("planner_ms_per_epoch", "planner", "ms/epoch"),
)
USER_COLUMNS = (
    ("ue", "user", ""),
    ("kind", "class", ""),
    ("ok_share", "ok", "frac"),
    ("unserved_share", "unserved", "frac"),
    ("nlos_share", "nlos", "frac"),
    ("rate_share", "rate", "frac"),
    ("los_share", "LoS", "frac"),
    ("rate_mean_mbps", "mean rate", "Mbit/s"),
    ("rate_p5_mbps", "p5 rate", "Mbit/s"),
    ("handovers", "handovers", ""),
    ("outage_episodes", "outages", ""),
    ("longest_outage_s", "longest", "s"),
)


def _cell(v: Any) -> str:
    """A table cell: text as it is, a number as the results table prints it (NaN "—")."""
    if isinstance(v, str):
        return v
    return format_value(int(v) if isinstance(v, (int, np.integer)) else float(v))


def _table(title: str, table: dict[str, np.ndarray], columns: Sequence[tuple[str, str, str]]) -> Table:
    out = Table(title=title, title_justify="left")
    for _, head, unit in columns:
        out.add_column(f"{head}\n{unit}" if unit else head, justify="right")
    keys = [k for k, _, _ in columns]
    n = len(table[keys[0]]) if table else 0
    for i in range(n):
        out.add_row(*(_cell(table[k][i]) for k in keys))
    return out


def _class_table(title: str, classes: dict[str, np.ndarray]) -> Table:
    out = Table(title=title, title_justify="left")
    out.add_column("metric")
    out.add_column("unit")
    for name in classes["class"].tolist():
        out.add_column({"urllc": "URLLC", "embb": "eMBB"}.get(name, name), justify="right")
    for key, label, unit in CLASS_ROWS:
        out.add_row(label, unit, *(_cell(v) for v in classes[key]))
    return out


def _uav_summary(uavs: dict[str, np.ndarray]) -> str:
    load = uavs["load_mean"]
    return (
        f"{len(load)} UAVs: load (served / l) min {np.nanmin(load):.3g}, median {np.nanmedian(load):.3g}, "
        f"max {np.nanmax(load):.3g}; flown {uavs['flown_m'].sum():.0f} m in all; planner "
        f"{np.median(uavs['planner_ms_per_epoch']):.3g} ms/epoch (median UAV); every UAV in the per-uav CSV"
    )


def _clean(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def analyze_command(
    logs: Sequence[Path],
    csv_dir: Path | None,
    plots_dir: Path | None,
    as_json: bool,
    per_user: bool,
    force: bool,
) -> None:
    # streamed: the summary and the breakdown read each log once, a chunk at a time (the CSV
    # tables and the plots read it again, holding what they draw)
    runs = [open_log(p, stream=True) for p in logs]
    stems = output_stems(runs)
    names = [runs[0].planner] if len(runs) == 1 else stems
    both = [summary_and_breakdown(run) for run in runs]
    summaries = {name: s for name, (s, _) in zip(names, both, strict=True)}
    parts: list[Breakdown] = [part for _, part in both]
    if as_json:
        doc = {
            name: {
                "log": str(run.path),
                "planner": run.planner,
                "seed": run.seed,
                "truncated": run.truncated,
                **{k: _clean(v) for k, v in s.as_dict().items()},
                **part.as_json(),
            }
            for (name, s), run, part in zip(summaries.items(), runs, parts, strict=True)
        }
        click.echo(json.dumps(doc, indent=2, allow_nan=False))
    else:
        console = Console()
        console.print(results_table(summaries))
        for name, run, part in zip(names, runs, parts, strict=True):
            label = name if len(runs) > 1 else f"{run.path.name} ({run.planner})"
            console.print(_class_table(f"{label}: per class (over the measured ticks)", part.classes))
            if part.uavs and len(part.uavs["uav"]) <= UAV_ROWS_SHOWN:
                console.print(_table(f"{label}: per UAV", part.uavs, UAV_COLUMNS))
            elif part.uavs:
                console.print(f"{label}: {_uav_summary(part.uavs)}", soft_wrap=True)
            if per_user:
                console.print(_table(f"{label}: per user", part.users, USER_COLUMNS))
    written: list[Path] = []
    try:
        for run, stem, part in zip(runs, stems, parts, strict=True) if csv_dir else ():
            written += write_csv(run, csv_dir, stem, force, part)  # type: ignore[arg-type]
        if plots_dir:
            written += write_plots(runs, plots_dir, stems, force)
    except OSError as exc:
        raise OutputError(f"cannot write: {exc}") from None
    for path in written:
        click.echo(f"wrote {path}", err=as_json)
    if len(runs) > 1 and not as_json:
        _paired(logs, {r.planner for r in runs}, plots_dir, force)


def _paired(logs: Sequence[Path], planners: set[str], plots_dir: Path | None, force: bool) -> None:
    """The paired comparison of ``netsim compare``, when the logs pair by seed across planners."""
    from netsim.cli_compare import compare_command

    if len(planners) < 2:
        return
    plot = plots_dir / "compare.png" if plots_dir else None
    try:
        code = compare_command(list(logs), "planner.kind", None, (), False, plot, None, force)
    except NetsimError as exc:  # logs that do not pair: the summaries above stand alone
        click.echo(f"netsim: note: no paired comparison: {str(exc).splitlines()[0]}", err=True)
        return
    if code:
        sys.exit(code)
