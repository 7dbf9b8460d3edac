"""Body of ``netsim run``: load, build, run with a progress bar, print the results table."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import NoReturn

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from netsim import budget, kernels
from netsim.analysis.summary import NOT_MEASURED, ROWS, RunSummary
from netsim.config import LoadedScenario, load_scenario
from netsim.config.schema import Scenario
from netsim.engine import RunResult, Simulation, World, build_world
from netsim.errors import ConfigError, OutputError
from netsim.outputs import free_name
from netsim.record.sink import NullSink, Sink
from netsim.signals import Interrupted, acknowledge, critical, interruptible, interruption, shielded


def default_log_path(loaded: LoadedScenario) -> Path:
    """``runs/<scenario>-<seed>-<planner>.mcap``, or the first free ``…-N.mcap`` after it: a
    default name never replaces an earlier run."""
    sc = loaded.config
    return free_name(Path("runs") / f"{sc.scenario.name}-{sc.scenario.seed}-{sc.planner.kind}.mcap")


def format_value(v: float | int, key: str = "") -> str:
    if (key in NOT_MEASURED and v < 0) or v != v:  # not measured, or undefined (NaN)
        return "—"
    if isinstance(v, int):
        return f"{v:d}"
    v = v + 0.0  # -0.0 prints as 0
    return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.0f}"


def results_table(columns: dict[str, RunSummary]) -> Table:
    """The results table: one row per metric, one column per run."""
    table = Table()
    table.add_column("metric")
    table.add_column("unit")
    for name in columns:
        table.add_column(name, justify="right")
    for key, label, unit in ROWS:
        table.add_row(label, unit, *(format_value(getattr(s, key), key) for s in columns.values()))
    return table


def _simulate(
    world: World, sink: Sink, sc: Scenario, show_bar: bool, err: Console, reproducible: bool
) -> RunResult:
    """The run itself, with a progress bar on a terminal."""
    if not show_bar:
        return Simulation(world, sink, record_timing=not reproducible).run()
    progress = Progress(
        TextColumn(f"[bold]{sc.scenario.name}[/] seed {sc.scenario.seed} {sc.planner.kind}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err,
        transient=True,
    )
    with progress:
        task = progress.add_task("run", total=sc.scenario.duration_s)
        tick = sc.scenario.tick_s
        sim = Simulation(
            world,
            sink,
            on_tick=lambda t: progress.update(task, completed=t + tick),
            record_timing=not reproducible,
        )
        return sim.run()


def look_ahead(sc: Scenario) -> str:
    """For ``joint``, its look-ahead in slots as the run uses it (``"auto"`` resolved):
    `` (look-ahead 11 slots, auto)``; nothing for the other planners."""
    if sc.planner.kind != "joint":
        return ""
    from netsim.planning.joint import BOUND_MAX_USERS, look_ahead_slots
    from netsim.vehicle.motion import slot_reach

    if sc.users.count > BOUND_MAX_USERS:
        return f" (no look-ahead: over {BOUND_MAX_USERS} users)"
    if sc.users.count == 0:
        return " (no look-ahead: no users)"
    v, setting, dt = sc.uavs, sc.planner.joint.horizon_slots, sc.scenario.epoch_s
    reach = slot_reach(v.max_speed_mps, v.max_accel_mps2, dt)
    h = look_ahead_slots(setting, v.max_speed_mps, dt, reach, v.max_accel_mps2)
    if h == 0:
        return " (no look-ahead)"
    return f" (look-ahead {h} slots{', auto' if setting == 'auto' else ''})"


def _open_log(path: Path, loaded: LoadedScenario, force: bool, err: Console) -> Sink:
    """The run's log, its partial file created (and a note for each partial log a killed run
    left under that name)."""
    from netsim.record.mcap_sink import McapSink

    mcap = McapSink.open(path, loaded, force=force)
    for stale in mcap.atomic.stale if mcap.atomic else ():
        err.print(f"netsim: note: {stale} is the partial log of a run that was killed (kept)", soft_wrap=True)
    return mcap


def run_command(
    scenario: Path,
    seed: int | None,
    duration: float | None,
    overrides: tuple[str, ...],
    out: Path | None,
    no_log: bool,
    quiet: bool,
    reproducible: bool = False,
    force: bool = False,
    max_memory_gib: float | None = None,
) -> RunResult:
    try:
        loaded = load_scenario(scenario, overrides, seed=seed, duration_s=duration)
    except ConfigError as exc:
        # name the flag the user typed, not only the key it sets
        flag = {"scenario.duration_s": duration, "scenario.seed": seed}
        names = {"scenario.duration_s": "--duration", "scenario.seed": "--seed"}
        if exc.key in flag and flag[exc.key] is not None:
            raise ConfigError(f"{names[exc.key]} ({exc.key})", exc.message, exc.source, exc.more) from None
        raise
    sc = loaded.config
    if loaded.empty:
        Console(stderr=True).print(
            f"netsim: note: {scenario} sets nothing (empty or comments only): running netsim's defaults",
            soft_wrap=True,
        )
    try:
        budget.check(budget.estimate(sc), budget.limit_bytes(max_memory_gib))
        world = build_world(sc)
    except ConfigError as exc:
        raise exc.with_source(str(scenario)) from None
    log_path = None if no_log else (out or default_log_path(loaded))
    sink: Sink = NullSink()
    console = Console()
    err = Console(stderr=True)
    show_bar = not quiet and sys.stderr.isatty()

    def stopped(stop: Interrupted) -> NoReturn:
        acknowledge()
        with shielded():  # a second Ctrl-C must not cut the close (a no-op if the run closed it)
            sink.close()
        where = f"; log finished up to the interruption: {log_path}" if log_path else ""
        err.print(f"netsim: interrupted{where}", soft_wrap=True)
        sys.exit(stop.code)

    try:
        with interruptible():
            try:
                if log_path is not None:
                    # a signal meanwhile waits until the sink is assigned, so that stopped() closes
                    # it whole (a SIGTERM just after its partial file appeared once left that behind)
                    with critical():
                        sink = _open_log(log_path, loaded, force, err)
                if show_bar and not kernels.cached():  # a terminal only: scripted runs keep a clean stderr
                    err.print(
                        "netsim: compiling the LoS kernels (first run after an install, ~30 s; cached after)"
                    )
                try:
                    result = _simulate(world, sink, sc, show_bar, err, reproducible)
                except SystemError as exc:  # a signal inside a compiled kernel comes back as this
                    stop = interruption(exc)
                    if stop is None:
                        raise
                    raise stop from None
            except Interrupted as stop:
                stopped(stop)
    except Interrupted as stop:  # swallowed before the run or in it, raised where its scope begins or ends
        stopped(stop)
    except OSError as exc:  # e.g. the disk filled up mid-run: what was flushed stays readable
        partial = getattr(sink, "partial", None) or log_path
        raise OutputError(f"{partial}: cannot write the log: {exc.strerror or exc}") from None
    if not quiet:
        console.print(
            f"{sc.scenario.name} · seed {sc.scenario.seed} · planner {result.planner}{look_ahead(sc)} · "
            f"{sc.users.count} users, {sc.uavs.count} UAVs x {sc.uavs.antennas} antennas",
            soft_wrap=True,
        )
        console.print(results_table({result.planner: result.summary}))
        rtf = result.summary.simulated_s / result.wall_s if result.wall_s > 0 else float("inf")
        console.print(f"wall time {result.wall_s:.2f} s, real-time factor {rtf:.0f}x")
        if log_path is not None:
            console.print(f"log: {log_path}", soft_wrap=True)
    return result
