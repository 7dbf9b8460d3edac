"""The fleet-level planner interface: a frozen :class:`FleetSnapshot` in, a :class:`FleetPlan` out.

A fleet planner sees every user, served or not, and every UAV at a planning epoch, and
returns a target per UAV and, if it plans one, the association it intends for the slot
(``association``; ``None`` leaves association to the engine). The per-UAV planners
(:class:`~netsim.planning.base.Planner`) run behind :class:`PerUav`, which gives each UAV
the snapshot it always had (the users it serves), so their results are unchanged.

How the engine uses a plan (``netsim.engine.simulation``): with no intended association
it associates users first, at the UAVs' current positions, then plans; with one, it plans
first and adopts the intended association if every intended link is feasible measured
from the targets (the user within R of its UAV's target, at most l users per UAV), and
otherwise falls back to its own optimal assignment over the same link table.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from netsim.planning.base import Plan, Planner, Snapshot, _ro
from netsim.radio.channel import Channel
from netsim.tolerances import within
from netsim.vehicle.motion import MOVING_MPS, Moves
from netsim.world.buildings import Buildings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class FleetSnapshot:
    """The whole fleet's view at a planning epoch. Arrays are read-only copies.

    Users: positions e_i (m), disk radii r_i = v_i·Δt (m), class, and the UAV serving each
    in the slot that ends now (−1: unserved). UAVs: positions, velocities (m/s: nonzero only
    for a UAV on a trip, :mod:`netsim.vehicle.motion`) and reach from rest (m)."""

    time_s: float
    epoch_s: float
    region_m: tuple[float, float]
    altitude_m: float
    user_height_m: float
    coverage_radius_m: float
    antennas: int
    min_separation_m: float
    urllc_rate_bps: float
    buildings: Buildings = field(repr=False)
    channel: Channel = field(repr=False)
    user_pos: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    user_radius: FloatArray = field(default_factory=lambda: np.zeros(0))
    is_urllc: BoolArray = field(default_factory=lambda: np.zeros(0, bool))
    serving: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    uav_pos: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    uav_reach: FloatArray = field(default_factory=lambda: np.zeros(0))
    max_speed_mps: float = 0.0  # V_max (0: not given); with uav_reach, how far ahead joint looks
    max_accel_mps2: float = math.inf  # a_max (inf: the paper's motion, no trips)
    uav_vel: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))  # (K, 2); empty: at rest
    # (K,): a moving UAV that must brake to rest this slot (at its battery's reserve: it leaves
    # for base once at rest); empty: none
    uav_stopping: BoolArray = field(default_factory=lambda: np.zeros(0, bool))
    move_energy: Callable[[FloatArray, FloatArray], FloatArray] | None = field(default=None, repr=False)
    energy_weight: float = 0.0  # λ [Mbit/J] (see Snapshot)
    # the propulsion energy [J] over the slot of any moves (trips and brakes; None: no model)
    moves_energy: Callable[[Moves], FloatArray] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        k = len(self.uav_pos)
        if len(self.uav_vel) == 0:  # not given: every UAV at rest
            object.__setattr__(self, "uav_vel", np.zeros((k, 2)))
        if len(self.uav_stopping) == 0:
            object.__setattr__(self, "uav_stopping", np.zeros(k, bool))
        if self.uav_vel.shape != (k, 2) or self.uav_stopping.shape != (k,):
            raise ValueError(f"uav_vel and uav_stopping need one row per UAV ({k})")
        names = (
            "user_pos",
            "user_radius",
            "is_urllc",
            "serving",
            "uav_pos",
            "uav_reach",
            "uav_vel",
            "uav_stopping",
        )
        for name in names:
            object.__setattr__(self, name, _ro(getattr(self, name)))

    @property
    def trips(self) -> bool:
        """Whether UAVs fly trips that carry speed from one slot to the next (a_max finite)."""
        return not math.isinf(self.max_accel_mps2)

    def moving(self, uav: int) -> bool:
        return bool(np.hypot(*self.uav_vel[uav]) > MOVING_MPS)

    @property
    def users(self) -> int:
        return len(self.user_pos)

    @property
    def uavs(self) -> int:
        return len(self.uav_pos)

    def uav_snapshot(self, uav: int, users: BoolArray) -> Snapshot:
        """The per-UAV :class:`Snapshot` of ``uav`` planning for the users of the mask."""
        u = users & self.is_urllc
        e = users & ~self.is_urllc
        return Snapshot(
            time_s=self.time_s,
            uav=uav,
            position=self.uav_pos[uav],
            altitude_m=self.altitude_m,
            reach_m=float(self.uav_reach[uav]),
            coverage_radius_m=self.coverage_radius_m,
            epoch_s=self.epoch_s,
            user_height_m=self.user_height_m,
            region_m=self.region_m,
            urllc_rate_bps=self.urllc_rate_bps,
            buildings=self.buildings,
            channel=self.channel,
            urllc_pos=self.user_pos[u],
            urllc_radius=self.user_radius[u],
            urllc_ids=np.flatnonzero(u),
            embb_pos=self.user_pos[e],
            embb_radius=self.user_radius[e],
            embb_ids=np.flatnonzero(e),
            move_energy=self.move_energy,
            energy_weight=self.energy_weight,
        )

    def claims(self) -> IntArray:
        """For each unserved user, the nearest UAV whose reach + R holds it (ties: the lowest
        index), −1 for the others: who may count it under ``planner.include_unserved``."""
        out = np.full(self.users, -1, dtype=np.int64)
        free = np.flatnonzero(self.serving < 0)
        if len(free) == 0 or self.uavs == 0:
            return out
        d = np.hypot(
            self.user_pos[free, None, 0] - self.uav_pos[None, :, 0],
            self.user_pos[free, None, 1] - self.uav_pos[None, :, 1],
        )
        d = np.where(within(d, self.uav_reach[None, :] + self.coverage_radius_m), d, np.inf)
        best = np.argmin(d, axis=1)  # the first of equal minima: the lowest index
        ok = np.isfinite(d[np.arange(len(free)), best])
        out[free[ok]] = best[ok]
        return out


@dataclass(frozen=True)
class FleetPlan:
    """A target per UAV (K, 2), the association intended for the slot (N,; −1 unserved) or
    ``None``, and one per-UAV :class:`Plan` each for the log's diagnostics."""

    targets: FloatArray
    association: IntArray | None
    plans: tuple[Plan, ...]
    planned_users: tuple[tuple[int, ...], ...] = ()  # per UAV, the users it planned for


