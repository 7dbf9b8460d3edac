"""The ``joint`` planner: every UAV's target and the association chosen together, every epoch.

The objective (docs/planners.md), maximised in strict lexicographic order over a target z_j
per UAV and an assignment of users to UAVs (each user at most once, at most l per UAV):

1. URLLC users covered by their UAV: covered(z_j, i), the same full-disk LoS-and-rate test
   as ``exact`` (``planner.coverage``);
2. users served: e_i within R of z_j;
3. eMBB throughput: Σ T_iz over the served eMBB users (Algorithm 2's T_iz,
   ``planner.embb_quadrature``, ``planner.embb_average``);
4. least displacement Σ |z_j − p_j|.

Constraints: z_j in its reach disk and the region (a candidate of UAV j: its position, the
lattice of its reach at ``planner.joint.cell_m``, and with ``planner.candidates =
"vertices"`` the vertices of the arrangement of the R-disks and coverable disks of the users
it can reach); and every two UAVs at least ``uavs.min_separation_m`` apart at every instant
of the slot. UAVs fly straight and arrive at the slot's end with one progress shape, so the
distance of a pair is |Δp + s(Δz − Δp)| for s in [0, 1], whose minimum is closed-form. A pair
already closer than the separation must not get closer than it is (staying put is always
feasible). With bounded acceleration a relocating UAV flies a trip that carries its speed
into the next slot, and a moving UAV's first candidate is its brake (:func:`trip_table`);
pairs with such moves are checked on their paths over the slot and a brake after it
(:func:`conflicts_moves`).

Solvers (``planner.joint.solver``):

* ``exact``: a MILP (HiGHS through :func:`scipy.optimize.milp`): x_jc = UAV j at candidate c,
  y_jci = user i served by j from c; one candidate per UAV, y_jci ≤ x_jc, Σ_i y_jci ≤ l·x_jc,
  each user once, and x_jc + Σ_{c' in conflict} x_j'c' ≤ 1 for separation. The tiers are
  one weighted objective, (N+1)²·[covered] + (N+1)·[served] + T_iz/T_max per link and
  ε·(1 − |z − p|/reach) per UAV (ε = 10⁻⁵/K): exact for tiers 1–2; tiers 3 and 4 are
  resolved to 10⁻⁵ of their normalised scales.
* ``fast``: greedy on marginal gain (the UAV and candidate that add the most, its best l
  unclaimed users, repeated K times, separation kept), then local search (one UAV at a time to
  one of its LOCAL_WIDTH best candidates, judged by the exact association of the UAVs sharing
  users with it), then pairs of neighbouring UAVs moving together, then groups of up to
  GROUP_SIZE entangled UAVs re-placed by the exact MILP with the others held (groups of at
  most GROUP_LINKS candidate-user links), then the exact association at the chosen targets.
  ``tools/bench.py plan`` measures its gap to ``exact``.
* ``auto``: ``fast`` with energy-aware planning (``planner.energy_weight`` > 0: the energy
  terms make the MILP slow, up to a minute an epoch in the Fig. 3 base); otherwise
  ``exact`` for fleets of at most ``planner.joint.exact_max_uavs`` UAVs none of which
  reaches more than ``planner.joint.exact_max_users`` users, else ``fast``.

Either way the association returned is the exact lexicographic optimum at the chosen targets
(:func:`netsim.association.assign_lexicographic`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from netsim.association import assign_lexicographic
from netsim.config.schema import BOUND_MAX_USERS, PlannerSection
from netsim.geometry.meb import min_enclosing_ball
from netsim.planning.base import Plan
from netsim.planning.bound import candidate_sets
from netsim.planning.common import coverage_at
from netsim.planning.coverage import (
    arrangement_vertices,
    candidate_cells,
    disk_arrangement,
    embb_pair_throughput,
    embb_throughput,
    los_distance_limit,
    point_sets,
)
from netsim.planning.fleet import FleetPlan, FleetSnapshot
from netsim.planning.milp import Rows, add_assignment, solve
from netsim.tolerances import within
from netsim.vehicle.motion import (
    MOVING_MPS,
    Moves,
    brake_moves,
    concat,
    edge_distance,
    least_distance,
    slot_moves,
    take,
    travel_time,
    trip_moves,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

TIE = 1e-9  # relative: two eMBB throughputs this close are equal (then displacement decides)
EPSILON = 1e-5  # the MILP's weight of tier 4, over K; tier 3's resolution there too
LOCAL_WIDTH = 2  # candidates per UAV and free-set the local search judges exactly
FAST_VERTEX_USERS = 24  # the fast solver adds the arrangement's vertices for UAVs reaching this many
GROUP_SIZE = 3  # UAVs the fast solver's last step re-places together, exactly
GROUP_LINKS = 2000  # the largest group (in candidate-user links) the fast solver re-places exactly
PRUNE_MAX = 5e7  # dominance pruning of a UAV's candidates when C² · n is at most this


@dataclass(frozen=True)
class UavTable:
    """One UAV's candidates and what each offers each user it can reach."""

    uav: int
    cells: FloatArray  # (C, 2), cells[0] = the UAV's position
    users: IntArray  # (n,) global ids, URLLC first
    eligible: BoolArray  # (C, n): e_i within R of the cell
    covered: BoolArray  # (C, n): covered(z, i) (False for eMBB users)
    t: FloatArray  # (C, n): T_iz [bit/s] of eMBB users where eligible, else 0
    disp: FloatArray  # (C,): |z − p| [m] (or to the goal of a relocating UAV)
    relocating: bool = False  # headed for a goal beyond this slot's reach (the look-ahead)
    # (C,): λ·E(z), the slot's propulsion energy weighed as throughput [bit/s]: λ [Mbit/J]·E [J]
    # ·10⁶/Δt (planner.energy_weight; zeros when it is 0)
    cost: FloatArray = field(default_factory=lambda: np.zeros(0))
    # a committed relocating UAV's (eligible, covered, t) from its position, as they really are
    # (:func:`committed`): its association, where it has to stay, is made with them
    stay_row: tuple[BoolArray, BoolArray, FloatArray] | None = None
    # a committed relocating UAV whose step would uncover a URLLC user it covers where it is
    uncovers: bool = False
    # each candidate's move over the slot, where they are not the slot's moves from rest
    # (a_max finite: a trip, or a moving UAV's brake); None: rest to rest, one progress shape
    moves: Moves | None = None
    # (C, 2): the trip goal each candidate's move flies to (a_max finite; NaN: none, the UAV
    # brakes or moves from rest); None: no candidate has one
    goals: FloatArray | None = None


