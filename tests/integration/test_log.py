"""The MCAP log as a public interface: stock-reader invariants, analyze, determinism, damage."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import killed_run, netsim
from mcap.reader import make_reader
from mcap.writer import Writer

from netsim.config import load_scenario
from netsim.engine import build_world
from netsim.world import inside_footprint

ROOT = Path(__file__).resolve().parents[2]
URBAN = ROOT / "scenarios" / "urban.toml"
DOWNTOWN = ROOT / "scenarios" / "downtown.toml"


@pytest.fixture(scope="module")
def urban_log(tmp_path_factory) -> tuple[Path, str]:
    out = tmp_path_factory.mktemp("log") / "urban.mcap"
    r = netsim("run", str(URBAN), "--duration", "30", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out, r.stdout


def test_the_chunks_are_zstd_level_1(urban_log):
    """mcap's writer compresses at zstd's level 3 and has no option for it; netsim's sink makes
    it level 1 (as small, three times as fast; netsim.record.mcap_sink._Zstd). Every chunk of
    a real log, read raw by the stock stream reader, is what level 1 makes of its contents,
    and not what level 3 makes (an mcap whose internals moved would silently write level 3)."""
    import zstandard
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with open(urban_log[0], "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert len(chunks) > 5 and all(c.compression == "zstd" for c in chunks)
    for c in chunks:
        raw = zstandard.ZstdDecompressor().decompress(c.data)
        assert len(raw) == c.uncompressed_size
        assert c.data == zstandard.ZstdCompressor(level=1).compress(raw)
    assert any(c.data != zstandard.ZstdCompressor(level=3).compress(
        zstandard.ZstdDecompressor().decompress(c.data)) for c in chunks)  # fmt: skip


def stock_messages(path: Path) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            assert message.log_time == message.publish_time
            msg = json.loads(message.data)
            if not channel.topic.startswith("/foxglove/"):  # Foxglove's own schema: a timestamp per entity
                assert msg["time_ns"] == message.log_time
            out.setdefault(channel.topic, []).append(msg)
    return out


def test_field_invariants_with_the_stock_reader(urban_log):
    path, _ = urban_log
    sc = load_scenario(URBAN).config
    msgs = stock_messages(path)
    ticks = round(30 / sc.scenario.tick_s)
    assert len(msgs["/ue/state"]) == len(msgs["/uav/state"]) == len(msgs["/metrics"]) == ticks
    assert len(msgs["/association"]) == len(msgs["/plan"]) == round(30 / sc.scenario.epoch_s)
    w, h = sc.region.size_m
    city = build_world(sc).buildings
    for m in msgs["/association"]:
        uav = np.array(m["uav"])
        assert len(set(m["ue"])) == len(m["ue"])  # each user once: on at most one UAV
        assert np.bincount(uav[uav >= 0], minlength=sc.uavs.count).max() <= sc.uavs.antennas
    for m in msgs["/link/state"]:
        assert len(set(m["ue"])) == len(m["ue"])
        assert np.bincount(m["uav"], minlength=sc.uavs.count).max() <= sc.uavs.antennas if m["uav"] else True
    for m in msgs["/ue/state"]:
        xy = np.column_stack([m["x"], m["y"]])
        assert np.all((xy >= 0) & (xy <= [w, h]))
        assert not inside_footprint(city, xy).any()
        assert np.all(np.hypot(m["vx"], m["vy"]) <= sc.users.speed_mps + 1e-9)
        assert set(m["kind"]) <= {"urllc", "embb"}
    for m in msgs["/uav/state"]:
        assert np.all(np.hypot(m["vx"], m["vy"]) <= sc.uavs.max_speed_mps + 1e-9)
        assert np.all((np.array(m["x"]) >= 0) & (np.array(m["x"]) <= w))
        assert np.all(np.array(m["z"]) == sc.uavs.altitude_m)
    for m in msgs["/metrics"]:
        assert m["urllc_satisfied"] <= m["urllc_total"]
        assert m["sum_bps"] == pytest.approx(m["urllc_bps"] + m["embb_bps"])
    boxes = msgs["/world/buildings"][0]["boxes"]
    assert len(boxes) == sc.buildings.count and all(len(b) == 6 for b in boxes)


def test_analyze_equals_the_runs_own_table(urban_log, tmp_path):
    path, run_out = urban_log
    r = netsim("analyze", str(path))
    assert r.returncode == 0, r.stderr
    rows = lambda s: [ln for ln in s.split("\n\n")[0].split("└")[0].splitlines() if "│" in ln]  # noqa: E731
    assert rows(r.stdout) == rows(run_out) and len(rows(run_out)) > 20  # the results table
    assert "per class" in r.stdout and "per UAV" in r.stdout
    j = netsim("analyze", str(path), str(path), "--json")
    doc = json.loads(j.stdout)
    # 30 s of 0.5 s ticks; the default warm-up of a 30 s run is its first 15 s
    assert len(doc) == 2 and all(v["ticks"] == 30 and v["warmup_s"] == 15.0 for v in doc.values())
    c = netsim("analyze", str(path), "--csv", str(tmp_path / "csv"), "--plots", str(tmp_path / "png"))
    assert c.returncode == 0, c.stderr
    users = (tmp_path / "csv" / "urban-users.csv").read_text().splitlines()
    assert users[0].startswith("time_s,ue,kind,x,y") and len(users) == 1 + 60 * 35
    assert len((tmp_path / "csv" / "urban-ticks.csv").read_text().splitlines()) == 61
    pngs = ("throughput.png", "user_throughput_cdf.png", "urllc_satisfaction.png", "urban-trajectories.png")
    pngs += ("urllc_outage_causes.png", "snr_cdf.png", "urban-uav_load.png", "urban-los_coverage.png")
    for png in pngs:
        assert (tmp_path / "png" / png).read_bytes()[:4] == b"\x89PNG"


def test_same_seed_gives_byte_identical_payloads(tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    for out in (a, b):
        assert netsim("run", str(URBAN), "--duration", "12", "--out", str(out), "-q").returncode == 0
    ma, mb = stock_messages(a), stock_messages(b)
    for topic in ma:
        if topic == "/plan":  # wall time is the one field that measures the machine
            for x, y in zip(ma[topic], mb[topic], strict=True):
                x.pop("wall_time_s"), y.pop("wall_time_s")
        assert ma[topic] == mb[topic], topic
    c, d = tmp_path / "c.mcap", tmp_path / "d.mcap"
    for out in (c, d):
        r = netsim("run", str(URBAN), "--duration", "12", "--out", str(out), "-q", "--reproducible")
        assert r.returncode == 0
    assert c.read_bytes() == d.read_bytes()


def test_sigkill_leaves_a_log_analysable_up_to_its_last_chunk(tmp_path):
    out = killed_run(URBAN, tmp_path / "killed.mcap", 300_000)
    with open(out, "rb") as f:  # no footer: the stock seeking reader gives up
        try:
            summary = make_reader(f).get_summary()
        except Exception:  # any failure of the stock reader is the point here
            summary = None
        assert summary is None
    r = netsim("analyze", str(out), "--json")
    assert r.returncode == 0, r.stderr
    assert "incomplete log" in r.stderr
    doc = json.loads(r.stdout)
    (summary,) = doc.values()
    assert summary["truncated"] and summary["ticks"] > 0 and summary["ticks"] % 6 == 0  # whole epochs


def test_bit_flip_reads_a_partial_log_with_a_warning(tmp_path, urban_log):
    data = bytearray(urban_log[0].read_bytes())
    data[len(data) * 3 // 4] ^= 0xFF  # past the 15 s warm-up: some measured ticks survive
    p = tmp_path / "flipped.mcap"
    p.write_bytes(bytes(data))
    r = netsim("analyze", str(p), "--json")
    assert r.returncode == 0, r.stderr
    assert "incomplete log" in r.stderr
    (summary,) = json.loads(r.stdout).values()
    assert 0 < summary["ticks"] < 30


@pytest.mark.parametrize(
    ("declared", "expected"),
    [
        (None, "log format 1 (written by netsim"),  # netsim before the format version
        ("2", "log format 2 (written by netsim"),  # netsim before the fleet planners
        ("3", "log format 3 (written by netsim"),  # netsim before energy on /uav/state
        ("4", "log format 4 (written by netsim"),  # netsim before the battery and kinematics
        ("5", "log format 5 (written by netsim"),  # netsim before the outage states and Foxglove
        ("6", "log format 6 (written by netsim"),  # netsim before courtyards
        ("7", "/link/state lacks shadowing_db, fading_db"),  # read (its scene aside, the same topics)
        ("8", "/link/state lacks shadowing_db, fading_db"),  # a damaged or hand-made log
    ],
)
def test_a_log_of_an_older_format_is_one_line_exit_2(tmp_path, urban_log, declared, expected):
    """A log whose /link/state lacks today's fields (netsim before common random numbers)."""

    old = tmp_path / "old.mcap"
    with open(urban_log[0], "rb") as src, open(old, "wb") as dst:
        reader = make_reader(src)
        w = Writer(dst)
        w.start(profile="netsim", library="test")
        channels: dict[int, int] = {}
        for name, meta in ((m.name, m.metadata) for m in reader.iter_metadata()):
            meta = {k: v for k, v in meta.items() if k != "log_format"}
            if declared is not None:
                meta["log_format"] = declared
            w.add_metadata(name, meta)
        src.seek(0)
        for schema, channel, message in make_reader(src).iter_messages():
            if channel.id not in channels:
                sid = w.register_schema(schema.name, schema.encoding, schema.data)
                channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding, sid)
            data = json.loads(message.data)
            if channel.topic == "/link/state":
                data.pop("shadowing_db")
                data.pop("fading_db")
            w.add_message(
                channels[channel.id], message.log_time, json.dumps(data).encode(), message.publish_time
            )
        w.finish()
    r = netsim("analyze", str(old))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert expected in r.stderr and "rerun the scenario" in r.stderr