class FleetPlanner(Protocol):
    """A planner of the whole fleet: ``plan_fleet(snapshot) -> FleetPlan``, no side effects."""

    name: str
    intends: bool  # whether its plans carry an intended association
    all_urllc: bool  # whether it treats every user as URLLC (see Planner.all_urllc)

    def plan_fleet(self, snapshot: FleetSnapshot) -> FleetPlan: ...


class PerUav:
    """A per-UAV planner as a fleet planner: each UAV plans alone for the users it serves
    (and, with ``include_unserved``, the unserved users it claims)."""

    intends = False

    def __init__(self, planner: Planner, include_unserved: bool = False) -> None:
        self.planner = planner
        self.name = planner.name
        self.all_urllc = bool(getattr(planner, "all_urllc", False))  # a planner of older code: False
        self.include_unserved = include_unserved

    def plan_fleet(self, snapshot: FleetSnapshot) -> FleetPlan:
        mine = snapshot.serving
        if self.include_unserved:
            mine = np.where(mine >= 0, mine, snapshot.claims())
        plans: list[Plan] = []
        users: list[tuple[int, ...]] = []
        for j in range(snapshot.uavs):
            snap = snapshot.uav_snapshot(j, mine == j)
            plans.append(self.planner.plan(snap))
            users.append(tuple(int(i) for i in np.concatenate([snap.urllc_ids, snap.embb_ids])))
        targets = np.array([p.target for p in plans], dtype=np.float64).reshape(-1, 2)
        return FleetPlan(targets, None, tuple(plans), tuple(users))
