"""Fuzzing the scenario and sweep loaders and the log reader: valid, or one clean error; never a crash."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from log_helpers import streamed_agrees

from netsim.config import load_scenario
from netsim.errors import ConfigError
from netsim.log import LogFormatError, open_log
from netsim.sweep import load_sweep

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
SWEEPS = sorted((ROOT / "scenarios" / "paper").glob("fig3*.toml"))
SECTIONS = [
    "scenario",
    "region",
    "users",
    "uavs",
    "buildings",
    "radio",
    "traffic",
    "association",
    "planner",
    "junk",
]
KEYS = [
    "seed",
    "duration_s",
    "tick_s",
    "epoch_s",
    "count",
    "urllc_fraction",
    "speed_mps",
    "antennas",
    "coverage_radius_m",
    "altitude_m",
    "max_speed_mps",
    "kind",
    "size_m",
    "height_m",
    "two_d",
    "shadowing",
    "alpha_db",
    "name",
    "placement",
    "mobility",
    "bogus",
    "file",
]


def toml_scalar(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_scalar(x) for x in v) + "]"
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


scalars = st.one_of(
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(["paper", "exact", "hotspots", "manhattan", "random_walk", "file"]),
)
values = st.one_of(scalars, st.lists(scalars, max_size=4))
documents = st.dictionaries(
    st.sampled_from(SECTIONS), st.dictionaries(st.sampled_from(KEYS), values, max_size=6), max_size=6
)


def expect_clean(path: Path, fn) -> None:
    try:
        fn(path)
    except ConfigError as exc:
        # one line per error (up to a cap and a count), each naming the file
        lines = str(exc).splitlines()
        assert 1 <= len(lines) <= ConfigError.MAX_LISTED + 1, lines
        assert all(ln.startswith(str(path)) for ln in lines), lines


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(documents)
def test_random_toml_documents(tmp_path, doc):
    text = "\n".join(
        f"[{sec}]\n" + "\n".join(f"{k} = {toml_scalar(v)}" for k, v in body.items())
        for sec, body in doc.items()
    )
    path = tmp_path / "fuzz.toml"
    path.write_text(text + "\n")
    expect_clean(path, load_scenario)


def mutate(data: bytes, draw) -> bytes:
    kind = draw(
        st.sampled_from(
            [
                "delete-line",
                "duplicate-line",
                "replace-value",
                "truncate",
                "bytes",
                "empty",
                "unknown-key",
                "nan",
            ]
        )
    )
    lines = data.split(b"\n")
    i = draw(st.integers(0, max(len(lines) - 1, 0)))
    if kind == "delete-line":
        del lines[i]
    elif kind == "duplicate-line":
        lines.insert(i, lines[i])
    elif kind == "replace-value" and b"=" in lines[i]:
        key = lines[i].split(b"=")[0]
        lines[i] = (
            key
            + b"= "
            + draw(
                st.sampled_from(
                    [
                        b"-1",
                        b"1e400",
                        b'"x"',
                        b"[1, 2, 3]",
                        b"true",
                        b"-inf",
                        b"nan",
                        b"99999999999999999999",
                        b"0",
                        b"{}",
                    ]
                )
            )
        )
    elif kind == "truncate":
        return data[: draw(st.integers(0, len(data)))]
    elif kind == "bytes":
        pos = draw(st.integers(0, len(data)))
        return data[:pos] + draw(st.binary(min_size=1, max_size=8)) + data[pos:]
    elif kind == "empty":
        return b""
    elif kind == "unknown-key":
        lines.insert(i, b"surprise_key = 1")
    elif kind == "nan" and b"=" in lines[i]:
        lines[i] = lines[i].split(b"=")[0] + b"= nan"
    return b"\n".join(lines)


@pytest.mark.parametrize("source", SCENARIOS, ids=lambda p: p.stem)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_scenario_files(tmp_path, source, data):
    path = tmp_path / source.name
    path.write_bytes(mutate(source.read_bytes(), data.draw))
    (tmp_path / "data").mkdir(exist_ok=True)
    if source.stem == "campus":
        (tmp_path / "data" / "campus.geojson").write_bytes(
            (ROOT / "scenarios" / "data" / "campus.geojson").read_bytes()
        )
    expect_clean(path, load_scenario)


@pytest.mark.parametrize("source", SWEEPS, ids=lambda p: p.stem)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_sweep_files(tmp_path, source, data):
    path = source.parent / f".fuzz-{source.name}"  # beside the real one, so that `base` resolves
    try:
        path.write_bytes(mutate(source.read_bytes(), data.draw))
        expect_clean(path, load_sweep)
    finally:
        path.unlink(missing_ok=True)


def test_directories_and_missing_files(tmp_path):
    expect_clean(tmp_path, load_scenario)
    expect_clean(tmp_path / "none.toml", load_scenario)
    expect_clean(tmp_path, load_sweep)


@pytest.fixture(scope="module")
def real_log(tmp_path_factory) -> bytes:
    import subprocess
    import sys

    out = tmp_path_factory.mktemp("fuzzlog") / "run.mcap"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "netsim",
            "run",
            str(ROOT / "scenarios" / "urban.toml"),
            "--duration",
            "12",
            "--out",
            str(out),
            "-q",
            "--set",
            "planner.kind=centroid",
        ],
        check=True,
    )
    return out.read_bytes()


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_damaged_logs_read_partially_or_fail_cleanly(tmp_path, real_log, data):
    blob = bytearray(real_log)
    kind = data.draw(st.sampled_from(["truncate", "flip", "flips", "splice"]))
    if kind == "truncate":
        blob = blob[: data.draw(st.integers(0, len(blob)))]
    elif kind in ("flip", "flips"):
        for _ in range(1 if kind == "flip" else data.draw(st.integers(2, 20))):
            i = data.draw(st.integers(0, len(blob) - 1))
            blob[i] ^= 1 << data.draw(st.integers(0, 7))
    else:
        i = data.draw(st.integers(0, len(blob)))
        blob = blob[:i] + bytearray(data.draw(st.binary(max_size=64))) + blob[i:]
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(blob))
    try:
        run = open_log(path)
    except LogFormatError as exc:
        assert str(exc).startswith(str(path)) and "\n" not in str(exc)
        return
    assert isinstance(run.messages, dict)
    for rec in run.records():  # every message that was read decodes into its typed record
        assert rec.time_ns >= 0
    streamed_agrees(path)


def test_a_corrupt_length_inside_a_record_allocates_nothing(tmp_path, real_log):
    """Hypothesis found it: one flipped bit in the scenario attachment's 8-byte data length
    claimed 2^46 bytes, and reading it raised MemoryError. Reads are capped by what is left of
    the file, so the log is reported incomplete instead."""
    blob = bytearray(real_log)
    at = blob.index(b"application/toml") + len(b"application/toml")
    blob[at + 5] ^= 0x40
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(blob))
    try:
        run = open_log(path)
    except LogFormatError as exc:
        assert str(exc).startswith(str(path))
    else:
        assert run.truncated


def test_a_chunk_declaring_a_gigabyte_is_refused_before_allocation(tmp_path, real_log):
    """A CRC check comes after decompression, and decompression allocates the declared size
    first: a chunk claiming 1 GiB from ~20 KB (a zstd bomb's ratio) is refused on the claim."""
    import struct

    blob = bytearray(real_log)
    at = 8  # after the magic: walk the records (opcode, u64 length) to the first chunk (0x06)
    while blob[at] != 0x06:
        at += 9 + struct.unpack_from("<Q", blob, at + 1)[0]
    struct.pack_into("<Q", blob, at + 9 + 16, 1 << 30)  # after start and end times
    path = tmp_path / "bomb.mcap"
    path.write_bytes(bytes(blob))
    code = (
        "import resource, sys; from netsim.log import open_log; "
        "peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss; before = peak(); "
        "run = open_log(sys.argv[1]); print(run.truncated, run.problem.split(':')[0], peak() - before)"
    )
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True)
    truncated, problem, grew_kib = out.stdout.split()
    assert truncated == "True" and problem == "ChunkTooLarge"
    assert int(grew_kib) < 100_000  # reading it grew the peak by far less than the 1 GiB claimed