def test_a_bug_while_reading_is_not_called_damage(urban_log, monkeypatch):
    """Damage to a file is "truncated"; an exception of another kind is netsim's bug and must
    propagate (a traceback in a test), never become a warning."""
    import netsim.log.reader as reader

    def broken(data):
        raise KeyError("a bug")

    monkeypatch.setattr(reader.orjson, "loads", broken)
    with pytest.raises(KeyError):
        reader.open_log(urban_log[0])


@pytest.mark.parametrize(
    ("topic", "msg", "expected"),
    [
        (
            "/uav/event",
            {"uav": [0], "event": ["explode"], "battery_fraction": [0.5]},
            "event: 'explode' is none of",
        ),
        ("/uav/event", {"uav": [0], "event": ["{x}"], "battery_fraction": [0.5]}, "event: '{x}' is none of"),
        ("/ue/state", None, "kind: 'drone' is none of embb, urllc"),
    ],
)
def test_words_netsim_never_writes_are_refused(topic, msg, expected):
    """A tampered log's event, mode or class names are refused, named (the replay formats
    event names into its text log: an unknown one must never reach it)."""
    from netsim.log.reader import _BY_TOPIC, _message_problem

    if msg is None:
        msg = {"id": [0], "kind": ["drone"], "x": [0.0], "y": [0.0], "z": [1.5], "vx": [0.0], "vy": [0.0]}
    got = _message_problem(topic, _BY_TOPIC[topic], {"time_ns": 0, **msg}, {"users": 1, "uavs": 1})
    assert got is not None and got.startswith(expected), got
    modes = {"id": [0], "x": [0.0], "y": [0.0], "z": [1.0], "vx": [0.0], "vy": [0.0], "target_x": [0.0]}
    modes |= {"target_y": [0.0], "capacity": [8], "served": [0], "power_w": [1.0], "energy_j": [1.0]}
    modes |= {"battery_fraction": [1.0], "mode": ["flying"]}
    got = _message_problem(
        "/uav/state", _BY_TOPIC["/uav/state"], {"time_ns": 0, **modes}, {"users": 1, "uavs": 1}
    )
    assert got is not None and got.startswith(
        "mode: 'flying' is none of air, landed, lost, outbound, returning"
    )
    modes["mode"] = ["outbound"]
    assert (
        _message_problem(
            "/uav/state", _BY_TOPIC["/uav/state"], {"time_ns": 0, **modes}, {"users": 1, "uavs": 1}
        )
        is None
    )


