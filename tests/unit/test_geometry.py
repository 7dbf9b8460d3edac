"""Geometry kernel hand cases (docs/model.md §2-5)."""

import math

import numpy as np
import pytest

from netsim.geometry import (
    Disk,
    apollonius_circle,
    apollonius_solutions,
    feasible_contains,
    feasible_nonempty,
    lattice_in_disk,
    lattice_in_disks,
    lattice_in_zone,
    lens_area,
    min_enclosing_ball,
    min_enclosing_ball_support,
    paper_zone,
)


def test_lens_hand_case_and_limits():
    assert lens_area((0, 0), 1, (1.5, 0), 2) == pytest.approx(2.3925, abs=1e-4)
    assert lens_area((0, 0), 1, (3, 0), 2) == 0.0  # external tangency
    assert lens_area((0, 0), 1, (1, 0), 2) == pytest.approx(math.pi)  # internal tangency
    assert lens_area((0, 0), 1, (0, 0), 2) == pytest.approx(math.pi)  # concentric
    assert lens_area((0, 0), 0, (0, 0), 2) == 0.0
    # two unit disks at distance 1: 2π/3 − √3/2
    assert lens_area((0, 0), 1, (1, 0), 1) == pytest.approx(2 * math.pi / 3 - math.sqrt(3) / 2)


def test_lens_is_continuous_at_tangency():
    for d in (3.0, 1.0):
        below, above = (
            lens_area((0, 0), 1, (d - 1e-9, 0), 2),
            lens_area((0, 0), 1, (d + 1e-9, 0), 2),
        )
        assert abs(below - above) < 1e-3


def test_apollonius_collinear_example():
    sols = apollonius_solutions([(0, 0), (10, 0), (5, 0)], [1, 1, 4])
    assert len(sols) == 2
    ys = sorted(s.center[1] for s in sols)
    assert ys == pytest.approx([-8 / 3, 8 / 3])
    assert all(s.center[0] == pytest.approx(5) and s.radius == pytest.approx(20 / 3) for s in sols)


def test_apollonius_equal_radii_is_circumcircle_plus_r():
    c = apollonius_circle([(0, 0), (10, 0), (5, 8)], [2, 2, 2])
    assert c is not None
    assert c.center == pytest.approx([5, 39 / 16])
    assert c.radius == pytest.approx(2 + math.hypot(5, 39 / 16))


def test_apollonius_absent_or_large_where_meb_has_two_supports():
    assert apollonius_circle([(0, 0), (20, 0), (10, 2)], [3, 3, 1]) is None
    big = apollonius_circle([(0, 0), (20, 0), (10, 2)], [3, 3, 1.5])
    assert big is not None and big.radius == pytest.approx(103.25)
    assert paper_zone([(0, 0), (20, 0), (10, 2)], [3, 3, 1.5], 46.0) is None  # r_a > R
    assert paper_zone([(0, 0), (20, 0), (10, 2)], [3, 3, 1.5], 46.0, "meb").radius == pytest.approx(33)


def test_apollonius_none_when_one_disk_strictly_inside_another():
    assert apollonius_circle([(0, 0), (1, 0), (30, 0)], [10, 1, 2]) is None


def test_apollonius_identical_disks_reduce_to_fewer():
    assert apollonius_circle([(0, 0), (0, 0), (0, 0)], [2, 2, 2]) == Disk((0, 0), 2)
    two = apollonius_circle([(0, 0), (0, 0), (10, 0)], [1, 1, 1])
    assert two is not None and two.radius == pytest.approx(6) and two.center == pytest.approx([5, 0])


def test_meb_two_support_case():
    disk, support = min_enclosing_ball_support([(0, 0), (20, 0), (10, 2)], [3, 3, 1])
    assert disk.center == pytest.approx([10, 0]) and disk.radius == pytest.approx(13)
    assert sorted(support.tolist()) == [0, 1]


@pytest.mark.parametrize(
    ("centers", "radii", "center", "radius"),
    [
        ([(3, 4)], [2], (3, 4), 2),  # one disk
        ([(1, 1), (1, 1), (1, 1)], [2, 2, 2], (1, 1), 2),  # identical
        ([(0, 0), (1, 0)], [5, 1], (0, 0), 5),  # containment
        ([(0, 0), (4, 0)], [0, 0], (2, 0), 2),  # points
        ([(0, 0), (10, 0), (5, 0)], [1, 1, 4], (5, 0), 6),  # collinear
        ([(0, 0), (2, 0), (4, 0), (6, 0)], [1, 1, 1, 1], (3, 0), 4),  # collinear ties
        (
            [(0, 0), (10, 0), (5, 5 * math.sqrt(3))],
            [1, 1, 1],
            (5, 5 / math.sqrt(3)),
            1 + 10 / math.sqrt(3),
        ),
    ],
)
def test_meb_degenerate_cases(centers, radii, center, radius):
    d = min_enclosing_ball(centers, radii)
    assert d.center == pytest.approx(center, abs=1e-9)
    assert d.radius == pytest.approx(radius)


