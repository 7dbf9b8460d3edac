"""Association under the antenna cap: feasibility, URLLC priority, and optimality vs brute force."""

import itertools

import numpy as np
import pytest

from netsim.association import LinkTable, associate, count_handovers


def brute_force_value(links, is_urllc, cap, previous=None, stickiness=0.0):
    """Best lexicographic objective over every assignment (tiny instances only)."""
    n, k = links.eligible.shape
    best = None
    for choice in itertools.product(range(-1, k), repeat=n):
        ch = np.array(choice)
        if any((ch == j).sum() > cap for j in range(k)):
            continue
        if any(c >= 0 and not links.eligible[i, c] for i, c in enumerate(ch)):
            continue
        value = objective(links, is_urllc, ch, previous, stickiness)
        best = value if best is None or value > best else best
    return best


def objective(links, is_urllc, ch, previous=None, stickiness=0.0):
    """(URLLC on an ok link, URLLC served, served, Σ rate + stickiness·max rate on the same UAV),
    tier 4 rounded to 1 bit/s so that float sums in another order compare equal."""
    served = ch >= 0
    idx = np.flatnonzero(served)
    ok = sum(bool(links.urllc_ok[i, ch[i]]) and is_urllc[i] for i in idx)
    rate_max = float(np.where(links.eligible, links.rate_bps, 0.0).max(initial=0.0)) or 1.0
    prev = np.full(len(ch), -1) if previous is None else previous
    t4 = sum(links.rate_bps[i, ch[i]] + stickiness * rate_max * (prev[i] == ch[i]) for i in idx)
    return (ok, int(np.sum(is_urllc & served)), int(served.sum()), round(t4))


@pytest.mark.parametrize("seed", range(60))
def test_matches_brute_force_on_small_instances(seed):
    rng = np.random.default_rng(seed)
    n, k, cap = rng.integers(1, 8), rng.integers(1, 3), int(rng.integers(1, 4))
    eligible = rng.random((n, k)) < 0.7
    links = LinkTable(eligible, eligible & (rng.random((n, k)) < 0.5), rng.uniform(1e6, 3e7, (n, k)))
    is_urllc = rng.random(n) < 0.5
    previous = rng.integers(-1, k, n)
    stickiness = float(rng.choice([0.0, 0.1, 0.5]))
    got = associate(links, is_urllc, cap, previous, stickiness)
    for j in range(k):
        assert (got == j).sum() <= cap
    for i, j in enumerate(got):
        assert j == -1 or eligible[i, j]
    # every tier, the rates and the stickiness bonus included
    want = brute_force_value(links, is_urllc, cap, previous, stickiness)
    assert objective(links, is_urllc, got, previous, stickiness) == want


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
    # to and from UAV 0 count; staying, gaining and losing service do not
    assert count_handovers(np.array([1, 2, 0, -1, 0]), np.array([0, 2, 1, 0, -1])) == 2


def test_one_more_user_served_beats_any_rate_gain():
    # A reaches both UAVs (30 Mbit/s on UAV 0, 1 Mbit/s on UAV 1), B only UAV 0 (1 Mbit/s);
    # one antenna each: serving both (A on UAV 1) beats A alone on its best link
    links = LinkTable(
        np.array([[True, True], [True, False]]), np.zeros((2, 2), bool), np.array([[3e7, 1e6], [1e6, 0.0]])
    )
    for stickiness in (0.0, 0.5, 1.0):
        got = associate(links, np.zeros(2, bool), 1, np.array([0, -1]), stickiness)
        assert got.tolist() == [1, 0]


def test_a_served_urllc_user_beats_any_number_of_embb_users():
    # one UAV, one antenna, six users at the same rate: the URLLC one (without an ok link) is
    # served, however many eMBB users there are
    n = 6
    eligible = np.ones((n, 1), bool)
    links = LinkTable(eligible, np.zeros((n, 1), bool), np.full((n, 1), 1e7))
    is_urllc = np.array([True, False, False, False, False, False])
    got = associate(links, is_urllc, 1, np.full(n, -1), 0.0)
    assert got.tolist() == [0, -1, -1, -1, -1, -1]


