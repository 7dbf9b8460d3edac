"""URLLC outage states and the per-user / per-class / per-UAV tables, on hand-built ticks and
against the records of a real run."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from netsim.analysis.entities import breakdown
from netsim.analysis.summary import Summarizer
from netsim.config import apply_overrides, validate_mapping
from netsim.engine import Simulation, build_world
from netsim.record import MemorySink
from netsim.record.records import (
    AssociationRecord,
    LinkState,
    PlanRecord,
    UavState,
    UeState,
    outage_states,
)


def test_each_state_by_hand():
    """Users 0-3 URLLC, 4-5 eMBB. Links: 0 LoS and fast (ok), 1 blocked (nlos), 2 LoS but slow
    (rate), 4 served; 3 and 5 have no link."""
    is_urllc = np.array([True, True, True, True, False, False])
    ue = np.array([0, 1, 2, 4])
    los = np.array([True, False, True, False])
    ok = np.array([True, False, False, False])
    assert outage_states(is_urllc, ue, los, ok) == ("ok", "nlos", "rate", "unserved", "embb", "embb")
    # no link at all: every URLLC user unserved
    empty = np.zeros(0, dtype=np.int64)
    assert outage_states(is_urllc[:2], empty, empty.astype(bool), empty.astype(bool)) == ("unserved",) * 2


@pytest.fixture(scope="module")
def downtown():
    """30 s of the downtown city: towers, street canyons, hotspots; every state occurs."""
    data = apply_overrides(
        {},
        [
            "scenario.duration_s=30.0",
            "scenario.warmup_s=6.0",
            "region.size_m=[500.0, 500.0]",
            "users.count=80",
            "users.placement='hotspots'",
            "users.hotspots=6",
            "users.hotspot_radius_m=50.0",
            "uavs.count=6",
            "uavs.antennas=12",
            "uavs.altitude_m=120.0",
            "buildings.kind='manhattan'",
            "buildings.height_m=[30.0, 90.0]",
            "planner.kind='exact'",
        ],
    )
    sc = validate_mapping(data, "<test>")
    sink = MemorySink()
    result = Simulation(build_world(sc), sink).run()
    return sc, sink, result


def test_the_logged_states_follow_the_links_and_sum_to_the_urllc_user_ticks(downtown):
    sc, sink, _ = downtown
    seen: Counter[str] = Counter()
    for ue, link, m in zip(
        sink.topic("/ue/state"), sink.topic("/link/state"), sink.topic("/metrics"), strict=True
    ):
        on = {int(i): k for k, i in enumerate(link.ue)}
        for i, (kind, state) in enumerate(zip(ue.kind, ue.outage, strict=True)):
            if kind == "embb":
                assert state == "embb"
                continue
            k = on.get(i)
            want = (
                "unserved"
                if k is None
                else "nlos"
                if not link.los[k]
                else "ok"
                if link.rate_bps[k] >= sc.traffic.urllc_rate_bps
                else "rate"
            )
            assert state == want
            seen[state] += 1
        urllc = [s for s in ue.outage if s != "embb"]
        assert len(urllc) == m.urllc_total and urllc.count("ok") == m.urllc_satisfied
    assert set(seen) == {"ok", "unserved", "nlos", "rate"}, seen  # every state reached


def test_the_tables_agree_with_the_run_summary(downtown):
    sc, sink, result = downtown
    parts = breakdown(sink.records, sc.scenario.tick_s, sc.scenario.warmup_s)
    s = result.summary
    u = parts.users
    urllc = u["kind"] == "urllc"
    shares = u["ok_share"] + u["unserved_share"] + u["nlos_share"] + u["rate_share"]
    assert np.allclose(shares[urllc], 1.0) and np.all(np.isnan(shares[~urllc]))
    assert np.mean(u["ok_share"][urllc]) == pytest.approx(s.urllc_satisfaction, rel=1e-12)
    assert int(u["handovers"].sum()) == s.handovers
    assert np.mean(u["rate_mean_mbps"]) == pytest.approx(s.mean_sum_mbps / sc.users.count, rel=1e-6)
    assert np.all(u["rate_p5_mbps"] <= u["rate_mean_mbps"] + 1e-9)
    c = parts.classes
    assert list(c["class"]) == ["urllc", "embb", "all"] and list(c["users"]) == [
        urllc.sum(),
        (~urllc).sum(),
        80,
    ]
    assert c["outage_episodes_per_user"][0] == pytest.approx(
        s.urllc_outage_episodes_per_min * s.simulated_s / 60.0, rel=1e-12
    )
    assert c["longest_outage_s"][0] == s.urllc_longest_outage_s
    assert parts.uavs["flown_m"].sum() == pytest.approx(s.distance_flown_m, rel=1e-9)
    assert np.all(parts.uavs["served_peak"] <= sc.uavs.antennas)


def _ue(t, states):
    z = np.zeros(len(states))
    kinds = tuple("embb" if x == "embb" else "urllc" for x in states)
    return UeState(t, np.arange(len(states)), kinds, z, z, z, z, z, tuple(states))


def _link(t, ue, uav, los, rate):
    r = np.array(rate, dtype=float)
    a = np.array
    return LinkState(
        t, a(ue, np.int64), a(uav, np.int64), a(los, bool), r, r, r, np.zeros(len(r), bool), r, r
    )


def _uav(t, x, served):
    one = np.ones(2)
    return UavState(
        t,
        np.arange(2),
        np.array(x, float),
        np.zeros(2),
        one,
        one,
        one,
        one,
        one,
        np.array([4, 4]),
        np.array(served),
        one,
        one,
        one,
        ("air", "air"),
    )


def test_tables_on_four_hand_built_ticks():
    """Tick 0.5 s, 2 users (0 URLLC, 1 eMBB), 2 UAVs with l = 4. User 0: ok, rate, unserved,
    ok (one outage of 2 ticks = 1 s); rates 20, 5, 0, 20 Mbit/s. User 1: NLoS 4 Mbit/s, then
    unserved, then LoS 8 twice; a handover from UAV 0 to UAV 1 at the second epoch."""
    recs = []
    states = [("ok", "embb"), ("rate", "embb"), ("unserved", "embb"), ("ok", "embb")]
    links = [
        ([0, 1], [0, 0], [True, False], [20e6, 4e6]),
        ([0], [0], [True], [5e6]),
        ([1], [1], [True], [8e6]),
        ([0, 1], [1, 1], [True, True], [20e6, 8e6]),
    ]
    recs.append(AssociationRecord(0, np.arange(2), np.array([0, 0]), 0))
    for k in range(4):
        t = k * 500_000_000
        if k == 2:
            recs.append(AssociationRecord(t, np.arange(2), np.array([-1, 1]), 1))
            z = np.zeros(2)
            recs.append(
                PlanRecord(
                    t,
                    np.arange(2),
                    z,
                    z,
                    ("x",) * 2,
                    *(np.zeros(2, np.int64),) * 3,
                    ((), ()),
                    z,
                    (),
                    np.array([0.01, 0.03]),
                )
            )
        recs.append(_ue(t, states[k]))
        recs.append(_uav(t, [0.0, 10.0 * k], [len([u for u in links[k][1] if u == j]) for j in (0, 1)]))
        recs.append(_link(t, *links[k]))
    parts = breakdown(recs, 0.5, 0.0)
    u = parts.users
    assert (u["ok_share"][0], u["rate_share"][0], u["unserved_share"][0], u["nlos_share"][0]) == (
        0.5,
        0.25,
        0.25,
        0.0,
    )
    assert math.isnan(u["ok_share"][1])  # an eMBB user has no URLLC state
    assert u["served_share"].tolist() == [0.75, 0.75]
    assert u["los_share"][0] == 1.0 and u["los_share"][1] == pytest.approx(2 / 3)
    assert u["rate_mean_mbps"].tolist() == pytest.approx([45 / 4, 20 / 4])
    # numpy's linear 5th percentile of 4 samples: rank 0.15 between the two smallest
    assert u["rate_p5_mbps"][0] == pytest.approx(0 + 0.15 * 5) and u["rate_p5_mbps"][1] == pytest.approx(
        0.15 * 4
    )
    assert u["outage_episodes"].tolist() == [1, 0] and u["longest_outage_s"][0] == 1.0
    assert u["handovers"].tolist() == [0, 1]  # user 0 went unserved, not to another UAV
    v = parts.uavs
    assert v["served_mean"].tolist() == [0.75, 0.75] and v["load_mean"].tolist() == [
        0.75 / 4,
        0.75 / 4,
    ]  # 2+1, 1+2
    assert v["served_peak"].tolist() == [2, 2] and v["full_share"].tolist() == [0.0, 0.0]
    assert v["flown_m"].tolist() == [0.0, 30.0]
    assert v["planner_s"].tolist() == [0.01, 0.03] and v["planner_ms_per_epoch"].tolist() == pytest.approx(
        [10.0, 30.0]
    )
    c = parts.classes
    assert c["rate_mean_mbps"][2] == pytest.approx((45 / 4 + 5) / 2)
    assert c["outage_episodes_per_user"][0] == 1.0 and math.isnan(c["outage_episodes_per_user"][1])
    # the summary agrees on what both compute
    s = Summarizer(0.5)
    for r in recs:
        s.emit(r)
    got = s.summary()
    assert got.urllc_outage_fraction == 0.5 and got.urllc_longest_outage_s == 1.0
    assert got.urllc_outage_mean_episode_s == 1.0 and got.handovers == 1
