"""Exact coverage from shadow polygons (``planner.coverage = "exact"``): hand-built cases and a
Monte Carlo oracle over random cities, each checked with an independent LoS test."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from city_helpers import HU, H, blocked_by_prisms, disk_samples, random_city

from netsim import kernels
from netsim.world.buildings import Buildings

CITIES = 20  # per kind of city and run: 160 disks, ~1,300 with the seeds tried while building it


def shadowed(buildings, src, centers, radii):
    """disks_shadowed for one source and several disks."""
    centers = np.asarray(centers, float).reshape(-1, 2)
    radii = np.asarray(radii, float).reshape(-1)
    n = len(centers)
    q = kernels.SetQuery(
        np.asarray(src, float).reshape(1, 2),
        H,
        centers,
        np.arange(n + 1),
        centers,
        radii,
        HU,
        np.zeros(n, np.int64),
        np.arange(n),
        kernels.obstacles(buildings),
    )
    return kernels.disks_shadowed(q, buildings.ground)


def test_a_sliver_between_lattice_points_is_found():
    # a pole 0.3 m wide casts a strip 0.3-0.6 m wide along +x; the disk (r = 1.2 m) crosses it
    # between the 1 m lattice rows y = ±0.5, so the lattice reading calls the user covered
    pole = Buildings.from_boxes(np.array([[10.0, -0.15, 0.0, 10.3, 0.15, 20.0]]), (100.0, 100.0))
    assert shadowed(pole, [0.0, 0.0], [[15.0, 0.5]], [1.2]).tolist() == [True]
    lattice = np.array([[x + 0.5, y + 0.5] for x in range(13, 17) for y in range(-2, 2)])
    lattice = lattice[np.hypot(lattice[:, 0] - 15.0, lattice[:, 1] - 0.5) <= 1.2]
    assert len(lattice) > 0
    assert not blocked_by_prisms(lattice, [0.0, 0.0], [shapely.box(10.0, -0.15, 10.3, 0.15)], [20.0]).any()
    # and the disk moved clear of the strip is covered
    assert shadowed(pole, [0.0, 0.0], [[15.0, 2.0]], [1.2]).tolist() == [False]


def test_grazing_contacts_count_as_blocked():
    # the shadow of a 20 m box [10, 20] x [-5, 5] seen from the origin ends at y = ±5·f(x)/…:
    # its upper edge is the ray from the corner (10, 5) scaled by f = (H - HU)/(H - 20) = 1.925
    box = Buildings.from_boxes(np.array([[10.0, -5.0, 0.0, 20.0, 5.0, 20.0]]), (200.0, 200.0))
    f = (H - HU) / (H - 20.0)
    top = np.array([10.0, 5.0]) * f  # the image of the corner (10, 5): the shadow's upper vertex
    n = np.array([-5.0, 10.0]) / np.hypot(5.0, 10.0)  # normal of the ray from the origin through it
    c = top + 3.0 * n
    assert shadowed(box, [0.0, 0.0], [c], [3.0]).tolist() == [True]  # touching: blocked
    assert shadowed(box, [0.0, 0.0], [c], [3.0 - 1e-6]).tolist() == [False]  # a micron clear
    # the same contact on the shadow's far edge (y = 9.625), with a low block poking out of the
    # shadow near it, so that the footprints are part of the question: still exact
    low = np.array([[32.0, 8.5, 0.0, 33.0, 9.7, 2.0]])
    both = Buildings.from_boxes(np.vstack([box.boxes, low]), (200.0, 200.0))
    edge = [30.0, 5.0 * f + 3.0]
    assert shadowed(both, [0.0, 0.0], [edge], [3.0]).tolist() == [True]
    assert shadowed(both, [0.0, 0.0], [edge], [3.0 - 1e-6]).tolist() == [False]
    # a disk touching the back wall from behind is blocked; one in front of a lit wall is not
    assert shadowed(box, [0.0, 0.0], [[23.0, 0.0]], [3.0]).tolist() == [True]
    assert shadowed(box, [0.0, 0.0], [[7.0, 0.0]], [3.0]).tolist() == [False]


def test_towers_taller_than_the_uav_cast_unbounded_shadows():
    tower = Buildings.from_boxes(np.array([[10.0, -2.0, 0.0, 12.0, 2.0, 80.0]]), (2000.0, 2000.0))
    # the shadow is the wedge between the rays from the UAV through (10, ±2), |y| ≤ x/5, to any
    # distance; a disk outside it (y = 80 at x = 300, beyond 60) is clear
    assert shadowed(
        tower, [0.0, 0.0], [[900.0, 0.0], [300.0, 50.0], [300.0, 80.0]], [1.0, 1.0, 1.0]
    ).tolist() == [True, True, False]
    planar = tower.with_height(np.inf)
    assert shadowed(planar, [0.0, 0.0], [[1500.0, 10.0]], [2.0]).tolist() == [True]


def test_a_disk_over_its_own_building_is_judged_on_the_free_ground():
    # the disk overlaps the footprint; only the ground outside it matters
    box = Buildings.from_boxes(np.array([[10.0, -5.0, 0.0, 20.0, 5.0, 20.0]]), (200.0, 200.0))
    assert shadowed(box, [0.0, 0.0], [[9.0, 0.0]], [1.5]).tolist() == [False]  # lit face, inside the box
    assert shadowed(box, [0.0, 0.0], [[19.0, 0.0]], [1.5]).tolist() == [True]  # reaches behind it


def test_touching_buildings_have_no_wall_between_them():
    # two touching blocks: the lower one's shadow over the taller one's roof is not ground
    low = np.array([[10.0, 0.0], [14.0, 0.0], [14.0, 6.0], [10.0, 6.0]])
    high = np.array([[6.0, 0.0], [10.0, 0.0], [10.0, 6.0], [6.0, 6.0]])
    city = Buildings.from_polygons([low, high], np.array([10.0, 30.0]), (100.0, 100.0))
    # seen from the right, the low block's shadow falls on the high block's footprint only
    # near the shared wall; a disk inside the pair's footprints, up to the shared wall, is free
    src = [60.0, 3.0]
    assert shadowed(city, src, [[10.5, 3.0]], [1.0]).tolist() == [False]


@pytest.mark.parametrize("polygons", [False, True], ids=["boxes", "polygons"])
def test_no_false_coverage_against_a_monte_carlo_oracle(polygons):
    """Random cities (thin poles, towers above the UAV, touching blocks, an L and a triangle),
    users beside the walls: a disk called covered has no sampled point in NLoS; a disk called
    shadowed has one, or (rarely: slivers) a dense resampling finds it."""
    check_against_oracle(np.random.default_rng(11 if polygons else 12), polygons, CITIES)


@pytest.mark.slow
@pytest.mark.parametrize("polygons", [False, True], ids=["boxes", "polygons"])
def test_no_false_coverage_on_thousands_of_disks(polygons):
    """The same oracle on 250 cities of each kind (2,000 disks each), other seeds."""
    check_against_oracle(np.random.default_rng(110 if polygons else 120), polygons, 250)


def check_against_oracle(rng, polygons, cities):
    covered = shadowed_count = 0
    for _ in range(cities):
        city, rings, heights = random_city(rng, polygons)
        shapes = [shapely.Polygon(r) for r in rings]
        union = shapely.union_all(shapes) if shapes else None
        src = rng.uniform(0, 100, 2)
        centers = rng.uniform(0, 100, (8, 2))
        radii = np.where(rng.random(8) < 0.1, 0.0, rng.uniform(0, 7, 8))
        for u in range(8):  # most users next to a wall, 0-3 m out
            if rng.random() < 0.6 and rings:
                p = rings[rng.integers(len(rings))]
                e = rng.integers(len(p))
                a, b = p[e], p[(e + 1) % len(p)]
                out = np.array([b[1] - a[1], a[0] - b[0]]) / np.hypot(*(b - a))
                centers[u] = a + rng.uniform() * (b - a) + out * rng.uniform(0, 3)
        got = shadowed(city, src, centers, radii)
        for i in range(8):
            pts = disk_samples(rng, centers[i], radii[i], 2000, union)
            if len(pts) == 0:
                continue
            seen = blocked_by_prisms(pts, src, shapes, heights).any()
            if not got[i]:
                covered += 1
                assert not seen, f"covered, but a sampled point is in NLoS: c={centers[i]}, r={radii[i]}"
            else:
                shadowed_count += 1
                if not seen:
                    dense = disk_samples(rng, centers[i], radii[i], 200_000, union)
                    assert blocked_by_prisms(dense, src, shapes, heights).any(), "shadowed, but no point is"
    assert covered > cities and shadowed_count > cities  # both answers are exercised


@pytest.mark.parametrize("polygons", [False, True])
def test_exact_coverage_is_the_same_on_any_number_of_threads(polygons):
    """From kernels.SHADOW_PARALLEL_MIN pairs the (cell, disk) pairs are cut into runs over the
    threads: each pair's answer is its own, so any number of threads or runs gives the serial
    answers, pair for pair."""
    if kernels._CORES < 2:
        pytest.skip("one core: nothing to split over")
    rng = np.random.default_rng(11 if polygons else 12)
    buildings = random_city(rng, polygons)[0]
    src = rng.uniform(0, 100, (60, 2))
    centers, radii = rng.uniform(0, 100, (50, 2)), rng.uniform(0.5, 6.0, 50)
    pair_src, pair_set = np.repeat(np.arange(60), 50), np.tile(np.arange(50), 60)
    assert len(pair_set) >= kernels.SHADOW_PARALLEL_MIN
    q = kernels.SetQuery(
        src, H, centers, np.arange(51), centers, radii, HU, pair_src, pair_set, kernels.obstacles(buildings)
    )
    before = kernels.threads()
    try:
        kernels.set_threads(1)
        serial = kernels.disks_shadowed(q, buildings.ground)
        assert 0 < serial.sum() < len(serial)  # some shadowed, some clear
        kernels.set_threads(2)
        for _ in range(30):  # a race between the runs shows in some calls only
            assert np.array_equal(kernels.disks_shadowed(q, buildings.ground), serial)
        # and cut into any number of runs, more than the pairs included
        for parts in (1, 3, 7, 4096):
            out = np.zeros(len(pair_set), dtype=np.bool_)
            kernels._disks_shadowed_parallel(*kernels._shadow_inputs(q, buildings.ground), out, parts)
            assert np.array_equal(out, serial), parts
    finally:
        kernels.set_threads(before)
