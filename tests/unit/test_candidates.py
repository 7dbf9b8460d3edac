"""Candidate targets beyond the lattice (``planner.candidates = "vertices"``): the optimum over A
of the distance conditions is found whatever the lattice's offset."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import snapshot

from netsim.config.schema import PlannerSection
from netsim.planning import make_planner


def covered(kind, snap, **kw):
    return make_planner(PlannerSection(kind=kind, **kw)).plan(snap).urllc_covered


def test_a_lens_narrower_than_a_cell_is_found():
    # two users 87.7 m apart with r = 2 m: each is coverable within 44 m, so together only from a
    # lens 0.3 m wide, x ∈ [99.85, 100.15], between the lattice columns x = 99.5 and 100.5
    snap = snapshot(position=(100.0, 110.0), reach=20.0, urllc=[(56.15, 100.0, 2.0), (143.85, 100.0, 2.0)])
    assert len(covered("exact", snap, candidates="lattice")) == 1
    assert covered("exact", snap) == (0, 1)
    plan = make_planner(PlannerSection(kind="exact")).plan(snap)
    # the least move into the lens: its top vertex, x = 100, y = 100 + √(44² − 43.85²)
    np.testing.assert_allclose(plan.target, [100.0, 100.0 + np.sqrt(44**2 - 43.85**2)], rtol=1e-12)
    assert covered("paper", snap, zone="meb") == (0, 1)  # the pair's zone holds the vertex too


def fine_grid_best(snap, step=0.25):
    """Brute force, independent of netsim: the most users within R − r_i of a point of A (a
    grid of ``step`` over A, and no building: covered is the distance condition alone)."""
    e0, reach = snap.position, snap.reach_m
    xs = np.arange(e0[0] - reach, e0[0] + reach + step, step)
    gx, gy = np.meshgrid(xs, np.arange(e0[1] - reach, e0[1] + reach + step, step))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    pts = pts[np.hypot(*(pts - e0).T) <= reach]
    d = np.hypot(pts[:, None, 0] - snap.urllc_pos[None, :, 0], pts[:, None, 1] - snap.urllc_pos[None, :, 1])
    return int((d <= snap.coverage_radius_m - snap.urllc_radius[None, :]).sum(axis=1).max())


def test_a_disk_smaller_than_a_cell_is_found():
    # r = 45.8 m: coverable only within 0.2 m of (100, 100), a lattice corner: no cell centre
    snap = snapshot(position=(105.0, 105.0), reach=10.0, urllc=[(100.0, 100.0, 45.8)])
    assert covered("exact", snap, candidates="lattice") == ()
    assert covered("exact", snap) == (0,)


@pytest.mark.parametrize("corner", [False, True], ids=["left edge", "corner"])
def test_a_lens_cut_by_the_region_edge_is_found(corner):
    # coverable only within 0.2 m of a user 0.1 m from the region's left edge (and bottom): the
    # disk's leftmost point is outside the region; where its circle meets x = 0 is inside
    y = 0.1 if corner else 100.0
    snap = snapshot(position=(5.0, y + 3.0), reach=10.0, urllc=[(0.1, y, 45.8)])
    assert covered("exact", snap, candidates="lattice") == ()
    assert covered("exact", snap) == (0,)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    pairs=st.integers(1, 3),
    shift=st.tuples(st.floats(0, 1), st.floats(0, 1)),
)
def test_the_optimum_does_not_depend_on_the_lattice_offset(seed, pairs, shift):
    """Pairs of users that can be covered together only from a lens 0–0.5 m wide somewhere in
    A (open ground): `exact` covers a pair, as many users as a fine brute force finds (never
    fewer), and shifting the whole scene by a fraction of a cell changes nothing."""
    rng = np.random.default_rng(seed)
    e0 = np.array([200.0, 200.0]) + rng.uniform(-0.5, 0.5, 2)
    users = []
    for k in range(pairs):
        p = e0 + rng.uniform(0, 3) * np.array([np.cos(2.1 * k), np.sin(2.1 * k)])
        r = rng.uniform(0, 6, 2)
        gap = (46 - r[0]) + (46 - r[1]) - rng.uniform(0.001, 0.5)  # the two users' distance
        u = np.array([np.cos(2.1 * k + 1.57), np.sin(2.1 * k + 1.57)])
        users += [(*(p - u * (gap / 2)), r[0]), (*(p + u * (gap / 2)), r[1])]
    snap = snapshot(position=tuple(e0), reach=8.0, urllc=users)
    best = len(covered("exact", snap))
    assert best >= max(2, fine_grid_best(snap))
    moved = snapshot(
        position=tuple(e0 + shift), reach=8.0, urllc=[(x + shift[0], y + shift[1], r) for x, y, r in users]
    )
    assert len(covered("exact", moved)) == best


@pytest.mark.parametrize("kind", ["paper", "exact", "benchmark"])
def test_the_lattice_reading_stays_available(kind):
    snap = snapshot(position=(100.0, 110.0), reach=20.0, urllc=[(56.15, 100.0, 2.0), (143.85, 100.0, 2.0)])
    plan = make_planner(PlannerSection(kind=kind, candidates="lattice")).plan(snap)
    assert all(((c + 0.5) % 1.0 == 0).all() for c in plan.candidates if c.tolist() != [100.0, 110.0])
