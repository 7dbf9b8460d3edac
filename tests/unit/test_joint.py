"""The fleet interface and the joint planner: separation, the exact solver against brute force,
the fast solver's gap, the upper bound against enumeration, and the engine's use of an intent."""

from __future__ import annotations

import dataclasses
import sys
from itertools import product
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from netsim.config.schema import PlannerSection
from netsim.engine.build import build_world
from netsim.engine.simulation import Simulation
from netsim.geometry.meb import min_enclosing_ball
from netsim.planning import FleetPlan, PerUav, Plan, make_fleet_planner, make_planner
from netsim.planning.bound import served_bound
from netsim.planning.joint import (
    EPSILON,
    Joint,
    allowed_cells,
    associate_at,
    gap,
    horizon_slots,
    min_distance,
    solve_exact,
)
from netsim.record.records import AssociationRecord, MetricsRecord
from netsim.record.sink import MemorySink

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from bench import fleet_problem as fleet  # the problems tools/bench.py plan measures
from bench import random_fleet

# -- separation: the closed form against dense sampling -------------------------------------------


def test_min_distance_head_on_parallel_and_crossing():
    # head on: they meet half way
    d = min_distance(
        np.array([0.0, 0.0]), np.array([[20.0, 0.0]]), np.array([20.0, 0.0]), np.array([[0.0, 0.0]])
    )
    assert d[0, 0] == pytest.approx(0.0, abs=1e-12)
    # parallel: the distance never changes
    d = min_distance(
        np.array([0.0, 0.0]), np.array([[10.0, 0.0]]), np.array([0.0, 5.0]), np.array([[10.0, 5.0]])
    )
    assert d[0, 0] == pytest.approx(5.0)
    # a crossing at right angles: a from (−10, 0) to (10, 0), b from (0, −10) to (0, 10): at
    # s = 1/2 both are at the origin
    d = min_distance(
        np.array([-10.0, 0.0]), np.array([[10.0, 0.0]]), np.array([0.0, -10.0]), np.array([[0.0, 10.0]])
    )
    assert d[0, 0] == pytest.approx(0.0, abs=1e-12)
    # b staying put, a passing it at 3 m
    d = min_distance(
        np.array([-10.0, 3.0]), np.array([[10.0, 3.0]]), np.array([0.0, 0.0]), np.array([[0.0, 0.0]])
    )
    assert d[0, 0] == pytest.approx(3.0)


def test_min_distance_matches_sampling(rng):
    for _ in range(200):
        pa, pb = rng.uniform(0, 50, 2), rng.uniform(0, 50, 2)
        za, zb = rng.uniform(0, 50, (3, 2)), rng.uniform(0, 50, (4, 2))
        got = min_distance(pa, za, pb, zb)
        s = np.linspace(0, 1, 20001)
        for i, j in product(range(3), range(4)):
            path = (pa + s[:, None] * (za[i] - pa)) - (pb + s[:, None] * (zb[j] - pb))
            sampled = np.hypot(path[:, 0], path[:, 1]).min()
            assert got[i, j] <= sampled + 1e-12
            assert got[i, j] == pytest.approx(sampled, abs=1e-2)


# -- the exact solver against brute force -----------------------------------------------------------


def _scalar(fs, tabs, choice):
    """The objective the MILP maximises, by an independent route: a Hungarian assignment over
    l copies of each UAV, and the separation checked by its own closed form."""
    n, k, cap = fs.users, fs.uavs, fs.antennas
    big = n + 1.0
    tmax = max((float(t.t.max()) for t in tabs if t.t.size), default=0.0) or 1.0
    w = np.zeros((n, k * cap))
    for j, tab in enumerate(tabs):
        c = choice[j]
        wj = np.where(
            tab.eligible[c], big * big * tab.covered[c] + big + tab.t[c] / (tmax * (1 + 1e-12)), 0.0
        )
        for slot in range(cap):
            w[tab.users, j * cap + slot] = wj
    r, c = linear_sum_assignment(w, maximize=True)
    eps = EPSILON / k
    disp = sum(eps * (1 - tab.disp[choice[j]] / fs.uav_reach[j]) for j, tab in enumerate(tabs))
    return float(w[r, c].sum()) + disp


def _separated(fs, tabs, choice):
    for a in range(fs.uavs):
        for b in range(a + 1, fs.uavs):
            pa, pb = fs.uav_pos[a], fs.uav_pos[b]
            za, zb = tabs[a].cells[choice[a]], tabs[b].cells[choice[b]]
            x, v = pa - pb, (za - pa) - (zb - pb)
            s = np.clip(-(x @ v) / (v @ v), 0, 1) if v @ v > 0 else 0.0
            need = min(fs.min_separation_m, float(np.hypot(*x)))
            if np.hypot(*(x + s * v)) < need - 1e-9:
                return False
    return True


def _cases(count):
    rng = np.random.default_rng(2026)
    cfg = PlannerSection(kind="joint", joint={"cell_m": 6.0, "horizon_slots": 0})
    joint = Joint(cfg)
    out = []
    while len(out) < count:
        fs = random_fleet(rng)
        tabs, conf = joint.tables(fs)
        if np.prod([len(t.cells) for t in tabs]) > 40_000:
            continue
        out.append((fs, tabs, conf, joint))
    return out


def _brute_force(fs, tabs):
    best = -np.inf
    for choice in product(*(range(len(t.cells)) for t in tabs)):
        if _separated(fs, tabs, choice):
            best = max(best, _scalar(fs, tabs, choice))
    return best


def _check_exact(cases):
    for fs, tabs, conf, _ in cases:
        choice = solve_exact(fs, tabs, conf)
        assert _separated(fs, tabs, choice)
        assert _scalar(fs, tabs, choice) == pytest.approx(_brute_force(fs, tabs), abs=1e-6)


def test_exact_solver_equals_brute_force():
    _check_exact(_cases(25))


@pytest.mark.slow
def test_exact_solver_equals_brute_force_200_fleets():
    _check_exact(_cases(200))


def test_fast_solver_gap_is_small_and_never_above_exact():
    gaps = []
    for fs, tabs, conf, joint in _cases(40):
        _, ve, _ = associate_at(fs, tabs, solve_exact(fs, tabs, conf))
        choice = joint.solve_fast(fs, tabs, conf)
        assert _separated(fs, tabs, choice)
        _, vf, _ = associate_at(fs, tabs, choice)
        # the exact optimum is never beaten on tiers 1–2, nor on tier 3 beyond the MILP's
        # resolution (10⁻⁵ of its scale); tier 4 is resolved no finer than that either
        assert (vf.covered, vf.served) <= (ve.covered, ve.served)
        if (vf.covered, vf.served) == (ve.covered, ve.served):
            assert vf.embb_bps <= ve.embb_bps * (1 + 1e-5) + 1e-6
        top = ve.covered + ve.served
        gaps.append((top - vf.covered - vf.served) / top if top else 0.0)
    # on these small, often adversarial problems (tight crowds, one antenna, binding separation)
    # the bound holds on every one (without the group step one of the 40 is 50 %
    # short): tools/bench.py plan prints the same figures on 200
    assert np.median(gaps) <= 0.02 and max(gaps) <= 0.1


def test_fast_solver_moves_three_uavs_together():
    """A fleet where the optimum moves all three UAVs at once (fleet 7 of the 200 that
    tools/bench.py plan draws): one antenna each, two URLLC users that two UAVs must share out,
    and a separation (17 m) that makes the third fly out of their way. Greedy, single and pair
    moves serve 2 users and cover none; the group step finds the 2 covered."""
    rng = np.random.default_rng(2026)
    fleets = [random_fleet(rng) for _ in range(8)]
    fs = fleets[7]
    assert (fs.uavs, fs.antennas, fs.users) == (3, 1, 4)
    joint = Joint(PlannerSection(kind="joint", joint={"cell_m": 6.0, "horizon_slots": 0}))
    tabs, conf = joint.tables(fs, vertices=False)
    choice = joint.solve_fast(fs, tabs, conf)
    _, v, _ = associate_at(fs, tabs, choice)
    assert (v.covered, v.served) == (2, 2)
    assert _separated(fs, tabs, choice)
    assert np.all(choice != 0)  # every UAV left its position