def test_meb_three_dimensions():
    c = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    d = min_enclosing_ball(c, np.full(6, 0.5))
    assert d.center == pytest.approx([0, 0, 0], abs=1e-12) and d.radius == pytest.approx(1.5)


def test_meb_rejects_bad_input():
    with pytest.raises(ValueError):
        min_enclosing_ball(np.zeros((0, 2)), [])
    with pytest.raises(ValueError):
        min_enclosing_ball([(0, 0)], [-1])


def test_zone_example_of_model_md():
    # (0,0,10), (40,0,10), (20,10,2), R = 46: D_u = disk((20, 0), 16), area 804 m²; F is larger
    c, r = np.array([(0, 0), (40, 0), (20, 10)], float), np.array([10, 10, 2.0])
    du = paper_zone(c, r, 46.0, "meb")
    assert du is not None and du.center == pytest.approx([20, 0]) and du.radius == pytest.approx(16)
    assert math.pi * du.radius**2 == pytest.approx(804.25, abs=0.01)
    f_area = len(lattice_in_disks(c, 46 - r, 0.1)) * 0.01
    assert f_area == pytest.approx(1347, rel=0.01)
    # with the UAV at (20, 27) and V dt = 10, A ∩ D_u is empty, but many cells of A cover all three
    reach = Disk((20, 27), 10)
    assert len(lattice_in_zone(du, reach)) == 0
    cells = lattice_in_disk(reach.center, reach.radius)
    assert feasible_contains(cells, c, r, 46.0).sum() > 100
    assert feasible_nonempty(c, r, 46.0) and not feasible_nonempty(c, r, 29.0)


def test_lattice_is_global_and_closed():
    pts = lattice_in_disk((0.0, 0.0), 1.0, cell=1.0)
    assert sorted(map(tuple, pts.tolist())) == [(-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5)]
    # a point exactly on the boundary is inside: (0.5, 0.5) at radius √0.5
    assert len(lattice_in_disk((0.0, 0.0), math.sqrt(0.5))) == 4
    assert len(lattice_in_disk((0.0, 0.0), 0.1)) == 0  # a tiny disk may hold no centre
    coarse = lattice_in_disk((10.0, 10.0), 5.0, cell=2.0)
    assert np.all(np.isclose((coarse / 2.0 - 0.5) % 1, 0))
    assert len(lattice_in_disks([(0, 0), (5, 0)], [1, 1])) == 0  # disjoint


def test_lattice_in_each_disk_equals_one_disk_at_a_time():
    from netsim.geometry.zones import lattice_in_disk, lattice_in_each_disk

    rng = np.random.default_rng(7)
    centers = rng.uniform(0, 100, (60, 2))
    radii = rng.uniform(0, 8, 60)
    radii[:3] = [0.0, 0.3, 0.5]  # no lattice point, a tiny disk, a disk through four centres
    centers[2] = [10.0, 10.0]
    points, start = lattice_in_each_disk(centers, radii, 1.0)
    assert start[0] == 0 and start[-1] == len(points)
    for k in range(len(centers)):
        one = lattice_in_disk(centers[k], radii[k], 1.0)
        assert np.array_equal(points[start[k] : start[k + 1]], one), k


def test_the_lattice_cut_to_the_region_is_the_whole_lattice_filtered(rng):
    from netsim.geometry.zones import lattice_in_disk

    for _ in range(60):
        w, h = rng.uniform(1, 60, 2)
        cell = float(rng.choice([0.1, 0.3, 0.5, 1.0, 2.5]))
        c = rng.uniform(-10, 70, 2)
        r = float(rng.uniform(0, 40))
        whole = lattice_in_disk(c, r, cell)
        inside = whole[(whole[:, 0] >= 0) & (whole[:, 0] <= w) & (whole[:, 1] >= 0) & (whole[:, 1] <= h)]
        cut = lattice_in_disk(c, r, cell, (w, h))
        cut = cut[(cut[:, 0] >= 0) & (cut[:, 0] <= w) & (cut[:, 1] >= 0) & (cut[:, 1] <= h)]
        assert cut.tolist() == inside.tolist()
    # centres exactly on the region's edge are enumerated: w = 3 with cells of 2: centres 1 and 3
    # (and at most one more row and column, which the caller's filter drops)
    got = lattice_in_disk((0.0, 0.0), 10.0, 2.0, (3.0, 1.0))
    assert {(1.0, 1.0), (3.0, 1.0)} <= set(map(tuple, got.tolist())) and len(got) <= 3 * 2
    # a reach of 10^6 m in a 50 m region enumerates the region's cells, not the reach's 4·10^12
    assert len(lattice_in_disk((25.0, 25.0), 1e6, 1.0, (50.0, 50.0))) <= 51 * 51
