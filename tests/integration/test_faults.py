"""Faults: signals during sweep and replay, a sweep worker killed mid-run, a full disk."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import psutil
import pytest
from cli_helpers import netsim

from netsim.log import open_log
from netsim.sweep import load_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[2]
URBAN = ROOT / "scenarios" / "urban.toml"

SWEEP = """
[sweep]
name = "f"
base = "BASE"
seeds = SEEDS
duration_s = 30.0
[set]
"users.count" = 12
[grid]
"planner.kind" = ["centroid", "exact"]
"""


def sweep_file(tmp_path: Path, seeds: int) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(SWEEP.replace("BASE", str(URBAN)).replace("SEEDS", str(seeds)))
    return p


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _low_priority() -> None:
    """In the child: nice 10, so that the test polling it is not the one starved of CPU (and
    not 19: a sweep at 19 beside a busy core gets so little that its close could outlast the
    test's timeouts)."""
    os.nice(10)


def sweep_caught_midway(cmd: list[str], out: Path, **popen: Any) -> tuple[subprocess.Popen, Path]:
    """The sweep ``cmd`` started (at a low priority) and running with 2 to 59 of its 60 rows
    written: the moment to signal it. A sweep seen to finish cleanly before the signal could be
    sent (a busy machine could let it) is started again in a fresh folder, up to three times;
    one that fails, or one seen midway that then ignores the signal, fails the test (CI's rc 0
    here was a sweep that inherited blocked signals: test_cli's test of a parent's mask).
    Returns the process and its results folder."""
    for attempt in range(3):
        where = out.with_name(f"{out.name}-{attempt}") if attempt else out
        argv = [str(where) if a == str(out) else a for a in cmd]
        proc = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            stdin=subprocess.DEVNULL,
            preexec_fn=_low_priority,
            **popen,
        )
        csv_path, deadline, seen = where / "results.csv", time.time() + 120, 0
        while time.time() < deadline and seen < 2 and proc.poll() is None:
            time.sleep(0.02)
            seen = len(rows(csv_path)) if csv_path.exists() else 0
        if 2 <= seen < 60 and proc.poll() is None:
            return proc, where
        try:
            _, err = proc.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            pytest.fail(f"the sweep wrote {seen} rows in 120 s and did not finish: {err[-2000:]}")
        if proc.returncode != 0:
            pytest.fail(
                f"the sweep failed before the test signalled it (exit {proc.returncode}): {err[-2000:]}"
            )
    pytest.fail("the sweep ran to its end before the test could signal it, three times")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_sweep_keeps_finished_rows_and_resumes(tmp_path, sig):
    path, out = sweep_file(tmp_path, 30), tmp_path / "out"
    proc, out = sweep_caught_midway(
        [sys.executable, "-m", "netsim", "sweep", str(path), "--serial", "--out", str(out)], out
    )
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    assert "interrupted" in err and "Traceback" not in err
    done = rows(out / "results.csv")
    assert 2 <= len(done) < 60 and all(r["status"] == "ok" for r in done)
    assert (out / "results.parquet").exists()
    ran, skipped, failed = run_sweep(load_sweep(path), out, serial=True)  # resume
    assert (ran, skipped, failed) == (60 - len(done), len(done), 0)
    assert len({r["run_id"] for r in rows(out / "results.csv")}) == 60


@pytest.mark.parametrize("command", ["console script", "python -m"])
def test_ctrl_c_to_the_group_during_a_dask_sweep_prints_no_worker_traceback(tmp_path, command):
    """A terminal's Ctrl-C reaches the command and its Dask workers (one process group): the
    command stops with 130 and its rows, and the workers, which ignore SIGINT once started
    (netsim/sweep/quiet.py), print nothing. Before, each worker printed a traceback (netsim's
    Interrupted through the console script, asyncio's KeyboardInterrupt through -m) and a
    warning per cancelled run."""
    path, out = sweep_file(tmp_path, 30), tmp_path / "out"
    exe = str(Path(sys.executable).with_name("netsim"))
    head = [exe] if command == "console script" else [sys.executable, "-m", "netsim"]
    proc, out = sweep_caught_midway(
        [*head, "sweep", str(path), "--workers", "2", "--out", str(out)],
        out,
        start_new_session=True,  # its own process group, as a terminal's job is
    )
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    assert "Traceback" not in err and "CancelledError" not in err and "WARNING" not in err, err
    assert 2 <= len(rows(out / "results.csv")) < 60