def test_an_ok_link_beats_serving_one_more_user():
    # U (URLLC) meets its rate only via UAV 0; E (eMBB, 30 Mbit/s) reaches UAV 0 only; one
    # antenna each. Tier 1 puts U on UAV 0 and leaves E out, though U on UAV 1 would let both in
    eligible = np.array([[True, True], [True, False]])
    ok = np.array([[True, False], [False, False]])
    links = LinkTable(eligible, ok, np.array([[1e7, 1e7], [3e7, 0.0]]))
    got = associate(links, np.array([True, False]), 1, np.full(2, -1), 0.0)
    assert got.tolist() == [0, -1]


def test_a_lone_urllc_user_takes_its_ok_link_over_a_faster_one():
    links = LinkTable(np.ones((1, 2), bool), np.array([[False, True]]), np.array([[3e7, 1e6]]))
    assert associate(links, np.array([True]), 1, np.full(1, -1), 0.0).tolist() == [1]


def lexicographic_optimum(links, is_urllc, cap, previous, stickiness):
    """The tiered optimum by an independent exact method: a min-cost flow in Python integers.

    Tier 4 is rounded to whole bit/s and the tiers are packed into one integer with
    arbitrary precision, so the order is exact whatever the size. Only each UAV's S best
    links can matter (S = the most users servable): if an optimum used a worse link of
    UAV j, one of j's S best users would be free, and moving j's slot to it loses nothing.
    """
    import networkx as nx

    k = links.eligible.shape[1]
    rows = np.flatnonzero(links.eligible.any(axis=1))
    c = min(cap, len(rows))
    s_max = min(len(rows), c * k)
    rate_max = float(np.where(links.eligible, links.rate_bps, 0.0).max())
    t4 = np.rint(links.rate_bps + stickiness * rate_max * (previous[:, None] == np.arange(k)))
    t4 = t4.astype(np.int64)
    m = s_max * (int(t4[links.eligible].max()) + 1) + 1
    ok = links.urllc_ok & is_urllc[:, None]
    g = nx.DiGraph()
    g.add_node("src", demand=-s_max)
    g.add_node("sink", demand=s_max)
    g.add_edge("src", "sink", capacity=s_max, weight=0)  # slots left empty
    for j in range(k):
        users = np.flatnonzero(links.eligible[:, j])
        order = np.lexsort((-t4[users, j], -is_urllc[users].astype(int), -ok[users, j].astype(int)))
        best = users[order[:s_max]]
        for i in best:
            w = int(ok[i, j]) * m**3 + int(is_urllc[i]) * m**2 + m + int(t4[i, j])
            g.add_edge(("u", int(i)), ("v", j), capacity=1, weight=-w)
            g.add_edge("src", ("u", int(i)), capacity=1, weight=0)
        g.add_edge(("v", j), "sink", capacity=c, weight=0)
    total = -nx.min_cost_flow_cost(g)
    t1, rest = divmod(total, m**3)
    t2, rest = divmod(rest, m**2)
    t3, t4_sum = divmod(rest, m)
    return (t1, t2, t3, t4_sum)


