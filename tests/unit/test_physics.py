"""The engine's physics, checked against hand-computed formulas and independent oracles:
line of sight, the link budget, urllc_ok, the shadowing's spread per class, and the summary
metrics on vectors whose values are known by hand."""

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from netsim.analysis.summary import Summarizer
from netsim.engine import Simulation, build_world
from netsim.geometry import segments_hit_boxes
from netsim.record import (
    AssociationRecord,
    LinkState,
    MemorySink,
    MetricsRecord,
    UavState,
    UeState,
)

# Table I and the default link budget: P_tx 30 dBm, G 10 + 0 dBi, N = −174 + 60 + 8 dBm
NOISE_DBM = -174 + 10 * math.log10(1e6) + 8.0


@pytest.fixture  # per test: mutation testing maps tests to the code they run
def urban_like():
    """120 s, 80 users among 80 buildings under hovering UAVs (a planner would seek line of
    sight), so that both LoS and NLoS links are common, URLLC ones included."""
    from netsim.config import apply_overrides, validate_mapping

    data = apply_overrides(
        {},
        ["scenario.duration_s=120.0", "users.count=80", "buildings.count=80", "planner.kind='hover'"],
    )
    sink = MemorySink()
    world = build_world(validate_mapping(data, "<test>"))
    Simulation(world, sink).run()
    return sink, world


def _states(sink):
    ue = {r.time_ns: r for r in sink.topic(UeState.topic)}
    uav = {r.time_ns: r for r in sink.topic(UavState.topic)}
    return ue, uav


def test_los_and_link_budget_by_hand(urban_like):
    sink, world = urban_like
    boxes = world.buildings.bounding_boxes()
    ue, uav = _states(sink)
    n_los = n_nlos = 0
    for rec in sink.topic(LinkState.topic):
        if len(rec.ue) == 0:
            continue
        u, a = ue[rec.time_ns], uav[rec.time_ns]
        p = np.column_stack([a.x[rec.uav], a.y[rec.uav], a.z[rec.uav]])
        q = np.column_stack([u.x[rec.ue], u.y[rec.ue], u.z[rec.ue]])
        # an independent LoS oracle: the numpy slab test of every (segment, box) pair
        m, b = len(p), len(boxes)
        pairs = [np.repeat(p, b, axis=0), np.repeat(q, b, axis=0)]
        lo, hi = np.tile(boxes[:, :3], (m, 1)), np.tile(boxes[:, 3:], (m, 1))
        hit = segments_hit_boxes(*pairs, lo, hi).reshape(m, b).any(axis=1)
        assert np.array_equal(rec.los, ~hit)
        d = np.linalg.norm(p - q, axis=1)
        assert rec.distance_m == pytest.approx(d)
        alpha = np.where(rec.los, 69.8, 82.7)
        beta = np.where(rec.los, 2.0, 2.69)
        mean_snr = 30 + 10 + 0 - (alpha + 10 * beta * np.log10(np.maximum(d, 1.0))) - NOISE_DBM
        assert rec.snr_db == pytest.approx(mean_snr - rec.shadowing_db + rec.fading_db, abs=1e-9)
        assert rec.rate_bps == pytest.approx(1e6 * np.log2(1 + 10 ** (rec.snr_db / 10)), rel=1e-12)
        n_los += int(rec.los.sum())
        n_nlos += int((~rec.los).sum())
    assert n_los > 100 and n_nlos > 10  # both states are exercised


def _urllc_cases(sink, world) -> dict[str, int]:
    seen = {"ok": 0, "nlos_fast": 0, "los_faded": 0}
    for rec in sink.topic(LinkState.topic):
        urllc = world.is_urllc[rec.ue]
        want = urllc & rec.los & (rec.rate_bps >= 10e6)
        assert np.array_equal(rec.urllc_ok, want)
        seen["ok"] += int(want.sum())
        seen["nlos_fast"] += int((urllc & ~rec.los & (rec.rate_bps >= 10e6)).sum())
        seen["los_faded"] += int((urllc & rec.los & (rec.rate_bps < 10e6)).sum())
    return seen


