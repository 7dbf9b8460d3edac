"""Run summary metrics, computed from the records alone (so a log gives the same numbers).

:class:`Summarizer` is a :class:`~netsim.record.Sink`: the engine feeds it while
running, and ``netsim analyze`` can feed it the records read back from a log.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import ClassVar

import numpy as np

from netsim.record.records import (
    EMBB_STATE,
    URLLC_STATES,
    AssociationRecord,
    LinkState,
    MetricsRecord,
    Record,
    UavState,
    UeState,
)

_IN_OUTAGE = {**{s: s != "ok" for s in URLLC_STATES}, EMBB_STATE: False}  # per /ue/state.outage word


@dataclass(frozen=True)
class RunSummary:
    """End-of-run metrics. Throughputs are means over measurement ticks. A metric that is
    undefined for the run (no URLLC user, no user served) is NaN, printed as "—"."""

    simulated_s: float  # measured time: the run less its warm-up
    warmup_s: float  # simulated before the measurement started
    ticks: int
    mean_sum_mbps: float
    mean_urllc_mbps: float
    mean_embb_mbps: float
    urllc_satisfaction: float  # fraction of URLLC user-ticks with LoS and rate >= threshold
    # per URLLC user, then averaged: the fraction of the measured ticks not satisfied, the
    # outage episodes (maximal runs of such ticks) per minute, and over all URLLC users the
    # mean episode length and the longest episode
    urllc_outage_fraction: float
    urllc_outage_episodes_per_min: float
    urllc_outage_mean_episode_s: float
    urllc_longest_outage_s: float
    served_fraction: float  # fraction of user-ticks associated to a UAV
    los_share: float  # fraction of the served user-ticks whose link has LoS
    capacity: float  # antenna slots of the UAVs in service (Σ l), mean over the ticks
    served_per_capacity: float  # users served over those slots
    # per-user mean rates (all users, unserved ticks counted as 0): spread and percentiles
    rate_std_mbps: float
    rate_p5_mbps: float
    rate_p50_mbps: float
    rate_p95_mbps: float
    jain_fairness: float  # over per-user mean throughput, all users
    handovers: int
    distance_flown_m: float  # all UAVs together
    # users served over the epoch's upper bound (K disks of radius R anywhere), ratio of the
    # run's means; -1 when the bound is off (metrics.upper_bound)
    served_bound_fraction: float = -1.0
    min_uav_distance_m: float = -1.0  # the least distance between two UAVs at any tick (-1: one UAV)
    # energy used over the measured time (propulsion + communication, uavs.energy)
    energy_per_uav_kj: float = 0.0  # mean over the UAVs
    energy_total_kj: float = 0.0  # all UAVs together
    energy_per_mbit_j: float = -1.0  # all UAVs' energy over the data delivered (-1: none delivered)

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


# -1: not measured in this run
NOT_MEASURED = frozenset({"served_bound_fraction", "min_uav_distance_m", "energy_per_mbit_j"})

ROWS: tuple[tuple[str, str, str], ...] = (
    ("simulated_s", "measured time", "s"),
    ("warmup_s", "warm-up (not measured)", "s"),
    ("mean_sum_mbps", "sum throughput", "Mbit/s"),
    ("mean_urllc_mbps", "URLLC throughput", "Mbit/s"),
    ("mean_embb_mbps", "eMBB throughput", "Mbit/s"),
    ("urllc_satisfaction", "URLLC satisfaction", "fraction"),
    ("urllc_outage_fraction", "URLLC outage per user", "fraction"),
    ("urllc_outage_episodes_per_min", "URLLC outage episodes per user", "1/min"),
    ("urllc_outage_mean_episode_s", "URLLC outage episode, mean", "s"),
    ("urllc_longest_outage_s", "URLLC outage episode, longest", "s"),
    ("served_fraction", "users served", "fraction"),
    ("los_share", "served links with LoS", "fraction"),
    ("capacity", "antenna slots in service", "count"),
    ("served_per_capacity", "served / antenna slots", "fraction"),
    ("rate_p5_mbps", "user rate, 5th percentile", "Mbit/s"),
    ("rate_p50_mbps", "user rate, median", "Mbit/s"),
    ("rate_p95_mbps", "user rate, 95th percentile", "Mbit/s"),
    ("rate_std_mbps", "user rate, standard deviation", "Mbit/s"),
    ("jain_fairness", "Jain fairness", "index"),
    ("handovers", "handovers", "count"),
    ("distance_flown_m", "UAV distance flown", "m"),
    ("served_bound_fraction", "served / upper bound", "fraction"),
    ("min_uav_distance_m", "least UAV separation", "m"),
    ("energy_per_uav_kj", "energy per UAV", "kJ"),
    ("energy_total_kj", "energy, all UAVs", "kJ"),
    ("energy_per_mbit_j", "energy per delivered Mbit", "J/Mbit"),
)

NAN = float("nan")


def jain(x: np.ndarray) -> float:
    """Jain's index (Σx)² / (n·Σx²); NaN (undefined) for an empty or all-zero vector."""
    s2 = float(np.sum(x * x))
    if len(x) == 0 or s2 == 0.0:
        return NAN
    return float(np.sum(x)) ** 2 / (len(x) * s2)


