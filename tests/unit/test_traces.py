"""Mobility traces: each format read against hand-computed positions, the planners' disks
from the trace itself, bad traces refused with the file and the line, and round trips
through ``netsim export-trace`` (export → import → the same positions at every tick)."""

from __future__ import annotations

import csv
import gzip
import math
import textwrap

import numpy as np
import pytest

from netsim.config import load_scenario
from netsim.engine import build_world
from netsim.errors import ConfigError
from netsim.log import open_log
from netsim.world.traces import TraceMobility, read_trace
from tests.cli_helpers import ROOT
from tests.cli_helpers import netsim_here as netsim


def put(tmp_path, name, text):
    f = tmp_path / name
    f.write_text(textwrap.dedent(text).lstrip())
    return str(f)


def where(path, fmt, times, **kw):
    """Every node's position at each time: (T, N, 2)."""
    tm = TraceMobility(read_trace(path, fmt, **kw))
    return np.array([tm.at(t) for t in times])


def close(got, want):
    np.testing.assert_allclose(got, np.array(want, dtype=float), rtol=0, atol=1e-12)


# --- each format against positions worked out by hand -----------------------------------------


def test_ns2_setdest_moves_from_where_the_node_is_and_a_later_setdest_interrupts(tmp_path):
    # node 0 waits at (0, 0) until t = 1, heads for (10, 0) at 2 m/s (it would arrive at t = 6),
    # is turned at t = 3 at (4, 0) toward (4, 8) at 1 m/s and arrives at t = 11
    f = put(
        tmp_path,
        "a.ns_movements",
        """
        # a comment, and the $god_ lines of CMU's setdest, are skipped
        $node_(0) set X_ 0.0
        $node_(0) set Y_ 0.0
        $node_(0) set Z_ 0.0
        $god_ set-dist 0 1 1
        $ns_ at 1.0 "$node_(0) setdest 10.0 0.0 2.0"
        $ns_ at 3.0 "$node_(0) setdest 4.0 8.0 1.0"
        """,
    )
    got = where(f, "ns2", [0, 1, 2, 3, 7, 11, 20])[:, 0]
    close(got, [[0, 0], [0, 0], [2, 0], [4, 0], [4, 4], [4, 8], [4, 8]])


def test_ns2_node_that_never_moves_stays_at_its_start(tmp_path):
    f = put(
        tmp_path, "b.ns2", "$node_(3) set X_ 5\n$node_(3) set Y_ 6\n$node_(1) set X_ 1\n$node_(1) set Y_ 2\n"
    )
    tr = read_trace(f, "ns2")
    assert tr.ids == ("1", "3")  # users are the nodes in order of their number
    assert TraceMobility(tr).at(50.0).tolist() == [[1, 2], [5, 6]]


def test_bonnmotion_2d_3d_and_the_params_file(tmp_path):
    # one node: (0, 0) at t = 0, (10, 0) at t = 10, (10, 20) at t = 20
    two = "0 0 0 10 10 0 20 10 20\n"
    three = "0 0 0 1.5 10 10 0 1.5\n"  # its first leg with z = 1.5 (8 numbers: only 3-D fits)
    f2 = put(tmp_path, "two.movements", two)
    close(where(f2, "bonnmotion", [5, 15, 30])[:, 0], [[5, 0], [10, 10], [10, 20]])
    f3 = put(tmp_path, "three.movements", three)
    close(where(f3, "bonnmotion", [5, 15])[:, 0], [[5, 0], [10, 0]])
    # 12 numbers are four 2-D waypoints or three 3-D ones: BonnMotion's .params says which
    amb = tmp_path / "amb.movements.gz"
    amb.write_bytes(gzip.compress(b"0 0 0 1 10 10 0 1 20 10 20 1\n"))
    with pytest.raises(ConfigError, match=r"users\.trace\.dims"):
        read_trace(str(amb), "bonnmotion")
    (tmp_path / "amb.params").write_text("model=RandomWaypoint\nJ=3D\n")
    close(where(str(amb), "bonnmotion", [5])[:, 0], [[5, 0]])
    with pytest.raises(ConfigError, match="time goes back"):  # the key wins: read as 2-D it is
        read_trace(str(amb), "bonnmotion", dims=2)  # (0, 0, 0), (1, 10, 10), (0, 1, 20), ...