def test_exact_tier_by_tier_at_a_hundred_thousand_users():
    # 10^5 users, 12 UAVs of 8 antennas; the last UAV reaches only 3 users and cannot fill,
    # few links meet URLLC: every tier is active. A single weighted objective needs weights
    # of (N+1)^2 ~ 1e10 here and rounds tier 4 away (it lost 78 Mbit/s, 0.4 % of the rate sum).
    n, k, cap = 100_000, 12, 8
    rng = np.random.default_rng(1)
    eligible = np.zeros((n, k), bool)
    eligible[np.arange(n), rng.integers(0, k - 1, n)] = True
    eligible[np.arange(n), rng.integers(0, k - 1, n)] = True
    eligible[:, k - 1] = False
    eligible[:3, k - 1] = True
    is_urllc = rng.random(n) < 0.3
    ok = eligible & (rng.random((n, k)) < 0.001)
    links = LinkTable(eligible, ok, rng.uniform(1e6, 3e8, (n, k)))
    previous = rng.integers(-1, k, n)
    got = associate(links, is_urllc, cap, previous, 0.1)
    assert np.bincount(got[got >= 0], minlength=k).max() <= cap
    assert np.all(eligible[got >= 0, got[got >= 0]])
    want = lexicographic_optimum(links, is_urllc, cap, previous, 0.1)
    have = objective(links, is_urllc, got, previous, 0.1)
    assert have[:3] == want[:3]
    assert want[:3] == (56, 88, 91)  # the instance really has every tier at work
    assert abs(have[3] - want[3]) <= have[2]  # tier 4 rounded to 1 bit/s per served user


@pytest.mark.parametrize("seed", range(150))
def test_matches_the_exact_optimum_on_medium_instances(seed):
    """Up to 40 users, 5 UAVs and 5 antennas, classes and URLLC links in every mix: every tier
    equal to the integer min-cost flow's optimum (tier 4 to 1 bit/s per served user)."""
    rng = np.random.default_rng(1000 + seed)
    n, k, cap = int(rng.integers(1, 41)), int(rng.integers(1, 6)), int(rng.integers(1, 6))
    eligible = rng.random((n, k)) < rng.uniform(0.2, 1.0)
    eligible[rng.integers(0, n), rng.integers(0, k)] = True
    ok = eligible & (rng.random((n, k)) < rng.uniform(0.0, 0.8))
    is_urllc = rng.random(n) < rng.uniform(0.0, 1.0)
    rates = rng.choice([rng.uniform(1e6, 3e8, (n, k)), np.full((n, k), 2e7)])  # ties too
    links = LinkTable(eligible, ok, rates)
    previous = rng.integers(-1, k, n)
    stickiness = float(rng.choice([0.0, 0.1, 1.0]))
    got = associate(links, is_urllc, cap, previous, stickiness)
    assert np.bincount(got[got >= 0], minlength=k).max(initial=0) <= cap
    assert np.all(eligible[got >= 0, got[got >= 0]])
    have = objective(links, is_urllc, got, previous, stickiness)
    want = lexicographic_optimum(links, is_urllc, cap, previous, stickiness)
    assert have[:3] == want[:3]
    assert abs(have[3] - want[3]) <= have[2] + 1


def test_the_exact_bound_is_stated():
    n = 1_000_001  # one more user than stage A can weigh exactly; refused before any allocation
    links = LinkTable(np.ones((n, 1), bool), np.zeros((n, 1), bool), np.ones((n, 1)))
    with pytest.raises(ValueError, match=r"association of 1000001 users exceeds the exact bound 1000000"):
        associate(links, np.zeros(n, bool), 2_000_000, np.full(n, -1), 0.0)


def dense_optimum(w, cap):
    """The optimum by a dense assignment: each UAV's column repeated ``cap`` times (the
    old users x slots method, an independent solver)."""
    from scipy.optimize import linear_sum_assignment

    wide = np.repeat(w.astype(float), cap, axis=1)
    r, c = linear_sum_assignment(wide, maximize=True)
    return int(wide[r, c].sum())


@pytest.mark.parametrize("seed", range(40))
def test_the_b_matching_equals_a_dense_assignment(seed):
    # integer weights with many ties (2, 3 distinct values) and wide ranges; links absent at 0
    from netsim.kernels import b_matching, ro

    rng = np.random.default_rng(seed)
    for _ in range(25):
        n, k, cap = int(rng.integers(1, 30)), int(rng.integers(1, 7)), int(rng.integers(1, 6))
        hi = int(rng.choice([2, 3, 10, 1000, 10**12]))
        w = np.where(rng.random((n, k)) < rng.uniform(0.1, 1.0), rng.integers(1, hi, (n, k)), 0)
        got = b_matching(ro(w, np.int64), cap)
        assert np.bincount(got[got >= 0], minlength=k).max(initial=0) <= cap
        assert np.all(w[got >= 0, got[got >= 0]] > 0)  # only links that exist
        assert int(w[got >= 0, got[got >= 0]].sum()) == dense_optimum(w, cap)


