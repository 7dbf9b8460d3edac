"""Planners on hand-built snapshots with known answers, and against the reference loop."""

import numpy as np
import pytest
from planning_helpers import cfg, random_snapshot, snapshot
from reference_planner import reference_plan

from netsim.planning import make_planner
from netsim.world import line_of_sight


def plan(kind, snap, **kw):
    return make_planner(cfg(kind, **kw)).plan(snap)


@pytest.mark.parametrize("kind", ["paper", "exact", "benchmark"])
def test_one_user_no_buildings_nearest_covering_cell(kind):
    # user at (100.5, 100.5), r = 3: covering cells are within 43 m; the UAV at (160, 100.5)
    snap = snapshot(position=(160.0, 100.5), reach=30.0, urllc=[(100.5, 100.5, 3.0)])
    p = plan(kind, snap)
    assert p.urllc_covered == (0,)
    assert np.hypot(*(p.target - [100.5, 100.5])) <= 43.0
    # the nearest covering lattice centre to the UAV: x = 143.5 on the user's row
    assert p.target.tolist() == [143.5, 100.5]
    if kind == "paper":
        assert p.stage == "single"


def test_already_covering_uav_stays():
    snap = snapshot(position=(100.0, 100.0), reach=10.0, urllc=[(110.0, 100.0, 2.0)])
    assert plan("exact", snap).target.tolist() == [100.0, 100.0]


def test_a_building_blocks_one_side():
    wall = [105, 60, 0, 115, 140, 55]  # tall wall east of the user
    snap = snapshot(position=(135.0, 100.0), reach=40.0, urllc=[(100.0, 100.0, 2.0)], boxes=[wall])
    p = plan("exact", snap)
    assert p.urllc_covered == (0,)
    # the wall shadows the user from the east at this altitude: the UAV goes round or over it
    ring = np.array([[100 + 2 * np.cos(a), 100 + 2 * np.sin(a), 1.5] for a in np.linspace(0, 2 * np.pi, 64)])
    uav = np.repeat([[p.target[0], p.target[1], 60.0]], len(ring), axis=0)
    assert line_of_sight(snap.buildings, uav, ring).all()
    start = np.repeat([[135.0, 100.0, 60.0]], len(ring), axis=0)
    assert not line_of_sight(snap.buildings, start, ring).all()


def test_three_users_coverable_only_from_a_small_lens():
    users = [(0.5, 100.5, 2.0), (84.5, 100.5, 2.0), (42.5, 140.5, 2.0)]
    # F is the 4 m x 26 m lens x in [40.5, 44.5], |y - 100.5| <= 13; the UAV starts above it
    snap = snapshot(position=(42.5, 125.5), reach=20.0, urllc=users)
    p = plan("exact", snap)
    assert p.urllc_covered == (0, 1, 2)
    assert all(np.hypot(*(p.target - [x, y])) <= 46 - r for x, y, r in users)
    # the top of the lens, where the circles |z − e_0| = |z − e_1| = 44 m cross: least move (a
    # vertex of the arrangement; the lattice alone stops at the cell below it, y = 113.5)
    np.testing.assert_allclose(p.target, [42.5, 100.5 + np.sqrt(44**2 - 42**2)], rtol=1e-12)
    grid = plan("exact", snap, candidates="lattice")
    assert grid.urllc_covered == (0, 1, 2) and grid.target.tolist() == [42.5, 113.5]
    # the paper's zone for the triple is D_u = disk((42.5, 100.5), 2), out of reach: it settles for a pair
    paper = plan("paper", snap, zone="meb")
    assert paper.stage == "pair" and len(paper.urllc_covered) == 2


def test_max_count_wins_when_not_all_can_be_covered():
    users = [(60.5, 100.5, 2.0), (300.5, 100.5, 2.0), (70.5, 110.5, 2.0)]
    snap = snapshot(position=(120.5, 100.5), reach=40.0, urllc=users)
    p = plan("exact", snap)
    assert p.urllc_covered == (0, 2)
    assert p.best_size >= 1


def test_embb_split_maximum_is_the_midpoint():
    # two static eMBB users 10 m apart, no URLLC: T(z) peaks midway between them
    snap = snapshot(position=(104.5, 104.5), reach=15.0, embb=[(100.5, 100.5, 0.0), (110.5, 100.5, 0.0)])
    for kind in ("paper", "exact"):
        p = plan(kind, snap)
        assert p.target.tolist() == [105.5, 100.5], kind
        assert p.stage == "none"
        assert p.embb_throughput_bps > 0


def test_area_average_penalises_partial_overlap():
    # one eMBB user with a big disk near the coverage edge: "area" favours moving closer
    snap = snapshot(position=(100.5, 100.5), reach=12.0, embb=[(150.5, 100.5, 10.0)], coverage=46.0)
    near = plan("exact", snap, embb_average="area")
    assert near.target[0] > 100.5


