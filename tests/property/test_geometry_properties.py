"""Geometry invariants over thousands of random inputs (Hypothesis)."""

import math

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from netsim.geometry import (
    apollonius_solutions,
    feasible_contains,
    lens_area,
    min_enclosing_ball_support,
    paper_zone,
)

coord = st.floats(-100, 100, allow_nan=False)
radius = st.floats(0.01, 50, allow_nan=False)
point = st.tuples(coord, coord)


@settings(max_examples=3000, deadline=None)
@given(point, radius, point, radius)
def test_lens_symmetric_bounded_zero_iff_disjoint(c1, r1, c2, r2):
    a = lens_area(c1, r1, c2, r2)
    assert a == lens_area(c2, r2, c1, r1)
    assert 0.0 <= a <= math.pi * min(r1, r2) ** 2 * (1 + 1e-12)
    d = math.dist(c1, c2)
    if d >= r1 + r2:
        assert a == 0.0
    elif d < r1 + r2 - 1e-6 * (r1 + r2):
        assert a > 0.0


@st.composite
def balls(draw, n_min=1, n_max=12):
    n = draw(st.integers(n_min, n_max))
    c = np.array([draw(point) for _ in range(n)])
    r = np.array([draw(st.floats(0, 30)) for _ in range(n)])
    if draw(st.booleans()):  # duplicates and ties
        k = draw(st.integers(0, n - 1))
        c = np.vstack([c, c[k]])
        r = np.append(r, r[k])
    return c, r


@settings(max_examples=3000, deadline=None)
@given(balls(), st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=4, max_size=4))
def test_meb_contains_all_touches_support_and_is_minimal(data, perturb):
    c, r = data
    disk, support = min_enclosing_ball_support(c, r)
    scale = max(1.0, float(np.abs(c).max()), float(r.max()))
    tol = 1e-8 * scale
    reach = np.linalg.norm(c - disk.center, axis=1) + r
    assert np.all(reach <= disk.radius + tol)
    assert 1 <= len(support) <= 3
    assert np.all(np.abs(reach[support] - disk.radius) <= tol)
    for dx, dy in perturb:
        for step in (1e-3, 1e-1, 5.0):
            other = disk.center + step * np.array([dx, dy])
            needed = np.max(np.linalg.norm(c - other, axis=1) + r)
            assert needed >= disk.radius - tol


@settings(max_examples=3000, deadline=None)
@given(st.lists(point, min_size=3, max_size=3), st.lists(st.floats(0, 30), min_size=3, max_size=3))
def test_apollonius_solutions_satisfy_tangency(centers, radii):
    c, r = np.array(centers), np.array(radii)
    for sol in apollonius_solutions(c, r):
        dist = np.linalg.norm(c - sol.center, axis=1)
        scale = max(1.0, sol.radius)
        assert np.all(np.abs(dist - (sol.radius - r)) <= 1e-9 * scale)
        assert np.all(sol.radius >= r - 1e-9 * scale)


@settings(max_examples=2000, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0, 46), st.floats(0, 46)), min_size=3, max_size=3),
    st.lists(st.floats(0, 15), min_size=3, max_size=3),
    st.sampled_from(["apollonius", "meb"]),
    st.lists(st.tuples(st.floats(0, 1), st.floats(0, 2 * math.pi)), min_size=8, max_size=8),
)
def test_paper_zone_is_inside_the_feasible_set(centers, radii, zone, samples):
    c, r = np.array(centers), np.array(radii)
    du = paper_zone(c, r, 46.0, zone)
    assume(du is not None)
    assert du is not None
    # analytically: |C - c_w| + radius(D_u) <= R - r_w for every w
    assert np.all(np.linalg.norm(c - du.center, axis=1) + du.radius <= 46.0 - r + 1e-7)
    pts = np.array(
        [du.center + du.radius * math.sqrt(u) * np.array([math.cos(a), math.sin(a)]) for u, a in samples]
    )
    assert feasible_contains(pts, c, r, 46.0).all()
