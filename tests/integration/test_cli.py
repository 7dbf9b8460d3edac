"""The real CLI on the real scenario files: runs, validation, logs, and bad input (exit 2)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import netsim, netsim_here
from mcap.reader import make_reader

from netsim import __version__
from netsim.record import ALL_RECORDS

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
# the metropolis takes about a minute even for 30 simulated seconds, the megacity two: slow tests
RUNNABLE = [
    pytest.param(p, marks=pytest.mark.slow) if p.stem in ("metro", "megacity") else p for p in SCENARIOS
]
URBAN = ROOT / "scenarios" / "urban.toml"


@pytest.mark.parametrize("scenario", RUNNABLE, ids=lambda p: p.stem)
def test_run_each_scenario_prints_results(scenario, tmp_path):
    r = netsim("run", str(scenario), "--duration", "30", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    for row in ("sum throughput", "URLLC satisfaction", "Jain fairness", "handovers"):
        assert row in r.stdout
    assert "log: runs/" in r.stdout
    assert list((tmp_path / "runs").glob("*.mcap"))
    assert "Traceback" not in r.stderr


def test_validate_accepts_every_scenario():
    r = netsim("validate", *map(str, SCENARIOS))
    assert r.returncode == 0, r.stderr
    assert r.stdout.count(": ok") == len(SCENARIOS)


def test_version_and_help():
    assert netsim("--version").stdout.strip().endswith(__version__)
    for cmd in ([], ["run"], ["validate"]):
        r = netsim(*cmd, "--help")
        assert r.returncode == 0 and "Usage" in r.stdout


def row(stdout: str, label: str) -> str:
    line = next(ln for ln in stdout.splitlines() if label in ln)
    return line.split("│")[-2].strip()


def test_set_and_seed_change_the_run():
    hover = netsim("run", str(URBAN), "--duration", "15", "--no-log", "--set", "planner.kind=hover")
    assert hover.returncode == 0, hover.stderr
    assert row(hover.stdout, "UAV distance flown") == "0"
    runs = [netsim("run", str(URBAN), "--duration", "15", "--no-log", "--seed", s) for s in ("1", "1", "2")]
    sums = [row(r.stdout, "sum throughput") for r in runs]
    assert sums[0] == sums[1] != sums[2]
    # 15 s without a warmup_s key: the default warm-up is the first half in whole 3 s epochs
    assert row(runs[0].stdout, "warm-up (not measured)") == "6"
    assert row(runs[0].stdout, "measured time") == "9"


def test_log_is_a_real_mcap_with_every_topic(tmp_path):
    out = tmp_path / "x" / "run.mcap"
    r = netsim("run", str(URBAN), "--duration", "12", "--out", str(out))
    assert r.returncode == 0, r.stderr
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        stats = summary.statistics.channel_message_counts
        counts = {c.topic: stats.get(i, 0) for i, c in summary.channels.items()}
        scene = {"/foxglove/buildings", "/foxglove/scene", "/foxglove/users"}
        assert set(counts) == {c.topic for c in ALL_RECORDS} | scene
        # events happen only with a battery (urban.toml has none), candidates with
        # log.candidate_links: the channels are there, empty
        empty = ("/uav/event", "/link/candidates")
        assert all(counts[t] == 0 for t in empty) and all(n > 0 for t, n in counts.items() if t not in empty)
        assert (
            counts["/foxglove/scene"] == counts["/foxglove/users"] == 24
            and counts["/foxglove/buildings"] == 1
        )
        assert counts["/metrics"] == 24 and counts["/plan"] == 4 and counts["/world/buildings"] == 1
        assert all(summary.schemas[c.schema_id].encoding == "jsonschema" for c in summary.channels.values())
        meta = list(reader.iter_metadata())
        assert meta[0].name == "netsim" and meta[0].metadata["seed"] == "1"
        attachments = list(reader.iter_attachments())
        assert attachments[0].data == URBAN.read_bytes()
    c = out.with_name("c.mcap")
    r = netsim(
        "run", str(URBAN), "--duration", "6", "--out", str(c), "-q", "--set", "log.candidate_links=true"
    )
    assert r.returncode == 0, r.stderr
    with open(c, "rb") as f:
        cand = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/link/candidates"])]
    assert len(cand) == 2 and all(len(c["ue"]) == len(c["snr_db"]) > 0 for c in cand)  # one per epoch


def test_missing_file_and_unwritable_log(tmp_path):
    r = netsim("run", str(tmp_path / "nope.toml"))
    assert r.returncode == 2 and "nope.toml: no such file" in r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = netsim("run", str(URBAN), "--out", str(blocker / "x.mcap"))
    assert r.returncode == 2 and "cannot write the log" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_validate_reports_each_bad_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[uavs]\ncount = 0\n")
    r = netsim("validate", str(URBAN), str(bad))
    assert r.returncode == 2
    assert "urban.toml: ok" in r.stdout and "bad.toml: uavs.count" in r.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_finishes_the_log(tmp_path, sig):
    out = tmp_path / "run.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "netsim", "run", str(URBAN), "--duration", "36000", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    partial = tmp_path / "run.mcap.partial"  # where the log is while it is written
    deadline = time.time() + 60
    while time.time() < deadline and (not partial.exists() or partial.stat().st_size < 200_000):
        time.sleep(0.1)
    assert proc.poll() is None and not out.exists()  # still running: only the partial file yet
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + sig, err
    assert not partial.exists()  # finished and moved into place
    assert "interrupted" in err and "Traceback" not in err
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()  # footer and summary present: a complete file
    assert summary is not None and summary.statistics.message_count > 0


def _signals_blocked() -> None:
    """In the child, before exec: SIGINT and SIGTERM blocked, as a parent's mask passes on."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