def test_urllc_ok_is_urllc_and_los_and_rate(urban_like):
    """LoS and the rate, both: a LoS link faded below 10 Mbit/s does not count (default link
    budget); nor does an NLoS link fast enough, which a wideband setting (100 MHz, NF 7 dB,
    0 dBi) makes common among 150 small buildings."""
    from netsim.config import apply_overrides, validate_mapping

    narrow = _urllc_cases(*urban_like)
    assert narrow["ok"] > 0 and narrow["los_faded"] > 0, narrow
    wide = ["radio.bandwidth_hz=1e8", "radio.noise_figure_db=7.0", "radio.tx_gain_dbi=0.0"]
    city = ["buildings.count=150", "buildings.size_m=[8.0, 20.0]", "users.count=100"]
    base = ["scenario.duration_s=120.0", "planner.kind='hover'", *city, *wide]
    sink = MemorySink()
    world = build_world(validate_mapping(apply_overrides({}, base), "<test>"))
    Simulation(world, sink).run()
    wideband = _urllc_cases(sink, world)
    assert wideband["ok"] > 0 and wideband["nlos_fast"] > 0, wideband


def test_shadowing_has_each_class_spread(urban_like):
    """One draw per (user, UAV, epoch): its spread is σ_LoS = 3.1 dB on LoS links and σ_NLoS =
    8.7 dB on NLoS ones (chi-square interval of the variance at a 1e-3 false-alarm rate)."""
    sink, _ = urban_like
    draws: dict[bool, dict[tuple[int, int, int], float]] = {True: {}, False: {}}
    for rec in sink.topic(LinkState.topic):
        epoch = rec.time_ns // 3_000_000_000
        for i in range(len(rec.ue)):
            draws[bool(rec.los[i])][(int(rec.ue[i]), int(rec.uav[i]), epoch)] = rec.shadowing_db[i]
    for los, sigma in ((True, 3.1), (False, 8.7)):
        x = np.array(list(draws[los].values()))
        n = len(x)
        assert n >= 20
        s2 = float(np.sum(x * x)) / n  # the mean is 0 by construction
        lo, hi = stats.chi2.ppf([5e-4, 1 - 5e-4], n) / n
        assert lo * sigma**2 <= s2 <= hi * sigma**2, (los, math.sqrt(s2), n)


def _ue(t, kinds, outage):
    z = np.zeros(len(kinds))
    return UeState(t, np.arange(len(kinds)), tuple(kinds), z, z, z, z, z, tuple(outage))


