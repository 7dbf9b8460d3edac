"""Geometry against independent methods: Monte Carlo lens areas, convex optimisation for the MEB."""

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from netsim.geometry import lens_area, min_enclosing_ball


@pytest.mark.parametrize(("d", "r1", "r2"), [(1.5, 1, 2), (1.0, 1, 1), (2.9, 1, 2), (0.5, 3, 1), (7, 5, 4)])
def test_lens_area_against_monte_carlo(d, r1, r2, rng):
    n = 400_000
    pts = rng.uniform(-r1, r1, (n, 2))
    inside1 = np.hypot(pts[:, 0], pts[:, 1]) <= r1
    inside2 = np.hypot(pts[:, 0] - d, pts[:, 1]) <= r2
    p = np.mean(inside1 & inside2)
    box = (2 * r1) ** 2
    se = box * math.sqrt(p * (1 - p) / n)
    assert lens_area((0, 0), r1, (d, 0), r2) == pytest.approx(p * box, abs=5 * se + 1e-9)


def _socp(c, r):
    """min ρ s.t. |x − c_i| + r_i ≤ ρ, by SLSQP from the centroid (an independent solver)."""
    x0 = np.append(c.mean(axis=0), np.max(np.linalg.norm(c - c.mean(axis=0), axis=1) + r))
    cons = [
        {"type": "ineq", "fun": lambda z, i=i: z[2] - np.linalg.norm(z[:2] - c[i]) - r[i]}
        for i in range(len(r))
    ]
    res = minimize(
        lambda z: z[2],
        x0,
        constraints=cons,
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 500},
    )
    return res.x


@pytest.mark.parametrize("seed", range(25))
def test_meb_against_convex_optimisation(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 30))
    c = rng.uniform(0, 46, (n, 2))
    r = rng.uniform(0, 15, n)
    disk = min_enclosing_ball(c, r)
    z = _socp(c, r)
    assert disk.radius <= z[2] + 1e-9  # never worse than the optimiser
    assert disk.radius == pytest.approx(z[2], rel=1e-5)
    assert np.linalg.norm(disk.center - z[:2]) < 1e-3 * max(1.0, disk.radius)
