"""Running the real ``netsim`` command in a subprocess (no stdin, captured output)."""

from __future__ import annotations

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