def test_reliability_epsilon_shrinks_coverage():
    # at 80 m a LoS link needs d3 <= 89.9 m for outage <= 0.1 (43.8 m horizontally), not 202 m
    snap = snapshot(position=(60.5, 100.5), reach=30.0, urllc=[(130.5, 100.5, 3.0)], altitude=80.0)
    loose = plan("exact", snap)
    strict = plan("exact", snap, reliability_epsilon=0.1)
    assert loose.urllc_covered == (0,) and strict.urllc_covered == (0,)
    assert strict.best_size < loose.best_size
    assert loose.target.tolist() == [87.5, 100.5]  # 43 m from the user: R - r
    assert 89.5 <= strict.target[0] <= 91.5  # about 40.8 m: the outage limit


def test_nobody_served_hovers():
    snap = snapshot(position=(10.0, 10.0), reach=30.0)
    for kind in ("paper", "benchmark", "exact"):
        p = plan(kind, snap)
        assert p.target.tolist() == [10.0, 10.0] and p.stage == "none"


@pytest.mark.parametrize("kind", ["paper", "benchmark", "exact"])
@pytest.mark.parametrize("seed", range(12))
def test_vectorised_equals_reference_loop(kind, seed):
    # the reference loop (tools/reference_planner.py) spells out the lattice reading of coverage
    rng = np.random.default_rng(seed)
    snap = random_snapshot(rng, int(rng.integers(0, 5)), int(rng.integers(0, 3)), int(rng.integers(0, 8)))
    zone = "meb" if seed % 3 == 0 else "apollonius"
    lattice = {"coverage": "lattice", "embb_quadrature": "lattice", "candidates": "lattice"}
    p = plan(kind, snap, zone=zone, **lattice)
    target, stage, zu, covered = reference_plan(snap, cfg(kind, zone=zone, **lattice))
    assert p.target.tolist() == target.tolist()
    assert p.stage == stage
    assert {tuple(c) for c in p.candidates.tolist()} == zu
    assert p.urllc_covered == covered


@pytest.mark.parametrize("average", ["overlap", "area"])
@pytest.mark.parametrize("seed", range(10))
def test_lattice_embb_throughput_equals_direct(seed, average):
    from netsim.planning.coverage import candidate_cells, embb_throughput, point_sets

    rng = np.random.default_rng(100 + seed)
    snap = random_snapshot(rng, 0, int(rng.integers(1, 6)), int(rng.integers(0, 12)), reach=20.0)
    cells = candidate_cells(snap, 1.0)
    sets = point_sets(snap.embb_pos, snap.embb_radius, 1.0, snap.buildings)
    fast = embb_throughput(snap, cells, sets, average, 1.0)
    slow = embb_throughput(snap, cells, sets, average, 1.0, method="direct")
    assert np.allclose(fast, slow, rtol=1e-10, atol=1e-3)
    assert slow.max() > 0


@pytest.mark.parametrize("kind", ["paper", "exact", "benchmark"])
def test_reach_and_zone_sizes_mean_the_same_for_every_planner(kind):
    # one URLLC user 40 m east of the UAV, open ground: A is the UAV's own position plus the
    # lattice centres (i + ½, j + ½) within 10 m of it; Z is the cells of A within R = 46 m of
    # the user (a LoS link of 46 m at 60 m altitude meets 10 Mbit/s)
    snap = snapshot(position=(100.0, 100.0), reach=10.0, urllc=[(140.0, 100.0, 0.0)])
    lattice = [(i + 0.5, j + 0.5) for i in range(80, 120) for j in range(80, 120)]
    a = [(100.0, 100.0)] + [p for p in lattice if (p[0] - 100) ** 2 + (p[1] - 100) ** 2 <= 100]
    z = [p for p in a if (p[0] - 140) ** 2 + (p[1] - 100) ** 2 <= 46**2]
    plan = make_planner(cfg(kind, candidates="lattice")).plan(snap)
    assert plan.reach_cells == len(a) == 317
    assert plan.zone_size == len(z) and 0 < len(z) < len(a)
    assert plan.best_size == len(z)  # every cell of Z covers the one user
    # the arrangement adds A's leftmost point (90, 100), the user's disk's (94, 100) and the two
    # points where the circles cross: a = (40² + 10² − 46²)/80 = −5.2 from e_0, at ±√(10² − a²);
    # all but (90, 100) are within 46 m of the user
    plan = make_planner(cfg(kind)).plan(snap)
    assert plan.reach_cells == 317 + 4
    assert plan.zone_size == plan.best_size == len(z) + 3
