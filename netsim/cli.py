"""The ``netsim`` command: a thin front end over config, engine and record.

User errors (bad scenario, bad override, unreadable file) print one line,
``FILE: KEY: what is wrong``, and exit with code 2; never a traceback.
"""

from __future__ import annotations

from netsim import signals

# before the heavy imports, signals are held until main() can catch them: a Ctrl-C from here
# on exits 130 with one line, not a traceback
signals.install(hold=True)

import logging  # noqa: E402
import sys  # noqa: E402
from collections.abc import Iterator  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import NoReturn  # noqa: E402

import click  # noqa: E402

from netsim import __version__  # noqa: E402
from netsim.errors import NetsimError, printable  # noqa: E402

EXIT_USER_ERROR = 2
EXIT_OUT_OF_MEMORY = 3  # not bad input: the machine or a limit refused memory


@contextmanager
def _user_errors() -> Iterator[None]:
    try:
        yield
    except NetsimError as exc:
        for line in str(exc).splitlines():  # one line per error, each a whole message
            click.echo(f"netsim: {printable(line, 2000)}", err=True)
        sys.exit(EXIT_USER_ERROR)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="netsim")
def cli() -> None:
    """Discrete-event simulator of UAV-assisted mmWave networks (URLLC + eMBB)."""


class _Warnings(logging.Handler):
    """netsim's library warnings (an incomplete log, a damaged results row) as the command's
    own lines: ``netsim: warning: ...``, printable, one line each."""

    def emit(self, record: logging.LogRecord) -> None:
        click.echo(f"netsim: warning: {printable(record.getMessage(), 2000)}", err=True)


def main(argv: list[str] | None = None) -> None:
    """The ``netsim`` command. SIGINT / SIGTERM at any point exit 130 / 143 with one line;
    the commands that write files finish them first."""
    try:
        signals.install()
        signals.release()  # a signal held since this module's imports is raised here
        _main(argv)
    except signals.Interrupted as stop:  # a first signal in _main's own handlers or clean-up
        signals.ignore()
        _interrupted(stop)
    except Exception as exc:
        # the same, wrapped in an error of its own by Python or a library: one that lands in a
        # class body during a command's lazy imports comes back as a RuntimeError ("Error calling
        # __set_name__"); seen as a traceback and exit 1 after a SIGTERM at start-up
        wrapped = signals.interruption(exc)
        if wrapped is None:
            raise
        signals.ignore()
        _interrupted(wrapped)


def _main(argv: list[str] | None) -> None:
    library, warnings = logging.getLogger("netsim"), _Warnings(logging.WARNING)
    library.addHandler(warnings)
    propagate, library.propagate = library.propagate, False
    try:
        ended: SystemExit | None = None
        try:
            code = cli.main(args=argv, prog_name="netsim", standalone_mode=False)
        except SystemExit as exc:  # a command that ends with its own exit code (sweep, replay, ...)
            ended, code = exc, None
        swallowed = signals.unacknowledged()
        if swallowed is not None:  # raised, swallowed, and the command ended before it came again
            raise swallowed
        if ended is not None:
            raise ended
    except click.UsageError as exc:  # a malformed command line: one line, like every bad input
        where = (
            f"netsim {exc.ctx.command_path.split(' ', 1)[1]}"
            if exc.ctx and " " in exc.ctx.command_path
            else "netsim"
        )
        click.echo(f"netsim: {printable(exc.format_message(), 2000)} (see '{where} --help')", err=True)
        sys.exit(EXIT_USER_ERROR)
    except click.ClickException as exc:
        click.echo(f"netsim: {printable(exc.format_message(), 2000)}", err=True)
        sys.exit(exc.exit_code)
    except click.Abort:  # end of input at a prompt (netsim asks nothing; kept for click's sake)
        click.echo("netsim: aborted", err=True)
        sys.exit(1)
    except signals.Interrupted as stop:
        _interrupted(stop)
    except MemoryError:  # a limit below the estimate (ulimit, a container) or a full machine
        click.echo(
            "netsim: out of memory: an allocation was refused (`netsim validate` estimates the peak)",
            err=True,
        )
        sys.exit(EXIT_OUT_OF_MEMORY)
    finally:  # the work is done and its files are whole: later signals do not change the exit code
        signals.ignore()
        library.removeHandler(warnings)
        library.propagate = propagate
    sys.exit(code if isinstance(code, int) else 0)


def _interrupted(stop: signals.Interrupted) -> NoReturn:
    signals.acknowledge()
    click.echo("netsim: interrupted", err=True)
    sys.exit(stop.code)


MAX_MEMORY = click.option(
    "--max-memory",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    metavar="GIB",
    help="Refuse a run whose estimated peak memory exceeds this many GiB [default: 80 % of this "
    "machine's memory].",
)

SEED = click.option(
    "--seed", type=click.IntRange(min=0), default=None, help="Root seed (overrides scenario.seed)."
)
OVERRIDES = click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY.PATH=VALUE",
    help="Override any scenario key, e.g. --set uavs.antennas=16 (repeatable; TOML values; a file "
    "path is relative to the working directory).",
)