def test_regroup_is_the_groups_optimum_with_the_others_held():
    """regroup on three UAVs with a fourth held, against enumeration: every tuple of the
    group's candidates that keeps the separation (within the group and from the held UAV),
    judged by the exact association of the group over the users the held UAV does not serve.
    The UAVs start close (a separation that binds against the held one too), so the
    candidates the MILP sees are a subset whose indices must be mapped back."""
    rng = np.random.default_rng(33)
    joint = Joint(PlannerSection(kind="joint", joint={"cell_m": 6.0, "horizon_slots": 0}))
    tried = 0
    while tried < 6:
        n = int(rng.integers(6, 14))
        fs = fleet(
            rng.normal(80, 10, (n, 2)),
            80 + rng.uniform(-14, 14, (4, 2)),
            urllc=rng.random(n) < 0.5,
            radius=rng.uniform(0, 3, n),
            reach=float(rng.uniform(5, 9)),
            antennas=int(rng.integers(1, 3)),
            sep=float(rng.uniform(8, 16)),
            coverage=float(rng.uniform(10, 20)),
        )
        tabs, conf = joint.tables(fs, vertices=False)
        choice = np.zeros(4, dtype=np.int64)
        choice[3] = int(rng.integers(0, len(tabs[3].cells)))  # the held UAV somewhere in its reach
        held = choice.copy()
        held[:3] = -1
        ok = [np.ones(len(t.cells), dtype=bool) for t in tabs]
        for (a, b), m in conf.items():  # against the held UAV's target
            if b == 3:
                ok[a] &= ~m[:, choice[3]]
            if a == 3:
                ok[b] &= ~m[choice[3], :]
        if not all(ok[g][0] for g in range(3)) or all(o.all() for o in ok[:3]):
            continue  # staying must be allowed, and the held UAV must rule some candidate out
        if np.prod([len(t.cells) for t in tabs[:3]]) > 30_000:
            continue
        tried += 1
        assoc, _, _ = associate_at(fs, tabs, choice)
        group = np.array([0, 1, 2])

        # the separation filter regroup is given (the fast solver's); the enumeration below
        # checks separation by its own closed form
        got = joint.regroup(
            fs, tabs, conf, choice, assoc, group, lambda j, ch, t=tabs, c=conf: allowed_cells(t, c, j, ch)
        )
        assert got is not None and got[3] == choice[3]
        assert _separated(fs, tabs, got)
        free = assoc != 3
        _, v_got, _ = associate_at(fs, tabs, got, group, free, details=False)
        best = None
        for c in product(*(np.flatnonzero(ok[g]) for g in range(3))):
            trial = choice.copy()
            trial[:3] = c
            if not _separated(fs, tabs, trial):
                continue
            _, v, _ = associate_at(fs, tabs, trial, group, free, details=False)
            if best is None or v.better(best):
                best = v
        assert (v_got.covered, v_got.served) == (best.covered, best.served)
        assert v_got.embb_bps >= best.embb_bps * (1 - 1e-4) - 1e-6


@pytest.mark.slow
def test_fast_solver_gap_on_larger_fleets():
    """5–8 UAVs among 20–48 users in crowds (tools/bench.py plan's medium fleets): groups of three
    re-placed exactly with the others held; the bound of 10 % holds on each (without the group
    step one of these 20 is 10.7 % short)."""
    from bench import random_medium_fleet

    rng = np.random.default_rng(7)
    joint = Joint(PlannerSection(kind="joint", joint={"cell_m": 6.0, "horizon_slots": 0}))
    for _ in range(20):
        fs = random_medium_fleet(rng)
        tabs, conf = joint.tables(fs)
        _, ve, _ = associate_at(fs, tabs, solve_exact(fs, tabs, conf))
        tf, cf = joint.tables(fs, vertices=False)
        choice = joint.solve_fast(fs, tf, cf)
        assert _separated(fs, tf, choice)
        _, vf, _ = associate_at(fs, tf, choice)
        assert gap(ve, vf) <= 0.1


def test_joint_prefers_covering_urllc_then_serving_then_staying():
    # one UAV, one antenna; an eMBB user 20 m east and a URLLC user 20 m west, R = 30, reach 10:
    # both are within R of the UAV, but the one antenna goes to the URLLC user (tier 1), and the
    # UAV need not move for it (tier 4): it stays
    fs = fleet([[120.0, 100.0], [80.0, 100.0]], [[100.0, 100.0]], urllc=[False, True], antennas=1)
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 0})).plan_fleet(fs)
    assert plan.association.tolist() == [-1, 0]
    assert plan.targets[0].tolist() == [100.0, 100.0]
    # two antennas: both served, still from where it is
    fs = fleet([[120.0, 100.0], [80.0, 100.0]], [[100.0, 100.0]], urllc=[False, True], antennas=2)
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 0})).plan_fleet(fs)
    assert plan.association.tolist() == [0, 0]
    # a URLLC user 35 m away (beyond R = 30): the UAV flies 5 m toward it, no farther (an eMBB
    # user would draw it closer: its T grows as the UAV nears, and tier 3 is above tier 4)
    fs = fleet([[135.0, 100.0]], [[100.0, 100.0]], urllc=[True])
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 0})).plan_fleet(fs)
    assert plan.association.tolist() == [0]
    assert plan.plans[0].urllc_covered == (0,)
    assert plan.targets[0] == pytest.approx([105.0, 100.0], abs=1e-9)
    fs = fleet([[135.0, 100.0]], [[100.0, 100.0]], urllc=[False])
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 0})).plan_fleet(fs)
    assert np.hypot(*(plan.targets[0] - [100.0, 100.0])) > 5.0


def test_joint_keeps_separation_when_two_uavs_want_one_spot():
    # two UAVs 16 m apart, both drawn to a user half way: at most one can hover above it; with a
    # 12 m separation they may not come closer than 12 m at any instant
    fs = fleet([[100.0, 100.0]], [[92.0, 100.0], [108.0, 100.0]], sep=12.0, antennas=1, coverage=3.0)
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 0, "cell_m": 1.0})).plan_fleet(fs)
    d = min_distance(fs.uav_pos[0], plan.targets[:1], fs.uav_pos[1], plan.targets[1:])
    assert d[0, 0] >= 12.0 - 1e-9
    assert (plan.association >= 0).sum() == 1


def test_relocation_goes_after_a_far_crowd():
    # a UAV with nobody near and a crowd 150 m away: with the look-ahead it flies its full reach
    # toward the crowd; without, nothing is within reach + R, so it stays
    # (150 m at 10 m per slot: 14 slots before it can serve them, so a horizon of 20 slots)
    crowd = [[170.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    fs = fleet(crowd, [[20.0, 100.0]], antennas=8)
    far = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 20})).plan_fleet(fs)
    step = far.targets[0] - [20.0, 100.0]
    assert np.hypot(*step) == pytest.approx(10.0) and step[0] > 9.9  # its full reach, eastward
    stay = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 0})).plan_fleet(fs)
    assert stay.targets[0].tolist() == [20.0, 100.0]