@dataclass(frozen=True)
class Value:
    """The objective's tiers for one solution; compared lexicographically."""

    covered: int
    served: int
    embb_bps: float
    disp_m: float
    cost_bps: float = 0.0  # Σ λ·E(z_j) as throughput (energy-aware planning; 0 otherwise)

    def better(self, other: Value) -> bool:
        if (self.covered, self.served) != (other.covered, other.served):
            return (self.covered, self.served) > (other.covered, other.served)
        mine, theirs = self.embb_bps - self.cost_bps, other.embb_bps - other.cost_bps
        scale = max(abs(mine), abs(theirs), 1e-300)
        if abs(mine - theirs) > TIE * scale:
            return mine > theirs
        scale = max(abs(self.cost_bps), abs(other.cost_bps), 1e-300)
        if abs(self.cost_bps - other.cost_bps) > TIE * scale:
            return self.cost_bps < other.cost_bps
        return self.disp_m < other.disp_m - 1e-9


def gap(best: Value, other: Value) -> float:
    """How far ``other`` falls short of ``best``: on tiers 1–2, the shortfall of covered + served
    over best's; if those agree, the relative shortfall of the eMBB throughput (0 if none)."""
    top, mine = best.covered + best.served, other.covered + other.served
    if top != mine:
        return (top - mine) / top if top else 0.0
    if best.embb_bps > 0:
        return max(0.0, (best.embb_bps - other.embb_bps) / best.embb_bps)
    return 0.0