def test_sumo_fcd_vehicles_and_persons_by_id_each_parked_outside_its_own_span(tmp_path):
    f = put(
        tmp_path,
        "a.fcd.xml",
        """
        <?xml version="1.0" encoding="UTF-8"?>
        <fcd-export xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
            <timestep time="0.00">
                <vehicle id="bus" x="0.00" y="0.00" angle="90.00" speed="0.00" lane="e_0"/>
            </timestep>
            <timestep time="1.00">
                <vehicle id="bus" x="8.00" y="0.00" angle="90.00" speed="8.00" lane="e_0"/>
                <person id="ann" x="3.00" y="4.00" angle="0.00" speed="0.00"/>
            </timestep>
            <timestep time="3.00">
                <person id="ann" x="3.00" y="6.00" angle="0.00" speed="1.00"/>
            </timestep>
        </fcd-export>
        """,
    )
    tr = read_trace(f, "sumo_fcd")
    assert tr.ids == ("ann", "bus")
    got = where(f, "sumo_fcd", [0.0, 0.5, 2.0, 9.0])
    close(got, [[[3, 4], [0, 0]], [[3, 4], [4, 0]], [[3, 5], [8, 0]], [[3, 6], [8, 0]]])


def test_csv_any_column_order_with_classes(tmp_path, make_scenario):
    f = put(tmp_path, "t.csv", "x,y,t,id,class\n0,0,0,b,urllc\n10,0,10,b,urllc\n5,5,0,a,embb\n")
    tr = read_trace(f, "csv")
    assert tr.ids == ("a", "b")
    assert tr.urllc.tolist() == [False, True]
    close(where(f, "csv", [4]), [[[5, 5], [4, 0]]])
    assert tr.top_speed_mps().tolist() == pytest.approx([0.0, 1.0])


def test_a_scenario_takes_count_speed_and_classes_from_its_trace(tmp_path):
    rows = ["id,t,x,y,class"] + [
        f"{i},{t},{50 + 10 * i + 2 * t},{100},{'urllc' if i < 2 else 'embb'}"
        for i in range(5)
        for t in (0, 30)
    ]
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    sc = put(
        tmp_path,
        "s.toml",
        """
        [scenario]
        duration_s = 30.0
        [users]
        mobility = "trace"
        trace = { file = "t.csv", format = "csv" }
        [buildings]
        kind = "none"
        """,
    )
    cfg = load_scenario(sc).config
    assert (cfg.users.count, cfg.users.speed_mps) == (5, pytest.approx(2.0))
    world = build_world(cfg)
    assert world.is_urllc.tolist() == [True, True, False, False, False]
    assert world.ue_pos.tolist() == [[50 + 10 * i, 100] for i in range(5)]


# --- the planners' disks from the trace ---------------------------------------------------------


def test_slot_radius_is_the_farthest_the_user_gets_not_where_it_ends(tmp_path):
    # out 10 m east and back within one 10 s slot; a second user walks a right angle
    f = put(tmp_path, "t.csv", "id,t,x,y\n0,0,0,0\n0,5,10,0\n0,10,0,0\n1,2,0,0\n1,6,4,0\n1,9,4,3\n")
    tm = TraceMobility(read_trace(f, "csv"))
    tm.at(0.0)
    assert tm.slot_radius(0.0, 10.0).tolist() == pytest.approx([10.0, 5.0])
    # from (5, 0) to (10, 0); from (0.5, 0) to (3, 0)
    assert tm.slot_radius(2.5, 2.5).tolist() == pytest.approx([5.0, 2.5])


# --- bad traces: one line naming the file and the line ------------------------------------------

