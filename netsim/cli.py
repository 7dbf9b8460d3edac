"""The ``netsim`` command: a thin front end over config, engine and record.

User errors (bad scenario, bad override, unreadable file) print one line,
``FILE: KEY: what is wrong``, and exit with code 2; never a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import click

from netsim import __version__
from netsim.errors import NetsimError

EXIT_USER_ERROR = 2


@contextmanager
def _user_errors() -> Iterator[None]:
    try:
        yield
    except NetsimError as exc:
        click.echo(f"netsim: {exc}", err=True)
        sys.exit(EXIT_USER_ERROR)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="netsim")
def main() -> None:
    """Discrete-event simulator of UAV-assisted mmWave networks (URLLC + eMBB)."""


@main.command()
@click.argument("scenario", type=click.Path(path_type=Path))
@click.option("--seed", type=click.IntRange(min=0), default=None, help="Root seed (overrides scenario.seed).")
@click.option(
    "--duration", type=click.FloatRange(min=0, min_open=True), default=None,
    help="Simulated seconds (overrides scenario.duration_s).",
)  # fmt: skip
@click.option(
    "--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
    help="Override any scenario key, e.g. --set uavs.antennas=16 (repeatable; TOML values).",
)  # fmt: skip
@click.option(
    "--out", type=click.Path(path_type=Path, dir_okay=False), default=None,
    help="Path of the run's MCAP log [default: runs/<scenario>-<seed>.mcap].",
)  # fmt: skip
@click.option("--no-log", is_flag=True, help="Write no log; print the results only.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no table.")
def run(
    scenario: Path, seed: int | None, duration: float | None, overrides: tuple[str, ...],
    out: Path | None, no_log: bool, quiet: bool,
) -> None:  # fmt: skip
    """Run SCENARIO (a TOML file) and print its results table."""
    from netsim.cli_run import run_command

    with _user_errors():
        run_command(scenario, seed, duration, overrides, out, no_log, quiet)


@main.command()
@click.argument("scenarios", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE", help="Overrides to check too.")
def validate(scenarios: tuple[Path, ...], overrides: tuple[str, ...]) -> None:
    """Check scenario files (schema, ranges and buildability) without running them."""
    from netsim.config import load_scenario
    from netsim.engine import build_world

    failed = 0
    for path in scenarios:
        try:
            loaded = load_scenario(path, overrides)
            build_world(loaded.config)
        except NetsimError as exc:
            msg = str(exc)
            if not msg.startswith(str(path)):
                msg = f"{path}: {msg}"
            click.echo(f"netsim: {msg}", err=True)
            failed += 1
            continue
        click.echo(f"{path}: ok")
    if failed:
        sys.exit(EXIT_USER_ERROR)


if __name__ == "__main__":  # pragma: no cover
    main()
