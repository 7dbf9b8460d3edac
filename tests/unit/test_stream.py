"""A streamed log (``open_log(path, stream=True)``): the same records, tables and results as
the log read whole, checked against the records the engine emitted, in bounded memory."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from log_helpers import same_record

from netsim.analysis.entities import BreakdownBuilder, breakdown
from netsim.analysis.report import summarize_log, summary_and_breakdown
from netsim.analysis.summary import Summarizer
from netsim.config import load_scenario
from netsim.engine import Simulation, build_world
from netsim.log import LogFormatError, open_log
from netsim.record import MemorySink, MetricsRecord, PlanRecord, TeeSink, UeState
from netsim.record.mcap_sink import McapSink
from netsim.record.records import ALL_RECORDS

URBAN = Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml"


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    path = tmp_path_factory.mktemp("stream") / "run.mcap"
    loaded = load_scenario(URBAN, ["scenario.duration_s=24.0", "users.count=20"])
    mem = MemorySink()
    result = Simulation(build_world(loaded.config), TeeSink([McapSink.open(path, loaded), mem])).run()
    return path, mem, result


def test_streamed_records_are_the_engines(logged):
    path, mem, _ = logged
    run = open_log(path, stream=True)
    got = list(run.records())
    assert len(got) == len(mem.records) > 0
    assert all(same_record(a, b) for a, b in zip(got, mem.records, strict=True))
    assert not run.loaded  # nothing was kept
    # some topics only, still in the engine's order
    topics = {UeState.topic, PlanRecord.topic}
    want = [r for r in mem.records if r.topic in topics]
    got = list(run.records(topics))
    assert len(got) == len(want) and all(same_record(a, b) for a, b in zip(got, want, strict=True))
    loaded = open_log(path)
    assert loaded.loaded and all(
        same_record(a, b) for a, b in zip(loaded.records(), mem.records, strict=True)
    )


def test_streamed_tables_are_the_engines_columns(logged):
    path, mem, _ = logged
    run = open_log(path, stream=True)
    metrics = mem.topic(MetricsRecord.topic)
    table = run.table(MetricsRecord.topic)  # scalars: one row per message
    assert table["time_s"].tolist() == [m.time_ns / 1e9 for m in metrics]
    assert table["sum_bps"].tolist() == [m.sum_bps for m in metrics]
    plans = mem.topic(PlanRecord.topic)
    table = run.table(PlanRecord.topic)  # arrays: one row per UAV per epoch; nested lists as objects
    assert table["uav"].tolist() == [u for p in plans for u in p.uav.tolist()]
    assert table["target_x"].tolist() == [x for p in plans for x in p.target_x.tolist()]
    assert table["urllc_covered"].dtype == object
    assert [list(c) for c in table["urllc_covered"]] == [list(c) for p in plans for c in p.urllc_covered]
    assert table["time_s"].tolist() == [p.time_ns / 1e9 for p in plans for _ in p.uav]
    whole = open_log(path)
    for cls in ALL_RECORDS:
        a, b = run.table(cls.topic), whole.table(cls.topic)
        assert a.keys() == b.keys(), cls.topic
        for k in a:
            assert a[k].dtype == b[k].dtype and a[k].tolist() == b[k].tolist(), (cls.topic, k)
    assert run.first(UeState.topic)["time_ns"] == mem.topic(UeState.topic)[0].time_ns
    assert run.first("/no/such/topic") is None


def test_the_summary_and_breakdown_read_what_they_need(logged):
    """Each reads only its own topics from a streamed log: a topic missing from its list
    would change a figure (every record fed gives the same results)."""
    path, mem, result = logged
    run = open_log(path, stream=True)
    summary, parts = summary_and_breakdown(run)
    assert summary == result.summary == summarize_log(run)
    sc = run.scenario.scenario
    every = Summarizer(sc.tick_s, sc.warmup_s)
    for rec in mem.records:
        every.emit(rec)
    assert summary == every.summary()
    want = breakdown(mem.records, sc.tick_s, sc.warmup_s)
    for name in ("users", "classes", "uavs"):
        a, b = getattr(parts, name), getattr(want, name)
        assert a.keys() == b.keys()
        for k in a:
            assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), (name, k)
    assert Summarizer.topics | BreakdownBuilder.topics < {c.topic for c in ALL_RECORDS}  # some are skipped
    assert not run.loaded


def test_streaming_holds_a_chunk_not_the_log(tmp_path):
    """Python's peak allocation while a streamed log is summarised stays a small part of
    what reading it whole takes (tracemalloc counts bytes, not time)."""
    path = tmp_path / "long.mcap"
    loaded = load_scenario(URBAN, ["scenario.duration_s=120.0", "users.count=60", "log.foxglove=false"])
    Simulation(build_world(loaded.config), McapSink.open(path, loaded)).run()

    def peak(fn) -> int:
        tracemalloc.start()
        try:
            fn()
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    whole = peak(lambda: summary_and_breakdown(open_log(path)))
    streamed = peak(lambda: summary_and_breakdown(open_log(path, stream=True)))
    assert streamed < whole / 4, (streamed, whole)


def test_a_message_with_no_rows_adds_none_and_keeps_the_dtype(logged):
    path = logged[0]
    run = open_log(path)
    plans = run.messages[PlanRecord.topic]
    empty = {k: ([] if isinstance(v, list) else v) for k, v in plans[1].items()}
    cut = run.with_messages({**run.messages, PlanRecord.topic: [plans[0], empty, plans[2]]})
    table = cut.table(PlanRecord.topic)
    rows = len(plans[0]["uav"]) + len(plans[2]["uav"])
    assert all(len(col) == rows for col in table.values())
    assert table["uav"].dtype == np.int64 and table["uav"].tolist() == plans[0]["uav"] + plans[2]["uav"]
    assert table["urllc_covered"].tolist() == plans[0]["urllc_covered"] + plans[2]["urllc_covered"]


def test_whole_numbers_in_a_float_field_are_read_as_floats(logged, tmp_path):
    """JSON has one number type: a log whose float array holds only whole numbers (a hand-made
    or another tool's log) still gives float64 arrays, streamed or whole."""
    from log_helpers import rewrite_log

    def tamper(meta=None, topic_=None, index_=None, msg=None):
        if topic_ == UeState.topic:
            msg = {**msg, "x": [round(v) for v in msg["x"]], "z": [0] * len(msg["z"])}
        return msg

    out = tmp_path / "ints.mcap"
    rewrite_log(logged[0], out, tamper)
    for stream in (True, False):
        states = list(open_log(out, stream=stream).records({UeState.topic}))
        assert states and all(s.x.dtype == np.float64 and s.z.dtype == np.float64 for s in states)
        assert states[0].x.tolist() == [float(round(v)) for v in logged[1].topic(UeState.topic)[0].x]


def test_a_cut_log_warns_once_with_the_same_count_whatever_is_read(logged, tmp_path, caplog):
    path = logged[0]
    cut = tmp_path / "cut.mcap"
    blob = path.read_bytes()
    cut.write_bytes(blob[: len(blob) * 2 // 3])

    def warnings(read) -> list[str]:
        caplog.clear()
        with caplog.at_level("WARNING", logger="netsim"):
            read()
        return [r.getMessage() for r in caplog.records if "incomplete log" in r.getMessage()]

    (whole,) = warnings(lambda: open_log(cut))
    streamed = open_log(cut, stream=True)
    assert warnings(lambda: list(streamed.records({MetricsRecord.topic}))) == [whole]  # a topic only
    assert warnings(lambda: list(streamed.records())) == []  # once per log
    assert streamed.truncated


def _tampered(src, dst, change):
    """A copy of the log with one message changed: ``change(topic, index, msg)`` returns the
    message to write (JSON) or bytes to write as they are."""
    from log_helpers import rewrite_log

    def tamper(meta=None, topic_=None, index_=None, msg=None):
        return msg if msg is None else change(topic_, index_, msg)

    rewrite_log(src, dst, tamper)
    return dst


def test_a_topic_nobody_asked_for_is_still_checked(logged, tmp_path):
    """Every pass decodes and checks every topic: a message no command reads (the city) that
    is not what netsim writes fails the log for every reader, streamed or whole."""
    bad = _tampered(
        logged[0],
        tmp_path / "bad.mcap",
        lambda t, i, m: {**m, "boxes": "no"} if t == "/world/buildings" else m,
    )
    for read in (
        lambda: open_log(bad),
        lambda: list(open_log(bad, stream=True).records({MetricsRecord.topic})),
    ):
        with pytest.raises(LogFormatError, match="/world/buildings message 0: boxes"):
            read()


def test_each_tick_lists_every_entity_once_in_order_and_times_increase(logged, tmp_path):
    short = _tampered(
        logged[0],
        tmp_path / "short.mcap",
        lambda t, i, m: (
            {k: v[:-1] if isinstance(v, list) else v for k, v in m.items()}
            if (t, i) == (UeState.topic, 3)
            else m
        ),
    )
    with pytest.raises(LogFormatError, match=r"/ue/state message 3: id: not the ids 0\.\.19"):
        list(open_log(short, stream=True).records())
    again = _tampered(
        logged[0],
        tmp_path / "again.mcap",
        lambda t, i, m: {**m, "time_ns": 500_000_000} if (t, i) == (MetricsRecord.topic, 2) else m,
    )
    with pytest.raises(LogFormatError, match="/metrics message 2: time_ns 500000000 does not follow"):
        open_log(again)


def test_a_log_replaced_between_reads_is_refused(logged, tmp_path):
    import shutil

    path = tmp_path / "run.mcap"
    shutil.copy(logged[0], path)
    run = open_log(path, stream=True)
    assert len(list(run.records(MetricsRecord.topic))) == len(
        logged[1].topic(MetricsRecord.topic)
    )  # one topic, by name
    path.write_bytes(path.read_bytes()[:-1000])  # rewritten in place (another run, --force)
    with pytest.raises(LogFormatError, match="changed since it was opened"):
        list(run.records())
