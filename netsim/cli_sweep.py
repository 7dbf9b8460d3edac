"""Body of ``netsim sweep``: progress with an ETA, a summary line, the exit code."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.table import Table

from netsim.signals import Interrupted, acknowledge, interruptible
from netsim.sweep import Sweep, load_sweep, run_sweep
from netsim.sweep.runner import claim_folder, drop_partial_logs, point_summaries, read_rows, scheduler_address

EXIT_RUN_FAILED = 1


SUMMARY = (
    ("mean_sum_mbps", "sum Mbit/s"),
    ("mean_urllc_mbps", "URLLC Mbit/s"),
    ("mean_embb_mbps", "eMBB Mbit/s"),
    ("urllc_satisfaction", "URLLC sat"),
    ("served_fraction", "served"),
)


def summary_table(sw: Sweep, out: Path) -> Table:
    """Per grid point: mean ± half-width of the 95 % CI (Student t, over seeds) of the main metrics."""
    table = Table(title=f"{sw.name}: mean ± 95 % CI over seeds (Student t)")
    for key in sw.grid_keys:
        table.add_column(key)
    table.add_column("n", justify="right")
    for _, label in SUMMARY:
        table.add_column(label, justify="right")
    for entry in point_summaries(sw, out, tuple(m for m, _ in SUMMARY)):
        cells = []
        for m, _ in SUMMARY:
            mean, low, high = entry[m]
            digits = 1 if "mbps" in m else 3
            cells.append("-" if mean != mean else f"{mean:.{digits}f}±{(high - low) / 2:.{digits}f}")
        table.add_row(*(str(entry[k]) for k in sw.grid_keys), str(entry["n"]), *cells)
    return table


def sweep_command(
    path: Path,
    workers: int,
    scheduler: str | None,
    out: Path | None,
    keep_logs: bool,
    serial: bool,
    force_new: bool = False,
    max_memory_gib: float | None = None,
) -> int:
    if scheduler is not None:
        scheduler_address(scheduler)  # a bad address is refused before anything is written
    sw = load_sweep(path, max_memory_gib)
    out = out or Path("runs") / "sweeps" / sw.name
    claim_folder(sw, out, force_new)  # before anything is printed: a refusal is one line
    read_rows(out / "results.csv")  # likewise a damaged results file
    total = len(sw.tasks())
    err = Console(stderr=True)
    err.print(
        f"sweep {sw.name}: {len(sw.points)} points x {len(sw.seeds)} seeds = {total} runs -> {out}",
        soft_wrap=True,
    )
    t0 = time.monotonic()
    try:
        with interruptible():
            ran, skipped, failed = _run(sw, out, workers, scheduler, keep_logs, serial, err, t0, force_new)
    except Interrupted as stop:
        acknowledge()
        dropped = drop_partial_logs(out / "logs") if keep_logs else []
        csv_path, parquet = out / "results.csv", out / "results.parquet"
        where = (
            f"finished runs are in {csv_path}{' (and results.parquet)' if parquet.exists() else ''}"
            if csv_path.exists()
            else "no run finished"
        )
        gone = f"; the partial logs of {len(dropped)} unfinished runs were removed" if dropped else ""
        err.print(f"netsim: interrupted; {where}{gone}; run the same command again to resume", soft_wrap=True)
        return stop.code
    took = time.monotonic() - t0
    err.print(
        f"{ran} runs in {took:.1f} s ({skipped} already done, {failed} failed); results: "
        f"{out / 'results.csv'}, {out / 'results.parquet'}",
        soft_wrap=True,
    )
    # a table is the product: never squeezed to 80 columns when stdout is a file or a pipe
    Console(width=None if sys.stdout.isatty() else 140).print(summary_table(sw, out))
    return EXIT_RUN_FAILED if failed else 0


def _run(
    sw: Sweep,
    out: Path,
    workers: int,
    scheduler: str | None,
    keep_logs: bool,
    serial: bool,
    err: Console,
    t0: float,
    force_new: bool,
) -> tuple[int, int, int]:
    if sys.stderr.isatty():
        progress = Progress(
            TextColumn(f"[bold]{sw.name}[/]"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=err,
        )
        with progress:
            task = progress.add_task("runs", total=None)

            def on_row(row: dict[str, Any], k: int, n: int) -> None:
                progress.update(task, total=n, completed=k)

            return run_sweep(sw, out, workers, scheduler, keep_logs, serial, on_row, force_new)
    else:

        def on_row(row: dict[str, Any], k: int, n: int) -> None:
            rate = k / max(time.monotonic() - t0, 1e-9)
            eta = (n - k) / rate if rate > 0 else float("inf")
            status = row["status"] if row["status"] == "ok" else f"FAILED: {row['error']}"
            print(f"[{k}/{n}] {row['run_id']} {status} (ETA {eta:.0f} s)", flush=True)

        return run_sweep(sw, out, workers, scheduler, keep_logs, serial, on_row, force_new)