def global_search(w, cap):
    """The b-matching's search over all K UAVs for every user (as it was before it looked at
    the user's group alone), in plain Python: successive longest augmenting paths, the same
    order of users, UAVs and ties."""
    none = -(1 << 62)
    n, k = w.shape
    w = [[int(x) for x in row] for row in w]
    assign, load, slot = [-1] * n, [0] * k, [-1] * n
    members = [[-1] * max(cap, 1) for _ in range(k)]
    move = [[none] * k for _ in range(k)]
    mover = [[-1] * k for _ in range(k)]
    drop, dropper = [none] * k, [-1] * k

    def refresh(j):
        move[j], mover[j], drop[j], dropper[j] = [none] * k, [-1] * k, none, -1
        for m in members[j][: load[j]]:
            own = w[m][j]
            if -own > drop[j]:
                drop[j], dropper[j] = -own, m
            for t in range(k):
                if t != j and w[m][t] > 0 and w[m][t] - own > move[j][t]:
                    move[j][t], mover[j][t] = w[m][t] - own, m

    for i in range(n):
        nxt = [-1] * k
        value = [0 if load[j] < cap else drop[j] for j in range(k)]
        for _ in range(k + 1):
            changed = False
            for j in range(k):
                if load[j] < cap:
                    continue
                for t in range(k):
                    if move[j][t] != none and value[t] != none and move[j][t] + value[t] > value[j]:
                        value[j], nxt[j], changed = move[j][t] + value[t], t, True
            if not changed:
                break
        best, at = 0, -1
        for j in range(k):
            if w[i][j] > 0 and value[j] != none and w[i][j] + value[j] > best:
                best, at = w[i][j] + value[j], j
        if at < 0:
            continue
        hand, j, path = i, at, []
        while True:
            path.append(j)
            if load[j] < cap:
                members[j][load[j]], slot[hand], assign[hand] = hand, load[j], j
                load[j] += 1
                break
            out = dropper[j] if nxt[j] < 0 else mover[j][nxt[j]]
            s = slot[out]
            members[j][s], slot[hand], assign[hand] = hand, s, j
            assign[out], slot[out] = -1, -1
            if nxt[j] < 0:
                break
            hand, j = out, nxt[j]
        for j in path:
            if load[j] == cap:
                refresh(j)
    return np.array(assign)


def grouped_city(rng):
    """1 to 4 groups of 1 to 3 UAVs (their columns shuffled, so a group's are not adjacent) and
    up to 39 users, each of one group: (N, K), True where user and UAV share a group."""
    sizes = rng.integers(1, 4, int(rng.integers(1, 5)))
    of = rng.permutation(np.repeat(np.arange(len(sizes)), sizes))
    user_group = rng.integers(0, len(sizes), int(rng.integers(1, 40)))
    return of[None, :] == user_group[:, None]


@pytest.mark.parametrize("seed", range(20))
def test_the_b_matching_searches_groups_as_it_searched_all_uavs(seed):
    # cities of several groups of UAVs (users linked within a group only, UAVs shuffled so a
    # group's columns are not adjacent), with ties: the same assignment, user for user
    from netsim.kernels import b_matching, ro, uav_groups

    rng = np.random.default_rng(seed)
    for _ in range(10):
        same_group = grouped_city(rng)
        (n, k), cap = same_group.shape, int(rng.integers(1, 4))
        hi = int(rng.choice([2, 3, 1000]))
        link = same_group & (rng.random((n, k)) < 0.7)
        w = np.where(link, rng.integers(1, hi, (n, k)), 0)
        got = b_matching(ro(w, np.int64), cap)
        np.testing.assert_array_equal(got, global_search(w, cap))
        first, uavs, label = uav_groups(ro(w, np.int64))
        for g in range(len(first) - 1):  # each group is linked within, and none across
            members = uavs[first[g] : first[g + 1]]
            assert np.all(np.diff(members) > 0) and np.all(label[members] == g)
        rows = w > 0
        assert all(len(set(label[np.flatnonzero(r)])) <= 1 for r in rows)