def test_a_signal_the_parent_blocked_still_finishes_the_log(tmp_path):
    """A command inherits its parent's blocked signals across exec, and installing a handler
    does not unblock them: started so (CI once had a test worker with SIGTERM blocked), a
    run went on through SIGTERM to its end and exited 0. netsim unblocks them at start."""
    out = tmp_path / "run.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "netsim", "run", str(URBAN), "--duration", "36000", "--out", str(out), "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
        preexec_fn=_signals_blocked,
    )
    partial = tmp_path / "run.mcap.partial"
    deadline = time.time() + 60
    while time.time() < deadline and (not partial.exists() or partial.stat().st_size < 100_000):
        time.sleep(0.05)
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail("SIGTERM did not stop the run in 60 s (its signals stayed blocked)")
    assert proc.returncode == 143, err
    with open(out, "rb") as f:
        assert make_reader(f).get_summary() is not None  # finished: footer and summary


@pytest.mark.parametrize("kind", ["paper", "benchmark", "exact", "hover", "centroid"])
def test_each_planner_runs_from_the_cli(kind):
    r = netsim("run", str(URBAN), "--duration", "15", "--no-log", "--set", f"planner.kind={kind}")
    assert r.returncode == 0, r.stderr
    assert f"planner {kind}" in r.stdout
    header = next(ln for ln in r.stdout.splitlines() if "metric" in ln)
    assert kind in header
    assert float(row(r.stdout, "sum throughput")) > 0


def test_planner_options_are_validated(tmp_path):
    r = netsim("run", str(URBAN), "--no-log", "--set", "planner.zone=circle")
    assert r.returncode == 2 and "planner.zone" in r.stderr
    r = netsim("run", str(URBAN), "--no-log", "--set", "planner.reliability_epsilon=0")
    assert r.returncode == 2 and "planner.reliability_epsilon" in r.stderr


def test_every_validation_error_is_listed_one_per_line():
    r = netsim(
        "run",
        str(URBAN),
        "--no-log",
        "--set",
        "uavs.count=0",
        "--set",
        "users.count=-1",
        "--set",
        "planner.kind=x",
    )
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 3 and "Traceback" not in r.stderr
    assert all(ln.startswith(f"netsim: {URBAN}: ") for ln in lines)
    assert {ln.split(": ")[2] for ln in lines} == {"uavs.count", "users.count", "planner.kind"}


def test_a_flag_is_named_as_typed():
    r = netsim("run", str(URBAN), "--no-log", "--duration", "10")
    assert r.returncode == 2 and "--duration (scenario.duration_s): must be a multiple" in r.stderr


def test_validate_knows_sweep_files_and_sweep_knows_scenarios():
    v = netsim("validate", str(ROOT / "scenarios" / "paper" / "fig3c.toml"))
    assert v.returncode == 0 and "ok (sweep fig3c: 24 points x 20 seeds)" in v.stdout, v.stderr
    s = netsim("sweep", str(URBAN))
    assert s.returncode == 2 and len(s.stderr.strip().splitlines()) == 1
    assert "a scenario file, not a sweep file" in s.stderr


def test_a_run_is_the_same_on_any_number_of_threads(monkeypatch, tmp_path):
    """--threads N sets the compiled kernels' threads; every kernel that splits its work over
    them is made to split every call (the thresholds set to 1), and the reproducible logs of
    one thread and of two hold the same messages (downtown: its towers block links, where
    the urban scenario's served links are all in line of sight)."""
    from netsim import kernels

    monkeypatch.setattr(kernels, "PARALLEL_MIN", 1)
    monkeypatch.setattr(kernels, "SHADOW_PARALLEL_MIN", 1)
    before = kernels.threads()

    def messages(threads: str) -> list[tuple[str, int, bytes]]:
        out = tmp_path / f"t{threads}.mcap"
        args = ["run", str(ROOT / "scenarios" / "downtown.toml"), "--duration", "12", "-q"]
        done = netsim_here(*args, "--reproducible", "--threads", threads, "--out", str(out))
        assert done.returncode == 0, done.stderr
        assert kernels.threads() == min(int(threads), kernels._CORES)
        with open(out, "rb") as f:
            return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages()]

    try:
        one = messages("1")
        assert len(one) > 100 and one == messages("2")
    finally:
        kernels.set_threads(before)
