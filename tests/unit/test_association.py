"""Association under the antenna cap: feasibility, URLLC priority, and optimality vs brute force."""

import itertools

import numpy as np
import pytest

from netsim.association import LinkTable, associate, count_handovers


def brute_force_value(links, is_urllc, cap):
    """Best lexicographic objective over every assignment (tiny instances only)."""
    n, k = links.eligible.shape
    best = None
    for choice in itertools.product(range(-1, k), repeat=n):
        ch = np.array(choice)
        if any((ch == j).sum() > cap for j in range(k)):
            continue
        if any(c >= 0 and not links.eligible[i, c] for i, c in enumerate(ch)):
            continue
        value = objective(links, is_urllc, ch)
        best = value if best is None or value > best else best
    return best


def objective(links, is_urllc, ch):
    served = ch >= 0
    idx = np.flatnonzero(served)
    ok = sum(bool(links.urllc_ok[i, ch[i]]) and is_urllc[i] for i in idx)
    return (ok, int(np.sum(is_urllc & served)), int(served.sum()))


@pytest.mark.parametrize("seed", range(40))
def test_matches_brute_force_on_small_instances(seed):
    rng = np.random.default_rng(seed)
    n, k, cap = rng.integers(1, 6), rng.integers(1, 3), int(rng.integers(1, 3))
    eligible = rng.random((n, k)) < 0.7
    links = LinkTable(eligible, eligible & (rng.random((n, k)) < 0.5), rng.uniform(1e6, 3e7, (n, k)))
    is_urllc = rng.random(n) < 0.5
    got = associate(links, is_urllc, cap, np.full(n, -1), 0.1)
    for j in range(k):
        assert (got == j).sum() <= cap
    for i, j in enumerate(got):
        assert j == -1 or eligible[i, j]
    assert objective(links, is_urllc, got) == brute_force_value(links, is_urllc, cap)


def test_urllc_take_the_last_antenna():
    # one UAV, one antenna: the URLLC user wins even with a far lower rate
    links = LinkTable(np.ones((2, 1), bool), np.array([[True], [False]]), np.array([[1e6], [9e8]]))
    got = associate(links, np.array([True, False]), 1, np.full(2, -1), 0.0)
    assert got.tolist() == [0, -1]


def test_nobody_in_range():
    links = LinkTable(np.zeros((3, 2), bool), np.zeros((3, 2), bool), np.zeros((3, 2)))
    assert associate(links, np.ones(3, bool), 2, np.full(3, -1), 0.1).tolist() == [-1, -1, -1]


def test_stickiness_keeps_the_current_uav_on_ties():
    links = LinkTable(np.ones((1, 2), bool), np.zeros((1, 2), bool), np.array([[1e7, 1e7]]))
    assert associate(links, np.zeros(1, bool), 1, np.array([1]), 0.1).tolist() == [1]
    assert associate(links, np.zeros(1, bool), 1, np.array([0]), 0.1).tolist() == [0]


def test_count_handovers():
    assert count_handovers(np.array([0, 1, -1, 2]), np.array([1, 1, 0, -1])) == 1