def test_summary_metrics_on_known_vectors():
    """Two ticks of 0.5 s, 3 users (users 0, 1 URLLC), one UAV (8 antennas) moving 3-4-5 m.
    Tick 0: user 0 ok, user 1 unserved, user 2 (eMBB) served; tick 1: user 0 served over a
    blocked link (nlos), user 1 ok, user 2 unserved."""
    s = Summarizer(0.5)
    for t, rates, ok, los, served, states in (
        (0, {0: 10e6, 2: 20e6}, [True, False], [True, True], [0, 2], ("ok", "unserved", "embb")),
        (500_000_000, {0: 30e6, 1: 10e6}, [False, True], [False, True], [0, 1], ("nlos", "ok", "embb")),
    ):
        ue = np.array(served)
        r = np.array([rates[i] for i in served])
        s.emit(_ue(t, ("urllc", "urllc", "embb"), states))
        s.emit(LinkState(t, ue, np.zeros(2, np.int64), np.array(los), r, r, r, np.array(ok), r, r))
        urllc = ue < 2
        s.emit(
            MetricsRecord(
                t, float(r.sum()), float(r[urllc].sum()), float(r[~urllc].sum()), sum(ok), 2, len(served)
            )
        )
        xy = np.array([[0.0, 0.0]]) if t == 0 else np.array([[3.0, 4.0]])
        one = np.ones(1)
        power = np.array([100.0 if t == 0 else 300.0])  # W over each 0.5 s tick
        ids = np.zeros(1, np.int64)
        s.emit(
            UavState(
                t,
                ids,
                xy[:, 0],
                xy[:, 1],
                one,
                one,
                one,
                one,
                one,
                np.array([8]),
                one,
                power,
                power * 0.5,
                one,
                ("air",),
            )
        )
    s.emit(AssociationRecord(0, np.arange(3), np.array([0, -1, 0]), 0))
    s.emit(AssociationRecord(500_000_000, np.arange(3), np.array([0, 0, 1]), 1))
    got = s.summary()
    exact = {"rel": 1e-12, "abs": 0.0}
    assert got.ticks == 2 and got.simulated_s == 1.0 and got.warmup_s == 0.0
    assert got.mean_sum_mbps == pytest.approx((30 + 40) / 2, **exact)
    # URLLC users 0, 1: 10 + (30 + 10) Mbit/s over 2 ticks; eMBB user 2: 20 over 2 ticks
    assert got.mean_urllc_mbps == pytest.approx(50 / 2, **exact)
    assert got.mean_embb_mbps == pytest.approx(20 / 2, **exact)
    # URLLC user-ticks: 4, satisfied: 2 (user 0 at tick 0, user 1 at tick 1)
    assert got.urllc_satisfaction == pytest.approx(0.5, **exact)
    # each URLLC user out of service one tick of two: one episode each, over 1 s (1/60 min)
    assert got.urllc_outage_fraction == pytest.approx(0.5, **exact)
    assert got.urllc_outage_episodes_per_min == pytest.approx(60.0, **exact)
    assert got.urllc_outage_mean_episode_s == 0.5 and got.urllc_longest_outage_s == 0.5
    assert got.los_share == pytest.approx(3 / 4, **exact)  # one of the 4 served links blocked
    assert got.capacity == 8.0 and got.served_per_capacity == pytest.approx(4 / 16, **exact)
    # per-user means 20, 5, 10 Mbit/s; numpy's linear percentiles of [5, 10, 20]: ranks 0.1, 1, 1.9
    assert (got.rate_p5_mbps, got.rate_p50_mbps, got.rate_p95_mbps) == pytest.approx(
        (5.5, 10.0, 19.0), **exact
    )
    mean = 35 / 3
    sd = math.sqrt(((20 - mean) ** 2 + (5 - mean) ** 2 + (10 - mean) ** 2) / 3)
    assert got.rate_std_mbps == pytest.approx(sd, **exact)
    assert got.served_fraction == pytest.approx(4 / 6, **exact)
    # per-user mean rates 20, 5, 10 Mbit/s: Jain = 35² / (3·(400 + 25 + 100)) = 1225/1575
    assert got.jain_fairness == pytest.approx(1225 / 1575, **exact)
    assert got.handovers == 1 and got.distance_flown_m == pytest.approx(5.0, **exact)
    # energy: 100 W and 300 W for 0.5 s each = 200 J, one UAV, over (30 + 40) Mbit/s x 0.5 s delivered
    assert got.energy_total_kj == pytest.approx(0.2, **exact) and got.energy_per_uav_kj == got.energy_total_kj
    assert got.energy_per_mbit_j == pytest.approx(200 / ((30 + 40) * 0.5), **exact)


@pytest.mark.parametrize(
    ("x", "index"),
    [
        ([1.0, 1.0], 1.0),
        ([1.0, 0.0], 0.5),
        ([3.0, 1.0], 0.8),
        ([2.0, 2.0, 2.0, 0.0], 0.75),
        ([], math.nan),
        ([0.0], math.nan),
    ],
)
def test_jain_by_hand(x, index):
    from netsim.analysis.summary import jain

    # (Σx)² / (n·Σx²); undefined (NaN) for an empty or all-zero vector
    assert jain(np.array(x)) == pytest.approx(index, rel=1e-12, nan_ok=True)