def min_distance(pa: FloatArray, za: FloatArray, pb: FloatArray, zb: FloatArray) -> FloatArray:
    """Least distance over the slot between UAV a (pa → za) and b (pb → zb), both flying straight
    at constant speed over the same slot: (len(za), len(zb)) for one pa, pb."""
    dp = np.asarray(pa, np.float64) - np.asarray(pb, np.float64)  # (2,)
    dz = za[:, None, :] - zb[None, :, :]  # (Ca, Cb, 2)
    v = dz - dp  # relative displacement over the slot
    vv = np.einsum("abk,abk->ab", v, v)
    s = np.clip(-np.einsum("abk,k->ab", v, dp) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
    closest = dp[None, None, :] + s[..., None] * v
    return np.asarray(np.hypot(closest[..., 0], closest[..., 1]))


def conflicts(pa: FloatArray, za: FloatArray, pb: FloatArray, zb: FloatArray, sep: float) -> BoolArray:
    """Which (candidate of a, candidate of b) pairs break the separation: closer than
    min(sep, the pair's distance now) at some instant."""
    need = min(sep, float(np.hypot(*(np.asarray(pa) - np.asarray(pb)))))
    return np.asarray(min_distance(pa, za, pb, zb) < need - 1e-9)


def reachable(fs: FleetSnapshot, j: int, reach: float | None = None) -> BoolArray:
    """The users within reach + R of UAV j: those it could serve at the slot's end (``reach``:
    the farthest of its candidates, default its reach from rest)."""
    p = fs.uav_pos[j]
    d0 = np.hypot(fs.user_pos[:, 0] - p[0], fs.user_pos[:, 1] - p[1])
    r = float(fs.uav_reach[j]) if reach is None else max(reach, float(fs.uav_reach[j]))
    return np.asarray(within(d0, r + fs.coverage_radius_m))


def conflicts_moves(fs: FleetSnapshot, a: int, ma: Moves, b: int, mb: Moves, sep: float) -> BoolArray:
    """:func:`conflicts` for moves of any shape (a trip, a brake; a_max finite): closer than
    min(sep, the pair's distance now) at some instant of the slot, or of the next one if both
    then brake to rest (or hold): so that braking, or holding, stays feasible next slot. Both
    first candidates (a UAV's stay, or its brake) never conflict: that fallback stays feasible
    even where an earlier plan was not flown as planned."""
    need = min(sep, float(np.hypot(*(fs.uav_pos[a] - fs.uav_pos[b]))))
    t0, t1 = fs.time_s, fs.time_s + fs.epoch_s
    d = least_distance(ma, mb, t0, t1)
    acc = fs.max_accel_mps2
    ta = brake_moves(ma.position(t1), ma.velocity(t1), t1, acc)
    tb = brake_moves(mb.position(t1), mb.velocity(t1), t1, acc)
    last = max(float(np.max(ta.duration, initial=0.0)), float(np.max(tb.duration, initial=0.0)))
    d = np.minimum(d, least_distance(ta, tb, t1, t1 + last))
    m = np.asarray(d < need - 1e-9)
    m[0, 0] = False
    return m


def slot_candidates(fs: FleetSnapshot, j: int, cells: FloatArray) -> Moves:
    """The slot's moves from rest of UAV j to each of ``cells``."""
    p = np.broadcast_to(fs.uav_pos[j], cells.shape)
    return slot_moves(p, cells, fs.time_s, fs.epoch_s, fs.max_speed_mps, fs.max_accel_mps2)


def extent(fs: FleetSnapshot, tab: UavTable) -> float:
    """How far from where it is UAV ``tab.uav`` may get over this slot and a brake after it."""
    if tab.moves is None:
        return float(fs.uav_reach[tab.uav])
    v, a = fs.max_speed_mps, fs.max_accel_mps2
    return v * fs.epoch_s + v * v / (2.0 * a)


def uav_table(
    fs: FleetSnapshot,
    cfg: PlannerSection,
    j: int,
    cells: FloatArray | None = None,
    goal: FloatArray | None = None,
    vertices: bool = True,
    moves: Moves | None = None,
    goals: FloatArray | None = None,
) -> UavTable:
    """UAV j's candidates (``cells``, or its own: see the module doc; the arrangement's
    vertices with ``vertices``, or for at most FAST_VERTEX_USERS users) and, for every user
    within reach + R of it, eligibility, coverage and T_iz from each candidate; ``disp`` is
    the distance from each candidate to ``goal`` (default: the UAV's position); ``moves``,
    the candidates' moves where they are not the slot's moves from rest (a trip, a brake)."""
    R = fs.coverage_radius_m
    p = fs.uav_pos[j]
    reach = float(fs.uav_reach[j])
    farthest = None if cells is None else float(np.max(np.hypot(*(cells - p).T), initial=0.0))
    snap = fs.uav_snapshot(j, reachable(fs, j, farthest))
    nu = len(snap.urllc_ids)
    ids = np.concatenate([snap.urllc_ids, snap.embb_ids]).astype(np.int64)
    pos = np.vstack([snap.urllc_pos, snap.embb_pos]).reshape(-1, 2)
    limit = los_distance_limit(snap.channel, snap.urllc_rate_bps, cfg.reliability_epsilon)
    if cells is None:
        parts = [candidate_cells(snap, cfg.joint.cell_m)]
        if cfg.candidates == "vertices" and len(ids):
            parts.append(nearest_points(snap.position, reach, snap.region_m, pos, np.full(len(ids), R)))
            if vertices or len(ids) <= FAST_VERTEX_USERS:
                parts.append(disk_arrangement(snap, pos, np.full(len(ids), R)))
                if nu:
                    parts.append(arrangement_vertices(snap, snap.urllc_pos, snap.urllc_radius, limit))
        cells = np.vstack(parts)
    d = np.hypot(cells[:, None, 0] - pos[None, :, 0], cells[:, None, 1] - pos[None, :, 1])
    eligible = within(d, R)
    covered = np.zeros_like(eligible)
    if nu:
        covered[:, :nu] = coverage_at(snap, cfg, cells, snap.urllc_pos, snap.urllc_radius)
    covered &= eligible
    t = np.zeros(eligible.shape)
    if len(ids) > nu:
        zi, ui = np.nonzero(eligible[:, nu:])
        if cfg.embb_quadrature == "polar":
            zi, ui, tz = embb_pair_throughput(
                snap, cells, snap.embb_pos, snap.embb_radius, cfg.embb_average, (zi, ui)
            )
            t[zi, nu + ui] = tz
        else:
            for u in range(len(ids) - nu):
                rows = zi[ui == u]
                sets = point_sets(
                    snap.embb_pos[u : u + 1], snap.embb_radius[u : u + 1], cfg.cell_m, snap.buildings
                )
                t[rows, nu + u] = embb_throughput(snap, cells[rows], sets, cfg.embb_average, cfg.cell_m)
    g = p if goal is None else goal
    disp = np.hypot(cells[:, 0] - g[0], cells[:, 1] - g[1])
    cost = np.zeros(len(cells))
    if fs.energy_weight > 0 and moves is not None and fs.moves_energy is not None:
        cost = fs.energy_weight * fs.moves_energy(moves) * (1e6 / fs.epoch_s)
    elif fs.energy_weight > 0 and fs.move_energy is not None:
        cost = fs.energy_weight * fs.move_energy(p, cells) * (1e6 / fs.epoch_s)
    return UavTable(j, cells, ids, eligible, covered, t, disp, cost=cost, moves=moves, goals=goals)


def nearest_points(
    p: FloatArray, reach: float, region: tuple[float, float], center: FloatArray, rho: FloatArray
) -> FloatArray:
    """For each disk (center, rho) not holding p, its point nearest p, where that is within
    reach and the region: the least move that brings the disk's user in (tier 4's optimum)."""
    delta = center - p
    d = np.hypot(delta[:, 0], delta[:, 1])
    go = (d > rho) & (d - rho <= reach)
    pts = p + delta[go] * ((d[go] - rho[go]) / d[go])[:, None]
    inside = (pts[:, 0] >= 0) & (pts[:, 0] <= region[0]) & (pts[:, 1] >= 0) & (pts[:, 1] <= region[1])
    return np.asarray(pts[inside]).reshape(-1, 2)


def prune(table: UavTable) -> UavTable:
    """Drop the candidates another one dominates: at least as good for every user on every
    tier (covered, eligible, T_iz) and no worse on the last tiers, (energy cost, distance) in
    that order (the cost is 0 without energy-aware planning: then the distance alone); of
    equal ones the first in that order stays. Exact for the joint optimum when the UAV's
    moves cannot conflict with another's."""
    c, n = table.eligible.shape
    if c <= 1 or c * c * max(n, 1) > PRUNE_MAX:
        return table
    cov, el, t, disp, cost = table.covered, table.eligible, table.t, table.disp, table.cost
    keep = np.ones(c, dtype=bool)
    order = np.lexsort((np.arange(c), disp, cost))  # cheapest, then nearest: a dominator comes first
    for a in order:
        if not keep[a]:
            continue
        # candidates a dominates (no worse on (cost, distance), at least as good everywhere)
        no_worse = (cost > cost[a]) | ((cost == cost[a]) & (disp >= disp[a]))
        dom = (
            np.all(cov[a] >= cov, axis=1) & np.all(el[a] >= el, axis=1) & np.all(t[a] >= t, axis=1) & no_worse
        )
        dom[a] = False
        keep &= ~dom
    keep[0] = True  # the UAV's position: hovering stays possible
    idx = np.flatnonzero(keep)
    return dataclasses.replace(
        table,
        cells=table.cells[idx],
        eligible=el[idx],
        covered=cov[idx],
        t=t[idx],
        disp=disp[idx],
        cost=cost[idx],
        moves=None if table.moves is None else take(table.moves, idx),
        goals=None if table.goals is None else table.goals[idx],
    )


class Joint:
    """Targets and association for the whole fleet, lexicographically optimal (see module doc)."""

    name = "joint"
    intends = True
    all_urllc = False

    def __init__(self, cfg: PlannerSection) -> None:
        self.cfg = cfg

    # -- the problem -------------------------------------------------------------------------
    def solver(self, fs: FleetSnapshot) -> str:
        """``planner.joint.solver``, with ``auto`` resolved for this fleet."""
        j = self.cfg.joint
        if j.solver != "auto":
            return j.solver
        if fs.energy_weight > 0:  # energy terms make the MILP slow (a minute per epoch, docs/energy.md)
            return "fast"
        most = max((int(reachable(fs, u).sum()) for u in range(fs.uavs)), default=0)
        return "exact" if fs.uavs <= j.exact_max_uavs and most <= j.exact_max_users else "fast"

    def tables(
        self,
        fs: FleetSnapshot,
        vertices: bool = True,
        held: dict[int, UavTable] | None = None,
        cache: dict[tuple[int, tuple[float, ...]], UavTable] | None = None,
    ) -> tuple[list[UavTable], dict[tuple[int, int], BoolArray]]:
        """Every UAV's (pruned) table and the separation conflicts of each pair that can meet.
        A UAV in ``held`` keeps the table given there and the look-ahead gives it no trip
        (:meth:`plan_fleet`); ``cache`` keeps the tables already built, keyed by UAV and goal,
        for one snapshot and one ``vertices``."""
        sep = fs.min_separation_m
        k = fs.uavs
        held = {} if held is None else held
        # a UAV that must brake (at its reserve) gets no trip: its one candidate is its brake
        stops = frozenset(np.flatnonzero(fs.uav_stopping).tolist()) if fs.trips else frozenset()
        goals = self.relocations(fs, frozenset(held) | stops)
        cache = {} if cache is None else cache
        tabs = []
        for j in range(k):
            if j in held:
                tabs.append(held[j])
                continue
            key = (j, tuple(goals[j].tolist()) if j in goals else ())
            if key not in cache:
                if fs.trips and (j in goals or fs.moving(j)):
                    cache[key] = trip_table(fs, self.cfg, j, goals.get(j), stops=j not in stops)
                elif j in goals:  # its candidates: its full reach toward the goal, or stay (see committed)
                    p, goal = fs.uav_pos[j], goals[j]
                    delta = goal - p
                    step = p + delta * min(1.0, float(fs.uav_reach[j]) / float(np.hypot(*delta)))
                    toward = np.clip(step, 0.0, np.array(fs.region_m))
                    cache[key] = committed(uav_table(fs, self.cfg, j, np.vstack([p, toward]), goal))
                else:
                    cache[key] = uav_table(fs, self.cfg, j, vertices=vertices)
            tabs.append(cache[key])
        reach = [extent(fs, tab) for tab in tabs]
        near = [
            (a, b)
            for a in range(k)
            for b in range(a + 1, k)
            if sep > 0 and np.hypot(*(fs.uav_pos[a] - fs.uav_pos[b])) < reach[a] + reach[b] + sep
        ]
        lonely = set(range(k)) - {a for pair in near for a in pair}
        if vertices:  # the exact solver: fewer candidates make a smaller MILP (fast needs none)
            tabs = [prune(tab) if j in lonely else tab for j, tab in enumerate(tabs)]
        conf = {}
        for a, b in near:
            ta, tb = tabs[a], tabs[b]
            if ta.moves is None and tb.moves is None:  # one progress shape: the closed form
                m = conflicts(fs.uav_pos[a], ta.cells, fs.uav_pos[b], tb.cells, sep)
            else:
                ma = ta.moves if ta.moves is not None else slot_candidates(fs, a, ta.cells)
                mb = tb.moves if tb.moves is not None else slot_candidates(fs, b, tb.cells)
                m = conflicts_moves(fs, a, ma, b, mb, sep)
            if m.any():
                conf[(a, b)] = m
        return tabs, conf

    def relocations(self, fs: FleetSnapshot, held: frozenset[int] = frozenset()) -> dict[int, FloatArray]:
        """The UAVs that relocate this slot, each with its goal (:func:`horizon_goals`): those
        whose best use over the next H slots is a user set beyond this slot's reach (never one
        of ``held``)."""
        horizon = horizon_slots(fs, self.cfg.joint.horizon_slots)
        if horizon == 0 or fs.users == 0 or fs.users > BOUND_MAX_USERS:
            return {}
        return horizon_goals(fs, horizon, held)

    def plan_fleet(self, fs: FleetSnapshot) -> FleetPlan:
        t0 = time.perf_counter()
        solver = self.solver(fs)
        held: dict[int, UavTable] = {}
        cache: dict[tuple[int, tuple[float, ...]], UavTable] = {}
        best = None
        for _ in range(fs.uavs + 1):  # each pass holds one UAV more, or is the last
            tabs, conf = self.tables(fs, solver == "exact", held, cache)
            choice = solve_exact(fs, tabs, conf) if solver == "exact" else self.solve_fast(fs, tabs, conf)
            # at the chosen targets, the exact association: a relocating UAV held home serves there
            assoc, value, per_uav = associate_at(fs, [uncommitted(t) for t in tabs], choice)
            if best is not None and value.covered < best[-1].covered:
                break  # the look-ahead solved again cost a URLLC user this slot: tier 1 first
            best = (tabs, choice, assoc, per_uav, value)
            # a relocating UAV that stays because its step would uncover a URLLC user it covers
            # is held: it keeps its table (it stays, serving whom it can), and the look-ahead is
            # solved again without its trip, so that another UAV may go in its place
            home = [j for j, tab in enumerate(tabs) if tab.uncovers and choice[j] == 0 and j not in held]
            if not home:
                break
            held.update((j, tabs[j]) for j in home)
        assert best is not None
        tabs, choice, assoc, per_uav, _ = best
        wall = (time.perf_counter() - t0) / max(fs.uavs, 1)
        plans = []
        users = []
        for j, tab in enumerate(tabs):
            mine = np.flatnonzero(assoc == j)
            cov_ids = tuple(int(i) for i in mine if per_uav[j][0].get(int(i), False))
            goal = None if tab.goals is None else tab.goals[choice[j]]
            trip = goal is not None and bool(np.all(np.isfinite(goal)))
            plans.append(
                Plan(
                    target=tab.cells[choice[j]].copy(),
                    goal=goal.copy() if trip and goal is not None else None,
                    stage=f"joint-{solver}" + ("-relocating" if tab.relocating else ""),
                    reach_cells=len(tab.cells),
                    urllc_covered=cov_ids,
                    embb_throughput_bps=float(per_uav[j][1]),
                    wall_time_s=wall,
                )
            )
            users.append(tuple(int(i) for i in mine))
        targets = np.array([p.target for p in plans], dtype=np.float64).reshape(-1, 2)
        return FleetPlan(targets, assoc, tuple(plans), tuple(users))

    # -- fast: greedy, then local search -------------------------------------------------------
    def solve_fast(
        self, fs: FleetSnapshot, tabs: list[UavTable], conf: dict[tuple[int, int], BoolArray]
    ) -> IntArray:
        k, cap = fs.uavs, fs.antennas
        weights, tscale = link_weights(fs, tabs)

        def scores(j: int, free: BoolArray, allowed: BoolArray) -> FloatArray:
            """Each candidate of UAV j against the users ``free`` (global mask): its top-l sum."""
            w = weights[j] * free[tabs[j].users][None, :]
            if w.shape[1] > cap:
                top = -np.partition(-w, cap - 1, axis=1)[:, :cap]
            else:
                top = w
            score = (
                top.sum(axis=1)
                - tabs[j].cost / tscale
                + EPSILON * (1.0 - tabs[j].disp / max(float(fs.uav_reach[j]), 1e-9))
            )
            return np.asarray(np.where(allowed, score, -np.inf))

        def gain(j: int, free: BoolArray, allowed: BoolArray) -> tuple[float, int]:
            score = scores(j, free, allowed)
            c = int(np.argmax(score))
            return float(score[c]), c

        def allowed(j: int, choice: IntArray) -> BoolArray:
            return allowed_cells(tabs, conf, j, choice)

        choice = np.full(k, -1, dtype=np.int64)
        free = np.ones(fs.users, dtype=bool)
        for _ in range(k):
            pick = (-np.inf, -1, -1)
            for jj in np.flatnonzero(choice < 0):
                g, c = gain(int(jj), free, allowed(int(jj), choice))
                if g > pick[0]:
                    pick = (g, int(jj), c)
            _, j, c = pick
            if j < 0:  # nothing allowed (cannot happen: staying put is always allowed)
                break
            choice[j] = c
            w = weights[j][c] * free[tabs[j].users]
            top = np.argsort(-w, kind="stable")[:cap]
            free[tabs[j].users[top[w[top] > 0]]] = False
        choice[choice < 0] = 0
        stay = np.zeros(k, dtype=np.int64)
        # a UAV left without a candidate stays put, and so do the UAVs whose moves forbid that
        # (each step sends one more UAV home, and all staying put is feasible)
        while True:
            bad = [j for j in range(k) if not allowed(j, choice)[choice[j]]]
            if not bad:
                break
            j = bad[0]
            if choice[j] != 0:
                choice[j] = 0
                continue
            for (a, b), m in conf.items():
                if a == j and m[0, choice[b]]:
                    choice[b] = 0
                elif b == j and m[choice[a], 0]:
                    choice[a] = 0
        assoc, value, _ = associate_at(fs, tabs, choice, details=False)
        _, stay_value, _ = associate_at(fs, tabs, stay, details=False)
        if stay_value.better(value):
            choice, value = stay, stay_value
            assoc, value, _ = associate_at(fs, tabs, choice, details=False)
        # local search: move one UAV at a time to one of its most promising candidates (the best
        # LOCAL_WIDTH against the users free for it, and against all its users), judged by the
        # exact association of its neighbourhood (the UAVs sharing users with it), the users
        # the others serve held fixed; kept if the neighbourhood's objective improves
        reach_of = np.zeros((fs.users, k), dtype=bool)
        for j, tab in enumerate(tabs):
            reach_of[tab.users, j] = True
        hood = [np.flatnonzero(reach_of[tabs[j].users].any(axis=0) | (np.arange(k) == j)) for j in range(k)]
        everyone = np.ones(fs.users, dtype=bool)
        for _ in range(self.cfg.joint.local_search_rounds):
            moved = False
            for j in range(k):
                ok = allowed(j, choice)
                near = hood[j]
                users = reach_of[:, near].any(axis=1) & ((assoc < 0) | np.isin(assoc, near))
                _, base, _ = associate_at(fs, tabs, choice, near, users, details=False)
                tries: list[int] = []
                for free in ((assoc < 0) | (assoc == j), everyone):
                    score = scores(j, free, ok)
                    order = np.argsort(-score, kind="stable")[:LOCAL_WIDTH]
                    tries += [
                        int(c) for c in order if np.isfinite(score[c]) and c != choice[j] and c not in tries
                    ]
                best_c, best_v = -1, base
                for c in tries:
                    trial = choice.copy()
                    trial[j] = c
                    _, v, _ = associate_at(fs, tabs, trial, near, users, details=False)
                    if v.better(best_v):
                        best_c, best_v = c, v
                if best_c >= 0:
                    choice = choice.copy()
                    choice[j] = best_c
                    assoc, value, _ = associate_at(fs, tabs, choice, details=False)
                    moved = True
            if not moved:
                break
        # then pairs: two neighbouring UAVs moving together (each to one of its LOCAL_WIDTH best
        # candidates against all its users), which no single move finds
        for a in range(k):
            for bb in hood[a]:
                b = int(bb)
                if b <= a:
                    continue
                near = np.union1d(hood[a], hood[b])
                users = reach_of[:, near].any(axis=1) & ((assoc < 0) | np.isin(assoc, near))
                _, base, _ = associate_at(fs, tabs, choice, near, users, details=False)
                top_a = np.argsort(-scores(a, everyone, allowed(a, choice)), kind="stable")[:LOCAL_WIDTH]
                best_pair: IntArray | None = None
                best_v = base
                for ca in top_a:
                    trial = choice.copy()
                    trial[a] = ca
                    sb = scores(b, everyone, allowed(b, trial))
                    for cb in np.argsort(-sb, kind="stable")[:LOCAL_WIDTH]:
                        if not np.isfinite(sb[cb]):
                            continue
                        trial[b] = cb
                        _, v, _ = associate_at(fs, tabs, trial, near, users, details=False)
                        if v.better(best_v):
                            best_pair, best_v = trial.copy(), v
                if best_pair is not None and all(allowed(j, best_pair)[best_pair[j]] for j in (a, b)):
                    choice = best_pair
                    assoc, value, _ = associate_at(fs, tabs, choice, details=False)
        # last, groups: each UAV with the (up to) GROUP_SIZE − 1 most entangled with it (those its
        # moves can conflict with first, then by users shared) re-placed together, exactly, the
        # rest held where they are: the coordinated moves of three that no pair move finds
        # (K, K): users shared (a float product: numpy's integer matmul is unblocked, seconds at
        # 20,000 users x 200 UAVs; the counts are exact in float64)
        ties = reach_of.T.astype(np.float64) @ reach_of.astype(np.float64)
        for a, b in conf:
            ties[a, b] += fs.users + 1
            ties[b, a] += fs.users + 1
        seen: set[tuple[int, ...]] = set()
        for j in range(k):
            mates = [int(b) for b in np.argsort(-ties[j], kind="stable") if b != j and ties[j, b] > 0]
            group = tuple(sorted([j, *mates[: GROUP_SIZE - 1]]))
            if len(group) < 2 or group in seen:
                continue
            seen.add(group)
            moved_to = self.regroup(fs, tabs, conf, choice, assoc, np.array(group), allowed)
            if moved_to is None:
                continue
            trial = moved_to
            near = np.unique(np.concatenate([hood[g] for g in group]))
            users = reach_of[:, near].any(axis=1) & ((assoc < 0) | np.isin(assoc, near))
            _, base, _ = associate_at(fs, tabs, choice, near, users, details=False)
            _, v, _ = associate_at(fs, tabs, trial, near, users, details=False)
            if v.better(base) and all(allowed(g, trial)[trial[g]] for g in range(k)):
                choice = trial
                assoc, value, _ = associate_at(fs, tabs, choice, details=False)
        return choice

    def regroup(
        self,
        fs: FleetSnapshot,
        tabs: list[UavTable],
        conf: dict[tuple[int, int], BoolArray],
        choice: IntArray,
        assoc: IntArray,
        group: IntArray,
        allowed: Callable[[int, IntArray], BoolArray],
    ) -> IntArray | None:
        """The group's best joint placement, exactly (the MILP of :func:`solve_exact` over the
        group's candidates that keep the separation from the others, and the users the others
        do not serve), the others held where they are; None when the group's (candidate, user)
        links exceed GROUP_LINKS (the MILP's time grows fast with them)."""
        held = choice.copy()
        held[group] = -1
        free = ~np.isin(assoc, np.setdiff1d(np.arange(fs.uavs), group))  # the others keep theirs
        if sum(int(tabs[int(g)].eligible[:, free[tabs[int(g)].users]].sum()) for g in group) > GROUP_LINKS:
            return None
        subs, picks = [], []
        for g in group.tolist():
            tab = tabs[g]
            idx = np.flatnonzero(allowed(g, held))  # never empty: its current candidate is allowed
            keep = free[tab.users]
            picks.append(idx)
            subs.append(
                dataclasses.replace(
                    tab,
                    cells=tab.cells[idx],
                    users=tab.users[keep],
                    eligible=tab.eligible[np.ix_(idx, keep)],
                    covered=tab.covered[np.ix_(idx, keep)],
                    t=tab.t[np.ix_(idx, keep)],
                    disp=tab.disp[idx],
                    cost=tab.cost[idx],
                )
            )
        pos = {int(g): i for i, g in enumerate(group)}
        sub_conf = {
            (pos[a], pos[b]): m[np.ix_(picks[pos[a]], picks[pos[b]])]
            for (a, b), m in conf.items()
            if a in pos and b in pos
        }
        local = milp_choice(fs, subs, sub_conf, int(free.sum()))
        trial = choice.copy()
        for i, g in enumerate(group.tolist()):
            trial[g] = picks[i][local[i]]
        return trial


def trip_table(
    fs: FleetSnapshot, cfg: PlannerSection, j: int, goal: FloatArray | None, stops: bool = True
) -> UavTable:
    """UAV j's candidates with bounded acceleration where it is moving or relocates: first its
    stay (moving: braking to rest, the nearest it can stop), then, with a goal, its trip there
    (:func:`netsim.vehicle.motion.trip_moves`, committed like any relocation). A moving UAV
    with no goal (its trip's set now within reach, say) may also stop anywhere farther on its
    line, every ``planner.joint.cell_m`` up to as far as a slot at V_max takes it past its brake
    (``stops``; a UAV that must stop, at its reserve, brakes)."""
    p, vel = fs.uav_pos[j : j + 1], fs.uav_vel[j : j + 1]
    acc, vmax = fs.max_accel_mps2, fs.max_speed_mps
    stay = brake_moves(p, vel, fs.time_s, acc)
    end = fs.time_s + fs.epoch_s
    none = np.full((1, 2), np.nan)
    if goal is None:
        speed = float(np.hypot(*vel[0]))
        if not stops or speed <= MOVING_MPS or vmax <= 0:
            return uav_table(fs, cfg, j, stay.position(end), moves=stay, goals=none)
        u = vel / speed
        brake = speed * speed / (2.0 * acc)
        far = min(brake + vmax * fs.epoch_s, float(edge_distance(p, u, fs.region_m)[0]))
        dist = brake + cfg.joint.cell_m * np.arange(1, max(int((far - brake) / cfg.joint.cell_m), 0) + 1)
        ends = p + u * dist[:, None]
        n = len(dist)
        line = trip_moves(np.repeat(p, n, 0), np.repeat(vel, n, 0), ends, fs.time_s, vmax, acc, fs.region_m)
        moves = concat(stay, line)
        return uav_table(fs, cfg, j, moves.position(end), moves=moves, goals=np.vstack([none, ends]))
    trip = trip_moves(p, vel, goal[None, :], fs.time_s, vmax, acc, fs.region_m)
    both = concat(stay, trip)
    return committed(
        uav_table(fs, cfg, j, both.position(end), goal, moves=both, goals=np.vstack([none, goal]))
    )


def committed(tab: UavTable) -> UavTable:
    """A relocating UAV's table (candidates: stay, step) committed to the trip: for choosing
    its target, its stay keeps the URLLC users it covers where it is (tier 1 comes first, trip
    or not) and serves no one else, so it stays only where the step uncovers a URLLC user or
    costs the fleet something (a conflict of the separation, or with energy-aware planning a
    step that serves no one and costs more than hovering; staying put stays feasible).
    Weighing its stay by everyone it would serve there let the one-slot objective keep it home
    whenever that served one user more this slot, and it went on wanting to leave, slot after
    slot (on a suburb run, 61 of 96 relocations stayed); not weighing the covered URLLC users
    either left them uncovered for the trip. Where it does stay, its users are assigned as they
    really are (:func:`uncommitted`)."""
    eligible, covered, t = tab.eligible.copy(), tab.covered.copy(), tab.t.copy()
    row = (eligible[0].copy(), covered[0].copy(), t[0].copy())
    eligible[0] = covered[0]
    t[0] = 0.0
    uncovers = bool((covered[0] & ~covered[1:].any(axis=0)).any())
    return dataclasses.replace(
        tab, eligible=eligible, covered=covered, t=t, relocating=True, stay_row=row, uncovers=uncovers
    )


def uncommitted(tab: UavTable) -> UavTable:
    """The table with its stay row as it really is (the inverse of :func:`committed`)."""
    if tab.stay_row is None:
        return tab
    eligible, covered, t = tab.eligible.copy(), tab.covered.copy(), tab.t.copy()
    eligible[0], covered[0], t[0] = tab.stay_row
    return dataclasses.replace(tab, eligible=eligible, covered=covered, t=t, stay_row=None)


def allowed_cells(
    tabs: list[UavTable], conf: dict[tuple[int, int], BoolArray], j: int, choice: IntArray
) -> BoolArray:
    """Which candidates of UAV j keep the separation from every UAV placed in ``choice``
    (choice[b] ≥ 0; −1: not placed)."""
    ok = np.ones(len(tabs[j].cells), dtype=bool)
    for (a, b), m in conf.items():
        if a == j and choice[b] >= 0:
            ok &= ~m[:, choice[b]]
        elif b == j and choice[a] >= 0:
            ok &= ~m[choice[a], :]
    return ok


AUTO_HORIZON_SLOTS = 10  # the look-ahead in the paper's motion (a UAV covers V_max·Δt a slot)
MAX_HORIZON_SLOTS = 10_000  # as for a number given (planner.joint.horizon_slots)


def horizon_slots(fs: FleetSnapshot, setting: int | str) -> int:
    """H, the look-ahead in slots: ``planner.joint.horizon_slots``, or with ``"auto"`` as many
    slots as a trip of AUTO_HORIZON_SLOTS·V_max·Δt takes (:func:`look_ahead_slots`)."""
    reach = float(np.max(fs.uav_reach)) if fs.uavs else 0.0
    return look_ahead_slots(setting, fs.max_speed_mps, fs.epoch_s, reach, fs.max_accel_mps2)


def look_ahead_slots(
    setting: int | str, max_speed_mps: float, epoch_s: float, reach_m: float, accel: float = math.inf
) -> int:
    """:func:`horizon_slots` from its parts: the setting, V_max, Δt, the UAVs' reach a slot and
    a_max (the one the run header prints: every UAV of a run has the same).

    ``"auto"`` looks as far as AUTO_HORIZON_SLOTS slots at V_max take a UAV. With trips (a_max
    finite) that is the slots a trip of 10·V_max·Δt from rest takes, ⌈(10·Δt + V_max/a_max)/Δt⌉
    where the trip reaches V_max:
    11 at V_max 12 m/s, a_max 5 m/s², Δt 3 s (the suburb; 10 m/s, the schema's default, also
    gives 11), within 0.1 % of a whole number of slots counting as it. In the paper's motion it is 10;
    a snapshot whose reach is below V_max·Δt there (built by hand) gets ⌈10·V_max·Δt / reach⌉,
    as many slots as its reach needs for the same ground. Unknown V_max (0) or no reach: 10;
    at most 10⁴. Moves from rest only, 11.25 of 36 m a slot, needed 32 (docs/planners.md,
    the history of its figures)."""
    if setting != "auto":
        return int(setting)
    free = max_speed_mps * epoch_s
    if not math.isinf(accel) and free > 0.0:
        trip = float(travel_time(np.array([AUTO_HORIZON_SLOTS * free]), np.zeros(1), max_speed_mps, accel)[0])
        return min(math.ceil(trip / epoch_s * (1.0 - 1e-3)), MAX_HORIZON_SLOTS)
    reach = reach_m
    if reach <= 0.0 or free <= reach:
        return AUTO_HORIZON_SLOTS
    # within 0.1 % of a whole number of slots counts as it (a nearly unbounded a_max keeps
    # 10), and no more than the schema's bound on an explicit H
    ratio = min(free / max(reach, 1e-9), float(MAX_HORIZON_SLOTS))
    return min(math.ceil(AUTO_HORIZON_SLOTS * ratio * (1.0 - 1e-3)), MAX_HORIZON_SLOTS)


def horizon_goals(
    fs: FleetSnapshot, horizon: int, held: frozenset[int] = frozenset()
) -> dict[int, FloatArray]:
    """Where the UAVs should be headed, over ``horizon`` slots: each UAV j picks at most one
    of the maximal user sets s one disk of radius R can hold (:func:`netsim.planning.bound.
    candidate_sets`; c_s and ρ_s the centre and radius of its users' smallest enclosing
    circle), and serves at most l of its users, each user once, for the H − τ_js slots left
    after flying there (τ_js = the slots before it is within R − ρ_s of c_s, where it serves the
    whole set: ⌈(|p_j − c_s| − (R − ρ_s))/reach⌉ − 1, at least 0). Maximising Σ (H − τ_js) over the
    users served is a small MILP (HiGHS). The UAVs whose set lies beyond this slot's reach
    (τ_js ≥ 1) are returned, each with c_s as its goal. With trips (a_max finite) τ_js is
    :func:`trip_slots`'s instead."""
    sets, _ = candidate_sets(fs.user_pos, fs.coverage_radius_m)
    k, cap = fs.uavs, fs.antennas
    if len(sets) == 0 or k == 0:
        return {}
    # each set's goal: the centre of its users' smallest enclosing circle, the point that keeps
    # them all within R longest as they walk on while the UAV flies there
    balls = [min_enclosing_ball(fs.user_pos[row], np.zeros(int(row.sum()))) for row in sets]
    centres = np.array([b.center for b in balls]).reshape(-1, 2)
    slack = fs.coverage_radius_m - np.array([b.radius for b in balls])  # R − ρ_s ≥ 0
    reach = np.maximum(fs.uav_reach, 1e-9)
    dist = np.hypot(
        fs.uav_pos[:, None, 0] - centres[None, :, 0], fs.uav_pos[:, None, 1] - centres[None, :, 1]
    )
    # the set is served from anywhere within R − ρ_s of c_s: after slot τ + 1 where
    # (τ + 1)·reach ≥ dist − (R − ρ_s); with trips, where the trip there takes τ + 1 slots
    if fs.trips:
        tau = trip_slots(fs, centres, dist, slack)
    else:
        tau = np.maximum(np.ceil((dist - slack[None, :]) / reach[:, None] - 1e-9) - 1, 0)
    value = np.maximum(horizon - tau, 0.0)  # (K, S)
    for j in held:  # no trip: only the sets it serves from this slot's reach
        value[j, tau[j] >= 1] = 0.0
    xj, xs = np.nonzero(value > 0)
    nx = len(xj)
    if nx == 0:
        return {}
    # y: (x index, user) for every user of the x's set
    members = [np.flatnonzero(sets[s_]) for s_ in xs]
    y_x = np.repeat(np.arange(nx), [len(m) for m in members])
    y_u = np.concatenate(members) if members else np.zeros(0, np.int64)
    ny = len(y_x)
    pull = 1e-3 * tau[xj, xs] / (horizon + 1.0)  # of equal plans, the shorter trips
    obj = np.concatenate([pull, -value[xj, xs][y_x]])
    rows = Rows()
    rows.add(xj, np.arange(nx), np.ones(nx), k, 1.0)  # one set per UAV
    add_assignment(rows, y_x, nx, cap)  # y <= x, Σ_i y <= l·x
    rows.add(y_u, nx + np.arange(ny), np.ones(ny), fs.users, 1.0)  # each user once
    x_all = solve(obj, rows, nx, 1.0, "joint planner, the horizon")
    out = {}
    for x in np.flatnonzero(x_all[:nx] > 0.5):
        if tau[xj[x], xs[x]] >= 1:
            out[int(xj[x])] = centres[xs[x]].copy()
    return out


def trip_slots(fs: FleetSnapshot, centres: FloatArray, dist: FloatArray, slack: FloatArray) -> FloatArray:
    """τ_js with trips (a_max finite): the slots before UAV j, flying its trip
    (:func:`netsim.vehicle.motion.trip_moves`, turning at speed where that is faster) to rest
    at the point R − ρ_s short of c_s on the line from where it is, ends a slot there, less
    one (at least 0): conservative, as it need not stop there. A trip that stops short of that
    point (flying on to its projection, near an edge where it may not turn) is timed on to it,
    from rest."""
    k, n = dist.shape
    e = (centres[None, :, :] - fs.uav_pos[:, None, :]) / np.maximum(dist, 1e-9)[..., None]
    aim = centres[None, :, :] - e * np.minimum(slack[None, :], dist)[..., None]
    trip = trip_moves(
        np.repeat(fs.uav_pos, n, 0), np.repeat(fs.uav_vel, n, 0), aim.reshape(-1, 2), 0.0,
        fs.max_speed_mps, fs.max_accel_mps2, fs.region_m,
    )  # fmt: skip
    left = np.hypot(*(aim.reshape(-1, 2) - trip.end).T)
    short = left > 1e-6  # not rounding: a trip that gets there ends there to 1e-14 m
    rest = travel_time(np.where(short, left, 0.0), np.zeros_like(left), fs.max_speed_mps, fs.max_accel_mps2)
    time = (trip.duration + np.where(short, rest, 0.0)).reshape(k, n)
    if fs.max_speed_mps <= 0:  # it cannot fly: it never gets there
        time = np.where(dist > slack[None, :], np.inf, 0.0)
    return np.asarray(np.maximum(np.ceil(time / fs.epoch_s - 1e-9) - 1, 0))


def associate_at(
    fs: FleetSnapshot,
    tabs: list[UavTable],
    choice: IntArray,
    only: IntArray | None = None,
    users: BoolArray | None = None,
    details: bool = True,
) -> tuple[IntArray, Value, list[tuple[dict[int, bool], float]]]:
    """The exact lexicographic association with UAV j at candidate ``choice[j]``: the
    assignment (N,), its :class:`Value`, and per UAV ({user: covered}, its eMBB T; empty
    without ``details``). With ``only`` (UAVs) and ``users`` (a mask), the same over those
    UAVs and users alone."""
    n, k = fs.users, fs.uavs
    which = list(range(k)) if only is None else [int(j) for j in only]
    out = np.full(n, -1, dtype=np.int64)
    disp = float(sum(tabs[j].disp[int(choice[j])] for j in which))
    cost = float(sum(tabs[j].cost[int(choice[j])] for j in which))
    per_uav: list[tuple[dict[int, bool], float]] = [({}, 0.0) for _ in range(k)]
    ids = np.unique(np.concatenate([tabs[j].users for j in which])) if which else np.zeros(0, np.int64)
    m = len(which)
    elig = np.zeros((len(ids), m), dtype=bool)
    cov = np.zeros((len(ids), m), dtype=bool)
    t = np.zeros((len(ids), m))
    for col, j in enumerate(which):
        tab = tabs[j]
        c = int(choice[j])
        r = np.searchsorted(ids, tab.users)
        elig[r, col] = tab.eligible[c]
        cov[r, col] = tab.covered[c]
        t[r, col] = tab.t[c]
    if users is not None:
        elig &= users[ids][:, None]
    rows = np.flatnonzero(elig.any(axis=1))
    if len(rows) == 0:
        return out, Value(0, 0, 0.0, disp, cost), per_uav
    cap = min(fs.antennas, len(rows))
    served_max = min(len(rows), cap * m)
    big = served_max + 1
    e = elig[rows]
    w_a = np.where(e, big * cov[rows].astype(np.int64) + 1, 0)
    tmax = float(t.max()) or 1.0
    local = np.full(len(ids), -1, dtype=np.int64)
    local[rows] = assign_lexicographic(e, w_a, t[rows] / tmax, cap, served_max)
    s = np.flatnonzero(local >= 0)
    cs = local[s]
    out[ids[s]] = np.array(which, dtype=np.int64)[cs]
    if details:
        for col, j in enumerate(which):
            mine = s[cs == col]
            per_uav[j] = ({int(ids[i]): bool(cov[i, col]) for i in mine}, float(t[mine, col].sum()))
    value = Value(int(cov[s, cs].sum()), len(s), float(t[s, cs].sum()), disp, cost)
    return out, value, per_uav


def link_weights(
    fs: FleetSnapshot, tabs: list[UavTable], users: int | None = None
) -> tuple[list[FloatArray], float]:
    """Tiers 1–3 of each (candidate, user) link as one weight, B²·[covered] + B +
    T_iz/T_s where the user is within R (0 elsewhere), and T_s, the scale of tier 3: both
    solvers maximise sums of these less Σ_j cost_j/T_s (energy-aware planning). T_s is the
    largest T_iz or the largest spread of one UAV's costs, whichever is larger, so every
    tier-3 term is at most 1 and each UAV's costs span at most 1; B exceeds what tier 3 and
    the costs can add or take over at most N links, so tiers 1–2 stay lexicographic:
    B = N + 1 + ⌈Σ_j (max − min of cost_j)/T_s⌉ ≤ N + 1 + K (bounded, whatever λ)."""
    tmax = max((float(t.t.max()) for t in tabs if t.t.size), default=0.0)
    spreads = [float(t.cost.max() - t.cost.min()) for t in tabs if t.cost.size]
    tscale = (max([tmax, *spreads]) or 1.0) * (1 + 1e-12)
    big = float((fs.users if users is None else users) + 1) + math.ceil(sum(spreads) / tscale)
    weights = [np.where(t.eligible, big * big * t.covered + big + t.t / tscale, 0.0) for t in tabs]
    return weights, tscale


def solve_exact(fs: FleetSnapshot, tabs: list[UavTable], conf: dict[tuple[int, int], BoolArray]) -> IntArray:
    """The candidate per UAV of the MILP's optimum (see the module doc)."""
    return milp_choice(fs, tabs, conf, fs.users)


def milp_choice(
    fs: FleetSnapshot, tabs: list[UavTable], conf: dict[tuple[int, int], BoolArray], users_n: int
) -> IntArray:
    """:func:`solve_exact` for the UAVs of ``tabs`` alone (``conf`` keyed by their positions in
    it, their users among at most ``users_n``); tabs[i] is UAV tabs[i].uav's table."""
    k, cap = len(tabs), fs.antennas
    weights, tscale = link_weights(fs, tabs, users_n)
    eps = EPSILON / max(k, 1)
    x_off = np.cumsum([0] + [len(t.cells) for t in tabs])
    nx = int(x_off[-1])
    obj_x = np.concatenate(
        [eps * (1.0 - t.disp / max(float(fs.uav_reach[t.uav]), 1e-9)) - t.cost / tscale for t in tabs]
    )
    yc, yu, yw = [], [], []  # per y: its x index, its user, its weight
    for j, tab in enumerate(tabs):
        ci, ui = np.nonzero(tab.eligible)
        yc.append(x_off[j] + ci)
        yu.append(tab.users[ui])
        yw.append(weights[j][ci, ui])
    y_x = np.concatenate(yc).astype(np.int64) if yc else np.zeros(0, np.int64)
    y_u = np.concatenate(yu).astype(np.int64) if yu else np.zeros(0, np.int64)
    y_w = np.concatenate(yw) if yw else np.zeros(0)
    ny = len(y_x)
    rows = Rows()
    uav_of_x = np.repeat(np.arange(k), np.diff(x_off))
    rows.add(uav_of_x, np.arange(nx), np.ones(nx), k, 1.0, 1.0)  # one candidate per UAV
    add_assignment(rows, y_x, nx, cap)  # y <= x, Σ_i y <= l·x
    users, u_row = np.unique(y_u, return_inverse=True)
    rows.add(u_row, nx + np.arange(ny), np.ones(ny), len(users), 1.0)  # each user at most once
    # separation: x_ac + Σ_{c' in conflict with c} x_bc' <= 1
    for (a, b), m in conf.items():
        ca = np.flatnonzero(m.any(axis=1))
        ri, cb = np.nonzero(m[ca])
        rows.add(
            np.concatenate([np.arange(len(ca)), ri]),
            np.concatenate([x_off[a] + ca, x_off[b] + cb]),
            np.ones(len(ca) + len(ri)),
            len(ca),
            1.0,
        )
    x_all = solve(-np.concatenate([obj_x, y_w]), rows, nx, 1.0, "joint planner")
    x = x_all[:nx]
    return np.array([int(np.argmax(x[x_off[j] : x_off[j + 1]])) for j in range(k)], dtype=np.int64)
