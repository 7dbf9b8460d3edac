"""The SimPy event loop: mobility ticks, association and planning epochs, measurement ticks.

Time inside the loop is an integer number of milliseconds. The order of the
events at one instant is explicit: each process waits on events scheduled
with a *phase* as their SimPy priority, and the queue sorts by (time, phase),
so at every instant:

1. ``MOVE``       users and UAVs advance to ``t`` (UAVs along their move's speed profile,
                  :mod:`netsim.vehicle.motion`); a returning UAV that has arrived lands,
                  an outbound one back at its post is in service again; at an epoch, a
                  UAV at its battery reserve leaves for ``uavs.base``, a landed one whose
                  swap is done takes off for its post, and users draw their velocity for
                  the next slot (held for the whole slot);
2. ``ASSOCIATE``  (epochs) users are assigned to UAVs under the antenna cap, at the UAVs'
                  current positions (planners that leave association to the engine);
3. ``PLAN``       (epochs) the fleet planner picks every in-service UAV's target (the
                  per-UAV planners: each UAV for the users it serves); each gets the slot's
                  rest-to-rest move toward it, or with a_max finite its trip to its plan's
                  goal, carrying its speed, or its brake (``Simulation.trips``);
4. ``ADOPT``      (epochs, planners that intend an association: ``joint``) the plan's
                  association is adopted if every intended link is feasible measured from
                  the targets, else the engine's own optimal assignment over those links;
                  under ``association.admission = "planned"`` (any planner) each UAV then
                  admits only the users its plan guarantees (``Simulation.admit``);
5. ``COLLECT``    (epochs) the epoch's plans are recorded;
6. ``MEASURE``    (every tick) links are evaluated with fading and every state recorded,
                  each UAV charged the energy of the coming tick (``tick_energy``), and
                  one that cannot pay it is lost.

Ticks are at ``k·tick`` for ``0 ≤ k < duration/tick``; each measurement stands
for the interval ``[t, t + tick)``. Random numbers are named, not consumed
(:mod:`netsim.rng`): shadowing by (user, UAV, epoch), fading by (user, UAV,
tick), so runs of one seed under two planners share them link by link. The
first ``scenario.warmup_s`` are run and recorded like the rest but left out of
the summary.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, assert_never, cast

import numpy as np
import simpy
from numpy.typing import NDArray

from netsim import kernels
from netsim.analysis.summary import RunSummary, Summarizer
from netsim.association import LinkTable, associate, count_handovers
from netsim.engine.build import World, build_world
from netsim.planning import (
    FleetPlan,
    FleetPlanner,
    FleetSnapshot,
    PerUav,
    Plan,
    Planner,
    Snapshot,
    make_fleet_planner,
)
from netsim.planning.bound import served_bound
from netsim.planning.common import coverage_at
from netsim.record.records import (
    AssociationRecord,
    BuildingsRecord,
    LinkCandidates,
    LinkState,
    MetricsRecord,
    PlanRecord,
    UavEvent,
    UavState,
    UeState,
    outage_states,
)
from netsim.record.sink import Sink, TeeSink
from netsim.tolerances import within
from netsim.vehicle import Moves, SlotEnergy, direct_moves, hold, propulsion, slot_moves, slot_reach
from netsim.vehicle.motion import MOVING_MPS, brake_moves, merge, trip_moves
from netsim.world.los import line_of_sight
from netsim.world.traces import TraceMobility

FloatArray = NDArray[np.float64]
MS_TO_NS = 1_000_000


class Mode(IntEnum):
    """A UAV's state of service (logged by name on ``/uav/state.mode``)."""

    AIR = 0  # in service: planned, associated
    RETURNING = 1  # at its reserve, flying to uavs.base
    LANDED = 2  # at the base (a swap under way, or for good)
    LOST = 3  # its battery ran out aloft
    OUTBOUND = 4  # a fresh battery, flying back to the post it left


MODE_NAMES = tuple(m.name.lower() for m in Mode)
AIRBORNE = np.array([Mode.AIR, Mode.RETURNING, Mode.OUTBOUND])  # drawing power


class Phase(IntEnum):
    """Order of events at one instant (SimPy priority; lower runs first)."""

    MOVE = 1
    ASSOCIATE = 2
    PLAN = 3
    ADOPT = 4
    COLLECT = 5
    MEASURE = 6


def at(env: simpy.Environment, t_ms: int, phase: Phase) -> simpy.Event:
    """An event that fires at absolute time ``t_ms`` in the given phase."""
    ev = simpy.Event(env)
    ev._ok = True
    ev._value = None
    env.schedule(ev, priority=phase, delay=t_ms - int(env.now))  # type: ignore[arg-type]
    return ev