# --- schema-aware mutations of the payloads: valid MCAP, valid CRCs, wrong JSON ------------

TOPICS = ["/ue/state", "/uav/state", "/link/state", "/association", "/plan", "/metrics", "/world/buildings"]
NASTY = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**63), 2**63),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.lists(st.integers(-3, 3), max_size=3),
    st.lists(st.lists(st.floats(-1, 1), max_size=3), max_size=2),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _mutate(msg, data):
    """One schema-aware change of a decoded message: a field of the wrong type or value, a
    field dropped or added, an array cut, lengthened or with one bad entry, or no object."""
    if not isinstance(msg, dict) or data.draw(st.integers(0, 19)) == 0:
        return data.draw(NASTY)
    key = data.draw(st.sampled_from(sorted(msg)))
    kind = data.draw(st.sampled_from(["replace", "drop", "add", "cut", "grow", "entry"]))
    out = dict(msg)
    value = out[key]
    if kind == "drop":
        del out[key]
    elif kind == "add":
        out[data.draw(st.text(min_size=1, max_size=4))] = data.draw(NASTY)
    elif kind in ("cut", "grow", "entry") and isinstance(value, list) and value:
        if kind == "cut":
            out[key] = value[: data.draw(st.integers(0, len(value) - 1))]
        elif kind == "grow":
            out[key] = value + [value[-1]] * data.draw(st.integers(1, 3))
        else:
            i = data.draw(st.integers(0, len(value) - 1))
            out[key] = [*value[:i], data.draw(NASTY), *value[i + 1 :]]
    else:
        out[key] = data.draw(NASTY)
    return out


