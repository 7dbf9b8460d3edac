"""Association of users to UAVs under the l-antenna cap, solved optimally.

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

The lexicographic order is made exact with weights: tier 4 is normalised to
sum below 1, and tiers 3, 2, 1 weigh 1, (N+1) and (N+1)² per user. The
problem is then a maximum-weight assignment of users to antenna slots (each
UAV's column repeated ``l`` times), solved by
:func:`scipy.optimize.linear_sum_assignment` (Hungarian/JV, optimal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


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
    rate = np.where(links.eligible, links.rate_bps, 0.0)
    rate_max = float(rate.max()) or 1.0
    same = (previous[:, None] == np.arange(k)[None, :]) & links.eligible
    tier4 = (rate + stickiness * rate_max * same) / ((1.0 + stickiness) * rate_max * (n + 1))
    big = float(n + 1)
    w = big * big * (links.urllc_ok & is_urllc[:, None]) + big * is_urllc[:, None] + 1.0 + tier4
    w = np.where(links.eligible, w, 0.0)
    # Only users with at least one eligible UAV enter the assignment.
    rows = np.flatnonzero(links.eligible.any(axis=1))
    cols = min(antennas, len(rows))
    weights = np.repeat(w[rows], cols, axis=1)  # slot s of UAV j is column j*cols + s
    r, c = linear_sum_assignment(weights, maximize=True)
    keep = weights[r, c] > 0
    out[rows[r[keep]]] = c[keep] // cols
    return out


def count_handovers(previous: IntArray, current: IntArray) -> int:
    """Users served by one UAV before and by a different UAV now."""
    return int(np.sum((previous >= 0) & (current >= 0) & (previous != current)))
