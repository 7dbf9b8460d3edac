"""The planner interface: an immutable :class:`Snapshot` in, a :class:`Plan` out.

Planners are pure: they see a frozen snapshot of one UAV's situation at a
planning epoch (its position, its reach disk A, the users it serves with
their uncertainty disks D_i, the city and the channel) and return where the
UAV should be at the end of the slot, with diagnostics for the log.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from netsim.radio.channel import Channel
from netsim.world.buildings import Buildings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _ro(a: NDArray[np.generic]) -> NDArray[np.generic]:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Snapshot:
    """One UAV's view at a planning epoch. Arrays are read-only copies.

    ``urllc_*`` / ``embb_*`` are the served users of each class (S and S' in the
    paper): positions e_i (m), disk radii r_i = v_i·Δt (m) and global user ids.
    """

    time_s: float
    uav: int
    position: FloatArray
    altitude_m: float
    reach_m: float
    coverage_radius_m: float
    epoch_s: float
    user_height_m: float
    region_m: tuple[float, float]
    urllc_rate_bps: float
    buildings: Buildings = field(repr=False)
    channel: Channel = field(repr=False)
    urllc_pos: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    urllc_radius: FloatArray = field(default_factory=lambda: np.zeros(0))
    urllc_ids: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    embb_pos: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    embb_radius: FloatArray = field(default_factory=lambda: np.zeros(0))
    embb_ids: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    # the slot's propulsion energy [J] of a move from ``position`` to each of some points, and
    # its weight λ [Mbit/J] (planner.energy_weight; None / 0: energy-blind planning)
    move_energy: Callable[[FloatArray, FloatArray], FloatArray] | None = field(default=None, repr=False)
    energy_weight: float = 0.0

    def __post_init__(self) -> None:
        for name in (
            "position",
            "urllc_pos",
            "urllc_radius",
            "urllc_ids",
            "embb_pos",
            "embb_radius",
            "embb_ids",
        ):
            object.__setattr__(self, name, _ro(getattr(self, name)))

    def clip_to_reach(self, point: FloatArray) -> FloatArray:
        """The point of A ∩ region nearest to ``point`` (A = disk(position, reach))."""
        delta = np.asarray(point, dtype=np.float64) - self.position
        dist = float(np.hypot(delta[0], delta[1]))
        target = self.position + delta * (min(1.0, self.reach_m / dist) if dist > 0 else 0.0)
        return np.clip(target, 0.0, np.array(self.region_m))


@dataclass(frozen=True)
class Plan:
    """Where to fly, and why.

    ``stage`` names what produced the zone: ``"triple"``, ``"pair"``, ``"single"``,
    ``"none"`` for the paper's planners, or the baseline's name.
    """

    target: FloatArray
    stage: str
    reach_cells: int = 0  # |A|: the candidates within reach, vertices included (0 for the baselines)
    zone_size: int = 0  # |Z|: the cells the URLLC stage kept (0 when it kept none)
    best_size: int = 0  # |Z_u|: the cells of Z covering the most URLLC users
    urllc_covered: tuple[int, ...] = ()
    embb_throughput_bps: float = 0.0
    candidates: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    wall_time_s: float = 0.0
    # a trip's goal beyond this slot (``joint`` with a_max finite): the UAV flies the least-time
    # move to rest there, carrying its speed into the next slot; ``target`` is where it is at
    # the slot's end (netsim.vehicle.motion.trip_moves)
    goal: FloatArray | None = None


class Planner(Protocol):
    """A trajectory planner: ``plan(snapshot) -> Plan``, with no side effects."""

    name: str
    # its view of classes: True treats every user as URLLC (the benchmark), so under
    # ``association.admission = "planned"`` it admits only the users its plan covers
    all_urllc: bool

    def plan(self, snapshot: Snapshot) -> Plan: ...