def test_a_relocating_uav_leaves_the_users_it_has_for_its_goal():
    # two users 25 m west of the UAV (within R = 30) and a crowd of six 110 m east, within
    # ρ = √18 of its centre (150, 100): it is served from within R − ρ of it, after 8 slots at
    # 10 m a slot, ⌈(110 − (30 − √18))/10⌉ = 9, less the slot of the step. Over 20 slots the
    # crowd is worth (20 − 8)·6 = 72 user-slots, the two 2·20 = 40, so the UAV relocates. It
    # flies its full reach east, out of the two's R, though staying would serve them this
    # slot: it does not stay home wanting to leave
    here = [[15.0, 100.0], [15.0, 102.0]]
    crowd = [[150.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    # (13 slots: 5·6 = 30 against 26, still; a trip counted until the UAV is over c_s, 10
    # slots, would not pay: 3·6 = 18)
    fs = fleet(here + crowd, [[40.0, 100.0]], antennas=8)
    for horizon in (20, 13):
        plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": horizon})).plan_fleet(fs)
        assert plan.targets[0] == pytest.approx([50.0, 100.0], abs=1e-9), horizon
        assert plan.plans[0].stage.endswith("-relocating")
        assert (plan.association >= 0).sum() == 0
    # a horizon too short for the trip to pay (H = 11: 3·6 = 18 against 2·11 = 22): it serves
    # the two, drawing nearer them (their T grows as it nears: tier 3)
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 11})).plan_fleet(fs)
    assert not plan.plans[0].stage.endswith("-relocating")
    assert plan.association.tolist() == [0, 0] + [-1] * 6
    assert plan.targets[0][0] < 40.0


def test_a_relocating_uav_keeps_the_urllc_user_it_covers():
    # the trip above, with one of the two users URLLC and covered where the UAV is (25 m, R = 30):
    # the look-ahead counts users of either class alike and still sends the UAV, but its step
    # (to 35 m of that user) would uncover it, and tier 1 comes first: it stays and serves both,
    # slot after slot (it does not go back and forth between serving them and leaving).
    # With both users eMBB the same UAV leaves them (the test above)
    here = [[15.0, 100.0], [15.0, 102.0]]
    crowd = [[150.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    fs = fleet(here + crowd, [[40.0, 100.0]], urllc=[True] + [False] * 7, antennas=8)
    for solver in ("exact", "fast"):
        cfg = PlannerSection(kind="joint", joint={"horizon_slots": 20, "solver": solver})
        slot = fs
        for _ in range(4):
            plan = Joint(cfg).plan_fleet(slot)
            assert plan.plans[0].stage.endswith("-relocating"), solver
            assert plan.targets[0].tolist() == [40.0, 100.0], solver
            assert plan.plans[0].urllc_covered == (0,), solver
            assert plan.association.tolist() == [0, 0] + [-1] * 6, solver
            slot = dataclasses.replace(slot, uav_pos=plan.targets.copy(), serving=plan.association)
    # within R but not covered (its disk of 10 m reaches 35 m > R): nothing to keep, and the UAV
    # flies its full reach east
    fs = fleet(
        here + crowd, [[40.0, 100.0]], urllc=[True] + [False] * 7, radius=[10.0] + [0.0] * 7, antennas=8
    )
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 20})).plan_fleet(fs)
    assert plan.targets[0] == pytest.approx([50.0, 100.0], abs=1e-9)
    # the URLLC user 31 m off (beyond R: not covered from where the UAV is): the same
    fs = fleet([[9.0, 100.0], [15.0, 102.0], *crowd], [[40.0, 100.0]], urllc=[True] + [False] * 7, antennas=8)
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 20})).plan_fleet(fs)
    assert plan.targets[0] == pytest.approx([50.0, 100.0], abs=1e-9)


def test_another_uav_goes_where_a_held_one_cannot():
    # the case above with a second, idle UAV 290 m east of UAV 0 (180 m from the crowd's centre:
    # ⌈(180 − (30 − √18))/10⌉ − 1 = 15 slots away). Counting users alike, the look-ahead gives the
    # crowd to UAV 0 (8 slots away: (20 − 8)·6 = 72 against 2·20 + (20 − 15)·6 = 70), whose
    # covered URLLC user keeps it home. Solved again without a trip for UAV 0, it sends UAV 1,
    # its full reach west; UAV 0 stays and serves its two
    here = [[15.0, 100.0], [15.0, 102.0]]
    crowd = [[150.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    fs = fleet(
        here + crowd,
        [[40.0, 100.0], [330.0, 100.0]],
        urllc=[True] + [False] * 7,
        antennas=8,
        region=(400.0, 200.0),
    )
    for solver in ("exact", "fast"):
        cfg = PlannerSection(kind="joint", joint={"horizon_slots": 20, "solver": solver})
        plan = Joint(cfg).plan_fleet(fs)
        assert plan.plans[1].stage.endswith("-relocating"), solver
        assert plan.targets[1] == pytest.approx([320.0, 100.0], abs=1e-9), solver
        assert plan.targets[0].tolist() == [40.0, 100.0], solver
        assert plan.plans[0].urllc_covered == (0,), solver
        assert plan.association.tolist() == [0, 0] + [-1] * 6, solver
    # with the URLLC user eMBB, nothing holds UAV 0 and the crowd is its: UAV 1 stays idle
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 20})).plan_fleet(
        dataclasses.replace(fs, is_urllc=np.zeros(8, bool))
    )
    assert plan.plans[0].stage.endswith("-relocating")
    assert plan.targets[1].tolist() == [330.0, 100.0]


def test_held_uavs_one_after_another_and_the_sets_they_keep():
    # a chain: UAV 1 (270 m, its own URLLC user 25 m east) is held as UAV 0 is; then the crowd
    # goes to UAV 2 (420 m: 270 − (30 − √18) → 24 slots; over 30, 6·6 = 36), its full reach west
    here = [[15.0, 100.0], [15.0, 102.0]]
    crowd = [[150.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    there = [[295.0, 100.0], [295.0, 102.0]]
    fs = fleet(
        here + crowd + there,
        [[40.0, 100.0], [270.0, 100.0], [420.0, 100.0]],
        urllc=[True] + [False] * 7 + [True, False],
        antennas=8,
        region=(450.0, 200.0),
    )
    for solver in ("exact", "fast"):
        cfg = PlannerSection(kind="joint", joint={"horizon_slots": 30, "solver": solver})
        plan = Joint(cfg).plan_fleet(fs)
        assert plan.targets[:2].tolist() == [[40.0, 100.0], [270.0, 100.0]], solver
        assert plan.targets[2] == pytest.approx([410.0, 100.0], abs=1e-9), solver
        assert plan.association.tolist() == [0, 0] + [-1] * 6 + [1, 1], solver
    # a held UAV keeps, in the look-ahead, the set it serves from where it is: with four in the
    # crowd and UAV 1 50 m north of UAV 0's two, UAV 1 still goes for the crowd (144 m off:
    # ⌈(144 − (30 − √18))/10⌉ − 1 = 11 slots, (20 − 11)·4 = 36). It would take UAV 0's two if
    # the held UAV lost its set (49 m from their centre, within R − 1 after 1 slot: 19·2 = 38)
    crowd4 = [[150.0 + dx, 100.0 + dy] for dx in (-3, 3) for dy in (-3, 3)]
    fs = fleet(
        here + crowd4,
        [[40.0, 100.0], [15.0, 150.0]],
        urllc=[True] + [False] * 5,
        antennas=8,
        region=(400.0, 200.0),
    )
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 20})).plan_fleet(fs)
    step = plan.targets[1] - [15.0, 150.0]
    assert np.hypot(*step) == pytest.approx(10.0) and step[0] > 9.0  # toward the crowd
    assert plan.association.tolist() == [0, 0] + [-1] * 4