def ratio(num: float, den: float) -> float:
    """num / den, or NaN when there is nothing to divide by."""
    return num / den if den else NAN


def percentiles(x: np.ndarray, qs: tuple[float, ...]) -> tuple[float, ...]:
    """The qs-th percentiles of x (numpy's linear interpolation); NaN for an empty x."""
    if len(x) == 0:
        return tuple(NAN for _ in qs)
    return tuple(float(v) for v in np.percentile(x, qs))


class Episodes:
    """Per entity, runs of consecutive ticks in a state: how many began, the ticks in it,
    the longest run and the one under way (a run still open at the end counts)."""

    def __init__(self, n: int) -> None:
        self.count = np.zeros(n, dtype=np.int64)
        self.ticks = np.zeros(n, dtype=np.int64)
        self.longest = np.zeros(n, dtype=np.int64)
        self.run = np.zeros(n, dtype=np.int64)

    def step(self, on: np.ndarray) -> None:
        self.count += on & (self.run == 0)
        self.run = np.where(on, self.run + 1, 0)
        self.ticks += on
        np.maximum(self.longest, self.run, out=self.longest)


class Summarizer:
    """Accumulates a :class:`RunSummary` from a stream of records, in O(users) memory."""

    # the topics it reads (a streamed log decodes only these)
    topics: ClassVar[frozenset[str]] = frozenset(
        c.topic for c in (MetricsRecord, UeState, LinkState, AssociationRecord, UavState)
    )

    def __init__(self, tick_s: float, warmup_s: float = 0.0) -> None:
        self.tick_s = tick_s
        self.warmup_s = warmup_s
        self.warmup_ns = round(warmup_s * 1e9)
        self.ticks = 0
        self.sum_bps = 0.0
        self.urllc_bps = 0.0
        self.embb_bps = 0.0
        self.urllc_sat = 0
        self.urllc_user_ticks = 0
        self.served = 0
        self.user_ticks = 0
        self.handovers = 0
        self.per_user: np.ndarray | None = None
        self.is_urllc: np.ndarray | None = None
        self.outage: Episodes | None = None
        self.ue_ticks = 0  # measured ticks of /ue/state (the outage figures' time base)
        self.link_ticks = 0
        self.los_ticks = 0
        self.capacity = 0
        self.last_uav: np.ndarray | None = None
        self.flown = 0.0
        self.bound = 0.0
        self.bound_served = 0
        self.min_sep = np.inf
        self.energy_j = 0.0  # all UAVs, over the measured ticks
        self.uavs = 0

    def emit(self, record: Record) -> None:
        if record.time_ns < self.warmup_ns:  # the warm-up is recorded, never measured
            return
        if isinstance(record, MetricsRecord):
            self.ticks += 1
            self.sum_bps += record.sum_bps
            self.urllc_bps += record.urllc_bps
            self.embb_bps += record.embb_bps
            self.urllc_sat += record.urllc_satisfied
            self.urllc_user_ticks += record.urllc_total
            self.served += record.served
            if record.served_bound >= 0:
                self.bound += record.served_bound
                self.bound_served += record.served
            if record.min_uav_distance_m >= 0:
                self.min_sep = min(self.min_sep, record.min_uav_distance_m)
        elif isinstance(record, UeState):
            if self.per_user is None:
                self.per_user = np.zeros(len(record.id))
                self.is_urllc = np.array([k == "urllc" for k in record.kind], dtype=bool)
                self.outage = Episodes(len(record.id))
            assert self.outage is not None
            self.ue_ticks += 1
            self.outage.step(
                np.fromiter(map(_IN_OUTAGE.__getitem__, record.outage), bool, len(record.outage))
            )
            self.user_ticks += len(record.id)
        elif isinstance(record, LinkState):
            if self.per_user is not None and len(record.ue):
                np.add.at(self.per_user, record.ue, record.rate_bps)
            self.link_ticks += len(record.ue)
            self.los_ticks += int(np.count_nonzero(record.los))
        elif isinstance(record, AssociationRecord):
            self.handovers += record.handovers
        elif isinstance(record, UavState):
            xy = np.column_stack([record.x, record.y])
            if self.last_uav is not None:
                self.flown += float(np.sum(np.hypot(*(xy - self.last_uav).T)))
            self.last_uav = xy
            self.energy_j += float(np.sum(record.power_w)) * self.tick_s  # the tick it stands for
            self.uavs = len(record.id)
            self.capacity += int(
                sum(c for c, m in zip(record.capacity.tolist(), record.mode, strict=True) if m == "air")
            )

    def epoch_done(self, time_ns: int) -> None:
        pass

    def close(self) -> None:
        pass

    def summary(self) -> RunSummary:
        n = max(self.ticks, 1)
        per_user = (self.per_user if self.per_user is not None else np.zeros(0)) / n
        delivered = self.sum_bps * self.tick_s / 1e6  # Mbit over the measured ticks
        urllc = self.is_urllc if self.is_urllc is not None else np.zeros(0, dtype=bool)
        out = self.outage if self.outage is not None else Episodes(0)
        n_urllc = int(np.count_nonzero(urllc))
        minutes = self.ue_ticks * self.tick_s / 60.0
        episodes = int(out.count[urllc].sum())
        p5, p50, p95 = percentiles(per_user / 1e6, (5.0, 50.0, 95.0))
        return RunSummary(
            simulated_s=self.ticks * self.tick_s,
            warmup_s=self.warmup_s,
            ticks=self.ticks,
            mean_sum_mbps=self.sum_bps / n / 1e6,
            mean_urllc_mbps=self.urllc_bps / n / 1e6,
            mean_embb_mbps=self.embb_bps / n / 1e6,
            urllc_satisfaction=ratio(self.urllc_sat, self.urllc_user_ticks),
            urllc_outage_fraction=(
                float(np.mean(out.ticks[urllc] / self.ue_ticks)) if n_urllc and self.ue_ticks else NAN
            ),
            urllc_outage_episodes_per_min=ratio(episodes / max(n_urllc, 1), minutes) if n_urllc else NAN,
            urllc_outage_mean_episode_s=ratio(float(out.ticks[urllc].sum()) * self.tick_s, episodes),
            urllc_longest_outage_s=(
                float(out.longest[urllc].max()) * self.tick_s if n_urllc and self.ue_ticks else NAN
            ),
            served_fraction=ratio(self.served, self.user_ticks),
            los_share=ratio(self.los_ticks, self.link_ticks),
            capacity=self.capacity / self.ticks if self.ticks else NAN,
            served_per_capacity=ratio(self.served, self.capacity),
            rate_std_mbps=float(np.std(per_user / 1e6)) if len(per_user) else NAN,
            rate_p5_mbps=p5,
            rate_p50_mbps=p50,
            rate_p95_mbps=p95,
            jain_fairness=jain(per_user),
            handovers=self.handovers,
            distance_flown_m=self.flown,
            served_bound_fraction=self.bound_served / self.bound if self.bound > 0 else -1.0,
            min_uav_distance_m=float(self.min_sep) if np.isfinite(self.min_sep) else -1.0,
            energy_per_uav_kj=self.energy_j / 1e3 / self.uavs if self.uavs else 0.0,
            energy_total_kj=self.energy_j / 1e3,
            energy_per_mbit_j=self.energy_j / delivered if delivered > 0 else -1.0,
        )
