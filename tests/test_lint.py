"""Lint, format and type checks, with the pinned tools of the test extras, as part of the suite
(so `.ci/run`, which runs the README's test command, fails when they fail)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TREES = ["netsim", "replay", "tests", "tools"]


def _run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        cmd, cwd=ROOT, capture_output=True, text=True, stdin=subprocess.DEVNULL, timeout=600
    )


def test_ruff_lint_and_format():
    lint = _run(sys.executable, "-m", "ruff", "check", *TREES)
    assert lint.returncode == 0, lint.stdout + lint.stderr
    fmt = _run(sys.executable, "-m", "ruff", "format", "--check", *TREES)
    assert fmt.returncode == 0, fmt.stdout + fmt.stderr


def test_mypy_on_the_package():
    r = _run(sys.executable, "-m", "mypy", "netsim", "replay")
    assert r.returncode == 0, r.stdout + r.stderr