def test_the_look_ahead_solved_again_never_costs_a_urllc_user():
    # UAV 0 (40 m) covers a URLLC user 25 m west; UAV 1 (270 m) can cover one 35 m east by
    # moving 5 m. The look-ahead gives the crowd to UAV 0 ((20 − 8)·6 + 20 = 92 against 20 +
    # (20 − 9)·6 = 86), which its user holds home; solved again without UAV 0's trip it sends
    # UAV 1 (86 against 40), whose trip would leave its URLLC user uncovered: 1 covered instead
    # of 2. Tier 1 first: the first solve's plan is kept, UAV 1 covers its user
    crowd = [[150.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    fs = fleet(
        [[15.0, 100.0], *crowd, [305.0, 100.0]],
        [[40.0, 100.0], [270.0, 100.0]],
        urllc=[True] + [False] * 6 + [True],
        antennas=8,
        region=(400.0, 200.0),
    )
    for solver in ("exact", "fast"):
        plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 20, "solver": solver})).plan_fleet(
            fs
        )
        assert plan.targets[0].tolist() == [40.0, 100.0], solver
        assert plan.targets[1] == pytest.approx([275.0, 100.0], abs=1e-9), solver
        assert [p.urllc_covered for p in plan.plans] == [(0,), (7,)], solver


def test_auto_horizon_looks_as_far_as_ten_slots_at_full_speed(make_scenario):
    # H = ⌈10·V_max·Δt / reach⌉, by hand: 10·36/11.25 = 32 exactly; 10·30/11.25 = 26.7 → 27;
    # a UAV that covers V_max·Δt (the paper's motion) or of unknown V_max: 10; a number: itself
    fs = dataclasses.replace(fleet([[0.0, 0.0]], [[100.0, 100.0]]), uav_reach=np.array([11.25]))
    assert horizon_slots(dataclasses.replace(fs, max_speed_mps=12.0), "auto") == 32
    assert horizon_slots(dataclasses.replace(fs, max_speed_mps=10.0), "auto") == 27
    paper = dataclasses.replace(fs, max_speed_mps=12.0, uav_reach=np.array([36.0]))
    assert horizon_slots(paper, "auto") == 10
    assert horizon_slots(fs, "auto") == 10
    assert horizon_slots(dataclasses.replace(fs, max_speed_mps=12.0), 7) == 7
    # a nearly unbounded a_max (reach 35.99986 of 36 m) keeps 10; a crawl is capped at 10⁴
    nearly = dataclasses.replace(fs, max_speed_mps=12.0, uav_reach=np.array([35.999856]))
    assert horizon_slots(nearly, "auto") == 10
    crawl = dataclasses.replace(fs, max_speed_mps=12.0, uav_reach=np.array([1e-300]))
    assert horizon_slots(crawl, "auto") == 10_000
    # and it reaches the plan: a crowd 150 m off, 11.25 m a slot, is served after
    # ⌈(150 − (30 − √18))/11.25⌉ − 1 = 11 slots: worth nothing in 10, chased in 32
    crowd = [[170.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    far = dataclasses.replace(fleet(crowd, [[20.0, 100.0]], antennas=8, reach=11.25), max_speed_mps=12.0)
    auto = Joint(PlannerSection(kind="joint")).plan_fleet(far)
    assert auto.plans[0].stage.endswith("-relocating")
    assert auto.targets[0] == pytest.approx([31.25, 100.0], abs=1e-9)
    ten = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 10})).plan_fleet(far)
    assert ten.targets[0].tolist() == [20.0, 100.0]
    # with trips (a_max finite) the slots a trip of 10·V_max·Δt from rest takes, by hand:
    # ⌈(30 + 12/5)/3⌉ = ⌈10.8⌉ = 11; ⌈(30 + 10/2)/3⌉ = ⌈11.67⌉ = 12; ⌈(30 + 10/100)/3⌉ = 11
    trips = dataclasses.replace(fs, max_speed_mps=12.0, max_accel_mps2=5.0)
    assert horizon_slots(trips, "auto") == 11
    assert horizon_slots(dataclasses.replace(trips, max_speed_mps=10.0, max_accel_mps2=2.0), "auto") == 12
    assert horizon_slots(dataclasses.replace(trips, max_speed_mps=10.0, max_accel_mps2=100.0), "auto") == 11
    assert horizon_slots(trips, 7) == 7
    # the engine gives the planner V_max and a_max
    for accel, expect in (("5.0", 11), ("inf", 10)):
        sc = make_scenario("uavs.max_speed_mps=12.0", "scenario.epoch_s=3.0", f"uavs.max_accel_mps2={accel}")
        snap = Simulation(build_world(sc), MemorySink()).fleet_snapshot()
        assert snap.max_speed_mps == 12.0
        assert horizon_slots(snap, sc.planner.joint.horizon_slots) == expect, accel


def test_the_run_header_names_the_look_ahead_the_run_uses(make_scenario):
    # `netsim run` prints joint's H with "auto" resolved, by hand as above: V_max = 12 m/s,
    # Δt = 3 s, a_max = 5 m/s²: a trip of 360 m takes 32.4 s, H = 11; a_max = ∞: 10; a number as
    # given; 0: none; more users than the look-ahead is solved for: none either
    from netsim.cli_run import look_ahead

    base = ("planner.kind='joint'", "uavs.max_speed_mps=12.0", "scenario.epoch_s=3.0")
    assert look_ahead(make_scenario(*base, "uavs.max_accel_mps2=5.0")) == " (look-ahead 11 slots, auto)"
    assert look_ahead(make_scenario(*base, "uavs.max_accel_mps2=inf")) == " (look-ahead 10 slots, auto)"
    assert look_ahead(make_scenario(*base, "planner.joint.horizon_slots=7")) == " (look-ahead 7 slots)"
    assert look_ahead(make_scenario(*base, "planner.joint.horizon_slots=0")) == " (no look-ahead)"
    assert look_ahead(make_scenario(*base, "users.count=401")) == " (no look-ahead: over 400 users)"
    assert look_ahead(make_scenario(*base, "users.count=0")) == " (no look-ahead: no users)"
    assert look_ahead(make_scenario("planner.kind='paper'")) == ""