def test_a_log_of_standing_users_reads_back(tmp_path):
    """users.speed_mps = 0: the log's resolved scenario writes every default back, among them
    random_walk.min_speed_mps = 0.3 > 0; reading it must not take that for a user's choice."""
    log = tmp_path / "still.mcap"
    sets = ["--set", "users.speed_mps=0.0", "--set", "users.random_waypoint.min_speed_mps=0.0"]
    urban = URBAN
    assert netsim("run", str(urban), "--duration", "6", "--out", str(log), "-q", *sets).returncode == 0
    r = netsim("analyze", str(log), "--json")
    assert r.returncode == 0, r.stderr
    # an explicit minimum above v_max is still refused
    bad = netsim("run", str(urban), "--no-log", "-q", *sets, "--set", "users.random_walk.min_speed_mps=0.5")
    assert (
        bad.returncode == 2
        and "users.random_walk.min_speed_mps: must be <= users.speed_mps=0.0" in bad.stderr
    )


def test_every_plot_of_a_metro_log(tmp_path):
    """20 UAVs, 1,000 users, 2,000 buildings: every plot is written and the tables agree."""
    from netsim.analysis.report import plot_names
    from netsim.log import open_log

    log = tmp_path / "metro.mcap"
    metro = ROOT / "scenarios" / "metro.toml"
    assert netsim("run", str(metro), "--duration", "9", "--out", str(log), "-q").returncode == 0
    r = netsim("analyze", str(log), "--plots", str(tmp_path / "png"), "--csv", str(tmp_path / "csv"))
    assert r.returncode == 0, r.stderr
    for name in plot_names([open_log(log)]):
        assert (tmp_path / "png" / name).read_bytes()[:4] == b"\x89PNG", name
    assert "per UAV" in r.stdout  # 20 rows: printed (more than 24 are summarised; all in the CSV)
    per_uav = (tmp_path / "csv" / "metro-per-uav.csv").read_text().splitlines()
    assert len(per_uav) == 1 + 20


