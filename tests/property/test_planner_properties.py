"""exact never covers fewer URLLC users than paper; on small snapshots it equals brute force."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from planning_helpers import cfg, random_snapshot
from reference_planner import reference_plan

from netsim.planning import make_planner
from netsim.world.los import inside_footprint


@settings(max_examples=300, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_urllc=st.integers(0, 8),
    n_buildings=st.integers(0, 12),
    zone=st.sampled_from(["apollonius", "meb"]),
    reach=st.floats(3.0, 25.0),
)
def test_exact_covers_at_least_as_many_as_paper(seed, n_urllc, n_buildings, zone, reach):
    rng = np.random.default_rng(seed)
    snap = random_snapshot(rng, n_urllc, 2, n_buildings, reach=reach)
    exact = make_planner(cfg("exact", zone=zone)).plan(snap)
    paper = make_planner(cfg("paper", zone=zone)).plan(snap)
    assert len(exact.urllc_covered) >= len(paper.urllc_covered)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_urllc=st.integers(1, 4), n_buildings=st.integers(0, 6))
def test_exact_equals_brute_force_on_small_snapshots(seed, n_urllc, n_buildings):
    rng = np.random.default_rng(seed)
    snap = random_snapshot(rng, n_urllc, 1, n_buildings, reach=4.0)
    exact = make_planner(
        cfg("exact", coverage="lattice", embb_quadrature="lattice", candidates="lattice")
    ).plan(snap)
    _, _, _, brute = reference_plan(
        snap, cfg("exact", coverage="lattice", embb_quadrature="lattice", candidates="lattice")
    )
    assert len(exact.urllc_covered) == len(brute)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_urllc=st.integers(1, 6), n_buildings=st.integers(0, 12))
def test_exact_coverage_implies_lattice_coverage(seed, n_urllc, n_buildings):
    """The lattice points of a disk are points of the disk outside the footprints, and none is
    farther from the UAV than the disk's farthest point: covered over the whole disk implies
    covered on its lattice (the converse is what the lattice gets wrong)."""
    from netsim.planning.common import coverage

    rng = np.random.default_rng(seed)
    snap = random_snapshot(rng, n_urllc, 0, n_buildings, reach=12.0)
    # the same candidates for both readings (the lattice of A and the arrangement's vertices)
    _, exact = coverage(snap, cfg("exact"), snap.urllc_pos, snap.urllc_radius)
    _, lattice = coverage(snap, cfg("exact", coverage="lattice"), snap.urllc_pos, snap.urllc_radius)
    # a user standing inside a footprint (these snapshots allow it) is blocked on the lattice,
    # which tests e_i itself; the exact reading takes the footprints out of the disk first
    outside = ~inside_footprint(snap.buildings, snap.urllc_pos)
    assert not np.any(exact[:, outside] & ~lattice[:, outside])