@cli.command()
@click.argument("scenario", type=click.Path(path_type=Path))
@SEED
@click.option(
    "--duration",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Simulated seconds (overrides scenario.duration_s).",
)
@OVERRIDES
@click.option(
    "--out",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Path of the run's MCAP log [default: runs/<scenario>-<seed>-<planner>.mcap, or -2, -3, ... "
    "after it if taken].",
)
@click.option("--force", is_flag=True, help="Replace the --out file if it exists.")
@click.option("--no-log", is_flag=True, help="Write no log; print the results only.")
@click.option(
    "--reproducible",
    is_flag=True,
    help="Record planning wall times as 0, so that the same seed gives a byte-identical log.",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no table.")
@MAX_MEMORY
@click.option(
    "--threads",
    type=click.IntRange(min=1),
    default=None,
    metavar="N",
    help="Threads of the compiled kernels, at most the cores; the same results on any number "
    "[default: NETSIM_THREADS, else every core].",
)
def run(
    scenario: Path,
    seed: int | None,
    duration: float | None,
    overrides: tuple[str, ...],
    out: Path | None,
    force: bool,
    no_log: bool,
    reproducible: bool,
    quiet: bool,
    max_memory: float | None,
    threads: int | None,
) -> None:
    """Run SCENARIO (a TOML file) and print its results table."""
    from netsim.cli_run import run_command

    with _user_errors():
        if threads is not None:
            from netsim import kernels

            kernels.set_threads(threads)
        run_command(scenario, seed, duration, overrides, out, no_log, quiet, reproducible, force, max_memory)


@cli.command()
@click.argument("scenarios", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE", help="Overrides to check too.")
@MAX_MEMORY
def validate(scenarios: tuple[Path, ...], overrides: tuple[str, ...], max_memory: float | None) -> None:
    """Check scenario or sweep files (schema, ranges, buildability, the estimated memory and
    work of a run; every grid point of a sweep)."""
    from netsim import budget
    from netsim.config import load_scenario
    from netsim.config.loader import read_toml
    from netsim.engine import build_world
    from netsim.sweep import load_sweep
    from netsim.world.geojson import city_summary
    from netsim.world.traces import TraceMobility, trace_summary

    failed = 0
    for path in scenarios:
        try:
            data, _ = read_toml(path)
            if isinstance(data.get("sweep"), dict):  # a sweep file: every grid point is checked
                sw = load_sweep(path, max_memory)
                click.echo(f"{path}: ok (sweep {sw.name}: {len(sw.points)} points x {len(sw.seeds)} seeds)")
                continue
            loaded = load_scenario(path, overrides)
            cost = budget.estimate(loaded.config)
            budget.check(cost, budget.limit_bytes(max_memory))
            world = build_world(loaded.config)
        except NetsimError as exc:
            for msg in str(exc).splitlines():
                if not msg.startswith(str(path)):
                    msg = f"{path}: {msg}"
                click.echo(f"netsim: {printable(msg, 2000)}", err=True)
            failed += 1
            continue
        click.echo(f"{path}: ok" + (" (sets nothing: netsim's defaults)" if loaded.empty else ""))
        click.echo(f"  {cost.describe()}")
        click.echo(f"  {city_summary(world.buildings)}")
        if isinstance(world.mobility, TraceMobility):
            s = loaded.config.scenario
            click.echo(f"  {trace_summary(world.mobility, s.duration_s, s.tick_s)}")
    if failed:
        sys.exit(EXIT_USER_ERROR)


@cli.command()
@click.argument("logs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--csv",
    "csv_dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Write tidy per-tick, per-user and per-UAV CSV tables into this folder.",
)
@click.option(
    "--plots",
    "plots_dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Write PNG plots (matplotlib) into this folder.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the summaries as JSON instead of a table.")
@click.option(
    "--per-user", is_flag=True, help="Also print one row per user (URLLC states, rates, handovers, outages)."
)
@click.option("--force", is_flag=True, help="Replace CSV and plot files that exist.")
def analyze(
    logs: tuple[Path, ...],
    csv_dir: Path | None,
    plots_dir: Path | None,
    as_json: bool,
    per_user: bool,
    force: bool,
) -> None:
    """Recompute the results of one or more runs from their MCAP logs alone: the results
    table, per class and per UAV (and with --per-user per user)."""
    from netsim.cli_analyze import analyze_command

    with _user_errors():
        analyze_command(logs, csv_dir, plots_dir, as_json, per_user, force)


@cli.command()
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "--save",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Write the recording to this .rrd file.",
)
@click.option("--serve", is_flag=True, help="Serve the web viewer on 127.0.0.1 and print its URL.")
@click.option("--spawn", is_flag=True, help="Open the native Rerun viewer.")
@click.option("--port", type=click.IntRange(1, 65535), default=9876, help="gRPC port of the viewer/server.")
@click.option("--web-port", type=click.IntRange(1, 65535), default=9090, help="Port of the web viewer.")
@click.option("--force", is_flag=True, help="Replace the --save file if it exists.")
def replay(
    log: Path, save: Path | None, serve: bool, spawn: bool, port: int, web_port: int, force: bool
) -> None:
    """Replay a run's MCAP log in Rerun (native viewer, web viewer, or an .rrd file)."""
    with _user_errors():
        from replay import replay_command

        sys.exit(replay_command(log, save, serve, spawn, port, web_port, force))


@cli.command()
@click.argument("sweep_file", type=click.Path(path_type=Path))
@click.option("--workers", type=click.IntRange(1, 256), default=2, help="Local Dask worker processes.")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Use an existing Dask scheduler instead.")
@click.option(
    "--out",
    type=click.Path(path_type=Path, file_okay=False),
    default=None,
    help="Results folder [default: runs/sweeps/<name>].",
)
@click.option("--keep-logs", is_flag=True, help="Keep every run's MCAP log in OUT/logs/.")
@click.option("--serial", is_flag=True, help="Run in this process, without Dask.")
@click.option(
    "--force-new",
    is_flag=True,
    help="OUT holds another sweep's results: move them aside (OUT/superseded-<id>/) and start afresh.",
)
@MAX_MEMORY
def sweep(
    sweep_file: Path,
    workers: int,
    scheduler: str | None,
    out: Path | None,
    keep_logs: bool,
    serial: bool,
    force_new: bool,
    max_memory: float | None,
) -> None:
    """Run a sweep: a grid of overrides x seeds of a base scenario; resumes where it stopped."""
    from netsim.cli_sweep import sweep_command

    with _user_errors():
        sys.exit(sweep_command(sweep_file, workers, scheduler, out, keep_logs, serial, force_new, max_memory))


@cli.command()
@click.argument("results", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--by", "by", default="planner.kind", show_default=True, help="The key whose values are compared."
)
@click.option("--baseline", default=None, help="The value of KEY the others are compared with.")
@click.option("--metric", "metrics", multiple=True, help="A metric to compare (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Print the comparisons as a JSON list.")
@click.option(
    "--plot",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Draw the metric against a grid key with CI bands (PNG).",
)
@click.option("--x", "x_key", default=None, help="The grid key on the plot's x axis.")
@click.option("--force", is_flag=True, help="Overwrite an existing --plot file.")
def compare(
    results: tuple[Path, ...],
    by: str,
    baseline: str | None,
    metrics: tuple[str, ...],
    as_json: bool,
    plot: Path | None,
    x_key: str | None,
    force: bool,
) -> None:
    """Paired comparison of runs by seed: a sweep's results (folder, Parquet, CSV) or MCAP logs."""
    from netsim.cli_compare import compare_command

    with _user_errors():
        sys.exit(compare_command(results, by, baseline, metrics, as_json, plot, x_key, force))


@cli.command("export-trace")
@click.argument("log", type=click.Path(path_type=Path))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["ns2", "bonnmotion", "sumo_fcd", "csv"]),
    required=True,
    help="The trace format (users.trace.format reads each back).",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="Trace file [default: the log's name with .ns_movements, .movements, .fcd.xml or .trace.csv].",
)
@click.option(
    "--digits",
    type=click.IntRange(0, 12),
    default=None,
    help="Round coordinates to this many decimals (SUMO writes 2) [default: exact, every double "
    "as it reads back].",
)
@click.option("--force", is_flag=True, help="Replace the --out file if it exists.")
def export_trace(log: Path, fmt: str, out: Path | None, digits: int | None, force: bool) -> None:
    """Write a run's user paths (every tick of LOG) as a mobility trace."""
    from netsim.cli_export import export_trace_command

    with _user_errors():
        export_trace_command(log, fmt, out, force, digits)