def test_analyze_compares_logs_that_pair_by_seed(tmp_path):
    from click.testing import CliRunner

    from netsim.cli import cli
    from netsim.engine import Simulation
    from netsim.record.mcap_sink import McapSink

    logs = []
    for seed in (1, 2):
        for planner in ("paper", "hover"):
            out = tmp_path / f"{seed}-{planner}.mcap"
            sets = ["scenario.duration_s=6.0", f"scenario.seed={seed}", f"planner.kind={planner}"]
            loaded = load_scenario(URBAN, sets)
            Simulation(build_world(loaded.config), McapSink.open(out, loaded)).run()
            logs.append(str(out))
    r = CliRunner().invoke(cli, ["analyze", *logs, "--plots", str(tmp_path / "png")])
    assert r.exit_code == 0, r.output
    assert "planner.kind: each value vs hover" in r.output and "t CI" in r.output
    assert (tmp_path / "png" / "compare.png").read_bytes()[:4] == b"\x89PNG"
    # logs that do not pair (one planner): the summaries only, and no comparison
    r = CliRunner().invoke(cli, ["analyze", logs[0], logs[2]])
    assert r.exit_code == 0 and "per class" in r.output and "each value vs" not in r.output


def _sink(tmp_path):
    """A real sink on a real partial file, with no scene."""
    from netsim.record.mcap_sink import McapSink

    loaded = load_scenario(URBAN, ["log.foxglove=false"])
    return McapSink.open(tmp_path / "s.mcap", loaded)


def _metrics(t_ns):
    from netsim.record.records import MetricsRecord

    return MetricsRecord(t_ns, 1.0, 0.5, 0.5, 1, 2, 3)


def test_an_epochs_end_waits_for_its_slot_to_reach_the_file(tmp_path, monkeypatch):
    # a slow disk (the writer's flush takes 0.3 s): when epoch_done returns, the slot's
    # chunk is in the file all the same, so that a kill after it keeps the slot
    import time

    from mcap.writer import Writer as McapWriter

    slow = McapWriter.flush

    def flush(self):
        time.sleep(0.3)
        slow(self)

    monkeypatch.setattr(McapWriter, "flush", flush)
    sink = _sink(tmp_path)
    partial = sink.partial
    before = partial.stat().st_size
    sink.emit(_metrics(0))
    sink.epoch_done(0)
    assert partial.stat().st_size > before  # the chunk was written, not merely queued
    sink.close()
    assert stock_messages(tmp_path / "s.mcap")["/metrics"][0]["served"] == 3


def test_a_closed_log_refuses_more_records_and_an_unclosed_one_lets_its_thread_go(tmp_path):
    import gc
    import threading

    sink = _sink(tmp_path)
    sink.emit(_metrics(0))
    sink.close()
    raised: list[Exception] = []

    def more() -> None:  # more records than the queue holds: an error, never a hang
        try:
            for t in range(20):
                sink.emit(_metrics(t))
        except RuntimeError as exc:
            raised.append(exc)

    late = threading.Thread(target=more, daemon=True)
    late.start()
    late.join(timeout=10)
    assert not late.is_alive() and "the log is closed" in str(raised[0])
    other = _sink(tmp_path / "b")
    other.emit(_metrics(0))
    (thread,) = [t for t in threading.enumerate() if t.name == "netsim-log"]
    del other  # a run that raised and dropped its sink without closing it
    gc.collect()
    thread.join(timeout=10)
    assert not thread.is_alive()