def test_summary_edge_cases_by_hand():
    # one tick, eMBB users only, two epochs with 2 and 3 handovers
    s = Summarizer(0.5)
    s.emit(_ue(0, ("embb",) * 2, ("embb",) * 2))
    r = np.array([4e6, 6e6])
    s.emit(
        LinkState(0, np.arange(2), np.zeros(2, np.int64), np.ones(2, bool), r, r, r, np.zeros(2, bool), r, r)
    )
    s.emit(MetricsRecord(0, 10e6, 0.0, 10e6, 0, 0, 2))
    s.emit(AssociationRecord(0, np.arange(2), np.zeros(2, np.int64), 2))
    s.emit(AssociationRecord(0, np.arange(2), np.zeros(2, np.int64), 3))
    got = s.summary()
    assert got.ticks == 1 and got.mean_sum_mbps == 10.0 and got.mean_embb_mbps == 10.0
    assert got.handovers == 5
    # no URLLC user: every URLLC figure is undefined, not 1 (nor 0)
    urllc = ("urllc_satisfaction", "urllc_outage_fraction", "urllc_outage_episodes_per_min")
    urllc += ("urllc_outage_mean_episode_s", "urllc_longest_outage_s")
    assert all(math.isnan(getattr(got, k)) for k in urllc)
    assert got.served_fraction == 1.0 and got.jain_fairness == pytest.approx(100 / 104, rel=1e-12)
    assert got.los_share == 1.0 and got.rate_p50_mbps == 5.0
    # nothing at all: what needs users or ticks is undefined
    empty = Summarizer(0.5).summary()
    assert empty.ticks == 0 and empty.mean_sum_mbps == 0.0
    undefined = ("served_fraction", "jain_fairness", "los_share", "capacity", "rate_p5_mbps", "rate_std_mbps")
    assert all(math.isnan(getattr(empty, k)) for k in (*urllc, *undefined))


def test_logged_positions_follow_the_logged_velocities(urban_like):
    """Closed-form kinematics between ticks (Δ = 0.5 s): a user moves by v·Δ (held for its slot,
    kept in the region); a UAV moves by v·Δ toward its target, or lands on it when that is
    within reach, and then stops."""
    sink, world = urban_like
    ue = sink.topic(UeState.topic)
    w, h = world.config.region.size_m
    moved = 0
    for a, b in itertools.pairwise(ue):
        want_x = np.clip(a.x + a.vx * 0.5, 0.0, w)
        want_y = np.clip(a.y + a.vy * 0.5, 0.0, h)
        assert b.x == pytest.approx(want_x, abs=1e-9) and b.y == pytest.approx(want_y, abs=1e-9)
        moved += int(np.count_nonzero(np.hypot(a.vx, a.vy) > 0))
    assert moved > 1000
    # the UAVs hover in that run: fly them with a planner
    from netsim.config import apply_overrides, validate_mapping

    sink = MemorySink()
    data = apply_overrides(
        {},
        ["scenario.duration_s=60.0", "users.count=35", "planner.kind='centroid'", "uavs.max_accel_mps2=inf"],
    )
    Simulation(build_world(validate_mapping(data, "<test>")), sink).run()
    uav = sink.topic(UavState.topic)
    flying = landed = 0
    for a, b in itertools.pairwise(uav):
        step = np.column_stack([a.vx, a.vy]) * 0.5
        left = np.column_stack([a.target_x - a.x, a.target_y - a.y])
        lands = np.hypot(*left.T) <= np.hypot(*step.T) + 1e-9
        want = np.where(
            lands[:, None], np.column_stack([a.target_x, a.target_y]), np.column_stack([a.x, a.y]) + step
        )
        assert np.column_stack([b.x, b.y]) == pytest.approx(want, abs=1e-9)
        # after landing a UAV stands still until the next plan
        at_target = (b.x == b.target_x) & (b.y == b.target_y)
        assert np.all(np.hypot(b.vx, b.vy)[at_target & (b.time_ns % 3_000_000_000 != 0)] == 0.0)
        flying += int(np.count_nonzero(~lands & (np.hypot(*step.T) > 0)))
        landed += int(np.count_nonzero(lands & (np.hypot(*step.T) > 0)))
    assert flying > 0 and landed > 0
    # at an epoch the plan sets the speed: the target's distance over Δt = 3 s, at most V_max = 10
    for a in uav:
        if a.time_ns % 3_000_000_000 == 0:
            dist = np.hypot(a.target_x - a.x, a.target_y - a.y)
            assert np.hypot(a.vx, a.vy) == pytest.approx(np.minimum(dist / 3.0, 10.0), abs=1e-9)