@pytest.fixture(scope="module")
def real_log_path(tmp_path_factory, real_log) -> Path:
    path = tmp_path_factory.mktemp("fuzzpayload") / "clean.mcap"
    path.write_bytes(real_log)
    return path


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_payloads_are_refused_in_one_line_or_read_whole(tmp_path, real_log_path, data):
    from log_helpers import rewrite_log, streamed_agrees

    from netsim.analysis.report import figures, summarize_log, user_table

    topic = data.draw(st.sampled_from(TOPICS))
    index = data.draw(st.integers(0, 3))

    def tamper(meta=None, topic_=None, index_=None, msg=None):
        return _mutate(msg, data) if msg is not None and (topic_, index_) == (topic, index) else msg

    bad = tmp_path / "bad.mcap"
    rewrite_log(real_log_path, bad, tamper)
    streamed_agrees(bad)
    try:
        run = open_log(bad)
    except LogFormatError as exc:
        msg = str(exc)
        assert msg.startswith(str(bad)) and "\n" not in msg and len(msg) < 600
        return
    # accepted: then everything downstream works on it (no traceback can come later)
    summarize_log(run)
    user_table(run)
    import matplotlib.pyplot as plt

    try:
        for _, fig in figures([run]):
            plt.close(fig)
    finally:
        plt.close("all")


def test_a_chunk_whose_zstd_frame_asks_for_a_terabyte_is_damage(tmp_path, real_log):
    """Found by the fuzzer above: one flipped bit in a zstd frame's header (the content-size
    flag) made zstandard allocate what the frame declared and raise MemoryError. The frame's
    declared size must match the chunk's, or the chunk is damaged."""
    blob = bytearray(real_log)
    i = blob.find(b"(\xb5/\xfd")  # the first chunk's zstd frame
    blob[i + 4] = 0xE0  # single segment, 8-byte content size
    blob[i + 5 : i + 13] = (1 << 40).to_bytes(8, "little")
    path = tmp_path / "damaged.mcap"
    path.write_bytes(bytes(blob))
    run = open_log(path)
    assert run.truncated and "zstd frame declares 1099511627776 bytes" in run.problem