BAD = [
    ("csv", "id,t,x,y\n0,0,1_0,1\n", "line 2: x is not a number: '1_0'"),
    ("csv", "id,t,x,y\n0,0,\u0661\u0660,1\n", "line 2: x is not a number"),
    ("csv", "id,t,x,y,x\n0,0,1,1,2\n", "line 1: the header names column x twice"),
    ("csv", "id,t,x,y\n0,0,1,1\n0,5,2,2\n0,4,3,3\n", "line 4: time goes back for node 0"),
    ("csv", "id,t,x,y\n0,0,1,1\n0,0,2,2\n", "line 3: node 0 is at two places at 0 s"),
    ("csv", "id,t,x\n0,0,1\n", "line 1: the header has no column y"),
    ("csv", "id,t,x,y\n0,zero,1,1\n", "line 2: t is not a number"),
    ("csv", "id,t,x,y\n0,0,1,nan\n", "line 2: time and coordinates must be finite"),
    ("csv", "id,t,x,y\n0,-1,1,1\n", "line 2: negative time"),
    ("csv", "id,t,x,y,class\n0,0,1,1,video\n", "line 2: class must be urllc or embb"),
    ("csv", "id,t,x,y\n0,0,1,1\n0,1,1\n", "line 3: 3 fields where the header has 4"),
    (
        "ns2",
        '$node_(0) set X_ 1\n$node_(0) set Y_ 1\n$ns_ at 2.0 "$node_(1) setdest 5 5 1"\n',
        "line 3: unknown node 1",
    ),
    ("ns2", '$node_(0) set X_ 1\n$ns_ at 2.0 "$node_(0) setdest 5 5 1"\n', "line 2: unknown node 0"),
    (
        "ns2",
        "$node_(0) set X_ 1\n$node_(0) set Y_ 1\n"
        '$ns_ at 5 "$node_(0) setdest 5 5 1"\n$ns_ at 4 "$node_(0) setdest 1 1 1"\n',
        "line 4: time goes back for node 0",
    ),
    ("ns2", "$node_(0) teleport 5\n", "line 1: not an ns-2 mobility command"),
    (
        "ns2",
        '$node_(0) set X_ 1\n$node_(0) set Y_ 1\n$ns_ at 1 "$node_(0) set X_ 9"\n',
        "line 3: only setdest",
    ),
    ("bonnmotion", "0 0 0 10 10 10\n0 1 1 5 2 2 3 3 3\n", "line 2: time goes back for node 1"),
    ("bonnmotion", "0 0 0 10 10\n", "line 1: 5 numbers are neither 2-D (t x y) nor 3-D (t x y z) waypoints"),
    (
        "sumo_fcd",
        '<fcd-export><timestep time="0"><person id="a" x="1"/></timestep></fcd-export>',
        "line 1: <person> without y",
    ),
    (
        "sumo_fcd",
        '<fcd-export>\n<person id="a" x="1" y="1"/></fcd-export>',
        "line 2: <person> outside a <timestep>",
    ),
    ("sumo_fcd", '<fcd-export>\n<timestep time="0">\n</fcd-export>', "line 3: not XML (mismatched tag)"),
    (
        "sumo_fcd",
        '<?xml version="1.0"?>\n<!DOCTYPE b [<!ENTITY a "aaaaaaaaaa">]>\n<fcd-export/>',
        "line 2: a DOCTYPE is not allowed",
    ),
    ("csv", "id,t,x,y\n", "no waypoints"),
]


@pytest.mark.parametrize(("fmt", "text", "message"), BAD, ids=[f"{f}-{m[:24]}" for f, _, m in BAD])
def test_a_bad_trace_names_the_file_and_the_line(tmp_path, fmt, text, message):
    f = tmp_path / "bad.trace"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        read_trace(str(f), fmt)
    assert str(f) in str(err.value)
    assert message in str(err.value)


def scenario_with(tmp_path, trace, fmt, users="", trace_keys=""):
    sc = tmp_path / "s.toml"
    sc.write_text(
        f"[scenario]\nduration_s = 30.0\n[users]\nmobility = 'trace'\n{users}\n"
        f"[users.trace]\nfile = '{trace}'\nformat = '{fmt}'\n{trace_keys}\n[buildings]\nkind = 'none'\n"
    )
    return sc


