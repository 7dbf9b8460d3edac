"""Typed records of a run: one record per topic per tick (or epoch), holding arrays.

Each record class names its log topic. Field names and units are the public
log format (``docs/log-format.md``): metres, m/s, seconds, bit/s, dB.
``time_ns`` is simulation time in nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Record:
    topic: ClassVar[str] = ""
    time_ns: int

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class BuildingsRecord(Record):
    topic: ClassVar[str] = "/world/buildings"
    boxes: FloatArray  # (B, 6): xmin, ymin, zmin, xmax, ymax, zmax (polygons: their bounds)
    footprints: tuple[FloatArray, ...]  # per building, its (m, 2) footprint, counter-clockwise
    # per building, its holes (courtyards), each a (k, 2) clockwise ring; () for most
    holes: tuple[tuple[FloatArray, ...], ...] = ()


@dataclass(frozen=True)
class UeState(Record):
    topic: ClassVar[str] = "/ue/state"
    id: IntArray
    kind: tuple[str, ...]  # "urllc" | "embb"
    x: FloatArray
    y: FloatArray
    z: FloatArray
    vx: FloatArray
    vy: FloatArray
    # each URLLC user's state at this tick (URLLC_STATES: "ok", "unserved", "nlos", "rate");
    # "embb" for an eMBB user
    outage: tuple[str, ...]


# A URLLC user is in exactly one of these at every tick (docs/log-format.md):
# ok: served, LoS and rate >= R_req; unserved: no UAV in range or no antenna left;
# nlos: served over a blocked link; rate: served with LoS, but below R_req (fading, distance)
URLLC_STATES: tuple[str, ...] = ("ok", "unserved", "nlos", "rate")
EMBB_STATE = "embb"


def outage_states(
    is_urllc: BoolArray, link_ue: IntArray, link_los: BoolArray, link_ok: BoolArray
) -> tuple[str, ...]:
    """Every user's state at a tick, from the tick's links (one per served user): see
    :data:`URLLC_STATES`. ``link_ok`` is the link's URLLC test (LoS and rate >= R_req)."""
    code = np.where(is_urllc, 1, 4)  # 1 unserved, or 4: eMBB
    served = link_ue[is_urllc[link_ue]]
    mask = is_urllc[link_ue]
    code[served] = np.where(link_ok[mask], 0, np.where(link_los[mask], 3, 2))
    names = (*URLLC_STATES, EMBB_STATE)
    return tuple(names[c] for c in code.tolist())


@dataclass(frozen=True)
class UavState(Record):
    topic: ClassVar[str] = "/uav/state"
    id: IntArray
    x: FloatArray
    y: FloatArray
    z: FloatArray
    vx: FloatArray
    vy: FloatArray
    target_x: FloatArray
    target_y: FloatArray
    capacity: IntArray  # antennas l
    served: IntArray  # users associated now
    power_w: FloatArray  # mean power over [t, t + tick): propulsion (uavs.energy) + communication
    energy_j: FloatArray  # energy used from the start of the run to t + tick
    battery_fraction: FloatArray  # state of charge at t + tick (1 with no battery: uavs.battery_wh = inf)
    # "air" (in service) | "returning" (to uavs.base) | "landed" | "lost" (battery ran out aloft)
    # | "outbound" (a fresh battery, flying back to its post)
    mode: tuple[str, ...]


@dataclass(frozen=True)
class UavEvent(Record):
    """What happened to UAVs at t (only at instants where something did): "return" (reached
    its reserve, leaves for uavs.base), "land", "takeoff" (a fresh battery, leaves for the post
    it left), "on_station" (back at its post, in service again), "depleted" (ran out aloft:
    lost)."""

    topic: ClassVar[str] = "/uav/event"
    uav: IntArray
    event: tuple[str, ...]
    battery_fraction: FloatArray  # state of charge at the event


@dataclass(frozen=True)
class LinkState(Record):
    topic: ClassVar[str] = "/link/state"
    ue: IntArray
    uav: IntArray
    los: BoolArray
    distance_m: FloatArray  # 3-D
    snr_db: FloatArray  # instantaneous, with fading (and shadowing)
    rate_bps: FloatArray
    urllc_ok: BoolArray  # URLLC user with LoS and rate >= threshold (False for eMBB)
    shadowing_db: FloatArray  # log-normal shadowing ξ [dB] of the link (a loss; 0 when off)
    fading_db: FloatArray  # 10·log10 |g|², the small-scale fading power gain [dB]


@dataclass(frozen=True)
class LinkCandidates(Record):
    """Every (user, UAV) pair within R at an epoch, the UAVs where they are: the links the
    association chose from (only with ``log.candidate_links = true``)."""

    topic: ClassVar[str] = "/link/candidates"
    ue: IntArray
    uav: IntArray
    los: BoolArray
    distance_m: FloatArray  # 3-D
    snr_db: FloatArray  # mean SNR: path loss only, no shadowing, no fading


@dataclass(frozen=True)
class AssociationRecord(Record):
    topic: ClassVar[str] = "/association"
    ue: IntArray
    uav: IntArray  # -1: unserved
    handovers: int  # users that changed UAV at this epoch
    intent: int = 0  # 0: the engine's own assignment; 1: the plan's intended one; 2: infeasible, own


@dataclass(frozen=True)
class PlanRecord(Record):
    topic: ClassVar[str] = "/plan"
    uav: IntArray
    target_x: FloatArray
    target_y: FloatArray
    stage: tuple[str, ...]
    reach_cells: IntArray  # |A|
    zone_size: IntArray  # |Z|
    best_size: IntArray  # |Z_u|
    urllc_covered: tuple[tuple[int, ...], ...]
    embb_throughput_bps: FloatArray  # T(z*)
    candidates: tuple[FloatArray, ...]  # (k, 2) cells per UAV
    wall_time_s: FloatArray  # the only field that is not deterministic
    planned_users: tuple[tuple[int, ...], ...] = ()  # per UAV, the users its plan is for (joint: intended)


@dataclass(frozen=True)
class MetricsRecord(Record):
    topic: ClassVar[str] = "/metrics"
    sum_bps: float
    urllc_bps: float
    embb_bps: float
    urllc_satisfied: int
    urllc_total: int
    served: int
    min_uav_distance_m: float = -1.0  # least horizontal distance between two UAVs now (-1: one UAV)
    served_bound: float = -1.0  # the epoch's upper bound on users served (-1: metrics.upper_bound off)


ALL_RECORDS: tuple[type[Record], ...] = (
    BuildingsRecord,
    UeState,
    UavState,
    UavEvent,
    LinkState,
    LinkCandidates,
    AssociationRecord,
    PlanRecord,
    MetricsRecord,
)