def associate_whole(links, is_urllc, antennas, previous, stickiness):
    """The association as one solve over every user and UAV (before it split by group)."""
    from netsim.association import assign_lexicographic

    n, k = links.eligible.shape
    out = np.full(n, -1)
    rows = np.flatnonzero(links.eligible.any(axis=1))
    if len(rows) == 0:
        return out
    elig = links.eligible[rows]
    cap = min(antennas, len(rows))
    served_max = min(len(rows), cap * k)
    big = served_max + 1
    urllc = is_urllc[rows, None]
    ok = links.urllc_ok[rows] & urllc
    w_a = np.where(elig, (big * big) * ok.astype(np.int64) + big * urllc.astype(np.int64) + 1, 0)
    rate = np.where(links.eligible, links.rate_bps, 0.0)
    rate_max = float(rate.max()) or 1.0
    same = (previous[:, None] == np.arange(k)[None, :]) & links.eligible
    t4 = (rate + stickiness * rate_max * same)[rows] / ((1.0 + stickiness) * rate_max)
    out[rows] = assign_lexicographic(elig, w_a, t4, cap, served_max)
    return out


@pytest.mark.parametrize("seed", range(30))
def test_the_association_by_groups_equals_one_solve_of_the_whole(seed, monkeypatch):
    # UAVs in groups (shuffled columns), users of each group linked within it, some users
    # with no link, ties in rates, a previous association, every eligible pattern: each
    # user's UAV is the one the whole problem's solve gives it (solved by groups at any size)
    from netsim import association

    monkeypatch.setattr(association, "GROUPS_FROM", 0)
    rng = np.random.default_rng(seed)
    for _ in range(10):
        same_group = grouped_city(rng)
        n, k = same_group.shape
        eligible = same_group & (rng.random((n, k)) < rng.uniform(0.2, 1.0))
        if rng.random() < 0.3:
            eligible = rng.random((n, k)) < 0.3  # no group structure at all
        rate = rng.choice([1e6, 2e6, 5e7], (n, k)) if rng.random() < 0.5 else rng.uniform(1e6, 3e8, (n, k))
        links = LinkTable(eligible, eligible & (rng.random((n, k)) < 0.5), rate)
        is_urllc = rng.random(n) < 0.4
        previous = np.where(rng.random(n) < 0.5, rng.integers(0, k, n), -1)
        antennas, stick = int(rng.integers(1, 5)), float(rng.choice([0.0, 0.1, 1.0]))
        np.testing.assert_array_equal(
            associate(links, is_urllc, antennas, previous, stick),
            associate_whole(links, is_urllc, antennas, previous, stick),
        )


def test_association_memory_is_linear_in_the_links():
    # 4,000 users, 40 UAVs, 4,096 antennas: the dense users x slots matrix would be
    # 4,000 x 163,840 x 8 B = 4.9 GiB; the association keeps the 1.6·10⁵ links (and a slot table)
    import tracemalloc

    n, k = 4000, 40
    rng = np.random.default_rng(3)
    eligible = rng.random((n, k)) < 0.5
    links = LinkTable(eligible, eligible & (rng.random((n, k)) < 0.3), rng.uniform(1e6, 3e8, (n, k)))
    tracemalloc.start()
    got = associate(links, rng.random(n) < 0.3, 4096, np.full(n, -1), 0.1)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert (got >= 0).sum() == n  # room for everyone
    assert peak < 100 * n * k  # measured ~61 B per link
