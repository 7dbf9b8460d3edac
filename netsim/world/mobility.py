"""Ground-user placement and mobility models (ns-3 names and parameter meanings).

Every model is a strategy with two methods: ``start(pos, slot_s, draws)``, which
puts the users into the model's stationary regime at time 0 (``users.start =
"stationary"``), and ``step(pos, slot_s, draws, k) -> vel``, called at each slot
boundary k (every Δt): it returns each user's velocity for the next slot, which
is then held constant for the whole slot, as the paper assumes. Every random
number is a draw of :class:`~netsim.rng.Draws` named by (user, slot index k,
purpose), so a user's path depends on nothing but the seed and its own id.

A velocity is accepted only if the straight path of the slot stays in
the region and touches no building footprint; otherwise the model reflects it
(off walls and buildings) or, failing that, the user waits one slot. So users
never leave the region, never enter a building and never exceed ``v_max``.

Deviations from ns-3 forced by the held-velocity rule (documented in
``docs/model.md``): a random-waypoint leg's last slot is slowed so the user
arrives exactly at the slot's end, and pauses and random-walk redraw periods
are whole numbers of slots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, assert_never

import numpy as np
from numpy.typing import NDArray

from netsim.config.schema import UsersSection
from netsim.errors import ConfigError
from netsim.rng import Draws
from netsim.world.buildings import Buildings
from netsim.world.cells import Cells, clash_nearby
from netsim.world.los import blocked, inside_footprint

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class Area:
    """Where users may stand: a rectangle ``[0, W] x [0, H]`` minus building footprints."""

    size_m: tuple[float, float]
    buildings: Buildings

    def inside(self, xy: FloatArray) -> NDArray[np.bool_]:
        w, h = self.size_m
        ok = (xy[:, 0] >= 0) & (xy[:, 0] <= w) & (xy[:, 1] >= 0) & (xy[:, 1] <= h)
        return ok & ~inside_footprint(self.buildings, xy)

    def path_free(self, p: FloatArray, q: FloatArray) -> NDArray[np.bool_]:
        """Straight ground path p→q stays in the region and touches no footprint."""
        w, h = self.size_m
        ok = (q[:, 0] >= 0) & (q[:, 0] <= w) & (q[:, 1] >= 0) & (q[:, 1] <= h)
        return ok & ~blocked(self.buildings, p, q)


@dataclass(frozen=True)
class Allocator:
    """Positions drawn uniformly in the region, or in a user's hotspot disc.

    Like ns-3's position allocators (``RandomRectanglePositionAllocator``,
    ``RandomDiscPositionAllocator``); random-waypoint draws its waypoints here too.
    """

    area: Area
    centres: FloatArray  # (H, 2) hotspot centres, or (0, 2) for uniform
    radius_m: float
    home: IntArray  # (N,) hotspot of each user, -1 for uniform

    def draw(self, users: IntArray, u: FloatArray) -> FloatArray:
        """One candidate point per listed user from two uniforms each, ``u[:, :2]``
        (the point may be inside a building; callers check)."""
        if len(self.centres) == 0:
            w, h = self.area.size_m
            return np.column_stack([u[:, 0] * w, u[:, 1] * h])
        r = self.radius_m * np.sqrt(u[:, 0])
        a = 2 * np.pi * u[:, 1]
        c = self.centres[self.home[users]]
        return c + np.column_stack([r * np.cos(a), r * np.sin(a)])

    @property
    def longest_leg_m(self) -> float:
        """The longest straight path between two points this allocator can draw."""
        if len(self.centres) == 0:
            return math.hypot(*self.area.size_m)
        return 2.0 * self.radius_m


def make_allocator(cfg: UsersSection, area: Area, draws: Draws) -> Allocator:
    if cfg.placement == "uniform":
        return Allocator(area, np.zeros((0, 2)), 0.0, np.full(cfg.count, -1, np.int64))
    w, h = area.size_m
    r = cfg.hotspot_radius_m
    u = draws.uniform("hotspots", np.arange(cfg.hotspots))
    centres = np.column_stack([r + u[:, 0] * (w - 2 * r), r + u[:, 1] * (h - 2 * r)])
    pick = draws.uniform("hotspots", np.arange(cfg.count), sub=1)[:, 0]
    home = np.minimum((pick * cfg.hotspots).astype(np.int64), cfg.hotspots - 1)
    return Allocator(area, centres, r, home)


def place_users(cfg: UsersSection, alloc: Allocator, draws: Draws) -> FloatArray:
    """Initial positions: outside buildings, at least ``min_separation_m`` apart.

    Rejection sampling in batches; the separation test uses a hash grid of cells of the
    separation's size, so placing n users costs O(n), not O(n²).
    """
    n = cfg.count
    pos = np.zeros((n, 2))
    todo = np.arange(n, dtype=np.int64)
    sep = cfg.min_separation_m
    sep2 = sep * sep
    grid: Cells = {}
    for attempt in range(200):
        if len(todo) == 0:
            return pos
        cand = alloc.draw(todo, draws.uniform("placement", todo, sub=attempt))
        ok = np.flatnonzero(alloc.area.inside(cand))
        if sep <= 0:
            pos[todo[ok]] = cand[ok]
            todo = np.delete(todo, ok)
            continue
        kept: list[int] = []
        cells = np.floor(cand / sep).astype(np.int64)
        for k in ok:
            cx, cy = int(cells[k, 0]), int(cells[k, 1])
            x, y = cand[k]

            def clash(j: int, x: float = x, y: float = y) -> bool:
                return bool((pos[j, 0] - x) ** 2 + (pos[j, 1] - y) ** 2 < sep2)

            if clash_nearby(grid, cx, cy, clash):
                continue
            i = int(todo[k])
            pos[i] = cand[k]
            grid.setdefault((cx, cy), []).append(i)
            kept.append(int(k))
        todo = np.delete(todo, kept)
    raise ConfigError(
        "users.count",
        f"could not place {len(todo)} of {n} users outside the buildings at "
        f"users.min_separation_m={cfg.min_separation_m} m",
    )


class Mobility(Protocol):
    """A ground-user mobility model: a stationary start, then velocities slot by slot."""

    def start(self, pos: FloatArray, slot_s: float, draws: Draws) -> FloatArray: ...

    def step(self, pos: FloatArray, slot_s: float, draws: Draws, k: int) -> FloatArray: ...


# Purposes of the "mobility" draws at one slot (the counter's slot word).
_WAYPOINT, _PAUSE, _HEADINGS, _REDRAW, _GAUSS = 0, 1, 2, 3, 4


def _speed_cap(vel: FloatArray, v_max: float) -> FloatArray:
    s = np.hypot(vel[:, 0], vel[:, 1])
    scale = np.where(s > v_max, v_max / np.where(s > 0, s, 1.0), 1.0)
    return vel * scale[:, None]


def resolve(area: Area, pos: FloatArray, vel: FloatArray, slot_s: float, draws: Draws, k: int) -> FloatArray:
    """Replace every velocity whose slot path is not free by a reflection, or by zero.

    Tries, in order: reflect x, reflect y, reverse; then eight random headings at
    the same speed; then standing still (always free).
    """
    vel = vel.copy()
    bad = np.flatnonzero(~area.path_free(pos, pos + vel * slot_s))
    if len(bad) == 0:
        return vel
    speed = np.hypot(vel[bad, 0], vel[bad, 1])
    u = np.hstack([draws.uniform("mobility", bad, time=k, sub=j, slot=_HEADINGS) for j in (0, 1)])
    heads = 2 * np.pi * u.T  # (8, len(bad))
    flips = (np.array([-1.0, 1.0]), np.array([1.0, -1.0]), np.array([-1.0, -1.0]))
    cands = [vel[bad] * f for f in flips]
    cands += [np.column_stack([speed * np.cos(h), speed * np.sin(h)]) for h in heads]
    pending = np.ones(len(bad), dtype=bool)
    for cand in cands:
        idx = np.flatnonzero(pending)
        if len(idx) == 0:
            break
        ok = area.path_free(pos[bad[idx]], pos[bad[idx]] + cand[idx] * slot_s)
        vel[bad[idx[ok]]] = cand[idx[ok]]
        pending[idx[ok]] = False
    vel[bad[pending]] = 0.0
    return vel


def _uniform_speed(lo: float, hi: float, u: FloatArray) -> FloatArray:
    return lo + (hi - lo) * u


class RandomWaypoint:
    """ns-3 ``RandomWaypointMobilityModel``: walk to a random waypoint, pause, repeat.

    Speed ~ U[min_speed_mps, v_max] per leg, pause ~ U[0, pause_s] rounded up to
    whole slots; waypoints come from the user's position allocator and are kept
    only if the straight path to them is free.
    """

    START_ROUNDS = 10_000  # rejection rounds of the stationary start (acceptance is >= ~1/3 here)

    def __init__(self, cfg: UsersSection, alloc: Allocator) -> None:
        n = cfg.count
        self.cfg = cfg
        self.alloc = alloc
        self.waypoint = np.zeros((n, 2))
        self.speed = np.zeros(n)
        self.moving = np.zeros(n, dtype=bool)
        self.pause_slots = np.zeros(n, dtype=np.int64)

    @property
    def min_speed(self) -> float:
        return min(self.cfg.random_waypoint.min_speed_mps, self.cfg.speed_mps)

    def start(self, pos: FloatArray, slot_s: float, draws: Draws) -> FloatArray:
        """The exact stationary regime of this (slotted) random waypoint, drawn per user.

        Perfect simulation (Le Boudec & Vojnović, INFOCOM 2005; Navidi & Camp 2004) of
        the model as netsim runs it. The waypoint chain moves from m to a uniform point
        of the allocator visible from m, so its stationary law is uniform over visible
        pairs (m0, m1); a cycle (leg m0 → m1 at speed v, then p pause slots) lasts
        D = ceil(|m1 − m0|/(v·Δt)) + p slots. The state at a random time is a cycle
        drawn with weight D and a uniform slot j of it. Candidates draw v from the
        density ∝ 1/v on [v_min, v_max] and are accepted with probability
        D·v / (L_max/Δt + v_max·(1 + p_max)), which is the weight D times the ratio of
        the uniform speed law to the proposal (an exact rejection sampler whose
        acceptance does not vanish as v_min → 0). Users who are pausing start at m1
        with D − j pause slots left; the others start at m0 + j·v·Δt along the leg.
        """
        n = len(pos)
        vmax, lo = self.cfg.speed_mps, self.min_speed
        if n == 0 or vmax == 0:
            return pos
        if lo <= 0:  # check_scenario refuses this: there is no stationary regime
            raise ValueError(f"random waypoint needs a minimum speed > 0 (got {lo})")
        pmax = self.cfg.random_waypoint.pause_s
        kp_max = math.ceil(pmax / slot_s) if pmax > 0 else 0
        bound = self.alloc.longest_leg_m / slot_s + vmax * (1 + kp_max)
        out = pos.copy()
        todo = np.arange(n, dtype=np.int64)
        area = self.alloc.area
        for attempt in range(self.START_ROUNDS):
            if len(todo) == 0:
                return out
            ends = draws.uniform("mobility_start", todo, sub=attempt, slot=0)
            rest = draws.uniform("mobility_start", todo, sub=attempt, slot=1)
            m0 = self.alloc.draw(todo, ends[:, 0:2])
            m1 = self.alloc.draw(todo, ends[:, 2:4])
            v = lo * (vmax / lo) ** rest[:, 0]
            leg = np.hypot(*(m1 - m0).T)
            k_move = np.maximum(np.ceil(leg / (v * slot_s)), 1.0)
            k_pause = np.ceil(rest[:, 1] * pmax / slot_s) if pmax > 0 else np.zeros(len(todo))
            cycle = k_move + k_pause
            ok = area.inside(m0) & area.inside(m1) & area.path_free(m0, m1) & (leg > 0)
            ok &= rest[:, 2] * bound < cycle * v
            if not ok.any():
                continue
            j = np.minimum(np.floor(rest[ok, 3] * cycle[ok]), cycle[ok] - 1)
            users = todo[ok]
            moving = j < k_move[ok]
            unit = (m1[ok] - m0[ok]) / leg[ok][:, None]
            along = np.where(moving, j * v[ok] * slot_s, 0.0)
            out[users] = np.where(moving[:, None], m0[ok] + unit * along[:, None], m1[ok])
            self.waypoint[users] = m1[ok]
            self.speed[users] = v[ok]
            self.moving[users] = moving
            self.pause_slots[users] = np.where(moving, 0, cycle[ok] - j).astype(np.int64)
            todo = todo[~ok]
        raise ConfigError(
            "users.start",
            f"no stationary random-waypoint start found for {len(todo)} users in "
            f"{self.START_ROUNDS} rounds (is the free area tiny?); set users.start = 'uniform'",
        )

    def step(self, pos: FloatArray, slot_s: float, draws: Draws, k: int) -> FloatArray:
        p = self.cfg.random_waypoint
        vel = np.zeros_like(pos)
        pausing = self.pause_slots > 0
        self.pause_slots[pausing] -= 1
        need = np.flatnonzero(~self.moving & ~pausing)
        for attempt in range(30):
            if len(need) == 0:
                break
            u = draws.uniform("mobility", need, time=k, sub=attempt, slot=_WAYPOINT)
            cand = self.alloc.draw(need, u)
            ok = self.alloc.area.inside(cand) & self.alloc.area.path_free(pos[need], cand)
            got = need[ok]
            self.waypoint[got] = cand[ok]
            self.speed[got] = _uniform_speed(self.min_speed, self.cfg.speed_mps, u[ok, 2])
            self.moving[got] = True
            need = need[~ok]
        mv = np.flatnonzero(self.moving)
        delta = self.waypoint[mv] - pos[mv]
        dist = np.hypot(delta[:, 0], delta[:, 1])
        reach = self.speed[mv] * slot_s
        arrive = dist <= reach
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = np.where(dist[:, None] > 0, delta / np.where(dist > 0, dist, 1.0)[:, None], 0.0)
        vel[mv] = np.where(arrive[:, None], delta / slot_s, unit * self.speed[mv][:, None])
        done = mv[arrive]
        self.moving[done] = False
        if p.pause_s > 0 and len(done):
            u = draws.uniform("mobility", done, time=k, slot=_PAUSE)[:, 0]
            self.pause_slots[done] = np.ceil(u * p.pause_s / slot_s).astype(np.int64)
        return _speed_cap(vel, self.cfg.speed_mps)


class RandomWalk:
    """ns-3 ``RandomWalk2dMobilityModel`` (Mode=Time): new speed and heading every period.

    Speed ~ U[min_speed_mps, v_max], heading ~ U[0, 2π); the period
    ``change_every_s`` is rounded to whole slots (at least one). Reflects off the
    region's walls and off buildings.
    """

    def __init__(self, cfg: UsersSection, area: Area) -> None:
        self.cfg = cfg
        self.area = area
        self.vel = np.zeros((cfg.count, 2))
        self.left = np.zeros(cfg.count, dtype=np.int64)

    def period(self, slot_s: float) -> int:
        """The redraw period in whole slots (at least one)."""
        return max(1, round(self.cfg.random_walk.change_every_s / slot_s))

    def _draw(self, users: IntArray, u: FloatArray) -> FloatArray:
        c = self.cfg.random_walk
        s = _uniform_speed(min(c.min_speed_mps, self.cfg.speed_mps), self.cfg.speed_mps, u[:, 0])
        h = 2 * np.pi * u[:, 1]
        return np.column_stack([s * np.cos(h), s * np.sin(h)])

    def start(self, pos: FloatArray, slot_s: float, draws: Draws) -> FloatArray:
        """Stationary: positions uniform (placement) and an isotropic velocity of the model's
        speed law are invariant for reflected motion (the billiard flow keeps Liouville
        measure); each user is at a uniform phase of its redraw period."""
        users = np.arange(len(pos))
        u = draws.uniform("mobility_start", users)
        self.vel = self._draw(users, u)
        period = self.period(slot_s)
        self.left = np.minimum(np.floor(u[:, 2] * period), period - 1).astype(np.int64)
        return pos

    def step(self, pos: FloatArray, slot_s: float, draws: Draws, k: int) -> FloatArray:
        redraw = np.flatnonzero(self.left <= 0)
        if len(redraw):
            self.vel[redraw] = self._draw(redraw, draws.uniform("mobility", redraw, time=k, slot=_REDRAW))
        self.left[redraw] = self.period(slot_s)
        self.left -= 1
        self.vel = resolve(self.area, pos, self.vel, slot_s, draws, k)
        return _speed_cap(self.vel, self.cfg.speed_mps)


class GaussMarkov:
    """ns-3 ``GaussMarkovMobilityModel`` with TimeStep = Δt.

    s_n = α·s_{n−1} + (1 − α)·s̄ + √(1 − α²)·σ_s·x,  d_n likewise with σ_d,
    x ~ N(0, 1); speed clipped to [0, v_max]. Mean heading d̄ ~ U[0, 2π) per user,
    reflected with the velocity when a wall or building is hit.
    """

    def __init__(self, cfg: UsersSection, area: Area, draws: Draws) -> None:
        n = cfg.count
        g = cfg.gauss_markov
        self.cfg = cfg
        self.area = area
        self.speed = np.full(n, min(g.mean_speed_mps, cfg.speed_mps))
        self.mean_dir = 2 * np.pi * draws.uniform("mobility_start", np.arange(n), sub=1)[:, 0]
        self.dir = self.mean_dir.copy()

    def start(self, pos: FloatArray, slot_s: float, draws: Draws) -> FloatArray:
        """Stationary: the AR(1) speed and heading start from their stationary laws
        N(s̄, σ_s²) and N(d̄, σ_d²) (speed clipped as in every step); positions uniform."""
        g = self.cfg.gauss_markov
        z = draws.normal("mobility_start", np.arange(len(pos)))
        self.speed = np.clip(g.mean_speed_mps + g.speed_std_mps * z[:, 0], 0.0, self.cfg.speed_mps)
        self.dir = self.mean_dir + g.direction_std_rad * z[:, 1]
        return pos

    def step(self, pos: FloatArray, slot_s: float, draws: Draws, k: int) -> FloatArray:
        g = self.cfg.gauss_markov
        n = len(self.speed)
        a = g.alpha
        c = math.sqrt(max(0.0, 1 - a * a))
        z = draws.normal("mobility", np.arange(n), time=k, slot=_GAUSS)
        self.speed = a * self.speed + (1 - a) * g.mean_speed_mps + c * g.speed_std_mps * z[:, 0]
        self.speed = np.clip(self.speed, 0.0, self.cfg.speed_mps)
        self.dir = a * self.dir + (1 - a) * self.mean_dir + c * g.direction_std_rad * z[:, 1]
        want = np.column_stack([self.speed * np.cos(self.dir), self.speed * np.sin(self.dir)])
        vel = resolve(self.area, pos, want, slot_s, draws, k)
        turned = np.flatnonzero(np.any(vel != want, axis=1) & (np.hypot(vel[:, 0], vel[:, 1]) > 0))
        if len(turned):
            new_dir = np.arctan2(vel[turned, 1], vel[turned, 0])
            self.mean_dir[turned] += new_dir - self.dir[turned]
            self.dir[turned] = new_dir
        return _speed_cap(vel, self.cfg.speed_mps)


class ConstantVelocity:
    """ns-3 ``ConstantVelocityMobilityModel``: speed v_max, random heading, kept until a
    wall or a building reflects it."""

    def __init__(self, cfg: UsersSection, area: Area, draws: Draws) -> None:
        h = 2 * np.pi * draws.uniform("mobility_start", np.arange(cfg.count), sub=1)[:, 0]
        self.cfg = cfg
        self.area = area
        self.vel = cfg.speed_mps * np.column_stack([np.cos(h), np.sin(h)])

    def start(self, pos: FloatArray, slot_s: float, draws: Draws) -> FloatArray:
        """Already stationary: uniform positions and isotropic headings at a fixed speed are
        invariant for reflected straight-line motion (the billiard flow keeps Liouville measure)."""
        return pos

    def step(self, pos: FloatArray, slot_s: float, draws: Draws, k: int) -> FloatArray:
        self.vel = resolve(self.area, pos, self.vel, slot_s, draws, k)
        return _speed_cap(self.vel, self.cfg.speed_mps)


def make_mobility(cfg: UsersSection, alloc: Allocator, draws: Draws) -> Mobility:
    match cfg.mobility:
        case "random_waypoint":
            return RandomWaypoint(cfg, alloc)
        case "random_walk":
            return RandomWalk(cfg, alloc.area)
        case "gauss_markov":
            return GaussMarkov(cfg, alloc.area, draws)
        case "constant_velocity":
            return ConstantVelocity(cfg, alloc.area, draws)
        case "trace":  # built from its file by netsim.engine.build.trace_mobility
            raise ValueError("a trace's mobility is built by trace_mobility")
        case _:
            assert_never(cfg.mobility)