def test_sigint_during_replay_leaves_a_readable_rrd(tmp_path):
    log = tmp_path / "run.mcap"
    assert (
        subprocess.run(
            [
                sys.executable,
                "-m",
                "netsim",
                "run",
                str(URBAN),
                "--duration",
                "3600",
                "--out",
                str(log),
                "-q",
                "--set",
                "planner.kind=centroid",
            ],
            stdin=subprocess.DEVNULL,
        ).returncode
        == 0
    )
    rrd = tmp_path / "run.rrd"
    proc = subprocess.Popen(
        [sys.executable, "-m", "netsim", "replay", str(log), "--save", str(rrd)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    partial = tmp_path / "run.rrd.partial"
    deadline = time.time() + 60
    while time.time() < deadline and not partial.exists():  # the recording is open: conversion under way
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, (out, err)
    assert "interrupted" in err and "Traceback" not in err
    assert f"the recording so far is in {partial}" in err
    assert not rrd.exists()  # only a whole recording gets its name
    from rerun.chunk import RrdReader

    assert list(RrdReader(str(partial)).stream().to_chunks())


@pytest.mark.parametrize("server_too", [False, True], ids=["worker", "server-then-worker"])
def test_a_killed_sweep_worker_loses_no_row(tmp_path, server_too):
    """A worker killed amid the sweep is restarted, forked from the warm server the workers came
    from (netsim/sweep/warm.py) or, that server killed first, from one multiprocessing starts
    again; its run is recorded as failed or run again, and no row is lost or doubled."""
    sw = load_sweep(sweep_file(tmp_path, 6))
    out = tmp_path / "out"
    result: list = []
    thread = threading.Thread(target=lambda: result.append(run_sweep(sw, out, workers=2)))
    thread.start()
    deadline = time.time() + 120
    while time.time() < deadline and (
        not (out / "results.csv").exists() or len(rows(out / "results.csv")) < 1
    ):
        time.sleep(0.05)
    # the workers: forked by the server the local cluster started (a child of this process)
    servers = [p for p in psutil.Process().children() if "forkserver" in " ".join(p.cmdline())]
    workers = [w.pid for p in servers for w in p.children()]
    assert workers, "no worker process found"
    if server_too:
        os.kill(servers[0].pid, signal.SIGKILL)
    os.kill(workers[-1], signal.SIGKILL)
    thread.join(timeout=300)
    assert result, "the sweep did not finish"
    got = rows(out / "results.csv")
    ids = [r["run_id"] for r in got]
    assert len(ids) == len(set(ids)) == 12  # no row lost or duplicated
    failed = [r for r in got if r["status"] != "ok"]
    if failed:  # recorded as failed, then re-run on resume
        assert run_sweep(sw, out, workers=2)[0] == len(failed)
        final = {r["run_id"]: r for r in rows(out / "results.csv")}
        assert len(final) == 12 and all(r["status"] == "ok" for r in final.values())


def _file_size_cap(limit: int):
    """In the child: files cannot grow past ``limit`` bytes (writes fail with EFBIG, as on a
    full disk; SIGXFSZ ignored so that the write returns the error instead of killing)."""

    def apply() -> None:
        import resource

        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


def test_full_disk_is_one_line_and_keeps_what_was_written(tmp_path):
    log = tmp_path / "run.mcap"
    r = subprocess.run(
        [sys.executable, "-m", "netsim", "run", str(URBAN), "--duration", "300", "--out", str(log)],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=120,
        preexec_fn=_file_size_cap(200_000),
    )
    assert r.returncode == 2
    partial = tmp_path / "run.mcap.partial"
    assert r.stderr.strip().splitlines() == [f"netsim: {partial}: cannot write the log: File too large"]
    assert not log.exists()
    run = open_log(partial)  # the chunks flushed before the disk filled are readable
    assert run.truncated and len(run.messages["/ue/state"]) > 0


def test_devices_are_not_outputs(tmp_path):
    r = netsim("run", str(URBAN), "--duration", "6", "--out", "/dev/full", "--force", timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "netsim: /dev/full: is not a regular file; refusing to write the log there"
    ]


def test_out_of_memory_is_one_line_exit_3_and_keeps_the_partial_log(tmp_path, monkeypatch, capsys):
    # the run dies of MemoryError part-way (a limit below the estimate, a full machine): one
    # line, exit 3, and the log written so far is left under its temporary name, readable
    import netsim.engine.simulation as simulation
    from netsim.cli import main

    calls = {"n": 0}
    measure = simulation.Simulation.measurement_process

    def starving(self, *a, **kw):
        for event in measure(self, *a, **kw):
            calls["n"] += 1
            if calls["n"] == 40:
                raise MemoryError
            yield event

    monkeypatch.setattr(simulation.Simulation, "measurement_process", starving)
    log = tmp_path / "run.mcap"
    with pytest.raises(SystemExit) as stop:
        main(["run", str(URBAN), "--duration", "60", "--out", str(log), "-q"])
    assert stop.value.code == 3
    err = capsys.readouterr().err
    assert err == "netsim: out of memory: an allocation was refused (`netsim validate` estimates the peak)\n"
    assert not log.exists()
    run = open_log(tmp_path / "run.mcap.partial")
    assert len(run.messages["/ue/state"]) > 0
