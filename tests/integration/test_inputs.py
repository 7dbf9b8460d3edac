"""Inputs within a budget: devices, FIFOs and oversized files are refused in one line, exit 2,
before anything is read (the real CLI; each would otherwise read without end or hang)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from cli_helpers import netsim
from log_helpers import rewrite_log as _rewrite

from netsim.inputs import SCENARIO_LIMIT

ROOT = Path(__file__).resolve().parents[2]
URBAN = ROOT / "scenarios" / "urban.toml"


def one_line(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in r.stderr, r.stderr


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "pipe.toml"
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_devices_are_not_inputs(tmp_path, device):
    one_line(netsim("run", device, "-q", cwd=tmp_path), device, "not a regular file")
    one_line(netsim("validate", device, cwd=tmp_path), device, "not a regular file")
    one_line(netsim("analyze", device, cwd=tmp_path), device, "not a regular file")
    city = ["--set", "buildings.kind='file'", "--set", f"buildings.file='{device}'"]
    one_line(
        netsim("run", str(URBAN), "-q", "--no-log", *city, cwd=tmp_path), "buildings.file", "not a regular"
    )


def test_a_fifo_never_blocks(tmp_path, fifo):
    one_line(netsim("run", str(fifo), "-q", cwd=tmp_path), "not a regular file")
    one_line(netsim("replay", str(fifo), cwd=tmp_path), "not a regular file")
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'[sweep]\nname = "x"\nbase = "{fifo}"\nseeds = 1\n')
    one_line(
        netsim("sweep", str(sweep), "--serial", "--out", str(tmp_path / "o"), cwd=tmp_path), "not a regular"
    )


def test_an_oversized_scenario_is_refused_unread(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(URBAN.read_text() + "#" * SCENARIO_LIMIT + "\n")
    one_line(netsim("validate", str(big), cwd=tmp_path), "over the 1,048,576-byte limit")


@pytest.mark.parametrize(
    ("override", "words"),
    [
        ("traffic.urllc_rate_bps=1e10", ["traffic.urllc_rate_bps", "bit/s/Hz"]),  # 2^(R/B) overflowed
        ("radio.bandwidth_hz=1000", ["traffic.urllc_rate_bps", "radio.bandwidth_hz=1000"]),
        ("users.count=" + "[" * 600 + "]" * 600, ["users.count", "nested more than 16 deep"]),
        ("users.count='" + "x" * 100_000 + "'", ["users.count", "characters)"]),
        ("scenario.name='..'", ["scenario.name"]),
    ],
)
def test_derived_and_hostile_values_are_one_line(tmp_path, override, words):
    r = netsim("run", str(URBAN), "-q", "--no-log", "--duration", "6", "--set", override, cwd=tmp_path)
    one_line(r, *words)
    assert len(r.stderr) < 1000


def test_a_run_shorter_than_a_slot_names_the_flag(tmp_path):
    r = netsim("run", str(URBAN), "-q", "--no-log", "--duration", "1e-10", cwd=tmp_path)
    one_line(r, "--duration (scenario.duration_s): must be at least one planning slot")


def test_deep_nesting_and_control_characters_in_a_file(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("[a]\nx = " + "[" * 600 + "]" * 600 + "\n")
    one_line(netsim("validate", str(deep), cwd=tmp_path), "nested more than 16 deep")
    dotted = tmp_path / "dotted.toml"
    dotted.write_text("a." * 500 + "b = 1\n")
    one_line(netsim("validate", str(dotted), cwd=tmp_path), "nested more than 16 deep")
    odd = tmp_path / "odd.toml"
    odd.write_text('[scenario]\n"a\\nb\\u001b[31m" = 1\n')
    r = netsim("validate", str(odd), cwd=tmp_path)
    one_line(r, "scenario.a\\nb\\x1b[31m: unknown key")
    assert "\x1b" not in r.stderr


def test_a_sweep_name_cannot_leave_its_folder(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'[sweep]\nname = ".."\nbase = "{URBAN}"\nseeds = 1\n')
    one_line(netsim("validate", str(sweep), cwd=tmp_path), "sweep.name")


def test_a_sweep_is_counted_before_it_is_built(tmp_path):
    values = "[" + ", ".join(str(i) for i in range(1, 11)) + "]"
    grid = "".join(f'"{k}" = {values}\n' for k in ("users.count", "uavs.count", "uavs.antennas"))
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'[sweep]\nname = "big"\nbase = "{URBAN}"\nseeds = 100000\n[grid]\n{grid}')
    one_line(netsim("validate", str(sweep), cwd=tmp_path), "1,000 points x 100,000 seeds", "cap of 1,000,000")
    more = "".join(
        f'"{k}" = [{v}, {v + 1.0}, {v + 2.0}, {v + 3.0}]\n'
        for k, v in (("uavs.altitude_m", 60.0), ("uavs.max_speed_mps", 10.0))
    )
    sweep.write_text(sweep.read_text() + more)  # 16,000 points
    one_line(netsim("validate", str(sweep), cwd=tmp_path), "grid: 16,000 grid points, over the cap of 10,000")


@pytest.mark.parametrize("address", ["foo", "tcp://127.0.0.1:99999", "tcp://[::", "://x", "10.0.0.5:8786"])
def test_scheduler_addresses_are_checked_before_anything_is_written(tmp_path, address):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'[sweep]\nname = "x"\nbase = "{URBAN}"\nseeds = 1\nduration_s = 6.0\n')
    r = netsim("sweep", str(sweep), "--scheduler", address, "--out", str(tmp_path / "o"), cwd=tmp_path)
    one_line(r, "--scheduler", "expected tcp://HOST:PORT on this machine")
    assert not (tmp_path / "o").exists()


def test_a_damaged_results_row_is_named_by_its_line(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'[sweep]\nname = "x"\nbase = "{URBAN}"\nseeds = 3\nduration_s = 6.0\n')
    out = tmp_path / "o"
    args = ("sweep", str(sweep), "--serial", "--out", str(out))
    assert netsim(*args, cwd=tmp_path).returncode == 0
    csv_path = out / "results.csv"
    lines = csv_path.read_text().splitlines(keepends=True)
    assert len(lines) == 4
    # the last row cut part-way (a killed writer): that run runs again, the others are kept
    csv_path.write_text("".join(lines[:3]) + lines[3][:25])
    r = netsim(*args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "line 4 is incomplete" in r.stderr and "Traceback" not in r.stderr
    # a damaged row in the middle: refused with its line number
    lines = csv_path.read_text().splitlines(keepends=True)
    lines[2] = lines[2].replace(",ok,", ",??,")
    csv_path.write_text("".join(lines))
    one_line(netsim(*args, cwd=tmp_path), "results.csv: line 3 is damaged")


def _at(topic: str, index: int, change):
    """A tamper that changes message ``index`` of ``topic``."""

    def tamper(meta=None, topic_=None, index_=None, msg=None):
        return change(msg) if msg is not None and (topic_, index_) == (topic, index) else msg

    return tamper


TAMPERED = {
    "a /metrics message that is {}": ("/metrics", 2, lambda m: {}),
    "a null field": ("/ue/state", 3, lambda m: {**m, "x": None}),
    "a negative user id": ("/link/state", 2, lambda m: {**m, "ue": [-5] * len(m["ue"])}),
    "a user id out of range": ("/link/state", 2, lambda m: {**m, "ue": [3_000_000_000] * len(m["ue"])}),
    "ragged arrays": ("/ue/state", 1, lambda m: {**m, "x": m["x"][:-1]}),
    "a string time": ("/uav/state", 1, lambda m: {**m, "time_ns": "1000"}),
    "strings for numbers": ("/link/state", 2, lambda m: {**m, "snr_db": ["x"] * len(m["snr_db"])}),
}


@pytest.fixture(scope="module")
def clean_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("clean")
    assert (
        netsim("run", str(URBAN), "-q", "--duration", "12", "--out", str(d / "run.mcap"), cwd=d).returncode
        == 0
    )
    return d / "run.mcap"


@pytest.mark.parametrize("case", list(TAMPERED))
def test_a_tampered_log_is_one_line_in_analyze_and_replay(tmp_path, clean_log, case):
    topic, index, change = TAMPERED[case]
    bad = tmp_path / "bad.mcap"
    _rewrite(clean_log, bad, _at(topic, index, change))
    one_line(netsim("analyze", str(bad), "--plots", str(tmp_path / "p"), cwd=tmp_path), str(bad), topic)
    one_line(netsim("replay", str(bad), "--save", str(tmp_path / "r.rrd"), cwd=tmp_path), str(bad), topic)


def test_a_tampered_seed_is_one_line(tmp_path, clean_log):
    def tamper(meta=None, topic_=None, index_=None, msg=None):
        if meta is not None:
            meta["seed"] = "abc"
        return msg

    bad = tmp_path / "bad.mcap"
    _rewrite(clean_log, bad, tamper)
    one_line(netsim("analyze", str(bad), cwd=tmp_path), "seed 'abc' is not a number")


def test_the_rewrite_itself_keeps_a_readable_log(tmp_path, clean_log):
    copy = tmp_path / "copy.mcap"
    _rewrite(clean_log, copy, lambda meta=None, topic_=None, index_=None, msg=None: msg)
    assert netsim("analyze", str(copy), cwd=tmp_path).returncode == 0


def test_a_run_too_large_for_memory_is_refused_before_it_starts(tmp_path):
    big = ["--set", "users.count=10000", "--set", "uavs.count=100", "--set", "uavs.antennas=4096"]
    for cmd in (("run", str(URBAN), "--no-log", "-q"), ("validate", str(URBAN))):
        r = netsim(*cmd, *big, "--max-memory", "16", cwd=tmp_path)
        one_line(
            r, f"{URBAN}: estimated memory: the run would need about 61.4 GiB", "over the limit of 16 GiB"
        )
    assert not list(tmp_path.iterdir())  # nothing written
    r = netsim("validate", str(URBAN), cwd=tmp_path)
    assert r.returncode == 0
    assert r.stdout.splitlines()[1].startswith(
        "  estimated peak memory 301 MiB; 600 ticks x 35 users x 3 UAVs"
    )
