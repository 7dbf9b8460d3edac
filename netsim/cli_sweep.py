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

from netsim.signals import Interrupted, interruptible
from netsim.sweep import Sweep, load_sweep, run_sweep

EXIT_RUN_FAILED = 1


def sweep_command(
    path: Path, workers: int, scheduler: str | None, out: Path | None, keep_logs: bool, serial: bool
) -> int:
    sw = load_sweep(path)
    out = out or Path("runs") / "sweeps" / sw.name
    total = len(sw.tasks())
    err = Console(stderr=True)
    err.print(f"sweep {sw.name}: {len(sw.points)} points x {len(sw.seeds)} seeds = {total} runs -> {out}")
    t0 = time.monotonic()
    try:
        with interruptible():
            ran, skipped, failed = _run(sw, out, workers, scheduler, keep_logs, serial, err, t0)
    except Interrupted as stop:
        err.print(
            f"netsim: interrupted; finished runs are in {out / 'results.csv'} "
            f"(and results.parquet); run the same command again to resume"
        )
        return stop.code
    took = time.monotonic() - t0
    err.print(
        f"{ran} runs in {took:.1f} s ({skipped} already done, {failed} failed); results: "
        f"{out / 'results.csv'}, {out / 'results.parquet'}"
    )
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

            return run_sweep(sw, out, workers, scheduler, keep_logs, serial, on_row)
    else:

        def on_row(row: dict[str, Any], k: int, n: int) -> None:
            rate = k / max(time.monotonic() - t0, 1e-9)
            eta = (n - k) / rate if rate > 0 else float("inf")
            status = row["status"] if row["status"] == "ok" else f"FAILED: {row['error']}"
            print(f"[{k}/{n}] {row['run_id']} {status} (ETA {eta:.0f} s)", flush=True)

        return run_sweep(sw, out, workers, scheduler, keep_logs, serial, on_row)