def test_a_relocating_uav_stays_where_the_separation_forbids_its_step():
    # the same UAV with a second one that cannot move (reach 0) 12 m east, on its way: the step
    # would take it within 10 m, so it stays put, and the second keeps its place
    here = [[15.0, 100.0], [15.0, 102.0]]
    crowd = [[150.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    fs = fleet(here + crowd, [[40.0, 100.0], [52.0, 100.0]], antennas=8, sep=10.0)
    fs = dataclasses.replace(fs, uav_reach=np.array([10.0, 0.0]))
    for solver in ("exact", "fast"):
        cfg = PlannerSection(kind="joint", joint={"horizon_slots": 20, "solver": solver})
        plan = Joint(cfg).plan_fleet(fs)
        assert plan.targets.tolist() == [[40.0, 100.0], [52.0, 100.0]], solver
        # held home, it serves the two it can (the crowd is beyond either UAV's R)
        assert plan.plans[0].stage.endswith("-relocating")
        assert plan.association.tolist() == [0, 0] + [-1] * 6, solver
    # with a URLLC user 5 m west, which its step would keep covered, and an idle third UAV
    # 290 m east: only the separation keeps UAV 0 home, which the look-ahead does not undo,
    # so the crowd stays UAV 0's and UAV 2 idle (held as for a URLLC user, UAV 0 would give the
    # crowd to UAV 2)
    fs = fleet(
        [[35.0, 100.0], [15.0, 102.0], *crowd],
        [[40.0, 100.0], [52.0, 100.0], [330.0, 100.0]],
        urllc=[True] + [False] * 7,
        antennas=8,
        sep=10.0,
        region=(400.0, 200.0),
    )
    fs = dataclasses.replace(fs, uav_reach=np.array([10.0, 0.0, 10.0]))
    for solver in ("exact", "fast"):
        cfg = PlannerSection(kind="joint", joint={"horizon_slots": 20, "solver": solver})
        plan = Joint(cfg).plan_fleet(fs)
        assert plan.targets.tolist() == [[40.0, 100.0], [52.0, 100.0], [330.0, 100.0]], solver
        assert plan.plans[0].urllc_covered == (0,), solver


# -- the upper bound against enumeration ------------------------------------------------------------


def _bound_by_enumeration(pos, k, cap, radius):
    best = 0
    n = len(pos)
    for labels in product(range(k + 1), repeat=n):  # k: unserved
        ok = True
        for j in range(k):
            grp = [i for i in range(n) if labels[i] == j]
            if len(grp) > cap:
                ok = False
                break
            if len(grp) > 1:
                ball = min_enclosing_ball(pos[grp], np.zeros(len(grp)))
                if ball.radius > radius + 1e-9:
                    ok = False
                    break
        if ok:
            best = max(best, sum(1 for x in labels if x < k))
    return best


def test_bound_hand_cases():
    cluster = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    far = [[100.0, 0.0], [101.0, 0.0]]
    pos = np.array(cluster + far)
    assert served_bound(pos, 1, 8, 5.0) == 3  # one disk: the bigger cluster
    assert served_bound(pos, 2, 8, 5.0) == 5
    assert served_bound(pos, 2, 2, 5.0) == 4  # two antennas each
    assert served_bound(pos, 1, 8, 60.0) == 5  # one disk of radius 60 holds both clusters
    assert served_bound(pos[:2], 2, 1, 5.0) == 2  # two disks over one set, one antenna each
    assert served_bound(np.zeros((0, 2)), 3, 8, 5.0) == 0


def test_bound_equals_enumeration(rng):
    for _ in range(30):
        n = int(rng.integers(1, 8))
        pos = rng.uniform(0, 60, (n, 2))
        k, cap, radius = int(rng.integers(1, 3)), int(rng.integers(1, 4)), float(rng.uniform(5, 30))
        assert served_bound(pos, k, cap, radius) == _bound_by_enumeration(pos, k, cap, radius)


# -- the interface and the engine -------------------------------------------------------------------


def test_per_uav_adapter_plans_each_uav_for_its_own_users():
    fs = fleet(
        [[100.0, 100.0], [150.0, 100.0], [10.0, 10.0]], [[100.0, 100.0], [150.0, 100.0]], serving=[1, 0, -1]
    )
    cfg = PlannerSection(kind="centroid")
    plan = PerUav(make_planner(cfg)).plan_fleet(fs)
    assert plan.association is None
    assert plan.planned_users == ((1,), (0,))
    # centroid of UAV 0's user (150, 100), clipped to its reach of 10 m
    assert plan.targets[0].tolist() == [110.0, 100.0]
    assert plan.targets[1].tolist() == [140.0, 100.0]


def test_claims_nearest_uav_within_reach_plus_r():
    fs = fleet(
        [[100.0, 100.0], [135.0, 100.0], [195.0, 100.0], [65.0, 100.0], [115.0, 100.0], [120.0, 100.0]],
        [[90.0, 100.0], [150.0, 100.0]],
        serving=[0, -1, -1, -1, -1, -1],
        reach=10.0,
        coverage=30.0,
    )
    # reach + R = 40 m. User 1: 45 m from UAV 0, 15 m from UAV 1 -> 1; user 2: 45 m from UAV 1
    # -> nobody; user 3: 25 m from UAV 0 -> 0; user 4: 25 m from UAV 0 and 35 m from UAV 1 ->
    # the nearer, 0; user 5: 30 m from both -> the lower index, 0; user 0 is served: unclaimed
    assert fs.claims().tolist() == [-1, 1, -1, 0, 0, 0]
    cfg = PlannerSection(kind="exact", include_unserved=True)
    with_claims = PerUav(make_planner(cfg), include_unserved=True).plan_fleet(fs)
    assert with_claims.planned_users == ((0, 3, 4, 5), (1,))
    alone = PerUav(make_planner(cfg)).plan_fleet(fs)
    assert alone.planned_users == ((0,), ())


class _Intent:
    """A fleet planner that stays put and intends a given association."""

    name = "intent"
    intends = True

    def __init__(self, assoc):
        self.assoc = np.asarray(assoc)

    def plan_fleet(self, fs):
        plans = tuple(Plan(target=p.copy(), stage="intent") for p in fs.uav_pos)
        users = tuple(tuple(int(i) for i in np.flatnonzero(self.assoc == j)) for j in range(fs.uavs))
        return FleetPlan(fs.uav_pos.copy(), self.assoc.copy(), plans, users)


def _tiny(make_scenario):
    return make_scenario(
        "users.count=4",
        "uavs.count=2",
        "uavs.antennas=2",
        "buildings.kind=none",
        "users.speed_mps=0",
        "region.size_m=[200.0, 200.0]",
        "uavs.coverage_radius_m=150.0",
        "scenario.duration_s=6.0",
        "scenario.warmup_s=0.0",
    )


def test_engine_adopts_a_feasible_intent(make_scenario):
    sc = _tiny(make_scenario)
    sink = MemorySink()
    Simulation(build_world(sc), sink, planner=_Intent([1, 1, -1, 0])).run()
    recs = [r for r in sink.records if isinstance(r, AssociationRecord)]
    assert recs and all(r.intent == 1 and r.uav.tolist() == [1, 1, -1, 0] for r in recs)


def test_engine_falls_back_when_the_intent_is_infeasible(make_scenario):
    sc = _tiny(make_scenario)
    sink = MemorySink()
    Simulation(build_world(sc), sink, planner=_Intent([1, 1, 1, 0])).run()  # 3 users on 2 antennas
    own = MemorySink()
    Simulation(
        build_world(sc), own, planner=make_planner(sc.planner.model_copy(update={"kind": "hover"}))
    ).run()
    recs = [r for r in sink.records if isinstance(r, AssociationRecord)]
    ref = [r for r in own.records if isinstance(r, AssociationRecord)]
    assert recs and all(r.intent == 2 for r in recs)
    # the engine's own optimal assignment, the same as any stay-put planner gets
    assert [r.uav.tolist() for r in recs] == [r.uav.tolist() for r in ref]
    assert all(r.intent == 0 for r in ref)


def test_separation_holds_at_every_tick_of_a_joint_run(make_scenario):
    # three UAVs 30 m apart over a 60 m square crowd: exact lets them bunch; joint keeps 25 m
    base = (
        "users.count=12",
        "uavs.count=3",
        "uavs.antennas=2",
        "buildings.kind=none",
        "region.size_m=[60.0, 60.0]",
        "uavs.coverage_radius_m=20.0",
        "uavs.max_speed_mps=5.0",
        "users.speed_mps=1.0",
        "uavs.min_separation_m=25.0",
        "scenario.duration_s=30.0",
        "users.min_separation_m=0.5",
    )
    least = {}
    for kind in ("joint", "exact"):
        sink = MemorySink()
        Simulation(build_world(make_scenario(*base, f"planner.kind={kind}")), sink).run()
        d = [r.min_uav_distance_m for r in sink.records if isinstance(r, MetricsRecord)]
        least[kind] = min(d)
        intents = {r.intent for r in sink.records if isinstance(r, AssociationRecord)}
        # joint's intent is always feasible (its targets often put a user at R exactly: the
        # engine's test of R must be the planner's); the per-UAV planners leave it to the engine
        assert intents == ({1} if kind == "joint" else {0})
    assert least["joint"] >= 25.0 - 1e-6
    assert least["exact"] < 25.0  # the test can fail: without the constraint they do come closer


def test_engine_adopts_joint_plans_that_put_users_at_r_exactly(make_scenario):
    # standing users (r = 0): the targets land on circles of radius R about users, where the
    # planner's and the engine's tests of "within R" must agree to the last bit (a strict
    # d <= R in the engine rejected every one of these plans)
    sc = make_scenario(
        "users.count=25",
        "uavs.count=3",
        "uavs.antennas=4",
        "buildings.kind=none",
        "region.size_m=[200.0, 200.0]",
        "uavs.coverage_radius_m=30.0",
        "uavs.max_speed_mps=5.0",
        "users.speed_mps=0.0",
        "users.urllc_fraction=0.3",
        "planner.kind=joint",
        "planner.joint.horizon_slots=0",
    )
    sink = MemorySink()
    Simulation(build_world(sc), sink).run()
    assert {r.intent for r in sink.records if isinstance(r, AssociationRecord)} == {1}


def test_make_fleet_planner_kinds():
    assert isinstance(make_fleet_planner(PlannerSection(kind="joint")), Joint)
    assert isinstance(make_fleet_planner(PlannerSection(kind="paper")), PerUav)
    with pytest.raises(ValueError, match="whole fleet"):
        make_planner(PlannerSection(kind="joint"))


# -- energy-aware planning (planner.energy_weight): the solvers against brute force -----------------


def _lex_brute_force(fs, tabs, separated=_separated):
    """The lexicographic optimum by enumeration, tier by tier as a tuple: (covered, served,
    eMBB T less Σ λ·E(z_j) as throughput), each choice's association by a Hungarian assignment
    over l copies of each UAV with the three tiers' own weights; ``separated(fs, tabs,
    choice)`` says which choices keep the separation."""
    n, k, cap = fs.users, fs.uavs, fs.antennas
    best = None
    for choice in product(*(range(len(t.cells)) for t in tabs)):
        if not separated(fs, tabs, choice):
            continue
        # for a fixed choice, tiers 1–3 of the assignment by exact integer-scaled weights
        ids = sorted({int(i) for t in tabs for i in t.users})
        row = {u: r for r, u in enumerate(ids)}
        cov = np.zeros((len(ids), k * cap))
        el = np.zeros((len(ids), k * cap), bool)
        tt = np.zeros((len(ids), k * cap))
        for j, tab in enumerate(tabs):
            c = choice[j]
            for col, u in enumerate(tab.users):
                for slot in range(cap):
                    cov[row[int(u)], j * cap + slot] = tab.covered[c, col]
                    el[row[int(u)], j * cap + slot] = tab.eligible[c, col]
                    tt[row[int(u)], j * cap + slot] = tab.t[c, col]
        if not ids:
            value = (0, 0, -sum(tab.cost[choice[j]] for j, tab in enumerate(tabs)))
        else:
            tmax = tt.max() or 1.0
            big = n + 2.0
            w = np.where(el, big * big * cov + big + tt / tmax, 0.0)  # 0: an unused slot
            r, c = linear_sum_assignment(w, maximize=True)
            keep = el[r, c]
            r, c = r[keep], c[keep]
            cost = sum(tab.cost[choice[j]] for j, tab in enumerate(tabs))
            value = (int(cov[r, c].sum()), len(r), float(tt[r, c].sum()) - cost)
        if best is None or value[:2] > best[:2] or (value[:2] == best[:2] and value[2] > best[2]):
            best = value
    return best


@pytest.mark.parametrize("weight", [0.05, 1.0, 1000.0])
def test_energy_aware_solvers_against_brute_force(weight):
    """With λ > 0 the exact solver is the lexicographic optimum (URLLC covered, served, then T
    less λ·E as throughput) by enumeration, to its resolution; the fast one never beats it
    and keeps the separation. λ = 1000 makes the energy terms dwarf any throughput, and some
    of these fleets have no eMBB user at all (the MILP's weights must stay bounded then)."""
    import dataclasses

    from netsim.vehicle import RotaryWing, SlotEnergy

    rng = np.random.default_rng(19)
    cfg = PlannerSection(kind="joint", energy_weight=weight, joint={"cell_m": 6.0, "horizon_slots": 0})
    joint = Joint(cfg)
    energy = SlotEnergy(RotaryWing(), 3.0, 10.0, 5.0)
    done = 0
    while done < 12:
        fs = dataclasses.replace(random_fleet(rng), move_energy=energy, energy_weight=weight)
        tabs, conf = joint.tables(fs)
        if np.prod([len(t.cells) for t in tabs]) > 5_000:
            continue
        assert all(np.any(t.cost != 0) for t in tabs)
        best = _lex_brute_force(fs, tabs)
        choice = solve_exact(fs, tabs, conf)
        assert _separated(fs, tabs, choice)
        _, ve, _ = associate_at(fs, tabs, choice)
        spreads = [float(t.cost.max() - t.cost.min()) for t in tabs]
        tscale = max([float(t.t.max()) for t in tabs if t.t.size] + spreads) or 1.0
        assert (ve.covered, ve.served) == best[:2]
        assert ve.embb_bps - ve.cost_bps == pytest.approx(best[2], abs=1e-4 * tscale)
        _, vf, _ = associate_at(fs, tabs, joint.solve_fast(fs, tabs, conf))
        assert (vf.covered, vf.served) <= (ve.covered, ve.served)
        if (vf.covered, vf.served) == (ve.covered, ve.served):
            assert vf.embb_bps - vf.cost_bps <= ve.embb_bps - ve.cost_bps + 1e-4 * tscale
        done += 1
    # auto takes the fast solver with energy terms (the MILP is slow with them), exact without
    assert joint.solver(fs) == "fast"
    assert Joint(PlannerSection(kind="joint", joint={"cell_m": 6.0})).solver(
        dataclasses.replace(fs, energy_weight=0.0)
    ) == ("exact" if fs.uavs <= 4 else "fast")


def test_a_joint_run_with_trips_keeps_the_vehicle_and_the_separation():
    """The shipped suburb (a_max 5 m/s²) with joint: relocating UAVs fly trips that carry their
    speed over slot boundaries, yet the velocity never changes faster than a_max, each tick's
    move is what its velocities say, and no two UAVs come closer than 10 m."""
    from netsim.config import load_scenario
    from netsim.record.records import UavState

    root = Path(__file__).resolve().parents[2]
    sc = load_scenario(
        root / "scenarios/suburb.toml", ["planner.kind=joint", "scenario.duration_s=90.0"]
    ).config
    sink = MemorySink()
    Simulation(build_world(sc), sink).run()
    states = sink.topic(UavState.topic)
    dt, a = sc.scenario.tick_s, sc.uavs.max_accel_mps2
    xy = np.array([np.column_stack([r.x, r.y]) for r in states])  # (T, K, 2)
    v = np.array([np.column_stack([r.vx, r.vy]) for r in states])
    assert np.all(np.hypot(*np.moveaxis(np.diff(v, axis=0), -1, 0)) <= a * dt + 1e-9)
    # the displacement of a tick is its mean velocity's, to the ramps' curvature (≤ a·dt²/2)
    off = np.diff(xy, axis=0) - (v[1:] + v[:-1]) / 2.0 * dt
    assert np.all(np.hypot(*np.moveaxis(off, -1, 0)) <= a * dt * dt / 2.0 + 1e-9)
    epochs = [i for i, r in enumerate(states) if r.time_ns % 3_000_000_000 == 0 and r.time_ns > 0]
    speed = np.hypot(v[epochs, :, 0], v[epochs, :, 1])
    assert speed.max() > 11.0  # trips at V_max (12 m/s) across slot boundaries
    per_slot = np.hypot(*np.moveaxis(np.diff(xy[[0, *epochs]], axis=0), -1, 0))
    assert per_slot.max() > 30.0  # farther than rest to rest's 11.25 m a slot
    least = [r.min_uav_distance_m for r in sink.records if isinstance(r, MetricsRecord)]
    assert min(least) >= sc.uavs.min_separation_m - 1e-6


def _trips(fs, **changes):
    """A fleet problem with the suburb's vehicle: V_max 12 m/s, a_max 5 m/s² (trips)."""
    return dataclasses.replace(fs, max_speed_mps=12.0, max_accel_mps2=5.0, **changes)


def _sampled_gaps(fs, tabs, dt=0.002):
    """Per pair of UAVs, the least distance of every pair of their candidates, sampled every
    ``dt`` over the slot and over both braking to rest after it, less the distance they must
    keep (min(sep, their distance now)); by an independent route: positions from the moves'
    own state, the velocity at the slot's end by a finite difference of them, and the brake
    after by hand (straight on at a_max to rest)."""
    from netsim.planning.joint import slot_candidates

    t0, t1, acc = fs.time_s, fs.time_s + fs.epoch_s, fs.max_accel_mps2
    ts = np.arange(t0, t1, dt)
    paths = []
    for j, tab in enumerate(tabs):
        moves = tab.moves if tab.moves is not None else slot_candidates(fs, j, tab.cells)
        during = moves.state(ts[:, None])[0]  # (T, C, 2)
        end = moves.state(np.array([[t1]]))[0][0]
        vel = (end - moves.state(np.array([[t1 - 1e-6]]))[0][0]) / 1e-6
        speed = np.hypot(vel[:, 0], vel[:, 1])
        u = np.divide(vel, speed[:, None], out=np.zeros_like(vel), where=speed[:, None] > 1e-6)
        s = np.minimum(np.arange(0.0, 12.0 / acc + 2 * dt, dt)[:, None], speed / acc)  # (S, C)
        after = end + u * (speed * s - 0.5 * acc * s * s)[..., None]
        paths.append(np.concatenate([during, end[None], after]))
    gaps = {}
    for a, b in product(range(fs.uavs), repeat=2):
        if a < b:
            delta = paths[a][:, :, None, :] - paths[b][:, None, :, :]
            need = min(fs.min_separation_m, float(np.hypot(*(fs.uav_pos[a] - fs.uav_pos[b]))))
            gaps[(a, b)] = np.hypot(delta[..., 0], delta[..., 1]).min(axis=0) - need
    return gaps


def _sampled_separation(gaps, margin):
    """The separation test of a choice by :func:`_sampled_gaps`: every pair of its candidates
    at least ``margin`` beyond what it must keep, or both the pair's first candidates."""

    def separated(fs, tabs, choice):
        return all(
            (choice[a], choice[b]) == (0, 0) or g[choice[a], choice[b]] >= margin
            for (a, b), g in gaps.items()
        )

    return separated


def test_the_exact_solver_with_trips_equals_brute_force_over_sampled_paths():
    """With bounded acceleration (trips, brakes, a moving UAV's stops on its line), the
    separation is checked on the moves' paths (``least_distance``, pieces of quartics), not by
    the closed form of straight moves: on random small fleets, some UAVs moving, some
    relocating, slots starting at 0 and later, the conflicts agree with dense sampling
    wherever sampling can tell (±5 cm), and the exact solver's choice is the lexicographic
    optimum by enumeration over every choice sampling finds separated (both ways of reading
    the ±5 cm)."""
    from netsim.vehicle.motion import slot_reach

    rng = np.random.default_rng(1717)
    done = moving = relocating = 0
    while done < 30:
        fs = random_fleet(rng)
        speed = np.where(rng.random(fs.uavs) < 0.6, rng.uniform(2.0, 12.0, fs.uavs), 0.0)
        heading = rng.uniform(0, 2 * np.pi, fs.uavs)
        fs = _trips(
            fs,
            uav_vel=np.column_stack([np.cos(heading), np.sin(heading)]) * speed[:, None],
            uav_reach=np.full(fs.uavs, slot_reach(12.0, 5.0, 3.0)),
            time_s=float(rng.choice([0.0, 6.0])),
        )
        cfg = PlannerSection(kind="joint", joint={"cell_m": 6.0, "horizon_slots": int(rng.choice([0, 6]))})
        joint = Joint(cfg)
        tabs, conf = joint.tables(fs)
        if np.prod([len(t.cells) for t in tabs]) > 3_000 or all(t.moves is None for t in tabs):
            continue
        gaps = _sampled_gaps(fs, tabs)
        for (a, b), gap_ab in gaps.items():
            said = conf.get((a, b), np.zeros(gap_ab.shape, bool))
            clear = np.abs(gap_ab) > 0.05
            clear[0, 0] = False  # both first candidates never conflict (the fallback)
            assert np.array_equal(said[clear], gap_ab[clear] < 0), (a, b)
        choice = solve_exact(fs, tabs, conf)
        assert _sampled_separation(gaps, -0.05)(fs, tabs, choice)
        _, ve, _ = associate_at(fs, tabs, choice)
        got = (ve.covered, ve.served, ve.embb_bps)
        strict = _lex_brute_force(fs, tabs, _sampled_separation(gaps, 0.05))
        loose = _lex_brute_force(fs, tabs, _sampled_separation(gaps, -0.05))
        tscale = max([float(t.t.max()) for t in tabs if t.t.size], default=1.0) or 1.0
        for bound, sign in ((strict, 1), (loose, -1)):  # strict ≤ the solver's ≤ loose
            if got[:2] == bound[:2]:
                assert sign * (got[2] - bound[2]) >= -1e-5 * tscale
            else:
                assert (got[:2] > bound[:2]) == (sign > 0), (got, bound)
        moving += int(np.any(np.hypot(*fs.uav_vel.T) > 0))
        relocating += int(any(t.relocating for t in tabs))
        done += 1
    assert moving >= 15 and relocating >= 3, (moving, relocating)


def test_a_trip_must_leave_room_to_brake_before_another_uav():
    """UAV 0 at rest at (0, 100) flies a trip east (21.6 m in the slot, then 12 m/s); UAV 1 hovers
    at (45, 100), 10 m separation. Within the slot they stay 23.4 m apart, but braking after
    it would take UAV 0 to 36 m, 9 m from UAV 1: the trip conflicts with UAV 1's stay. With
    UAV 1 at (47, 100) the brake ends 11 m off: no conflict."""
    from netsim.planning.joint import conflicts_moves, slot_candidates
    from netsim.vehicle.motion import brake_moves, concat, trip_moves

    for x1, clash in ((45.0, True), (47.0, False)):
        fs = _trips(fleet([[150.0, 100.0]], [[0.0, 100.0], [x1, 100.0]], reach=11.25))
        p = fs.uav_pos[:1]
        ma = concat(
            brake_moves(p, np.zeros((1, 2)), 0.0, 5.0),
            trip_moves(p, np.zeros((1, 2)), np.array([[150.0, 100.0]]), 0.0, 12.0, 5.0),
        )
        mb = slot_candidates(fs, 1, fs.uav_pos[1:2].copy())  # UAV 1 stays
        m = conflicts_moves(fs, 0, ma, 1, mb, 10.0)
        assert m.tolist() == [[False], [clash]], x1


def test_trip_slots_by_hand():
    """τ with trips: a set whose users' circle has slack R − ρ = 10 m, its centre 100 m east:
    90 m to go. From rest 90/12 + 2.4 = 9.9 s: 4 slots, τ = 3; moving toward it at 12 m/s
    (90 − 14.4)/12 + 2.4 = 8.7 s: τ = 2; moving away at 12 m/s it turns back through rest (4.8 s,
    back where it was at 12 m/s), then (90 − 14.4)/12 + 2.4 s: 13.5 s, τ = 4."""
    from netsim.planning.joint import trip_slots

    fs = _trips(
        fleet([[200.0, 100.0]], [[100.0, 100.0]] * 5, reach=11.25, sep=0.0, region=(400.0, 400.0)),
        uav_vel=np.array([[0.0, 0.0], [12.0, 0.0], [-12.0, 0.0], [0.0, 12.0], [0.0, 12.0]]),
        uav_pos=np.array([[100.0, 100.0]] * 4 + [[100.0, 5.0]]),
    )
    dist = np.array([[100.0]] * 4 + [[float(np.hypot(100.0, 95.0))]])
    tau = trip_slots(fs, np.array([[200.0, 100.0]]), dist, np.array([10.0]))
    # moving north at 12 m/s: a turn at speed onto the line to the set (3.79 s), then 10.83 s in
    # all (trip_moves' own test checks such turns by hand): τ = 3; braking first to (100,
    # 114.4), then |(100, −14.4)| − 10 = 91.03 m from rest, would take 12.39 s, τ = 4. 5 m from
    # the region's edge (nearer than 14.4 m, its brake) it may not turn at speed: it brakes to
    # (100, 19.4), then from rest the 118.5 m to the point 10 m short of the centre on the line
    # from where it was: 2.4 + 2.4 + (118.5 − 28.8)/12 + 2.4 = 14.7 s, τ = 4
    assert tau[:, 0].tolist() == [3.0, 2.0, 4.0, 3.0, 4.0]
    # 17 m from the north edge flying at it, to a set at (101.5, 398.5) (slack 0): no turn may
    # (braking on from its arc would cross the edge), and flying on to the projection
    # (100, 398.5) beats braking first: (15.5 − 14.4)/12 + 2.4 = 2.492 s, which alone would
    # give τ = 0; then 1.5 m from rest, 2·√(1.5/5) = 1.095 s: 3.587 s, τ = 1
    edge = _trips(
        fleet([[101.5, 398.5]], [[100.0, 383.0]], reach=11.25, sep=0.0, region=(400.0, 400.0)),
        uav_vel=np.array([[0.0, 12.0]]),
    )
    tau = trip_slots(edge, np.array([[101.5, 398.5]]), np.array([[float(np.hypot(1.5, 15.5))]]), np.zeros(1))
    assert tau.tolist() == [[1.0]]


def test_joint_sends_a_uav_on_a_trip_and_a_moving_one_without_a_goal_brakes():
    # a crowd of 6 centred 150 m east of a UAV at rest: with trips (a_max 5 m/s²) it is 5 slots
    # off (124.2 m beyond R − ρ: 124.2/12 + 2.4 = 12.8 s), worth it in H = 11: its plan is the
    # trip, at 21.6 m at the slot's end, with the crowd's centre as its goal
    crowd = [[170.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    base = dataclasses.replace(
        fleet(crowd, [[20.0, 100.0]], antennas=8, reach=11.25), max_speed_mps=12.0, max_accel_mps2=5.0
    )
    plan = Joint(PlannerSection(kind="joint")).plan_fleet(base)
    assert plan.plans[0].stage.endswith("-relocating")
    assert plan.targets[0] == pytest.approx([41.6, 100.0], abs=1e-9)
    goal = plan.plans[0].goal
    assert goal is not None and goal == pytest.approx([170.0, 100.0], abs=1e-9)
    # moving north at 12 m/s with no crowd worth a trip (H = 1): it cannot stop where it
    # is, and its one candidate is its brake, 14.4 m on
    moving = dataclasses.replace(base, uav_vel=np.array([[0.0, 12.0]]))
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 1})).plan_fleet(moving)
    assert plan.targets[0] == pytest.approx([20.0, 114.4], abs=1e-9)
    assert plan.plans[0].goal is None and plan.plans[0].reach_cells == 1  # its line stops: dominated
    # with a crowd ahead on its line (centred 50 m north) it stops for it instead: its brake
    # (114.4) leaves the crowd beyond R = 30 m; of its line stops, every 5 m past the brake,
    # the one nearest the crowd's centre, 149.4, gives the most throughput (tier 3): it
    # cruises the slot (36 m) and stops there in the next
    ahead = [[20.0 + dx, 150.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    moving = _trips(
        fleet(ahead, [[20.0, 100.0]], antennas=8, reach=11.25),
        uav_vel=np.array([[0.0, 12.0]]),
    )
    plan = Joint(PlannerSection(kind="joint", joint={"horizon_slots": 1})).plan_fleet(moving)
    assert plan.association is not None and (plan.association == 0).all()
    stop = plan.plans[0].goal
    assert stop is not None and stop == pytest.approx([20.0, 149.4], abs=1e-9)
    # 49.4 m to go from 12 m/s: cruise 35 m (2.917 s), then brake; at 3 s 35 + 12·0.083 − 2.5·0.083²
    tail = 3.0 - 35.0 / 12.0
    assert plan.targets[0] == pytest.approx([20.0, 100.0 + 35.0 + 12.0 * tail - 2.5 * tail**2], abs=1e-9)


def test_a_trips_energy_cost_is_its_own_profiles(make_scenario):
    """Energy-aware planning weighs a trip by the energy of the trip's own speed profile over the
    slot (up from rest at 5 m/s² to 12 m/s, then cruise), not by a move from rest's."""
    from scipy.integrate import quad

    from netsim.planning.joint import trip_table
    from netsim.vehicle import RotaryWing

    sc = make_scenario(
        "planner.kind=joint",
        "planner.energy_weight=0.01",
        "uavs.max_speed_mps=12.0",
        "uavs.max_accel_mps2=5.0",
        "region.size_m=[600.0, 600.0]",
    )
    fs = Simulation(build_world(sc), MemorySink()).fleet_snapshot()
    goal = fs.uav_pos[0] + np.array([200.0, 0.0])
    tab = trip_table(fs, sc.planner, 0, goal)
    model = RotaryWing()

    def speed(t: float) -> float:
        return min(5.0 * t, 12.0)

    joules = quad(lambda t: float(model.power_w(speed(t))), 0.0, 3.0, points=[2.4])[0]
    hover = float(model.power_w(0.0)) * 3.0
    assert tab.cost.tolist() == pytest.approx([0.01 * e * 1e6 / 3.0 for e in (hover, joules)], rel=1e-9)


def test_a_uav_that_must_stop_is_given_its_brake_alone():
    # moving east at 12 m/s toward a crowd 150 m off: a trip; at its battery's reserve
    # (uav_stopping, the engine's flag) its one candidate is its brake, 14.4 m on, with no goal
    crowd = [[170.0 + dx, 100.0 + dy] for dx in (-3, 0, 3) for dy in (-3, 3)]
    base = _trips(
        fleet(crowd, [[20.0, 100.0]], antennas=8, reach=11.25),
        uav_vel=np.array([[12.0, 0.0]]),
    )
    go = Joint(PlannerSection(kind="joint")).plan_fleet(base)
    assert go.plans[0].goal is not None and go.targets[0] == pytest.approx([56.0, 100.0], abs=1e-9)
    stop = Joint(PlannerSection(kind="joint")).plan_fleet(
        dataclasses.replace(base, uav_stopping=np.array([True]))
    )
    assert stop.plans[0].goal is None and stop.targets[0] == pytest.approx([34.4, 100.0], abs=1e-9)


def test_a_pruned_trip_table_keeps_each_candidates_move_and_goal():
    """Dominance pruning drops candidates of a lonely UAV's table; each remaining candidate
    must keep its own move and trip goal (where they take the UAV at the slot's end)."""
    from netsim.planning.joint import prune, trip_table
    from netsim.vehicle.motion import brake_moves, trip_moves

    # moving north at 12 m/s toward a user 62 m ahead, within R = 30 m only of the slot's
    # last stops: the stops before them serve no one, as the brake, from farther: dominated
    users = [[20.0, 162.0]]
    fs = _trips(
        fleet(users, [[20.0, 100.0]], antennas=8, reach=11.25),
        uav_vel=np.array([[0.0, 12.0]]),
    )
    cfg = PlannerSection(kind="joint")
    full = trip_table(fs, cfg, 0, None)
    tab = prune(full)
    assert 1 < len(tab.cells) < len(full.cells)  # the test needs some dropped, some kept
    assert tab.moves is not None and tab.goals is not None
    end = fs.time_s + fs.epoch_s
    p, v = fs.uav_pos[:1], fs.uav_vel[:1]
    for k, cell in enumerate(tab.cells):
        g = tab.goals[k]
        if np.all(np.isnan(g)):
            want = brake_moves(p, v, fs.time_s, 5.0).position(end)[0]
        else:
            want = trip_moves(p, v, g[None], fs.time_s, 12.0, 5.0, fs.region_m).position(end)[0]
        assert cell == pytest.approx(want, abs=1e-9)
        assert tab.moves.position(end)[k] == pytest.approx(want, abs=1e-9)
