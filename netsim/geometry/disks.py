"""Disks and the overlap (lens) area of two disks, eq. (11) of the paper, corrected.

The paper's η term is garbled and its formula has no disjoint or containment
case (``acos`` of an argument > 1 gives NaN): see docs/model.md §2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Disk:
    """A closed disk (or ball, in any dimension): ``center`` (length-d array) and ``radius``."""

    center: FloatArray = field()
    radius: float

    def __init__(self, center: ArrayLike, radius: float) -> None:
        c = np.array(center, dtype=np.float64).reshape(-1)
        c.setflags(write=False)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radius", float(radius))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Disk):
            return NotImplemented
        return self.radius == other.radius and np.array_equal(self.center, other.center)

    def __hash__(self) -> int:
        return hash((self.radius, self.center.tobytes()))

    def __repr__(self) -> str:
        return f"Disk(center={self.center.tolist()}, radius={self.radius!r})"

    def contains(self, points: ArrayLike, tol: float = 0.0) -> NDArray[np.bool_]:
        """Closed membership of each row of ``points`` (within ``tol`` metres)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, len(self.center))
        return np.asarray(np.linalg.norm(p - self.center, axis=1) <= self.radius + tol)

    def contains_disk(self, center: ArrayLike, radius: float, tol: float = 0.0) -> bool:
        d = float(np.linalg.norm(np.asarray(center, dtype=np.float64) - self.center))
        return d + radius <= self.radius + tol


def lens_area(c1: ArrayLike, r1: float, c2: ArrayLike, r2: float) -> float:
    """Area of the intersection of two disks (the paper's A_ovl, eq. (11)).

    A = r1²·acos((d² + r1² − r2²)/(2 d r1)) + r2²·acos((d² + r2² − r1²)/(2 d r2))
        − ½·√((−d + r1 + r2)(d + r1 − r2)(d − r1 + r2)(d + r1 + r2))

    for |r1 − r2| < d < r1 + r2; 0 when d ≥ r1 + r2 (disjoint or externally
    tangent); π·min(r1, r2)² when d ≤ |r1 − r2| (containment, d = 0 included).
    Continuous at both tangencies, never NaN. A negative radius is treated as 0.
    """
    r1 = max(float(r1), 0.0)
    r2 = max(float(r2), 0.0)
    if r1 > r2:  # evaluate in one order, so that swapping the disks gives the same float
        r1, r2 = r2, r1
    d = float(np.linalg.norm(np.asarray(c1, dtype=np.float64) - np.asarray(c2, dtype=np.float64)))
    if d >= r1 + r2:
        return 0.0
    if d <= abs(r1 - r2):
        return math.pi * min(r1, r2) ** 2
    a1 = min(1.0, max(-1.0, (d * d + r1 * r1 - r2 * r2) / (2.0 * d * r1)))
    a2 = min(1.0, max(-1.0, (d * d + r2 * r2 - r1 * r1) / (2.0 * d * r2)))
    k = (-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)
    area = r1 * r1 * math.acos(a1) + r2 * r2 * math.acos(a2) - 0.5 * math.sqrt(max(k, 0.0))
    # near tangency the terms cancel; rounding must not leave [0, π·min(r)²]
    return min(max(area, 0.0), math.pi * r1 * r1)