@dataclass
class State:
    """Mutable state of a running simulation (owned by the engine, never by planners)."""

    ue_pos: FloatArray
    ue_vel: FloatArray
    uav_pos: FloatArray
    uav_vel: FloatArray
    uav_target: FloatArray
    serving: NDArray[np.int64]
    shadow_z: FloatArray  # standard normal of each user's serving link this epoch (0 if unserved)
    epoch_pos: FloatArray  # user positions at the last epoch (for radius_source = "last")
    last_disp: FloatArray  # user displacement over the last slot [m] (NaN before the first)
    uav_energy: FloatArray  # energy each UAV has used so far [J]
    moves: Moves  # each UAV's current move (its speed profile; netsim.vehicle.motion)
    mode: NDArray[np.int64]  # Mode per UAV
    charge_j: FloatArray  # energy drawn from each UAV's battery since it was last charged [J]
    takeoff_ms: FloatArray  # when a landed UAV takes off again (inf: never)
    post: FloatArray  # where each UAV left service for the base (its post, to fly back to)
    plans: list[Plan | None] = field(default_factory=list)
    fleet_plan: FleetPlan | None = None
    bound: float = -1.0  # the epoch's upper bound on users served (-1: not computed)
    events: list[tuple[int, str, int]] = field(default_factory=list)  # (t_ms, phase, uav) trace


@dataclass(frozen=True)
class RunResult:
    summary: RunSummary
    wall_s: float
    planner: str


