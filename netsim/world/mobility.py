"""Ground-user placement and mobility models (ns-3 names and parameter meanings).

Every model is a strategy with one method, ``step(pos, slot_s, rng) -> vel``,
called at each slot boundary (every Δt): it returns each user's velocity for
the next slot, which is then held constant for the whole slot, as the paper
assumes. A velocity is accepted only if the straight path of the slot stays in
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
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from netsim.config.schema import UsersSection
from netsim.errors import ConfigError
from netsim.world.buildings import Buildings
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

    def draw(self, users: IntArray, rng: np.random.Generator) -> FloatArray:
        """One candidate point per listed user (may be inside a building; callers check)."""
        n = len(users)
        if len(self.centres) == 0:
            w, h = self.area.size_m
            return np.column_stack([rng.uniform(0, w, n), rng.uniform(0, h, n)])
        r = self.radius_m * np.sqrt(rng.uniform(0, 1, n))
        a = rng.uniform(0, 2 * np.pi, n)
        c = self.centres[self.home[users]]
        return c + np.column_stack([r * np.cos(a), r * np.sin(a)])


def make_allocator(cfg: UsersSection, area: Area, rng: np.random.Generator) -> Allocator:
    if cfg.placement == "uniform":
        return Allocator(area, np.zeros((0, 2)), 0.0, np.full(cfg.count, -1, np.int64))
    w, h = area.size_m
    r = cfg.hotspot_radius_m
    centres = np.column_stack([rng.uniform(r, w - r, cfg.hotspots), rng.uniform(r, h - r, cfg.hotspots)])
    home = rng.integers(0, cfg.hotspots, cfg.count).astype(np.int64)
    return Allocator(area, centres, r, home)


def place_users(cfg: UsersSection, alloc: Allocator, rng: np.random.Generator) -> FloatArray:
    """Initial positions: outside buildings, at least ``min_separation_m`` apart.

    Rejection sampling in batches; the separation test uses a hash grid of cells of the
    separation's size, so placing n users costs O(n), not O(n²).
    """
    n = cfg.count
    pos = np.zeros((n, 2))
    todo = np.arange(n, dtype=np.int64)
    sep = cfg.min_separation_m
    sep2 = sep * sep
    grid: dict[tuple[int, int], list[int]] = {}
    for _ in range(200):
        if len(todo) == 0:
            return pos
        cand = alloc.draw(todo, rng)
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
            clash = False
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for j in grid.get((cx + dx, cy + dy), ()):
                        if (pos[j, 0] - x) ** 2 + (pos[j, 1] - y) ** 2 < sep2:
                            clash = True
                            break
                    if clash:
                        break
                if clash:
                    break
            if clash:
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
    """A ground-user mobility model: velocities for the next slot."""

    def step(self, pos: FloatArray, slot_s: float, rng: np.random.Generator) -> FloatArray: ...


def _speed_cap(vel: FloatArray, v_max: float) -> FloatArray:
    s = np.hypot(vel[:, 0], vel[:, 1])
    scale = np.where(s > v_max, v_max / np.where(s > 0, s, 1.0), 1.0)
    return vel * scale[:, None]


def resolve(
    area: Area, pos: FloatArray, vel: FloatArray, slot_s: float, rng: np.random.Generator
) -> FloatArray:
    """Replace every velocity whose slot path is not free by a reflection, or by zero.

    Tries, in order: reflect x, reflect y, reverse; then eight random headings at
    the same speed; then standing still (always free).
    """
    vel = vel.copy()
    bad = np.flatnonzero(~area.path_free(pos, pos + vel * slot_s))
    if len(bad) == 0:
        return vel
    speed = np.hypot(vel[bad, 0], vel[bad, 1])
    heads = rng.uniform(0, 2 * np.pi, (8, len(bad)))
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


class RandomWaypoint:
    """ns-3 ``RandomWaypointMobilityModel``: walk to a random waypoint, pause, repeat.

    Speed ~ U[min_speed_mps, v_max] per leg, pause ~ U[0, pause_s] rounded up to
    whole slots; waypoints come from the user's position allocator and are kept
    only if the straight path to them is free.
    """

    def __init__(self, cfg: UsersSection, alloc: Allocator) -> None:
        n = cfg.count
        self.cfg = cfg
        self.alloc = alloc
        self.waypoint = np.zeros((n, 2))
        self.speed = np.zeros(n)
        self.moving = np.zeros(n, dtype=bool)
        self.pause_slots = np.zeros(n, dtype=np.int64)

    def step(self, pos: FloatArray, slot_s: float, rng: np.random.Generator) -> FloatArray:
        p = self.cfg.random_waypoint
        vel = np.zeros_like(pos)
        pausing = self.pause_slots > 0
        self.pause_slots[pausing] -= 1
        need = np.flatnonzero(~self.moving & ~pausing)
        for _ in range(30):
            if len(need) == 0:
                break
            cand = self.alloc.draw(need, rng)
            ok = self.alloc.area.inside(cand) & self.alloc.area.path_free(pos[need], cand)
            got = need[ok]
            self.waypoint[got] = cand[ok]
            lo = min(p.min_speed_mps, self.cfg.speed_mps)
            self.speed[got] = rng.uniform(lo, self.cfg.speed_mps, len(got))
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
            self.pause_slots[done] = np.ceil(rng.uniform(0, p.pause_s, len(done)) / slot_s).astype(np.int64)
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

    def step(self, pos: FloatArray, slot_s: float, rng: np.random.Generator) -> FloatArray:
        c = self.cfg.random_walk
        redraw = np.flatnonzero(self.left <= 0)
        s = rng.uniform(min(c.min_speed_mps, self.cfg.speed_mps), self.cfg.speed_mps, len(redraw))
        h = rng.uniform(0, 2 * np.pi, len(redraw))
        self.vel[redraw] = np.column_stack([s * np.cos(h), s * np.sin(h)])
        self.left[redraw] = max(1, round(c.change_every_s / slot_s))
        self.left -= 1
        self.vel = resolve(self.area, pos, self.vel, slot_s, rng)
        return _speed_cap(self.vel, self.cfg.speed_mps)


class GaussMarkov:
    """ns-3 ``GaussMarkovMobilityModel`` with TimeStep = Δt.

    s_n = α·s_{n−1} + (1 − α)·s̄ + √(1 − α²)·σ_s·x,  d_n likewise with σ_d,
    x ~ N(0, 1); speed clipped to [0, v_max]. Mean heading d̄ ~ U[0, 2π) per user,
    reflected with the velocity when a wall or building is hit.
    """

    def __init__(self, cfg: UsersSection, area: Area, rng: np.random.Generator) -> None:
        n = cfg.count
        g = cfg.gauss_markov
        self.cfg = cfg
        self.area = area
        self.speed = np.full(n, min(g.mean_speed_mps, cfg.speed_mps))
        self.mean_dir = rng.uniform(0, 2 * np.pi, n)
        self.dir = self.mean_dir.copy()

    def step(self, pos: FloatArray, slot_s: float, rng: np.random.Generator) -> FloatArray:
        g = self.cfg.gauss_markov
        n = len(self.speed)
        a = g.alpha
        k = math.sqrt(max(0.0, 1 - a * a))
        self.speed = (
            a * self.speed + (1 - a) * g.mean_speed_mps + k * g.speed_std_mps * rng.standard_normal(n)
        )
        self.speed = np.clip(self.speed, 0.0, self.cfg.speed_mps)
        self.dir = a * self.dir + (1 - a) * self.mean_dir + k * g.direction_std_rad * rng.standard_normal(n)
        want = np.column_stack([self.speed * np.cos(self.dir), self.speed * np.sin(self.dir)])
        vel = resolve(self.area, pos, want, slot_s, rng)
        turned = np.flatnonzero(np.any(vel != want, axis=1) & (np.hypot(vel[:, 0], vel[:, 1]) > 0))
        if len(turned):
            new_dir = np.arctan2(vel[turned, 1], vel[turned, 0])
            self.mean_dir[turned] += new_dir - self.dir[turned]
            self.dir[turned] = new_dir
        return _speed_cap(vel, self.cfg.speed_mps)


class ConstantVelocity:
    """ns-3 ``ConstantVelocityMobilityModel``: speed v_max, random heading, kept until a
    wall or a building reflects it."""

    def __init__(self, cfg: UsersSection, area: Area, rng: np.random.Generator) -> None:
        h = rng.uniform(0, 2 * np.pi, cfg.count)
        self.cfg = cfg
        self.area = area
        self.vel = cfg.speed_mps * np.column_stack([np.cos(h), np.sin(h)])

    def step(self, pos: FloatArray, slot_s: float, rng: np.random.Generator) -> FloatArray:
        self.vel = resolve(self.area, pos, self.vel, slot_s, rng)
        return _speed_cap(self.vel, self.cfg.speed_mps)


def make_mobility(cfg: UsersSection, alloc: Allocator, rng: np.random.Generator) -> Mobility:
    if cfg.mobility == "random_waypoint":
        return RandomWaypoint(cfg, alloc)
    if cfg.mobility == "random_walk":
        return RandomWalk(cfg, alloc.area)
    if cfg.mobility == "gauss_markov":
        return GaussMarkov(cfg, alloc.area, rng)
    return ConstantVelocity(cfg, alloc.area, rng)