def test_the_cli_refuses_a_trace_outside_the_region_in_one_line(tmp_path):
    (tmp_path / "t.csv").write_text("id,t,x,y\n0,0,10,10\n0,5,10,10\n0,10,900,10\n")
    r = netsim("run", str(scenario_with(tmp_path, "t.csv", "csv")), "--no-log", "-q")
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
    assert (
        "t.csv: line 4: at trace time 10 s node 0 is at (900, 10) m, outside the 400 x 400 m region"
        in r.stderr
    )
    # the same path 500 m east, shifted back with users.trace.offset_m, runs
    (tmp_path / "t.csv").write_text("id,t,x,y\n0,0,510,10\n0,100,890,10\n")
    assert netsim("run", str(scenario_with(tmp_path, "t.csv", "csv")), "--no-log", "-q").returncode == 2
    shifted = scenario_with(tmp_path, "t.csv", "csv", trace_keys="offset_m = [-500.0, 0.0]")
    r = netsim("run", str(shifted), "--no-log", "-q")
    assert r.returncode == 0, r.stderr


def test_the_trace_decides_count_and_speed_and_says_when_it_overrides(tmp_path):
    (tmp_path / "t.csv").write_text("id,t,x,y\n0,0,10,10\n0,10,30,10\n1,0,5,5\n")
    for extra, warning, count, speed in (
        ("count = 3", "users.count = 3 is replaced by the 2 nodes of the trace t.csv", 2, 2.0),
        ("speed_mps = 1.0", "users.speed_mps = 1 is below the trace's top speed, 2 m/s", 2, 2.0),
        ("speed_mps = 5.0", None, 2, 5.0),  # a looser bound is kept
    ):
        sc = scenario_with(tmp_path, "t.csv", "csv", extra)
        r = netsim("validate", str(sc))
        assert r.returncode == 0, r.stderr
        assert (warning in r.stderr) if warning else ("warning" not in r.stderr), r.stderr
        cfg = load_scenario(sc).config
        assert (cfg.users.count, cfg.users.speed_mps) == (count, speed)


def test_speed_counts_only_the_run_and_a_trace_faster_than_the_uavs_is_refused(tmp_path):
    # 17.6 m/s before the run starts (trace time 50 s) and a teleport after it ends do not count
    (tmp_path / "t.csv").write_text("id,t,x,y\na,0,900,10\na,50,20,10\na,100,30,10\na,101,300,10\n")
    sc = scenario_with(tmp_path, "t.csv", "csv", trace_keys="start_s = 50.0")
    assert load_scenario(sc).config.users.speed_mps == pytest.approx(0.2)
    (tmp_path / "t.csv").write_text("id,t,x,y\na,0,10,10\na,10,300,10\n")  # 29 m/s, UAVs 10 m/s
    r = netsim("validate", str(scenario_with(tmp_path, "t.csv", "csv")))
    assert r.returncode == 2
    assert "users.trace.file:" in r.stderr and "users move at up to 29 m/s during the run" in r.stderr


# --- round trips: export → import → the same positions at every tick ---------------------------


@pytest.fixture(scope="module")
def source_run(tmp_path_factory):
    """A 30 s run of the urban scenario's random waypoint users, logged."""
    d = tmp_path_factory.mktemp("rt")
    log = d / "u.mcap"
    r = netsim("run", str(ROOT / "scenarios/urban.toml"), "--duration", "30", "--out", str(log), "-q")
    assert r.returncode == 0, r.stderr
    return log


@pytest.mark.parametrize("fmt", ["csv", "ns2", "bonnmotion", "sumo_fcd"])
def test_export_then_import_gives_the_same_positions_at_every_tick(source_run, tmp_path, fmt):
    trace = tmp_path / f"u.{fmt}"
    r = netsim("export-trace", str(source_run), "--format", fmt, "--out", str(trace))
    assert r.returncode == 0, r.stderr
    back = tmp_path / "back.mcap"
    r = netsim(
        "run",
        str(ROOT / "scenarios/urban.toml"),
        "--duration",
        "30",
        "--set",
        "users.mobility='trace'",
        "--set",
        f"users.trace.file='{trace}'",
        "--set",
        f"users.trace.format='{fmt}'",
        "--out",
        str(back),
        "-q",
    )
    assert r.returncode == 0, r.stderr
    want = open_log(source_run).messages["/ue/state"]
    got = open_log(back).messages["/ue/state"]
    assert len(got) == len(want) == 60
    for a, b in zip(want, got, strict=True):
        assert a["time_ns"] == b["time_ns"]
        assert b["x"] == a["x"] and b["y"] == a["y"]  # exactly: every knot falls on a tick
        assert b["kind"] == a["kind"]  # classes: the csv column, or the same fraction and seed
    # the trace of the replayed run is the same file again
    again = tmp_path / f"again.{fmt}"
    assert netsim("export-trace", str(back), "--format", fmt, "--out", str(again)).returncode == 0
    assert again.read_bytes() == trace.read_bytes()


