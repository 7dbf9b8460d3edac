"""The small mixed-integer programs of the fleet planner and the bound, built and solved one way.

Each program is: minimise cost·x subject to lo ≤ A·x ≤ hi, 0 ≤ x ≤ upper, the first
``integer`` variables integral (HiGHS through :func:`scipy.optimize.milp`, relative gap 0).
:class:`Rows` collects A block by block, as (row, column, value) triplets.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class Rows:
    """A constraint matrix built block by block, with each block's bounds."""

    def __init__(self) -> None:
        self.i: list[NDArray[np.int64]] = []
        self.j: list[NDArray[np.int64]] = []
        self.v: list[FloatArray] = []
        self.lo: list[FloatArray] = []
        self.hi: list[FloatArray] = []
        self.count = 0

    def add(
        self,
        rows: ArrayLike,
        cols: ArrayLike,
        vals: ArrayLike,
        count: int,
        hi: ArrayLike,
        lo: ArrayLike = -np.inf,
    ) -> None:
        """``count`` rows, lo ≤ row ≤ hi; ``rows`` are numbered within the block."""
        self.i.append(self.count + np.asarray(rows, np.int64))
        self.j.append(np.asarray(cols, np.int64))
        self.v.append(np.asarray(vals, np.float64))
        self.lo.append(np.broadcast_to(np.asarray(lo, np.float64), (count,)))
        self.hi.append(np.broadcast_to(np.asarray(hi, np.float64), (count,)))
        self.count += count


def add_assignment(rows: Rows, parent: NDArray[np.int64], nx: int, cap: float) -> None:
    """For variables y_t = x[nx + t] each under its parent x[parent[t]]: y_t ≤ x_parent, and
    Σ_{t under p} y_t ≤ cap·x_p for every parent p < nx (a chosen place serves ≤ cap users)."""
    ny = len(parent)
    y = nx + np.arange(ny)
    rows.add(
        np.repeat(np.arange(ny), 2), np.column_stack([y, parent]).ravel(), np.tile([1.0, -1.0], ny), ny, 0.0
    )
    rows.add(
        np.concatenate([parent, np.arange(nx)]),
        np.concatenate([y, np.arange(nx)]),
        np.concatenate([np.ones(ny), np.full(nx, -float(cap))]),
        nx,
        0.0,
    )


def solve(cost: FloatArray, rows: Rows, integer: int, upper: ArrayLike, what: str) -> FloatArray:
    """The optimal x; raises if HiGHS finds none (each caller's program has a feasible point)."""
    from scipy import sparse
    from scipy.optimize import Bounds, LinearConstraint, milp

    n = len(cost)
    a = sparse.csr_array(
        (np.concatenate(rows.v), (np.concatenate(rows.i), np.concatenate(rows.j))), shape=(rows.count, n)
    )
    res = milp(
        cost,
        constraints=LinearConstraint(a, np.concatenate(rows.lo), np.concatenate(rows.hi)),
        integrality=np.concatenate([np.ones(integer), np.zeros(n - integer)]),
        bounds=Bounds(0.0, np.broadcast_to(np.asarray(upper, np.float64), (n,))),
        options={"mip_rel_gap": 0.0, "presolve": True},
    )
    if res.x is None:
        raise AssertionError(f"{what}: the MILP found no solution ({res.message})")
    return np.asarray(res.x)
