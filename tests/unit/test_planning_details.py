"""The planners' small parts, by hand: the reach clip, the baselines, the candidate lattice,
the LoS distance limit, covered(z, i) at its edges, ties, the eMBB sums' two methods, and the
diagnostics each planner reports."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from planning_helpers import cfg, random_snapshot, snapshot

from netsim.config.schema import RadioSection
from netsim.planning import make_planner
from netsim.planning.baselines import Centroid, Hover
from netsim.planning.coverage import (
    candidate_cells,
    choose,
    coverage_matrix,
    embb_throughput,
    los_distance_limit,
    point_sets,
)
from netsim.radio import Channel


def test_clip_to_reach_by_hand():
    snap = snapshot(position=(100.0, 100.0), reach=10.0, region=(400.0, 300.0))
    assert snap.clip_to_reach(np.array([103.0, 104.0])).tolist() == [103.0, 104.0]  # 5 m: inside
    assert snap.clip_to_reach(np.array([100.3, 100.4])).tolist() == [100.3, 100.4]  # 0.5 m too
    assert snap.clip_to_reach(np.array([130.0, 140.0])).tolist() == pytest.approx([106.0, 108.0])  # 50 m → 10
    assert snap.clip_to_reach(np.array([100.0, 100.0])).tolist() == [100.0, 100.0]
    assert snap.clip_to_reach(np.array([100.0, 80.0])).tolist() == pytest.approx([100.0, 90.0])
    edge = snapshot(position=(2.0, 298.0), reach=10.0, region=(400.0, 300.0))
    assert edge.clip_to_reach(np.array([-20.0, 320.0])).tolist() == pytest.approx([0.0, 300.0])  # the region
    reach0 = snapshot(position=(50.0, 50.0), reach=0.0)
    assert reach0.clip_to_reach(np.array([60.0, 50.0])).tolist() == [50.0, 50.0]


def test_snapshot_arrays_are_read_only_copies():
    pos = np.array([[1.0, 2.0]])
    snap = dataclasses.replace(
        snapshot(), urllc_pos=pos, urllc_radius=np.array([1.0]), urllc_ids=np.array([0])
    )
    pos[0, 0] = 99.0
    assert snap.urllc_pos[0, 0] == 1.0  # a copy
    with pytest.raises(ValueError):
        snap.urllc_pos[0, 0] = 5.0  # read-only
    with pytest.raises(ValueError):
        snap.position[0] = 5.0


def test_the_baselines_by_hand():
    snap = snapshot(
        position=(100.0, 100.0), reach=50.0, urllc=[(110.0, 100.0, 1.0)], embb=[(110.0, 130.0, 2.0)]
    )
    h = Hover().plan(snap)
    assert h.stage == "hover" and h.target.tolist() == [100.0, 100.0] and 0 < h.wall_time_s < 60
    c = Centroid().plan(snap)
    assert c.stage == "centroid" and c.target.tolist() == [110.0, 115.0] and 0 < c.wall_time_s < 60
    far = Centroid().plan(dataclasses.replace(snap, reach_m=5.0))
    assert far.target.tolist() == pytest.approx(
        [100.0 + 5 * 10 / math.hypot(10, 15), 100.0 + 5 * 15 / math.hypot(10, 15)]
    )
    alone = Centroid().plan(snapshot(position=(7.0, 8.0)))
    assert alone.target.tolist() == [7.0, 8.0]


def test_candidate_cells_against_an_enumeration():
    for pos, reach, cell in (((3.0, 4.0), 7.0, 1.0), ((396.0, 1.2), 6.5, 0.5), ((200.0, 399.5), 3.0, 2.0)):
        snap = snapshot(position=pos, reach=reach)
        got = candidate_cells(snap, cell)
        assert got[0].tolist() == list(pos)  # e_0 first
        ii = np.arange(-1000, 1000)
        xs = (ii + 0.5) * cell
        gx, gy = np.meshgrid(xs, xs, indexing="ij")
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        inside = (np.hypot(pts[:, 0] - pos[0], pts[:, 1] - pos[1]) <= reach) & np.all(
            (pts >= 0) & (pts <= 400.0), axis=1
        )
        assert sorted(map(tuple, got[1:].tolist())) == sorted(map(tuple, pts[inside].tolist()))


def test_candidate_cells_on_the_regions_edge_and_beyond_any_reach():
    # region 5 x 5 m, cells of 2 m: centres 1, 3 and 5, the last exactly on the edge
    snap = snapshot(position=(4.0, 4.0), reach=5.0, region=(5.0, 5.0))
    got = {tuple(c) for c in candidate_cells(snap, 2.0)[1:].tolist()}
    assert got == {(x, y) for x in (1.0, 3.0, 5.0) for y in (1.0, 3.0, 5.0) if math.hypot(x - 4, y - 4) <= 5}
    assert (5.0, 5.0) in got and (5.0, 1.0) in got and len(got) == 9  # all nine are within 5 m
    # a reach of 10^6 m: every cell of the region, and no array beyond it
    huge = snapshot(position=(200.0, 200.0), reach=1e6, region=(400.0, 300.0))
    assert len(candidate_cells(huge, 1.0)) == 1 + 400 * 300


def test_point_sets_use_the_cell_size():
    sets = point_sets(np.array([[10.0, 10.0]]), np.array([1.0]), 0.5, snapshot().buildings)
    # e_i, then the centres ((i + 1/2)·0.5) within 1 m: 12 of them
    assert sets.points[0].tolist() == [10.0, 10.0] and sets.count.tolist() == [13]
    assert np.all(np.hypot(sets.points[1:, 0] - 10, sets.points[1:, 1] - 10) <= 1.0)
    assert set(np.round((sets.points[1:] / 0.5 - 0.5), 9).ravel()) <= set(range(0, 100))


@pytest.mark.parametrize("k", [0.0, 0.5, 2.0, 8.0])
@pytest.mark.parametrize("eps", [1.0, 0.2, 0.01])
def test_the_los_distance_limit_meets_the_rate_and_the_outage_exactly(k, eps):
    from netsim.radio.channel import outage_probability

    ch = Channel.from_config(RadioSection(shadowing=False, rician_k=k, rx_gain_dbi=3.0))
    req = 10e6
    d = los_distance_limit(ch, req, eps)
    budget = ch.tx_power_dbm + ch.tx_gain_dbi + ch.rx_gain_dbi - ch.noise_dbm
    gamma = 2.0 ** (req / ch.bandwidth_hz) - 1.0
    if eps == 1.0:  # the mean channel alone: rate(d) = R_req
        assert float(ch.rate_bps(ch.mean_snr_db(d, True))) == pytest.approx(req, rel=1e-9)
        assert 10 * math.log10(gamma) == pytest.approx(budget - float(ch.path_loss_db(d, True)), abs=1e-9)
    else:  # the Rician outage at d is exactly ε
        snr = float(ch.mean_snr_db(d, True))
        got = float(outage_probability(snr, True, req, ch.bandwidth_hz, k))
        rate = float(ch.rate_bps(snr))
        # the outage is ε unless the mean rate binds first (then the rate is exactly R_req)
        assert got == pytest.approx(eps, rel=1e-6) or (got < eps and rate == pytest.approx(req, rel=1e-9))
    assert los_distance_limit(ch, req, eps) <= los_distance_limit(ch, req, 1.0)


def small_snap(**kw):
    return snapshot(position=(100.0, 100.0), altitude=60.0, **kw)


def test_covered_at_the_edges_of_the_rate_limit():
    dh = 60.0 - 1.5
    snap = small_snap()
    cells = np.array([[100.0, 100.0]])  # a single cell, straight above one user
    sets = point_sets(np.array([[100.0, 100.0]]), np.array([0.0]), 1.0, snap.buildings)
    assert coverage_matrix(snap, cells, sets, dh).tolist() == [[True]]  # horizontal limit exactly 0
    assert coverage_matrix(snap, cells, sets, math.sqrt(dh**2 + 0.5)).tolist() == [[True]]  # 0.71 m
    assert coverage_matrix(snap, cells, sets, dh - 0.01).tolist() == [[False]]  # too far even straight down
    # a user 0.6 m aside: within a 0.71 m horizontal limit, outside a 0.5 m one
    aside = point_sets(np.array([[100.6, 100.0]]), np.array([0.0]), 1.0, snap.buildings)
    assert coverage_matrix(snap, cells, aside, math.sqrt(dh**2 + 0.5)).tolist() == [[True]]
    assert coverage_matrix(snap, cells, aside, math.sqrt(dh**2 + 0.25)).tolist() == [[False]]
    # users surely within the limit (their farthest point is), next to one that is not
    two = point_sets(np.array([[101.0, 100.0], [100.0, 130.0]]), np.array([1.0, 0.0]), 1.0, snap.buildings)
    assert coverage_matrix(snap, cells, two, dh + 5.0).tolist() == [[True, False]]
    no_cells = coverage_matrix(snap, np.zeros((0, 2)), two, dh + 5.0)
    assert no_cells.shape == (0, 2)


def test_choose_ties_by_score_then_displacement_then_coordinates():
    origin = np.array([0.0, 0.0])
    cells = np.array([[5.0, 1.0], [3.0, 1.0], [1.0, 5.0], [9.0, 9.0]])
    assert choose(cells, np.array([1.0, 1.0, 1.0, 2.0]), origin) == 3  # the best score
    # equal scores and equal displacement (√26): the smallest x, then y
    tied = np.array([[5.0, 1.0], [1.0, 5.0], [-1.0, 5.0], [-1.0, -5.0]])
    assert choose(tied, np.ones(4), origin) == 3
    same_y = np.array([[5.0, 1.0], [-5.0, 1.0]])
    assert choose(same_y, np.ones(2), origin) == 1
    # relative tolerance: 1e-10 apart at 1e-3 is not a tie (1e-7 relative)
    small = np.array([[1.0, 0.0], [2.0, 0.0]])
    assert choose(small, np.array([1e-3, 1e-3 + 1e-10]), origin) == 1
    assert choose(small, np.array([1e-3, 1e-3 * (1 + 1e-12)]), origin) == 0  # a tie: nearer wins


@pytest.mark.parametrize("cell", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("average", ["overlap", "area"])
def test_the_two_embb_methods_agree(rng, cell, average):
    for _ in range(4):
        snap = random_snapshot(rng, 0, 5, 8, reach=9.0 * max(cell, 1.0))
        cells = candidate_cells(snap, cell)
        assert len(cells) >= 64
        sets = point_sets(snap.embb_pos, snap.embb_radius, cell, snap.buildings)
        direct = embb_throughput(snap, cells, sets, average, cell, method="direct")
        lattice = embb_throughput(snap, cells, sets, average, cell, method="lattice")
        np.testing.assert_allclose(lattice, direct, rtol=1e-11)
        assert np.all(direct > 0)


def test_the_embb_average_reaches_the_plan():
    # a user whose disk reaches beyond R = 46 m: "overlap" averages over the part within R,
    # "area" over the whole disk (the part outside counts 0), so it is lower
    snap = snapshot(position=(100.0, 100.0), reach=2.0, embb=[(144.0, 100.0, 4.0)])
    overlap = make_planner(cfg("paper", embb_average="overlap")).plan(snap)
    area = make_planner(cfg("paper", embb_average="area")).plan(snap)
    assert area.embb_throughput_bps < overlap.embb_throughput_bps


def test_diagnostics_without_urllc_users_and_with_one():
    none = snapshot(position=(100.0, 100.0), reach=3.0, embb=[(105.0, 100.0, 1.0)])
    for kind in ("paper", "exact"):
        plan = make_planner(cfg(kind)).plan(none)
        cells = len(candidate_cells(none, 1.0))  # e_0 and the 32 lattice cells within 3 m
        # no zone: Z is empty and Z_u is all of A
        assert (plan.stage, plan.zone_size, plan.best_size, plan.urllc_covered) == ("none", 0, cells, ())
        assert plan.reach_cells == cells == 33 and 0 <= plan.wall_time_s < 60
    one = snapshot(position=(100.0, 100.0), reach=3.0, urllc=[(104.0, 100.0, 1.0)])
    ex = make_planner(cfg("exact", candidates="lattice")).plan(one)
    assert ex.stage == "exhaustive" and ex.urllc_covered == (0,)
    assert ex.best_size == ex.zone_size == len(candidate_cells(one, 1.0))  # every cell covers it
    pa = make_planner(cfg("paper")).plan(one)
    assert pa.stage == "single" and pa.urllc_covered == (0,) and pa.zone_size > 0
    b = make_planner(cfg("benchmark")).plan(none)  # benchmark: the eMBB user is URLLC to it
    assert b.stage == "single" and b.embb_throughput_bps == 0.0
