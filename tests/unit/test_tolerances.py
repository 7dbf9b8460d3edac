"""The one tolerance policy: a length L is within r when L ≤ r + 1e-9·max(r, 1 m)."""

import numpy as np
import pytest

from netsim.tolerances import slack, within, within_sq


@pytest.mark.parametrize(("r", "allowed"), [(0.0, 1e-9), (0.5, 1e-9), (46.0, 4.6e-8), (1e5, 1e-4)])
def test_the_slack_is_relative_with_a_one_metre_floor(r, allowed):
    assert float(slack(r)) == pytest.approx(allowed)
    assert within(r + 0.9 * allowed, r) and not within(r + 1.1 * allowed, r)


@pytest.mark.parametrize("r", [0.0, 3.0, 46.0, 1e5])
def test_squared_lengths_are_compared_with_squared_bounds(r):
    # the same decision on L and on L², at every scale (metres are never added to m²)
    for f in (0.5, 0.9, 1.1, 2.0):
        length = r + f * float(slack(r))
        assert bool(within_sq(length**2, r)) == bool(within(length, r)) == (f < 1)


def test_arrays_broadcast():
    got = within_sq(np.array([[1.0, 4.0], [9.0, 16.0]]), np.array([2.0, 3.0]))
    assert got.tolist() == [[True, True], [False, False]]  # 1 ≤ 2², 4 ≤ 3²; 9 > 2², 16 > 3²