@cli.command("export-scene")
@click.argument("scenario", type=click.Path(path_type=Path))
@click.option(
    "--sionna",
    "out",
    type=click.Path(path_type=Path, file_okay=False),
    required=True,
    help="Folder to write: scene.xml (Mitsuba 3), meshes/*.ply, positions.json.",
)
@click.option(
    "--log",
    "log",
    type=click.Path(path_type=Path),
    default=None,
    help="Take the positions of every tick of this run's log [default: the scenario's start].",
)
@SEED
@OVERRIDES
@click.option(
    "--glass-above-m",
    type=click.FloatRange(min=0),
    default=40.0,
    show_default=True,
    help="Buildings at least this tall get glass walls (others concrete).",
)
@click.option("--force", is_flag=True, help="Replace the folder if it exists.")
def export_scene(
    scenario: Path,
    out: Path,
    log: Path | None,
    seed: int | None,
    overrides: tuple[str, ...],
    glass_above_m: float,
    force: bool,
) -> None:
    """Write SCENARIO's city as a Sionna RT / Mitsuba 3 scene (ITU materials at 73 GHz)."""
    from netsim.cli_export import export_scene_command

    with _user_errors():
        export_scene_command(scenario, overrides, seed, out, log, glass_above_m, force)


if __name__ == "__main__":  # pragma: no cover
    main()
