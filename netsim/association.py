"""Association of users to UAVs under the l-antenna cap, solved optimally, tier by tier.

Each user is served by at most one UAV, each UAV serves at most ``l`` users
(one per antenna), and only users within the coverage radius R (horizontal)
can be served. Among all such assignments we pick one that maximises, in
strict lexicographic order:

1. the number of URLLC users on a link that meets their requirement on the
   mean channel (LoS and rate ≥ R_req);
2. the number of URLLC users served at all;
3. the number of users served;
4. the sum over served users of ``(rate + stickiness·rate_max·[same UAV as before])``,
   rates on the mean channel (|g|² = 1, no shadowing).

It is solved in two exact stages, each a maximum-weight assignment of users to UAVs with
at most ``c = min(l, users)`` users per UAV, in integers (:func:`netsim.kernels.b_matching`:
successive longest augmenting paths over the K UAVs, memory linear in the N × K link table):

* **Stage A, tiers 1–3**, with integer weights ``(S+1)²·[tier 1] + (S+1)·[tier 2] + 1``
  per link, S the most users that can be served (≤ the slots). At most S links are
  chosen, so a unit of a higher tier outweighs any change of the lower ones; every sum
  stays below 2⁶² up to :data:`MAX_SERVED`.
* **Optimal duals of stage A**, by longest paths over the UAVs (at most K rounds,
  exact in integers): ``v_j`` is the most that one more user at UAV j is worth, and
  ``u_i = max(0, max_j w_ij − v_j)``. By complementary slackness the assignments optimal
  for tiers 1–3 are *exactly* those that use only tight links (``u_i + v_j = w_ij``),
  serve every user with ``u_i > 0`` and fill every UAV with ``v_j > 0``.
* **Stage B, tier 4**, over the tight links only: weight ``M·([u_i > 0] + [v_j > 0]) +
  q_ij + 1`` with ``q_ij = round(Q·t_ij)``, ``t_ij`` the normalised tier-4 value in [0, 1],
  Q as large as int64 allows for this S (Q ≥ 2⁶¹/(S+1)² − 1: ~10⁻¹³ of the largest rate for
  S ≈ 10³) and M = S·(Q+1) + 1, so that meeting every obligation of stage A outweighs all of
  tier 4. Stage B is exact for the rounded tier 4; a single weighted objective would need
  ~S³·Q and lose tier 4 around 10³ users.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from netsim.kernels import b_matching, ro, uav_groups

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]

GROUPS_FROM = 200_000  # (user, UAV) entries from which the association is solved group by group
MAX_SERVED = 1_000_000  # S·((S+1)² + S + 2) < 2⁶² up to here: stage A's sums fit in int64


@dataclass(frozen=True)
class LinkTable:
    """Candidate links of one epoch: for each user i and UAV j, eligibility and quality."""

    eligible: BoolArray  # (N, K) within R
    urllc_ok: BoolArray  # (N, K) LoS and mean rate >= R_req
    rate_bps: FloatArray  # (N, K) mean-channel rate


def associate(
    links: LinkTable,
    is_urllc: BoolArray,
    antennas: int,
    previous: IntArray,
    stickiness: float,
) -> IntArray:
    """Serving UAV of each user (``-1`` for unserved), optimal for the objective above."""
    n, k = links.eligible.shape
    out = np.full(n, -1, dtype=np.int64)
    if n == 0 or k == 0 or not links.eligible.any():
        return out
    # Only users with at least one eligible UAV enter the assignment.
    rows = np.flatnonzero(links.eligible.any(axis=1))
    elig = links.eligible[rows]
    cap = min(antennas, len(rows))
    served_max = min(len(rows), cap * k)
    if served_max > MAX_SERVED:
        raise ValueError(f"association of {served_max} users exceeds the exact bound {MAX_SERVED}")
    big = served_max + 1
    rate_max = float(links.rate_bps[links.eligible].max()) or 1.0  # rates are >= 0
    # The objective is a sum over users and a user links only to UAVs of its group (a set of
    # UAVs that chains of users join), so each group is solved on its own: the same weights,
    # the same order of users and UAVs, and so the same assignment as one solve of the whole
    # (the b-matching, the duals and stage B each decompose by group), in a group's size.
    if elig.size >= GROUPS_FROM:
        first, uavs, of = uav_groups(elig)
        group = of[np.argmax(elig, axis=1)]
    else:  # one solve of the whole costs less than a solve per group
        first, uavs, group = np.array([0, k]), np.arange(k), np.zeros(len(rows), np.int64)
    by_group = np.argsort(group, kind="stable")
    bounds = np.searchsorted(group[by_group], np.arange(len(first)))
    for g in range(len(first) - 1):
        sel = by_group[bounds[g] : bounds[g + 1]]  # ascending
        users, cols = rows[sel], uavs[first[g] : first[g + 1]]
        e = elig[sel][:, cols]
        urllc = is_urllc[users, None]
        ok = links.urllc_ok[users][:, cols] & urllc
        w_a = np.where(e, (big * big) * ok.astype(np.int64) + big * urllc.astype(np.int64) + 1, 0)
        rate = np.where(e, links.rate_bps[users][:, cols], 0.0)
        same = (previous[users, None] == cols[None, :]) & e
        t4 = (rate + stickiness * rate_max * same) / ((1.0 + stickiness) * rate_max)
        got = assign_lexicographic(e, w_a, t4, cap, served_max)
        out[users] = np.where(got >= 0, cols[np.maximum(got, 0)], -1)
    return out


def assign_lexicographic(
    elig: BoolArray, w_a: IntArray, t4: FloatArray, cap: int, served_max: int
) -> IntArray:
    """The two exact stages above, for any integer tiers ``w_a`` (> 0 on every eligible link,
    every sum over ``served_max`` links below 2⁶²) and a last tier ``t4`` in [0, 1]: the
    assignment (column per row, −1 for none) optimal for ``w_a``, and among those for the
    rounded ``t4``. Each column takes at most ``cap`` rows."""
    big = served_max + 1
    assign_a = _assign(w_a, cap)
    u, v = _duals(w_a, elig, assign_a, cap)
    tight = elig & (u[:, None] + v[None, :] == w_a)
    quantum = (1 << 61) // (big * big) - 1  # Q: stage B's sums stay below 2⁶² (checked)
    obligation = served_max * (quantum + 1) + 1  # M: above the whole of tier 4
    if served_max * (2 * obligation + quantum + 1) >= 1 << 62:
        raise AssertionError("association stage B: weights would overflow")
    bonus = (u > 0)[:, None].astype(np.int64) + (v > 0)[None, :]
    q = np.rint(np.clip(t4, 0.0, 1.0) * quantum).astype(np.int64)
    w_b = np.where(tight, obligation * bonus + q + 1, 0)
    assign_b = _assign(w_b, cap)
    if _value(w_a, assign_b) != _value(w_a, assign_a):
        raise AssertionError("association stage B left the optimum of tiers 1-3")
    return assign_b


def _assign(w: IntArray, cap: int) -> IntArray:
    """Maximum-weight assignment of rows to columns, at most ``cap`` rows per column; links of
    weight 0 are absent."""
    return np.asarray(b_matching(ro(w, np.int64), cap), dtype=np.int64)


def _value(w: IntArray, assign: IntArray) -> int:
    """Total weight of an assignment (an exact integer)."""
    idx = np.flatnonzero(assign >= 0)
    return int(w[idx, assign[idx]].sum())


def _duals(w: IntArray, elig: BoolArray, assign: IntArray, cap: int) -> tuple[IntArray, IntArray]:
    """Optimal duals (u per user, v per UAV) of the b-matching LP at an optimal ``assign``.

    v is the least solution of: v ≥ 0; v_j ≥ w_ij for every unserved user i; and
    v_j ≥ v_j' + w_ij − w_ij' for every user i served by j' (moving i from j' to j frees
    a slot at j'). Optimality of ``assign`` means the longest paths this defines are
    finite and a UAV with a free slot gets v = 0; both are checked, with dual
    feasibility and complementary slackness, so a wrong stage A cannot pass silently.
    """
    k = w.shape[1]
    served = assign >= 0
    neg = -(1 << 62)  # "no link": adding it to any dual or weight stays within int64
    free = np.where(elig & ~served[:, None], w, neg)
    v = np.maximum(free.max(axis=0, initial=neg), 0)
    # move[j', j] = best gain of moving one user of j' to j
    move = np.full((k, k), neg, dtype=np.int64)
    idx = np.flatnonzero(served)
    if len(idx):
        own = w[idx, assign[idx]]
        gain = np.where(elig[idx], w[idx] - own[:, None], neg)
        np.maximum.at(move, assign[idx], gain)
    np.fill_diagonal(move, neg)
    for _ in range(k + 1):
        nxt = np.maximum(v, (v[:, None] + move).max(axis=0))
        if np.array_equal(nxt, v):
            break
        v = nxt
    else:
        raise AssertionError("association stage A is not optimal: a profitable rotation exists")
    u = np.maximum(np.where(elig, w - v[None, :], neg).max(axis=1), 0)
    load = np.bincount(assign[served], minlength=k)
    ok = (
        np.all(~elig | (u[:, None] + v[None, :] >= w))
        and np.all(u[served] + v[assign[served]] == w[idx, assign[idx]])
        and np.all(u[~served] == 0)
        and np.all(v[load < cap] == 0)
    )
    if not ok:
        raise AssertionError("association stage A: duals fail complementary slackness")
    return u, v


def count_handovers(previous: IntArray, current: IntArray) -> int:
    """Users served by one UAV before and by a different UAV now."""
    return int(np.sum((previous >= 0) & (current >= 0) & (previous != current)))
