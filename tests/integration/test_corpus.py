"""The bad-input corpus, ``tests/corpus/``: every case is the ``netsim`` command on a real file,
with the exit code and first line of stderr ``cases.toml`` states for it.

Each case runs in its own copy of the folder. The cases marked ``process = true`` (the memory
and time bombs, the devices, the deep nesting, and replay, which starts Rerun) run as a real
process capped at 1 GiB of memory (``RLIMIT_DATA``: the private writable memory the kernel
grants; netsim's interpreter takes ~300 MiB of it) and 2 minutes of CPU, two at a time; the
others call :func:`netsim.cli.main` in this process (the same code, without the ~1 s of
imports each). Beyond its line, every case must print no traceback; when it is refused
(exit 2), exactly one line and nothing written to its output folder; and leave every file of
the folder as it was, with nothing added: no input is written over, whatever the command was
asked to write.
"""

from __future__ import annotations

import hashlib
import os
import resource
import shutil
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.cli_helpers import netsim_here

ROOT = Path(__file__).resolve().parents[2]
CORPUS = ROOT / "tests" / "corpus"
URBAN = ROOT / "scenarios" / "urban.toml"
MEMORY_CAP = 1 << 30
CPU_CAP_S = 120
CASES = {c["name"]: c for c in tomllib.loads((CORPUS / "cases.toml").read_text())["case"]}


@dataclass(frozen=True)
class Outcome:
    code: int
    stderr: str
    first: str  # the expected first line, placeholders filled in
    changed: list[str]  # files of the folder changed, added or removed
    written: list[str]  # what the command wrote into its empty output folder


def _digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        if p.is_file() and not p.is_symlink()
        else f"link:{os.readlink(p)}"
        if p.is_symlink()
        else "dir"
        for p in sorted(folder.rglob("*"))
    }


def _limits() -> None:
    resource.setrlimit(resource.RLIMIT_DATA, (MEMORY_CAP, MEMORY_CAP))
    resource.setrlimit(resource.RLIMIT_CPU, (CPU_CAP_S, CPU_CAP_S))


def _run(case: dict, base: Path) -> Outcome:
    here = base / "corpus"
    shutil.copytree(CORPUS, here, symlinks=True, ignore=shutil.ignore_patterns("__pycache__"))
    out = base / "tmp"
    out.mkdir()
    fill = {"{urban}": str(URBAN), "{corpus}": str(here), "{tmp}": str(out)}

    def filled(text: str) -> str:
        for key, value in fill.items():
            text = text.replace(key, value)
        return text

    before = _digests(here)
    args = list(map(filled, case["args"]))
    if case.get("process", False):
        r = subprocess.run(
            [sys.executable, "-m", "netsim", *args],
            cwd=here,
            capture_output=True,
            text=True,
            stdin=subprocess.DEVNULL,
            timeout=300,
            preexec_fn=_limits,
        )
        code, stderr = r.returncode, r.stderr
    else:
        code, stderr = _in_process(args, here)
    after = _digests(here)
    changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    written = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    return Outcome(code, stderr, filled(case["first"]), changed, written)


def _in_process(args: list[str], cwd: Path) -> tuple[int, str]:
    """``netsim ARGS`` through :func:`netsim.cli.main`, in ``cwd``: (exit code, stderr)."""
    r = netsim_here(*args, cwd=cwd)
    return r.returncode, r.stderr


# one worker runs the whole corpus (its fixture runs every case once, two processes at a time)
pytestmark = pytest.mark.xdist_group("corpus")


@pytest.fixture(scope="module")
def outcomes(request, tmp_path_factory) -> dict[str, Outcome]:
    wanted = [
        item.callspec.params["case"]
        for item in request.session.items
        if item.module is request.module and hasattr(item, "callspec")
    ]
    base = tmp_path_factory.mktemp("corpus")
    with ThreadPoolExecutor(max_workers=2) as pool:  # the real processes, two at a time
        futures = {
            name: pool.submit(_run, CASES[name], base / f"case{i}")
            for i, name in enumerate(wanted)
            if CASES[name].get("process", False)
        }
        done = {  # meanwhile the others, one by one in this thread (they change directory)
            name: _run(CASES[name], base / f"case{i}")
            for i, name in enumerate(wanted)
            if not CASES[name].get("process", False)
        }
        return done | {name: f.result() for name, f in futures.items()}


@pytest.mark.parametrize("case", list(CASES))
def test_the_case_gives_its_exit_code_and_first_line(outcomes, case):
    got = outcomes[case]
    lines = got.stderr.splitlines()
    assert "Traceback" not in got.stderr, got.stderr
    assert (got.code, lines[0] if lines else "") == (CASES[case]["exit"], got.first), got.stderr
    if got.code == 2:  # refused: one line, and nothing written anywhere
        assert len(lines) == 1, got.stderr
        assert got.written == [], f"a refused command wrote {got.written}"
    assert got.changed == [], f"the command changed {got.changed}"


def test_the_corpus_covers_every_command_and_kind_of_input():
    from netsim.cli import cli

    commands = {c["args"][0] for c in CASES.values()}
    assert commands == set(cli.commands)  # every command of netsim has a bad-input case
    used = {a for c in CASES.values() for a in c["args"]}
    files = {
        str(p.relative_to(CORPUS))
        for p in CORPUS.rglob("*")
        if p.is_file() and p.name != "cases.toml" and p.suffix not in (".py", ".md")
    }
    named = {f for f in files if f in used or any(f"../{f}" in a or f"'{f}'" in a for a in used)}
    # every file is a case's input, except the bases that other cases include
    assert files - named <= {"cities/well-formed.geojson", "scenarios/ok.toml", "sweeps/ok.toml"} | {
        f for f in files if f.startswith("scenarios/ok")
    }
