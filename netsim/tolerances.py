"""netsim's one tolerance policy: every named slack, its unit and why it is what it is.

Closed membership ("p is in the disk", "the user is within R") is decided on lengths with a
**relative** slack: a length L counts as ≤ r when L ≤ r + slack(r), slack(r) = REL·max(r, 1 m).
Squared lengths are compared with the squared bound, (r + slack(r))², never with r² plus a
length. REL = 1e-9 is far above float64 rounding of coordinates of a 100 km region (≈ 1e-11 m
relative after a few operations) and far below any physical distance that matters (1 mm in
1,000 km); the 1 m floor keeps a point (r = 0) from needing exact equality. The compiled
kernels (:mod:`netsim.kernels`) keep their own culling margins, much larger and documented
there, which only ever skip work and never change an answer.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

REL = 1e-9  # relative slack on lengths [m/m]
LENGTH_FLOOR_M = 1.0  # lengths below this get the slack of 1 m: REL·1 m = 1 nm
REL_TIE = 1e-9  # relative tolerance on a planner's objective (bit/s): scores this close tie


def slack(r: ArrayLike) -> NDArray[np.float64]:
    """The slack [m] allowed on a length bound r [m]: REL·max(|r|, 1 m)."""
    return np.asarray(REL * np.maximum(np.abs(np.asarray(r, dtype=np.float64)), LENGTH_FLOOR_M))


def within(length: ArrayLike, r: ArrayLike) -> NDArray[np.bool_]:
    """length ≤ r, closed, with the relative slack (both in m)."""
    r = np.asarray(r, dtype=np.float64)
    return np.asarray(np.asarray(length) <= r + slack(r))


def within_sq(length2: ArrayLike, r: ArrayLike) -> NDArray[np.bool_]:
    """A squared length [m²] against a length bound r [m]: length² ≤ (r + slack(r))²."""
    r = np.asarray(r, dtype=np.float64)
    return np.asarray(np.asarray(length2) <= (r + slack(r)) ** 2)
