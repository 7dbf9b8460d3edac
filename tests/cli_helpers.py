"""Running the real ``netsim`` command in a subprocess (no stdin, captured output)."""

from __future__ import annotations

import contextlib
import io
import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def netsim(*args: str, cwd: Path | None = None, env: dict | None = None, timeout: float = 300):
    """``python -m netsim ARGS``: returns the CompletedProcess (text mode)."""
    return subprocess.run(
        [sys.executable, "-m", "netsim", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def netsim_here(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``netsim ARGS`` through :func:`netsim.cli.main` in this process (the same code as the
    command, without a second of imports and kernel loading each): a CompletedProcess with the
    exit code, stdout and stderr. A traceback escapes as an exception and fails the test."""
    from netsim.cli import main

    err, out = io.StringIO(), io.StringIO()
    here = os.getcwd()
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    unraisable = sys.unraisablehook
    if cwd is not None:
        os.chdir(cwd)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
            try:
                main(list(args))
                code = 0
            except SystemExit as stop:
                code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    finally:  # main() takes over SIGINT, SIGTERM and the unraisable hook: give them back
        os.chdir(here)
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        sys.unraisablehook = unraisable
    return subprocess.CompletedProcess(["netsim", *args], code, out.getvalue(), err.getvalue())


def start_netsim(*args: str, env: dict | None = None, cwd: Path | None = None) -> subprocess.Popen:
    """``python -m netsim ARGS`` in the background, output piped (text mode), no stdin."""
    return subprocess.Popen(
        [sys.executable, "-m", "netsim", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
        env=env,
        cwd=cwd,
    )


def wait_for_size(path: Path, size: int, timeout: float = 60) -> None:
    """Wait until ``path`` exists and holds at least ``size`` bytes (or the timeout passes)."""
    import time

    deadline = time.time() + timeout
    while time.time() < deadline and (not path.exists() or path.stat().st_size < size):
        time.sleep(0.05)


def killed_run(scenario: Path, out: Path, size: int) -> Path:
    """Start a long run logging to ``out``, SIGKILL it once the log holds ``size`` bytes; the
    log is then where a killed run leaves it, ``out`` + ``.partial`` (returned)."""
    import os
    import signal

    proc = start_netsim(
        "run", str(scenario), "--duration", "30000", "--out", str(out), "--set", "planner.kind=centroid"
    )
    partial = out.with_name(out.name + ".partial")
    wait_for_size(partial, size)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    assert not out.exists()  # never under its final name
    return partial