def test_export_trace_never_writes_over_a_file_unless_forced(source_run, tmp_path):
    out = tmp_path / "t.csv"
    out.write_text("mine")
    r = netsim("export-trace", str(source_run), "--format", "csv", "--out", str(out))
    assert r.returncode == 2 and out.read_text() == "mine"
    assert "--force" in r.stderr
    r = netsim("export-trace", str(source_run), "--format", "csv", "--out", str(source_run), "--force")
    assert r.returncode == 2  # nor over its input, even with --force
    assert (
        netsim("export-trace", str(source_run), "--format", "csv", "--out", str(out), "--force").returncode
        == 0
    )
    assert out.read_text().startswith("id,t,x,y,class\n")


def test_ns2_export_reads_back_in_the_ns3_sense(source_run, tmp_path):
    """The ns-2 file's own semantics, checked independently of the reader: each setdest's
    speed times the tick is the distance to its destination."""
    out = tmp_path / "u.ns_movements"
    assert netsim("export-trace", str(source_run), "--format", "ns2", "--out", str(out)).returncode == 0
    pos = {}
    for row in out.read_text().splitlines():
        if row.startswith("$node_"):
            node, axis, value = row.split("(")[1].split(")")[0], row.split()[2][0], float(row.split()[3])
            pos.setdefault(node, {})[axis] = value
        elif row.startswith("$ns_"):
            t = float(row.split()[2])
            node = row.split("(")[1].split(")")[0]
            x, y, s = (float(v) for v in row.rstrip('"').split()[-3:])
            d = math.hypot(x - pos[node]["X"], y - pos[node]["Y"])
            assert s * 0.5 == pytest.approx(d, abs=1e-9), (t, node)
            pos[node] = {"X": x, "Y": y}
    assert len(pos) == 35


def test_a_setdest_that_arrives_as_the_next_one_starts_is_exactly_there(tmp_path):
    # 0.4002039105278336 m at 4.002039105278336 m/s takes 0.1 s, but 0 + d/s is not the double
    # 0.1: the next command (at 0.1) must find the node at its destination, not 1 ulp short
    d = 0.4002039105278336
    assert 0.0 + d / (d / 0.1) != 0.1
    f = put(
        tmp_path,
        "a.ns2",
        f"""
        $node_(0) set X_ 0.0
        $node_(0) set Y_ 0.0
        $ns_ at 0.0 "$node_(0) setdest {d!r} 0.0 {d / 0.1!r}"
        $ns_ at 0.1 "$node_(0) setdest 1.0 0.0 {d / 0.1!r}"
        """,
    )
    tm = TraceMobility(read_trace(f, "ns2"))
    assert tm.at(0.1)[0, 0] == d
    assert tm.trace.t.tolist()[:2] == [0.0, 0.1]


def test_a_repeated_waypoint_is_one_knot(tmp_path):
    f = put(tmp_path, "t.csv", "id,t,x,y\n0,0,1,1\n0,0,1,1\n0,5,2,1\n")
    assert read_trace(f, "csv").t.tolist() == [0.0, 5.0]


