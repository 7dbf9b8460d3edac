"""Per-user, per-class and per-UAV tables of a run, from its records alone (``netsim analyze``).

Every figure is over the measured ticks (the warm-up left out). A user's rate at a tick is its
link's rate, 0 when it is unserved; its 5th-percentile rate is over its own ticks. A URLLC
user is in exactly one state per tick (``/ue/state.outage``): ``ok``, ``unserved``, ``nlos``,
``rate``; an outage episode is a maximal run of ticks not ``ok``. Handovers are a user's
changes from one serving UAV to another at an epoch (as ``/association.handovers`` counts
them). A UAV's planner time is the sum of its ``/plan.wall_time_s`` over the measured epochs.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from netsim.analysis.summary import NAN, Episodes, percentiles, ratio
from netsim.record.records import (
    EMBB_STATE,
    URLLC_STATES,
    AssociationRecord,
    LinkState,
    PlanRecord,
    Record,
    UavState,
    UeState,
)

STATE_CODE = {s: k for k, s in enumerate(URLLC_STATES)}  # ok 0, unserved 1, nlos 2, rate 3
_CODE_OF = {**STATE_CODE, EMBB_STATE: -1}


@dataclass(frozen=True)
class Breakdown:
    """Columns of equal length per table: ``users`` (one row per user), ``classes`` (one row
    per class: urllc, embb, all) and ``uavs`` (one row per UAV)."""

    users: dict[str, np.ndarray]
    classes: dict[str, np.ndarray]
    uavs: dict[str, np.ndarray]

    def as_json(self) -> dict[str, list[dict[str, Any]]]:
        """Each table as a list of rows; NaN (undefined) as None."""

        def rows(table: dict[str, np.ndarray]) -> list[dict[str, Any]]:
            keys = list(table)
            n = len(table[keys[0]]) if keys else 0
            cols = [table[k].tolist() for k in keys]
            return [
                {
                    k: (None if isinstance(c[i], float) and c[i] != c[i] else c[i])
                    for k, c in zip(keys, cols, strict=True)
                }
                for i in range(n)
            ]

        return {"classes": rows(self.classes), "uavs": rows(self.uavs), "users": rows(self.users)}


class BreakdownBuilder:
    """Accumulates a :class:`Breakdown` from a run's records, in emission order. It keeps
    three small numbers per user per measured tick (the 5th-percentile rates need them all):
    6 bytes, 144 MB for 20,000 users over 600 s at 0.5 s ticks."""

    # the topics it reads (a streamed log decodes only these)
    topics: ClassVar[frozenset[str]] = frozenset(
        c.topic for c in (AssociationRecord, UeState, LinkState, UavState, PlanRecord)
    )

    def __init__(self, tick_s: float, warmup_s: float = 0.0) -> None:
        self.tick_s = tick_s
        self.warmup_ns = round(warmup_s * 1e9)
        self.kind: tuple[str, ...] = ()
        self.states: list[np.ndarray] = []  # per tick, per user: URLLC state code, -1 eMBB
        self.rates: list[np.ndarray] = []  # per tick, per user (0 unserved)
        self.los: list[np.ndarray] = []  # per tick, per user: 1 LoS, 0 NLoS, -1 unserved
        self.handovers: np.ndarray | None = None
        self.previous: np.ndarray | None = None
        self.uav_served: list[np.ndarray] = []
        self.uav_capacity: np.ndarray | None = None
        self.uav_last: np.ndarray | None = None
        self.uav_flown: np.ndarray | None = None
        self.uav_plan_s: np.ndarray | None = None
        self.uav_epochs = 0
        self.n = 0

    def emit(self, rec: Record) -> None:
        if isinstance(rec, AssociationRecord):  # handovers count from the first epoch on
            self._associate(rec)
        if isinstance(rec, UeState):  # who the users are, even if no tick is measured
            self.n = len(rec.id)
            self.kind = rec.kind
        if rec.time_ns < self.warmup_ns:
            return
        if isinstance(rec, UeState):
            self.states.append(np.fromiter(map(_CODE_OF.__getitem__, rec.outage), np.int8, len(rec.outage)))
        elif isinstance(rec, LinkState):
            rate = np.zeros(self.n)
            los = np.full(self.n, -1, dtype=np.int8)
            rate[rec.ue] = rec.rate_bps
            los[rec.ue] = rec.los
            self.rates.append(rate.astype(np.float32))
            self.los.append(los)
        elif isinstance(rec, UavState):
            xy = np.column_stack([rec.x, rec.y])
            if self.uav_last is None or self.uav_flown is None:
                self.uav_flown = np.zeros(len(rec.id))
            else:
                self.uav_flown += np.hypot(*(xy - self.uav_last).T)
            self.uav_last = xy
            self.uav_capacity = rec.capacity
            self.uav_served.append(rec.served.copy())
        elif isinstance(rec, PlanRecord):
            if self.uav_plan_s is None:
                self.uav_plan_s = np.zeros(len(rec.uav))
            self.uav_plan_s[rec.uav] += rec.wall_time_s
            self.uav_epochs += 1

    def _associate(self, rec: AssociationRecord) -> None:
        if self.handovers is None:
            self.handovers = np.zeros(len(rec.ue), dtype=np.int64)
        cur = rec.uav
        if self.previous is not None and rec.time_ns >= self.warmup_ns:
            self.handovers += (self.previous >= 0) & (cur >= 0) & (self.previous != cur)
        self.previous = cur.copy()

    def epoch_done(self, time_ns: int) -> None:
        pass

    def close(self) -> None:
        pass

    def result(self) -> Breakdown:
        n, ticks = self.n, len(self.rates)
        states = np.vstack(self.states[:ticks]) if ticks else np.zeros((0, n), np.int8)
        rates = np.vstack(self.rates) if ticks else np.zeros((0, n), np.float32)
        los = np.vstack(self.los) if ticks else np.zeros((0, n), np.int8)
        urllc = np.array([k == "urllc" for k in self.kind], dtype=bool)
        users = _user_table(n, urllc, states, rates.astype(np.float64), los, self.tick_s)
        handovers = self.handovers if self.handovers is not None else np.zeros(n, np.int64)
        users["handovers"] = handovers
        classes = _class_table(users, urllc, self.tick_s)
        return Breakdown(users, classes, self._uav_table(ticks))

    def _uav_table(self, ticks: int) -> dict[str, np.ndarray]:
        if not self.uav_served or self.uav_capacity is None:
            return {}
        served = np.vstack(self.uav_served).astype(np.float64)  # (ticks, K)
        cap = self.uav_capacity.astype(np.float64)
        k = served.shape[1]
        plan = self.uav_plan_s if self.uav_plan_s is not None else np.zeros(k)
        return {
            "uav": np.arange(k),
            "capacity": self.uav_capacity.copy(),
            "served_mean": served.mean(axis=0),
            "load_mean": served.mean(axis=0) / np.where(cap > 0, cap, np.nan),
            "served_peak": served.max(axis=0).astype(np.int64),
            "full_share": (served >= cap[None, :]).mean(axis=0),
            "flown_m": self.uav_flown if self.uav_flown is not None else np.zeros(k),
            "planner_s": plan,
            "planner_ms_per_epoch": plan / max(self.uav_epochs, 1) * 1e3,
        }


def _user_table(
    n: int, urllc: np.ndarray, states: np.ndarray, rates: np.ndarray, los: np.ndarray, tick_s: float
) -> dict[str, np.ndarray]:
    ticks = len(rates)
    served = los >= 0
    out: dict[str, np.ndarray] = {
        "ue": np.arange(n),
        "kind": np.where(urllc, "urllc", "embb"),
        "served_share": served.mean(axis=0) if ticks else np.full(n, NAN),
    }
    for name, code in STATE_CODE.items():  # URLLC users only; NaN for eMBB
        share = (states == code).mean(axis=0) if ticks else np.full(n, NAN)
        out[f"{name}_share"] = np.where(urllc, share, NAN)
    served_ticks = served.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        out["los_share"] = np.where(served_ticks > 0, (los == 1).sum(axis=0) / served_ticks, NAN)
    out["rate_mean_mbps"] = rates.mean(axis=0) / 1e6 if ticks else np.full(n, NAN)
    out["rate_p5_mbps"] = np.percentile(rates, 5.0, axis=0) / 1e6 if ticks else np.full(n, NAN)
    ep = Episodes(n)
    for row in states:
        ep.step((row != STATE_CODE["ok"]) & (row >= 0))
    out["outage_episodes"] = np.where(urllc, ep.count, 0)
    out["longest_outage_s"] = np.where(urllc, ep.longest * tick_s, NAN)
    return out


def _class_table(users: dict[str, np.ndarray], urllc: np.ndarray, tick_s: float) -> dict[str, np.ndarray]:
    rows: dict[str, list[Any]] = {"class": [], "users": []}
    cols = ("ok_share", "unserved_share", "nlos_share", "rate_share")

    def add(name: str, key: str, value: Any) -> None:
        rows.setdefault(key, []).append(value)

    for name, sel in (("urllc", urllc), ("embb", ~urllc), ("all", np.ones(len(urllc), bool))):
        rows["class"].append(name)
        rows["users"].append(int(sel.sum()))
        m = int(sel.sum())
        for c in cols:
            add(name, c, _mean(users[c][sel]) if name == "urllc" else NAN)
        add(name, "served_share", _mean(users["served_share"][sel]))
        add(name, "los_share", _nanmean(users["los_share"][sel]))
        rate = users["rate_mean_mbps"][sel]
        add(name, "rate_mean_mbps", _mean(rate))
        add(name, "rate_p5_user_mbps", percentiles(rate[~np.isnan(rate)], (5.0,))[0])
        add(name, "rate_p5_mbps", _mean(users["rate_p5_mbps"][sel]))
        add(name, "handovers_per_user", ratio(float(users["handovers"][sel].sum()), m))
        if name != "urllc":  # URLLC figures: on the URLLC row only
            add(name, "outage_episodes_per_user", NAN)
            add(name, "longest_outage_s", NAN)
        else:
            u = sel & urllc
            add(
                name,
                "outage_episodes_per_user",
                ratio(float(users["outage_episodes"][u].sum()), int(u.sum())),
            )
            longest = users["longest_outage_s"][u]
            add(name, "longest_outage_s", float(longest.max()) if len(longest) else NAN)
    return {k: np.array(v) for k, v in rows.items()}


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if len(x) else NAN


def _nanmean(x: np.ndarray) -> float:
    x = x[~np.isnan(x)]
    return float(np.mean(x)) if len(x) else NAN


def breakdown(records: Iterable[Record], tick_s: float, warmup_s: float) -> Breakdown:
    b = BreakdownBuilder(tick_s, warmup_s)
    for rec in records:
        b.emit(rec)
    return b.result()