class Simulation:
    """A scenario built and ready to run. ``run()`` drives the SimPy loop to the end."""

    def __init__(
        self,
        world: World,
        sink: Sink,
        planner: Planner | FleetPlanner | None = None,
        on_tick: Callable[[float], None] | None = None,
        trace: bool = False,
        record_timing: bool = True,
    ) -> None:
        sc = world.config
        self.world = world
        self.sc = sc
        self.planner: FleetPlanner
        if planner is None:
            self.planner = make_fleet_planner(sc.planner)
        elif isinstance(planner, PerUav) or hasattr(planner, "plan_fleet"):
            self.planner = cast(FleetPlanner, planner)
        else:  # a per-UAV planner: each UAV plans alone
            self.planner = PerUav(cast(Planner, planner), sc.planner.include_unserved)
        self.summarizer = Summarizer(sc.scenario.tick_s, sc.scenario.warmup_s)
        self.sink = TeeSink([sink, self.summarizer])
        self.on_tick = on_tick
        self.trace = trace
        self.record_timing = record_timing
        self.tick_ms = round(sc.scenario.tick_s * 1000)
        self.epoch_ms = round(sc.scenario.epoch_s * 1000)
        self.duration_ms = round(sc.scenario.duration_s * 1000)
        n, k = sc.users.count, sc.uavs.count
        self.state = State(
            ue_pos=world.ue_pos.copy(),
            ue_vel=np.zeros((n, 2)),
            uav_pos=world.uav_pos.copy(),
            uav_vel=np.zeros((k, 2)),
            uav_target=world.uav_pos.copy(),
            serving=np.full(n, -1, dtype=np.int64),
            shadow_z=np.zeros(n),
            epoch_pos=world.ue_pos.copy(),
            last_disp=np.full(n, np.nan),
            uav_energy=np.zeros(k),
            moves=hold(world.uav_pos, 0.0),
            mode=np.full(k, int(Mode.AIR), dtype=np.int64),
            charge_j=np.zeros(k),
            takeoff_ms=np.full(k, np.inf),
            post=world.uav_pos.copy(),
            plans=[None] * k,
        )
        self.propulsion = propulsion(sc.uavs.energy)
        v = sc.uavs
        self.capacity_j = v.battery_wh * 3600.0
        self.reach_m = slot_reach(v.max_speed_mps, v.max_accel_mps2, sc.scenario.epoch_s)
        best = self.propulsion.best_range_speed_mps() if self.propulsion is not None else v.max_speed_mps
        self.return_mps = min(best, v.max_speed_mps)
        self.slot_energy = (
            SlotEnergy(self.propulsion, sc.scenario.epoch_s, v.max_speed_mps, v.max_accel_mps2)
            if self.propulsion is not None
            else None
        )
        self.kinds = tuple("urllc" if u else "embb" for u in world.is_urllc)
        self.env = simpy.Environment()

    # -- helpers -----------------------------------------------------------------------------
    def _ticks(self, phase: Phase, every_ms: int) -> Generator[simpy.Event, Any, None]:
        """Yield-able events at 0, every_ms, 2·every_ms, ... < duration, in ``phase``."""
        t = 0
        while t < self.duration_ms:
            yield at(self.env, t, phase)
            t += every_ms

    def _mark(self, phase: str, uav: int = -1) -> None:
        if self.trace:
            self.state.events.append((int(self.env.now), phase, uav))

    def _uav_xyz(self) -> FloatArray:
        alt = np.full(len(self.state.uav_pos), self.sc.uavs.altitude_m)
        return np.column_stack([self.state.uav_pos, alt])

    def _ue_xyz(self, idx: NDArray[np.int64] | slice = slice(None)) -> FloatArray:
        p = self.state.ue_pos[idx]
        return np.column_stack([p, np.full(len(p), self.sc.users.height_m)])

    # -- processes -----------------------------------------------------------------------------
    def mobility_process(self) -> Generator[simpy.Event, Any, None]:
        st, w = self.state, self.world
        dt = self.tick_ms / 1000.0
        size = np.array(self.sc.region.size_m)
        trace = w.mobility if isinstance(w.mobility, TraceMobility) else None
        for ev in self._ticks(Phase.MOVE, self.tick_ms):
            yield ev
            self._mark("move")
            now = int(self.env.now)
            if now > 0:
                if trace is None:
                    st.ue_pos = np.clip(st.ue_pos + st.ue_vel * dt, 0.0, size)
                st.uav_pos = st.moves.position(now / 1000.0)
                st.uav_vel = st.moves.velocity(now / 1000.0)
            if trace is not None:  # positions from the trace; the velocity is the tick's mean
                st.ue_pos = trace.at(now / 1000.0)
                st.ue_vel = (trace.ahead(now / 1000.0 + dt) - st.ue_pos) / dt
            self.battery(now)
            if now % self.epoch_ms == 0:
                k = now // self.epoch_ms
                if k > 0:
                    st.last_disp = np.hypot(*(st.ue_pos - st.epoch_pos).T)
                st.epoch_pos = st.ue_pos.copy()
                if trace is None:
                    st.ue_vel = w.mobility.step(st.ue_pos, self.sc.scenario.epoch_s, w.draws, k)

    def battery(self, now: int) -> None:
        """Landings and arrivals on station (any tick), returns at the reserve and take-offs
        after a swap (epochs); each an event on ``/uav/event``."""
        st, v = self.state, self.sc.uavs
        t = now / 1000.0
        events: list[tuple[int, str, float]] = []  # (UAV, event, state of charge then)
        end = st.moves.t0 + st.moves.duration
        there = (st.mode == Mode.OUTBOUND) & (t >= end - 1e-9)
        if np.any(there):
            st.mode[there] = Mode.AIR
            events += self.named(there, "on_station")
        landed = (st.mode == Mode.RETURNING) & (t >= end - 1e-9)
        if np.any(landed):
            st.mode[landed] = Mode.LANDED
            st.takeoff_ms[landed] = now + v.swap_s * 1000.0
            base = np.broadcast_to(np.asarray(v.base, np.float64), st.uav_pos.shape)
            st.uav_pos = np.where(landed[:, None], base, st.uav_pos)
            st.uav_vel[landed] = 0.0
            st.moves = merge(st.moves, hold(st.uav_pos, t), landed)
            events += self.named(landed, "land")
        if now % self.epoch_ms == 0 and math.isfinite(self.capacity_j):
            low = (st.mode == Mode.AIR) & (st.charge_j >= (1.0 - v.reserve_fraction) * self.capacity_j)
            low &= ~self.moving()  # a moving UAV brakes first (:meth:`stopping`)
            if np.any(low):
                base = np.broadcast_to(np.asarray(v.base, np.float64), st.uav_pos.shape)
                home = direct_moves(st.uav_pos, base, t, self.return_mps, v.max_accel_mps2)
                st.moves = merge(st.moves, home, low)
                st.post[low] = st.uav_pos[low]
                st.mode[low] = Mode.RETURNING
                st.uav_target[low] = base[low]
                events += self.named(low, "return")
            up = (st.mode == Mode.LANDED) & (now >= st.takeoff_ms)
            if np.any(up):
                events += self.named(up, "takeoff", charged=True)
                back = direct_moves(st.uav_pos, st.post, t, self.return_mps, v.max_accel_mps2)
                st.moves = merge(st.moves, back, up)
                st.mode[up] = Mode.OUTBOUND
                st.uav_target[up] = st.post[up]
                st.charge_j[up] = 0.0
                st.takeoff_ms[up] = np.inf
        self.emit_events(now, events)

    def named(
        self, which: NDArray[np.bool_], event: str, charged: bool = False
    ) -> list[tuple[int, str, float]]:
        """(UAV, event, its state of charge now, or 1 for a fresh battery) for the UAVs of a mask."""
        frac = self.battery_fraction()
        return [(int(j), event, 1.0 if charged else float(frac[j])) for j in np.flatnonzero(which)]

    def emit_events(self, now: int, events: list[tuple[int, str, float]]) -> None:
        if events:
            uav = np.array([j for j, _, _ in events], dtype=np.int64)
            name = tuple(e for _, e, _ in events)
            frac = np.array([f for _, _, f in events])
            self.sink.emit(UavEvent(now * MS_TO_NS, uav, name, frac))

    def battery_fraction(self) -> FloatArray:
        """Each UAV's state of charge (1 with no battery)."""
        if not math.isfinite(self.capacity_j):
            return np.ones(len(self.state.charge_j))
        return np.asarray(np.maximum(1.0 - self.state.charge_j / self.capacity_j, 0.0))

    def association_process(self) -> Generator[simpy.Event, Any, None]:
        st, sc = self.state, self.sc
        intends = self.planner.intends
        planned = sc.association.admission == "planned"
        for ev in self._ticks(Phase.ADOPT if intends else Phase.ASSOCIATE, self.epoch_ms):
            yield ev
            self._mark("associate")
            if sc.metrics.upper_bound:
                in_service = int(np.count_nonzero(st.mode == Mode.AIR))
                st.bound = float(
                    served_bound(st.ue_pos, in_service, sc.uavs.antennas, sc.uavs.coverage_radius_m)
                )
            intent = 0
            if intends and st.fleet_plan is not None and st.fleet_plan.association is not None:
                links = self.link_table(st.uav_target)
                new = st.fleet_plan.association.astype(np.int64)
                intent = 1
                if not self.feasible(links, new):
                    new = self.own_association(links)
                    intent = 2
            else:
                links = self.link_table()
                new = self.own_association(links)
            previous = st.serving
            if planned:
                if not intends:  # this epoch's plans are made for ``new``: admit once they are
                    st.serving = new
                    yield at(self.env, int(self.env.now), Phase.ADOPT)
                    self._mark("admit")
                new = self.admit(links, new)
            handovers = count_handovers(previous, new)
            st.serving = new
            # shadowing: one draw per (user, serving UAV, epoch), whoever else is served
            ue = np.flatnonzero(new >= 0)
            st.shadow_z = np.zeros(len(new))
            epoch = int(self.env.now) // self.epoch_ms
            st.shadow_z[ue] = self.world.draws.normal("shadowing", ue, time=epoch, sub=new[ue])[:, 0]
            n = len(new)
            self.sink.emit(
                AssociationRecord(int(self.env.now) * MS_TO_NS, np.arange(n), new.copy(), handovers, intent)
            )

    def own_association(self, links: LinkTable) -> NDArray[np.int64]:
        sc = self.sc
        return associate(
            links, self.world.is_urllc, sc.uavs.antennas, self.state.serving, sc.association.stickiness
        )

    def admit(self, links: LinkTable, assoc: NDArray[np.int64]) -> NDArray[np.int64]:
        """The paper's accounting (``association.admission = "planned"``): the association of
        the slot once each UAV admits only the users its plan guarantees.

        A user the planner views as URLLC (every user, for a planner that treats all as URLLC)
        may stay only on the UAV it was planned with, and only if covered(target, i) holds
        there (full-disk LoS and rate, the planners' own test); an eMBB user may take any UAV
        in range. The engine's optimal assignment is then made again over these links, so an
        antenna a refused user frees goes to an eMBB user in range."""
        st, sc = self.state, self.sc
        k = sc.uavs.count
        view_urllc = np.ones(len(assoc), bool) if self.planner.all_urllc else self.world.is_urllc
        fs = self.fleet_snapshot()
        allowed = links.eligible & ~view_urllc[:, None]
        for j in range(k):
            mine = np.flatnonzero((assoc == j) & view_urllc)
            if len(mine) == 0:
                continue
            snap = fs.uav_snapshot(j, assoc == j)
            cov = coverage_at(
                snap, sc.planner, st.uav_target[j : j + 1], fs.user_pos[mine], fs.user_radius[mine]
            )[0]
            allowed[mine[cov], j] = links.eligible[mine[cov], j]
        restricted = LinkTable(allowed, links.urllc_ok & allowed, np.where(allowed, links.rate_bps, 0.0))
        return self.own_association(restricted)

    def feasible(self, links: LinkTable, intent: NDArray[np.int64]) -> bool:
        """Every intended link within R (``links``) and at most l users per UAV."""
        k = self.sc.uavs.count
        if len(intent) != len(links.eligible) or np.any((intent < -1) | (intent >= k)):
            return False
        ue = np.flatnonzero(intent >= 0)
        if not np.all(links.eligible[ue, intent[ue]]):
            return False
        return bool(np.all(np.bincount(intent[ue], minlength=k) <= self.sc.uavs.antennas))

    def planning_process(self) -> Generator[simpy.Event, Any, None]:
        st, sc = self.state, self.sc
        epoch_s = sc.scenario.epoch_s
        size = np.array(sc.region.size_m)
        v = sc.uavs
        for ev in self._ticks(Phase.PLAN, self.epoch_ms):
            yield ev
            air = st.mode == Mode.AIR
            for on in np.flatnonzero(air).tolist():
                self._mark("plan", on)
            t = self.env.now / 1000.0
            if np.all(air):
                fleet = self.planner.plan_fleet(self.fleet_snapshot())
            else:
                fleet = self.plan_in_service(air)
            for uav, plan in enumerate(fleet.plans):
                st.plans[uav] = plan
                if air[uav]:
                    st.uav_target[uav] = np.clip(np.asarray(plan.target, dtype=np.float64), 0.0, size)
            slot = slot_moves(st.uav_pos, st.uav_target, t, epoch_s, v.max_speed_mps, v.max_accel_mps2)
            if not math.isinf(v.max_accel_mps2):
                slot = self.trips(slot, fleet, air, t)
            st.moves = merge(st.moves, slot, air)
            st.uav_vel = st.moves.velocity(t)
            st.fleet_plan = fleet

    def moving(self) -> NDArray[np.bool_]:
        """The UAVs whose speed is not 0 (to rounding): on a trip, or braking from one."""
        vel = self.state.uav_vel
        return np.asarray(np.hypot(vel[:, 0], vel[:, 1]) > MOVING_MPS)

    def stopping(self) -> NDArray[np.bool_]:
        """The UAVs in service that are moving at their battery's reserve: they brake to rest
        this slot, whatever their plan, and leave for base at the first epoch they are at rest."""
        st, v = self.state, self.sc.uavs
        if not math.isfinite(self.capacity_j):
            return np.zeros(len(st.mode), dtype=bool)
        low = st.charge_j >= (1.0 - v.reserve_fraction) * self.capacity_j
        return np.asarray((st.mode == Mode.AIR) & self.moving() & low)

    def trips(self, slot: Moves, fleet: FleetPlan, air: NDArray[np.bool_], t: float) -> Moves:
        """The slot's moves with bounded acceleration: a UAV whose plan has a goal flies its
        trip there (:func:`~netsim.vehicle.motion.trip_moves`), carrying its speed; a moving UAV
        whose plan has none, or which is at its battery's reserve, brakes to rest (it cannot
        stop where it is), and leaves for its base once at rest; the others move from rest as
        before. ``st.uav_target`` becomes where each is at the slot's end."""
        st, v = self.state, self.sc.uavs
        moving = air & self.moving()
        goals = np.array([p is not None and p.goal is not None for p in fleet.plans]) & air
        goals &= ~self.stopping()
        if not (np.any(goals) or np.any(moving)):
            return slot
        if np.any(goals):
            g = np.array([p.goal if ok and p.goal is not None else st.uav_pos[j] for j, (p, ok) in
                          enumerate(zip(fleet.plans, goals, strict=True))], dtype=np.float64)  # fmt: skip
            trip = trip_moves(
                st.uav_pos, st.uav_vel, g, t, v.max_speed_mps, v.max_accel_mps2, self.sc.region.size_m
            )
            slot = merge(slot, trip, goals)
        stop = moving & ~goals
        if np.any(stop):
            slot = merge(slot, brake_moves(st.uav_pos, st.uav_vel, t, v.max_accel_mps2), stop)
        changed = goals | stop
        st.uav_target = np.where(changed[:, None], slot.position(t + self.sc.scenario.epoch_s), st.uav_target)
        return slot

    def plan_in_service(self, air: NDArray[np.bool_]) -> FleetPlan:
        """The fleet plan when some UAVs are out of service: the in-service ones planned as a
        fleet of their own, the others given a plan that names their mode."""
        st, k = self.state, self.sc.uavs.count
        idx = np.flatnonzero(air)
        sub = self.planner.plan_fleet(self.fleet_snapshot(air)) if len(idx) else None
        plans: list[Plan] = []
        users: list[tuple[int, ...]] = [()] * k
        for j in range(k):
            plans.append(Plan(target=st.moves.end[j].copy(), stage=MODE_NAMES[st.mode[j]]))
        assoc = None
        if sub is not None:
            for local, j in enumerate(idx.tolist()):
                plans[j] = sub.plans[local]
                if sub.planned_users:
                    users[j] = sub.planned_users[local]
            if sub.association is not None:
                a = np.asarray(sub.association, dtype=np.int64)
                assoc = np.where(a >= 0, idx[np.maximum(a, 0)], -1)
        targets = np.array([p.target for p in plans], dtype=np.float64).reshape(k, 2)
        return FleetPlan(targets, assoc, tuple(plans), tuple(users))

    def collect_process(self) -> Generator[simpy.Event, Any, None]:
        st = self.state
        for ev in self._ticks(Phase.COLLECT, self.epoch_ms):
            yield ev
            self._mark("collect")
            plans = [p for p in st.plans if p is not None]
            k = len(plans)
            self.sink.emit(
                PlanRecord(
                    int(self.env.now) * MS_TO_NS,
                    uav=np.arange(k),
                    target_x=st.uav_target[:, 0].copy(),
                    target_y=st.uav_target[:, 1].copy(),
                    stage=tuple(p.stage for p in plans),
                    reach_cells=np.array([p.reach_cells for p in plans], dtype=np.int64),
                    zone_size=np.array([p.zone_size for p in plans], dtype=np.int64),
                    best_size=np.array([p.best_size for p in plans], dtype=np.int64),
                    urllc_covered=tuple(tuple(int(i) for i in p.urllc_covered) for p in plans),
                    embb_throughput_bps=np.array([p.embb_throughput_bps for p in plans]),
                    candidates=tuple(np.asarray(p.candidates, dtype=np.float64) for p in plans),
                    wall_time_s=np.array([p.wall_time_s if self.record_timing else 0.0 for p in plans]),
                    planned_users=st.fleet_plan.planned_users if st.fleet_plan is not None else (),
                )
            )

    def measurement_process(self) -> Generator[simpy.Event, Any, None]:
        st, sc, w = self.state, self.sc, self.world
        ch = w.channel
        thr = sc.traffic.urllc_rate_bps
        n, k = sc.users.count, sc.uavs.count
        ue_ids = np.arange(n)
        uav_ids = np.arange(k)
        capacity = np.full(k, sc.uavs.antennas, dtype=np.int64)
        for ev in self._ticks(Phase.MEASURE, self.tick_ms):
            yield ev
            self._mark("measure")
            now_ms = int(self.env.now)
            t_ns = now_ms * MS_TO_NS
            # the coming tick's energy first: a UAV that cannot pay for it is lost, and serves
            # no one from now on
            energy = self.deplete(now_ms, self.tick_energy())
            st.uav_energy = st.uav_energy + energy
            st.charge_j = st.charge_j + energy
            ue = np.flatnonzero(st.serving >= 0)
            uav = st.serving[ue]
            a = self._uav_xyz()[uav]
            b = self._ue_xyz(ue)
            los = self.link_los(ue, uav, a, b)
            dist = np.linalg.norm(a - b, axis=1)
            shadow_db = ch.shadowing_db(los, st.shadow_z[ue])
            mean_snr = ch.mean_snr_db(dist, los, shadow_db)
            tick = now_ms // self.tick_ms
            gain = ch.gain(los, w.draws.normal("fading", ue, time=tick, sub=uav)[:, :2])
            with np.errstate(divide="ignore"):
                fading_db = 10.0 * np.log10(gain)
            snr = mean_snr + fading_db
            rate = ch.rate_bps(mean_snr, gain)
            urllc = w.is_urllc[ue]
            ok = urllc & los & (rate >= thr)
            served = np.bincount(uav, minlength=k).astype(np.int64)
            ue_xyz = self._ue_xyz()
            uav_xyz = self._uav_xyz()
            uav_xyz[(st.mode == Mode.LANDED) | (st.mode == Mode.LOST), 2] = 0.0  # on the ground
            emit = self.sink.emit
            emit(
                UeState(
                    t_ns,
                    ue_ids,
                    self.kinds,
                    ue_xyz[:, 0],
                    ue_xyz[:, 1],
                    ue_xyz[:, 2],
                    st.ue_vel[:, 0].copy(),
                    st.ue_vel[:, 1].copy(),
                    outage_states(w.is_urllc, ue, los, ok),
                )
            )
            emit(
                UavState(
                    t_ns,
                    uav_ids,
                    uav_xyz[:, 0],
                    uav_xyz[:, 1],
                    uav_xyz[:, 2],
                    st.uav_vel[:, 0].copy(),
                    st.uav_vel[:, 1].copy(),
                    st.uav_target[:, 0].copy(),
                    st.uav_target[:, 1].copy(),
                    capacity,
                    served,
                    energy / (self.tick_ms / 1000.0),
                    st.uav_energy.copy(),
                    self.battery_fraction(),
                    tuple(MODE_NAMES[m] for m in st.mode),
                )
            )
            emit(LinkState(t_ns, ue, uav, los, dist, snr, rate, ok, shadow_db, fading_db))
            emit(
                MetricsRecord(
                    t_ns,
                    sum_bps=float(rate.sum()),
                    urllc_bps=float(rate[urllc].sum()),
                    embb_bps=float(rate[~urllc].sum()),
                    urllc_satisfied=int(ok.sum()),
                    urllc_total=int(w.is_urllc.sum()),
                    served=len(ue),
                    min_uav_distance_m=min_pair_distance(st.uav_pos[st.mode == Mode.AIR]),
                    served_bound=st.bound,
                )
            )
            if (now_ms + self.tick_ms) % self.epoch_ms == 0:  # the slot's last tick: close its chunk
                self.sink.epoch_done(t_ns)
            if self.on_tick is not None:
                self.on_tick(now_ms / 1000.0)

    def tick_energy(self) -> FloatArray:
        """Each UAV's energy over the coming tick [t, t + tick), integrated exactly over its
        move's speed profile (hovering once the move is done), with the communication power;
        nothing for a UAV on the ground (landed or lost)."""
        st = self.state
        t = self.env.now / 1000.0
        dt = self.tick_ms / 1000.0
        aloft = np.isin(st.mode, AIRBORNE)
        e = st.moves.energy(self.propulsion, t, t + dt) + self.sc.uavs.energy.comm_w * dt
        return np.asarray(np.where(aloft, e, 0.0))

    def deplete(self, now: int, energy: FloatArray) -> FloatArray:
        """A UAV aloft whose battery cannot pay for the coming tick is lost where it is, at t,
        having drawn what was left; the energy each UAV draws over the tick."""
        st = self.state
        aloft = np.isin(st.mode, AIRBORNE)
        out = aloft & (st.charge_j + energy > self.capacity_j)
        if np.any(out):
            st.mode[out] = Mode.LOST
            st.moves = merge(st.moves, hold(st.uav_pos, now / 1000.0), out)
            st.uav_vel[out] = 0.0
            st.serving = np.where(np.isin(st.serving, np.flatnonzero(out)), -1, st.serving)
            energy = np.where(out, self.capacity_j - st.charge_j, energy)
            self.emit_events(now, [(int(j), "depleted", 0.0) for j in np.flatnonzero(out)])
        return energy

    # -- per-epoch computations ------------------------------------------------------------------
    def link_table(self, uav_xy: FloatArray | None = None) -> LinkTable:
        """Mean-channel quality of every (user, UAV) pair within the coverage radius, the UAVs
        where they are (or at ``uav_xy``: a plan's targets)."""
        st, sc, w = self.state, self.sc, self.world
        n, k = sc.users.count, sc.uavs.count
        xy = st.uav_pos if uav_xy is None else uav_xy
        R = sc.uavs.coverage_radius_m
        # the pairs that may be in range (by cells of side R), else every pair
        near = kernels.pairs_near(st.ue_pos, xy, R)
        ui, uj = near if near is not None else np.indices((n, k)).reshape(2, -1)
        d_h = np.hypot(st.ue_pos[ui, 0] - xy[uj, 0], st.ue_pos[ui, 1] - xy[uj, 1])
        # at a plan's targets R is closed to rounding, as the planner that chose them tests it
        # (its targets often put a user at R exactly); the engine's own association where the
        # UAVs are keeps the strict d <= R the paper's reproduction was made with
        keep = (d_h <= R if uav_xy is None else within(d_h, R)) & (st.mode == Mode.AIR)[uj]
        ui, uj = ui[keep], uj[keep]  # (a UAV out of service serves no one)
        eligible = np.zeros((n, k), dtype=bool)
        eligible[ui, uj] = True
        a = np.column_stack([xy, np.full(k, sc.uavs.altitude_m)])[uj]
        b = self._ue_xyz(ui)
        los = self.link_los(ui, uj, a, b)
        dist = np.linalg.norm(a - b, axis=1)
        snr = w.channel.mean_snr_db(dist, los)
        if uav_xy is None and sc.log.candidate_links:  # what the association chooses from
            t_ns = int(self.env.now) * MS_TO_NS
            self.sink.emit(LinkCandidates(t_ns, ui.astype(np.int64), uj.astype(np.int64), los, dist, snr))
        rate_pairs = w.channel.rate_bps(snr)
        rate = np.zeros((n, k))
        ok = np.zeros((n, k), dtype=bool)
        rate[ui, uj] = rate_pairs
        ok[ui, uj] = los & (rate_pairs >= sc.traffic.urllc_rate_bps)
        return LinkTable(eligible, ok, rate)

    def link_los(
        self, ue: NDArray[np.int64], uav: NDArray[np.int64], a: FloatArray, b: FloatArray
    ) -> NDArray[np.bool_]:
        """Each link's LoS state, UAVs at ``a``, users at ``b``: the city's geometry, or with
        ``radio.los_state = "statistical"`` u < P_LoS of the link, u one uniform per (user, UAV,
        epoch) (so a link keeps its draw over the slot and its state moves with P_LoS only)."""
        if self.sc.radio.los_state == "geometry":
            return line_of_sight(self.world.buildings, a, b)
        plos = self.world.channel.los_probability
        assert plos is not None  # check_radio: statistical needs a model with a P_LoS
        epoch = int(self.env.now) // self.epoch_ms
        p = plos(
            np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]), self.sc.uavs.altitude_m - self.sc.users.height_m
        )
        u = self.world.draws.uniform("los_state", ue, time=epoch, sub=uav)[:, 0]
        return np.asarray(u < p)

    def user_radius(self) -> FloatArray:
        """r_i, how far each user may go in the coming slot, as ``planner.radius_source`` says:
        ``slot`` |v_next|·Δt (the slot's own velocity: an oracle), ``max`` v_max·Δt, ``last``
        the displacement over the previous slot (v_max·Δt before there is one). On a trace,
        ``slot`` is the farthest the user gets from here during the slot (exact), and v_max
        the trace's top speed."""
        st, sc = self.state, self.sc
        epoch_s = sc.scenario.epoch_s
        worst = np.full(len(st.ue_pos), sc.users.speed_mps * epoch_s)
        match sc.planner.radius_source:
            case "slot" if isinstance(self.world.mobility, TraceMobility):
                return self.world.mobility.slot_radius(self.env.now / 1000.0, epoch_s)
            case "slot":
                return np.asarray(np.hypot(st.ue_vel[:, 0], st.ue_vel[:, 1]) * epoch_s)
            case "max":
                return worst
            case "last":
                return np.where(np.isnan(st.last_disp), worst, st.last_disp)
            case _:
                assert_never(sc.planner.radius_source)

    def fleet_snapshot(self, uavs: NDArray[np.bool_] | None = None) -> FleetSnapshot:
        """The planners' view; with ``uavs``, of those UAVs only (numbered in order)."""
        st, sc, w = self.state, self.sc, self.world
        epoch_s = sc.scenario.epoch_s
        serving, uav_pos = st.serving, st.uav_pos
        if uavs is not None:
            local = np.full(sc.uavs.count, -1, dtype=np.int64)
            local[uavs] = np.arange(int(uavs.sum()))
            serving = np.where(serving >= 0, local[np.maximum(serving, 0)], -1)
            uav_pos = uav_pos[uavs]
        return FleetSnapshot(
            time_s=self.env.now / 1000.0,
            epoch_s=epoch_s,
            region_m=sc.region.size_m,
            altitude_m=sc.uavs.altitude_m,
            user_height_m=sc.users.height_m,
            coverage_radius_m=sc.uavs.coverage_radius_m,
            antennas=sc.uavs.antennas,
            min_separation_m=sc.uavs.min_separation_m,
            urllc_rate_bps=sc.traffic.urllc_rate_bps,
            buildings=w.buildings,
            channel=w.channel,
            user_pos=st.ue_pos,
            user_radius=self.user_radius(),
            is_urllc=w.is_urllc,
            serving=serving,
            uav_pos=uav_pos,
            uav_reach=np.full(len(uav_pos), self.reach_m),
            max_speed_mps=sc.uavs.max_speed_mps,
            max_accel_mps2=sc.uavs.max_accel_mps2,
            uav_vel=st.uav_vel if uavs is None else st.uav_vel[uavs],
            uav_stopping=self.stopping() if uavs is None else self.stopping()[uavs],
            move_energy=self.slot_energy,
            moves_energy=self.moves_energy if self.propulsion is not None else None,
            energy_weight=sc.planner.energy_weight,
        )

    def moves_energy(self, moves: Moves) -> FloatArray:
        """The propulsion energy [J] of ``moves`` over the slot that starts at their t0."""
        return moves.energy(
            self.propulsion, float(moves.t0[0]), float(moves.t0[0]) + self.sc.scenario.epoch_s
        )

    def snapshot(self, uav: int) -> Snapshot:
        """UAV ``uav``'s per-UAV snapshot: the users it serves."""
        fs = self.fleet_snapshot()
        return fs.uav_snapshot(uav, fs.serving == uav)

    # -- driver ------------------------------------------------------------------------------------
    def run(self) -> RunResult:
        t0 = time.perf_counter()
        city = self.world.buildings
        self.sink.emit(BuildingsRecord(0, city.bounding_boxes(), city.all_footprints(), city.all_holes()))
        env = self.env
        env.process(self.mobility_process())
        env.process(self.association_process())
        env.process(self.planning_process())
        env.process(self.collect_process())
        env.process(self.measurement_process())
        env.run(until=self.duration_ms)
        self.sink.close()
        return RunResult(self.summarizer.summary(), time.perf_counter() - t0, self.planner.name)


def min_pair_distance(xy: FloatArray) -> float:
    """The least horizontal distance between two of the points (−1 with fewer than two)."""
    if len(xy) < 2:
        return -1.0
    i, j = np.triu_indices(len(xy), k=1)
    return float(np.min(np.hypot(xy[i, 0] - xy[j, 0], xy[i, 1] - xy[j, 1])))


def run_scenario(sc: Any, sink: Sink, on_tick: Callable[[float], None] | None = None) -> RunResult:
    """Build and run a validated :class:`~netsim.config.Scenario` into ``sink``."""
    return Simulation(build_world(sc), sink, on_tick=on_tick).run()