def test_a_trace_named_by_set_is_relative_to_the_working_directory(tmp_path):
    (tmp_path / "walk.csv").write_text("id,t,x,y\n0,0,10,10\n0,10,20,10\n")
    r = netsim(
        "validate",
        str(ROOT / "scenarios/urban.toml"),
        "--set",
        "users.mobility=trace",
        "--set",
        "users.count=1",
        "--set",
        "users.trace.file=walk.csv",
        "--set",
        "users.trace.format=csv",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert "trace: 1 node, 2 waypoints" in r.stdout


def test_a_sweep_over_a_trace_scenario_runs_every_point(tmp_path):
    # the sweep's identity of a point is the scenario with its trace resolved (count, v_max),
    # as each run loads it: otherwise every run would see "another definition"
    rows = ["id,t,x,y"] + [f"{i},{t},{100 + 20 * i + t},{200}" for i in range(4) for t in (0, 12)]
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    scenario_with(tmp_path, "t.csv", "csv")
    (tmp_path / "sw.toml").write_text(
        '[sweep]\nname = "tr"\nbase = "s.toml"\nseeds = 2\nduration_s = 6.0\n'
        '[grid]\n"planner.kind" = ["exact", "hover"]\n'
    )
    r = netsim("sweep", str(tmp_path / "sw.toml"), "--serial", "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "out" / "results.csv") as f:
        statuses = [row["status"] for row in csv.DictReader(f)]
    assert statuses == ["ok"] * 4


def test_a_byte_order_mark_is_skipped(tmp_path):
    f = tmp_path / "t.csv"
    f.write_bytes(b"\xef\xbb\xbfid,t,x,y\nw1,0,10,10\n")
    assert read_trace(str(f), "csv").ids == ("w1",)
    g = tmp_path / "t.ns2"
    g.write_bytes(b"\xef\xbb\xbf$node_(0) set X_ 10\n$node_(0) set Y_ 5\n")
    assert TraceMobility(read_trace(str(g), "ns2")).at(0.0).tolist() == [[10.0, 5.0]]


def test_bonnmotion_params_must_say_2d_or_3d(tmp_path):
    (tmp_path / "w.movements").write_text("0 0 0 10 10 0\n")
    (tmp_path / "w.params").write_text("J=4D\n")
    with pytest.raises(ConfigError, match="J=4D: BonnMotion's J is 2D or 3D"):
        read_trace(str(tmp_path / "w.movements"), "bonnmotion")


def test_dims_is_for_bonnmotion_only(tmp_path):
    (tmp_path / "t.ns2").write_text("$node_(0) set X_ 10\n$node_(0) set Y_ 5\n")
    r = netsim("validate", str(scenario_with(tmp_path, "t.ns2", "ns2", trace_keys="dims = 3")))
    assert r.returncode == 2 and "users.trace.dims: applies to BonnMotion traces" in r.stderr


def test_sumo_namespaces_and_separate_id_spaces(tmp_path):
    f = put(
        tmp_path,
        "n.fcd.xml",
        """
        <s:fcd-export xmlns:s="http://sumo.dlr.de/xsd/fcd_file.xsd">
            <s:timestep time="0"><s:vehicle id="a" x="1" y="1"/><s:person id="a" x="5" y="5"/></s:timestep>
            <s:timestep time="2"><s:vehicle id="a" x="3" y="1"/><s:person id="a" x="5" y="7"/></s:timestep>
        </s:fcd-export>
        """,
    )
    tr = read_trace(f, "sumo_fcd")
    assert tr.ids == ("person:a", "vehicle:a")
    close(where(f, "sumo_fcd", [1.0]), [[[5, 6], [2, 1]]])


def test_a_bonnmotion_export_is_a_whole_pair_and_a_gz_name_is_gzip(source_run, tmp_path):
    out = tmp_path / "w.movements.gz"
    assert (
        netsim("export-trace", str(source_run), "--format", "bonnmotion", "--out", str(out)).returncode == 0
    )
    assert out.read_bytes()[:2] == b"\x1f\x8b" and (tmp_path / "w.params").read_text().endswith("J=2D\n")
    assert read_trace(str(out), "bonnmotion").count == 35  # its .params is found: dims from J=2D
    out.unlink()
    r = netsim("export-trace", str(source_run), "--format", "bonnmotion", "--out", str(out))
    assert r.returncode == 2 and "w.params: exists" in r.stderr and not out.exists()  # neither written
