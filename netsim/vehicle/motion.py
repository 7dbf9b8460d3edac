"""How a UAV moves: with bounded speed and acceleration, straight or turning at speed.

A move starts at ``p0`` at time ``t0``, may first turn (``turn`` seconds at a constant
acceleration vector, from the velocity ``w`` to ``v0·u``: only a moving UAV on a trip turns),
then flies straight along the unit vector ``u`` and ends at rest after ``duration`` seconds in
all. Its straight part's speed is a trapezoid: linearly from ``v0`` to the cruise speed ``vc``
over ``ramp`` seconds, cruise, down to 0 over ``down`` seconds (``ramp = down = 0``: the
cruise starts and ends at once, the constant-speed motion of an unbounded acceleration).

A planning slot's move from rest (:func:`slot_moves`) lasts the whole slot Δt, like the
constant-speed model it generalises (arrive at the slot's end): every such move of a slot
shares the ramp

    τ = min(V_max / a_max, Δt / 2)   (v0 = 0, down = ramp = τ, dist = vc · (Δt − τ))

and so the shape of its progress s(t)/dist, whatever its distance. A UAV at rest covers at
most ``reach = min(V_max, a_max·τ)·(Δt − τ)`` in such a move (V_max·Δt with a_max = ∞,
a_max·Δt²/4 for a triangle), the most any rest-to-rest profile under both bounds covers; a
target beyond it is approached by ``reach`` and the UAV stops short. The acceleration of a
move of ``dist`` ≤ reach is vc/τ ≤ a_max. Because every such move has the same progress
shape, the least distance between two UAVs over the slot is that of two constant-speed moves
(closed form, used by the ``joint`` planner's separation).

A trip (:func:`trip_moves`, a_max finite) is a move to rest at a goal beyond the slot: from
rest the least-time straight one, up at a_max to V_max, cruise, down at a_max. It may outlast
the slot, and the UAV then enters the next slot moving; a moving UAV turns at speed onto the
line to its goal (:func:`turning_trips`: a constant acceleration vector of magnitude a_max, a
parabola, then the straight move from the speed it turned to) or brakes at a_max
(:func:`brake_moves`). From rest a trip covers 21.6 m in a 3 s slot
at V_max 12 m/s and a_max 5 m/s² (the suburb's) and 36 m a slot at cruise, where moves from
rest cover 11.25 m. :func:`least_distance` gives the least distance of two moves of any shape.

A return to base (:func:`direct_moves`) is the least-time profile at a given cruise speed:
ramp = vc/a_max, lasting dist/vc + ramp (a triangle when it is too short to reach vc).

The energy of any window of a move is integrated exactly for its speed profile:
P(vc)·t for the cruise, P(0)·t for the hover after it and 24-node Gauss–Legendre over each
ramp (:func:`netsim.vehicle.power.ramp_energy`) and over the smooth pieces of a turn
(:func:`turn_energy`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from netsim.vehicle.power import NODES, WEIGHTS, PowerModel, ramp_energy

FloatArray = NDArray[np.float64]


def slot_ramp(v_max: float, a_max: float, slot_s: float) -> float:
    """τ, the ramp time every move of a slot shares (0 with an unbounded acceleration)."""
    if math.isinf(a_max) or v_max == 0:
        return 0.0
    return min(v_max / a_max, slot_s / 2.0)


def slot_top_speed(v_max: float, a_max: float, slot_s: float) -> float:
    """The fastest cruise of a slot's move: V_max, or a_max·Δt/2 when a triangle is all there
    is time for."""
    tau = slot_ramp(v_max, a_max, slot_s)
    return v_max if tau == 0 else min(v_max, a_max * tau)


def slot_reach(v_max: float, a_max: float, slot_s: float) -> float:
    """The farthest a UAV at rest gets in one slot under both bounds, ending at rest."""
    return slot_top_speed(v_max, a_max, slot_s) * (slot_s - slot_ramp(v_max, a_max, slot_s))


@dataclass
class Moves:
    """One move per UAV (arrays of length K; ``p0``, ``u``, ``end`` and ``w`` are (K, 2)).

    A move may start with a *turn*: ``turn`` seconds at a constant acceleration vector
    (magnitude ≤ a_max) from the velocity ``w`` it has to ``v0·u`` (its path a parabola, its
    speed at most the larger of the two: the velocity moves on a straight segment). Then, from
    where the turn ends (:attr:`q`), its speed along ``u`` goes linearly from ``v0`` to ``vc``
    over ``ramp`` seconds, holds ``vc``, and goes linearly to 0 over its last ``down`` seconds;
    ``duration`` in all, the turn included. A move without a turn has ``turn = 0`` and
    ``w = v0·u``; a slot's move from rest has ``v0 = 0`` and ``down = ramp``."""

    t0: FloatArray
    duration: FloatArray
    ramp: FloatArray  # the straight part's first phase [s]: v0 → vc
    vc: FloatArray
    p0: FloatArray
    u: FloatArray
    end: FloatArray  # where it stops: its target, exactly, when it gets there (K, 2)
    v0: FloatArray  # the speed the straight part starts with [m/s]
    down: FloatArray  # the last phase's length [s]: vc → 0
    turn: FloatArray  # the turn's length [s] (0: none)
    w: FloatArray  # the velocity the move starts with (K, 2) [m/s]

    @property
    def turn_accel(self) -> FloatArray:
        """The turn's acceleration vector (0 where there is no turn)."""
        safe = np.where(self.turn > 0, self.turn, 1.0)[..., None]
        return np.asarray(
            np.where((self.turn > 0)[..., None], (self.u * self.v0[..., None] - self.w) / safe, 0.0)
        )

    @property
    def q(self) -> FloatArray:
        """Where the turn ends and the straight part starts (``p0`` without a turn)."""
        return np.asarray(self.p0 + (self.w + self.u * self.v0[..., None]) * (self.turn / 2.0)[..., None])

    def progress(self, t: float | FloatArray) -> FloatArray:
        """s(t): the distance flown along the straight part by time ``t`` (0 before it, its
        length after the end)."""
        x = np.clip(t - self.t0 - self.turn, 0.0, self.duration - self.turn)
        up, down, vc, v0, d = self.ramp, self.down, self.vc, self.v0, self.duration - self.turn
        safe_up = np.where(up > 0, up, 1.0)
        safe_down = np.where(down > 0, down, 1.0)
        x1 = np.minimum(x, up)
        first = v0 * x1 + (vc - v0) * x1**2 / (2.0 * safe_up)
        cruise = vc * np.clip(x - up, 0.0, d - (up + down))
        left = np.clip(x - (d - down), 0.0, down)  # time into the ramp down
        last = vc * (left - left**2 / (2.0 * safe_down))
        return np.asarray(np.where(up > 0, first, 0.0) + cruise + np.where(down > 0, last, 0.0))

    def state(self, t: float | FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position, velocity and acceleration vectors at ``t`` (right-continuous; broadcast
        over the moves' axes): at its start before ``t0``, at its end, at rest, after it."""
        x = t - self.t0
        turning = (x < self.turn)[..., None]
        xt = np.clip(x, 0.0, self.turn)[..., None]
        at = self.turn_accel
        on = ((x >= 0) & (x < self.duration))[..., None]
        over = (t >= self.t0 + self.duration)[..., None]
        line = self.q + self.u * self.progress(t)[..., None]
        pos = np.where(over, self.end, np.where(turning, self.p0 + self.w * xt + 0.5 * at * xt**2, line))
        vel = np.where(turning, self.w + at * xt, self.u * self._line_speed(x - self.turn)[..., None])
        acc = np.where(turning, at, self.u * self._line_accel(x - self.turn)[..., None])
        return np.asarray(pos), np.asarray(np.where(on, vel, 0.0)), np.asarray(np.where(on, acc, 0.0))

    def _line_speed(self, x: FloatArray) -> FloatArray:
        """The straight part's speed ``x`` s into it (0 outside it)."""
        up, down, vc, v0, d = self.ramp, self.down, self.vc, self.v0, self.duration - self.turn
        safe_up = np.where(up > 0, up, 1.0)
        safe_down = np.where(down > 0, down, 1.0)
        v = np.where(
            x < up, v0 + (vc - v0) * x / safe_up, np.where(x < d - down, vc, vc * (d - x) / safe_down)
        )
        return np.asarray(np.where((x >= 0) & (x < d), v, 0.0))

    def _line_accel(self, x: FloatArray) -> FloatArray:
        """The straight part's dV/dt along ``u`` ``x`` s into it (0 outside it)."""
        up, down, vc, v0, d = self.ramp, self.down, self.vc, self.v0, self.duration - self.turn
        safe_up = np.where(up > 0, up, 1.0)
        safe_down = np.where(down > 0, down, 1.0)
        acc = np.where(x < up, (vc - v0) / safe_up, np.where(x < d - down, 0.0, -vc / safe_down))
        return np.asarray(np.where((x >= 0) & (x < d), acc, 0.0))

    def position(self, t: float) -> FloatArray:
        """Every UAV's position at ``t`` (its end, exactly, once the move is over)."""
        return self.state(t)[0]

    def velocity(self, t: float) -> FloatArray:
        return self.state(t)[1]

    def speed(self, t: float | FloatArray) -> FloatArray:
        """|v(t)| (right-continuous: a move at its start has its first speed, at its end 0)."""
        v = self.state(t)[1]
        return np.asarray(np.hypot(v[..., 0], v[..., 1]))

    def accel(self, t: float | FloatArray) -> FloatArray:
        """The acceleration vector at ``t`` (right-continuous; 0 outside the move)."""
        return self.state(t)[2]

    def energy(self, model: PowerModel | None, a: float, b: float) -> FloatArray:
        """Each UAV's propulsion energy over [a, b] in J: the move's profile where it is on,
        hovering before and after it (``model`` None: 0)."""
        k = len(self.t0)
        if model is None:
            return np.zeros(k)
        up, down, vc, d = self.ramp, self.down, self.vc, self.duration
        t0 = self.t0 + self.turn
        phases = (  # (start, end, speed at start, speed at end), absolute times
            (t0, t0 + up, self.v0, vc),
            (t0 + up, self.t0 + d - down, vc, vc),
            (self.t0 + d - down, self.t0 + d, vc, np.zeros(k)),
        )
        lo, hi = np.maximum(self.t0, a), np.minimum(t0, b)
        total = turn_energy(model, self.w, self.turn_accel, lo - self.t0, hi - self.t0)
        flown = np.maximum(hi - lo, 0.0)
        for s0, s1, v0, v1 in phases:
            lo, hi = np.maximum(s0, a), np.minimum(s1, b)
            span = np.maximum(hi - lo, 0.0)
            length = np.where(s1 > s0, s1 - s0, 1.0)
            va = v0 + (v1 - v0) * np.clip((lo - s0) / length, 0.0, 1.0)
            vb = v0 + (v1 - v0) * np.clip((hi - s0) / length, 0.0, 1.0)
            total += ramp_energy(model, va, vb, span)
            flown += span
        hover = float(model.power_w(0.0))
        return np.asarray(total + hover * np.maximum((b - a) - flown, 0.0))


def turn_energy(
    model: PowerModel, w: FloatArray, acc: FloatArray, lo: FloatArray, hi: FloatArray
) -> FloatArray:
    """∫ P(|w + acc·x|) dx over [lo, hi] (each UAV's; 0 where hi ≤ lo): Gauss–Legendre on the
    pieces between the least speed's time and the times the speed crosses one of
    ``model.kinks_mps``, where P(|v|) is smooth."""
    k = len(w)
    out = np.zeros(k)
    live = np.flatnonzero(hi > lo)
    if len(live) == 0:
        return out
    w, acc, lo, hi = w[live], acc[live], lo[live], hi[live]
    aa = np.einsum("kc,kc->k", acc, acc)
    wa = np.einsum("kc,kc->k", w, acc)
    ww = np.einsum("kc,kc->k", w, w)
    cuts = [lo, hi, np.clip(-wa / np.where(aa > 0, aa, 1.0), lo, hi)]
    for v in model.kinks_mps:  # |w + acc·x|² = v²: aa·x² + 2·wa·x + ww − v² = 0
        disc = np.maximum(wa * wa - aa * (ww - v * v), 0.0)
        for sign in (-1.0, 1.0):
            root = np.where(aa > 0, (-wa + sign * np.sqrt(disc)) / np.where(aa > 0, aa, 1.0), lo)
            cuts.append(np.clip(root, lo, hi))
    edges = np.sort(np.stack(cuts, axis=-1), axis=-1)
    s, e = edges[:, :-1], edges[:, 1:]
    x = s[..., None] + (e - s)[..., None] * NODES  # (k, pieces, nodes)
    vel = w[:, None, None, :] + acc[:, None, None, :] * x[..., None]
    power = model.power_w(np.hypot(vel[..., 0], vel[..., 1]))
    out[live] = np.sum((power @ WEIGHTS) * (e - s), axis=-1)
    return out


def slot_moves(
    p: FloatArray, target: FloatArray, t0: float, slot_s: float, v_max: float, a_max: float
) -> Moves:
    """The slot's move of every UAV from rest at ``p`` toward ``target`` (arriving at the slot's
    end, or stopping ``reach`` short of a target beyond it)."""
    p = np.asarray(p, np.float64)
    delta = np.asarray(target, np.float64) - p
    dist = np.hypot(delta[:, 0], delta[:, 1])
    u = np.divide(delta, dist[:, None], out=np.zeros_like(delta), where=dist[:, None] > 0)
    tau = slot_ramp(v_max, a_max, slot_s)
    flown = np.minimum(dist, slot_reach(v_max, a_max, slot_s))
    k = len(p)
    top = slot_top_speed(v_max, a_max, slot_s)
    vc = np.minimum(flown / (slot_s - tau), top)  # = the top speed exactly where the target is beyond reach
    end = np.where((flown < dist)[:, None], p + u * flown[:, None], target)
    z = np.zeros(k)
    taus = np.full(k, tau)
    return Moves(
        np.full(k, float(t0)), np.full(k, float(slot_s)), taus, vc, p.copy(), u, end, z, taus.copy(),
        z.copy(), np.zeros((k, 2)),
    )  # fmt: skip


def direct_moves(p: FloatArray, target: FloatArray, t0: float, cruise_mps: float, a_max: float) -> Moves:
    """The least-time move of every UAV from rest at ``p`` to rest at ``target``, cruising at
    ``cruise_mps`` (a triangle below it when the distance is too short)."""
    p = np.asarray(p, np.float64)
    delta = np.asarray(target, np.float64) - p
    dist = np.hypot(delta[:, 0], delta[:, 1])
    u = np.divide(delta, dist[:, None], out=np.zeros_like(delta), where=dist[:, None] > 0)
    k = len(p)
    if math.isinf(a_max):
        tau = np.zeros(k)
        vc = np.full(k, float(cruise_mps))
    else:
        full = dist >= cruise_mps**2 / a_max
        vc = np.where(full, cruise_mps, np.sqrt(dist * a_max))
        tau = vc / a_max
    # at rest (vc = 0) a move of any length never ends; one of no length is over at once
    duration = np.where(vc > 0, dist / np.where(vc > 0, vc, 1.0) + tau, np.where(dist > 0, np.inf, 0.0))
    end = np.asarray(target, np.float64).copy()
    return Moves(
        np.full(k, float(t0)), duration, tau, vc, p.copy(), u, end, np.zeros(k), np.array(tau, copy=True),
        np.zeros(k), np.zeros((k, 2)),
    )  # fmt: skip


MOVING_MPS = 1e-6  # slower than this a UAV is at rest (a move's end, to rounding)


def travel_time(dist: FloatArray, v0: FloatArray, v_max: float, a_max: float) -> FloatArray:
    """The least time to cover ``dist`` ≥ 0 along a line starting at speed ``v0`` toward it
    and ending at rest, under both bounds (:func:`trip_moves`' profile); a UAV that cannot
    stop in ``dist`` brakes, turns and comes back (from rest, the same profile)."""
    dist = np.asarray(dist, np.float64)
    v0 = np.asarray(v0, np.float64)
    if v_max <= 0:  # it cannot fly
        return np.asarray(np.where(dist > 0, np.inf, 0.0))
    if math.isinf(a_max):
        return np.asarray(dist / v_max)
    stop = v0**2 / (2.0 * a_max)
    over = dist < stop
    d = np.where(over, stop - dist, dist)  # what is left after braking, from rest
    v = np.where(over, 0.0, v0)
    up, cruise, down, _ = _to_rest(d, v, v_max, a_max)
    return np.asarray(np.where(over, v0 / a_max, 0.0) + up + cruise + down)


def _to_rest(
    d: FloatArray, v0: FloatArray, v_max: float, a_max: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The least-time profile over ``d`` ≥ v0²/(2·a_max) from speed ``v0`` to rest: (time up
    to the top speed, cruise time, time down, the top speed)."""
    rise = (v_max**2 - v0**2) / (2.0 * a_max)
    fall = v_max**2 / (2.0 * a_max)
    full = rise + fall <= d
    top = np.where(full, v_max, np.sqrt(np.maximum(a_max * d + v0**2 / 2.0, v0**2)))
    up = np.maximum(top - v0, 0.0) / a_max
    cruise = np.where(full, (d - rise - fall) / v_max if v_max > 0 else 0.0, 0.0)
    return up, cruise, top / a_max, top


def trip_moves(
    p: FloatArray,
    vel: FloatArray,
    goal: FloatArray,
    t0: float,
    v_max: float,
    a_max: float,
    region: tuple[float, float] | None = None,
) -> Moves:
    """Each UAV's move from its state (position ``p``, velocity ``vel``) to rest at its
    ``goal``, under both bounds (a_max finite). From rest it is the least-time straight move
    (up at a_max to V_max, cruise, down at a_max; with ``region``, a stop beyond its edge is
    moved back onto it). A moving UAV first turns (:func:`turning_trips`): the fastest of
    turning onto the line to its goal at its own speed, at V_max or at 3/4, 1/2 or 1/4 of it,
    braking to rest and setting off from there, or flying on to the goal's projection on its
    line and stopping there (near an edge, where no turn may; such a move ends short of the
    goal). The move may outlast the slot: the next slot's move starts from where it is then,
    as it is."""
    p = np.asarray(p, np.float64)
    vel = np.asarray(vel, np.float64)
    if v_max <= 0:  # it cannot fly: it stops
        return brake_moves(p, vel, t0, a_max)
    goal = np.asarray(goal, np.float64)
    k = len(p)
    delta = goal - p
    far = np.hypot(delta[:, 0], delta[:, 1])
    u = np.divide(delta, far[:, None], out=np.zeros_like(delta), where=far[:, None] > 0)
    d = far if region is None else np.minimum(far, edge_distance(p, u, region))
    z = np.zeros(k)
    up, cruise, down, top = _to_rest(d, z, v_max, a_max)
    rest = Moves(
        np.full(k, float(t0)), up + cruise + down, up, top, p.copy(), u, p + u * d[:, None], z, down,
        z.copy(), np.zeros((k, 2)),
    )  # fmt: skip
    moving = np.hypot(vel[:, 0], vel[:, 1]) > MOVING_MPS
    if not np.any(moving):
        return rest
    return merge(rest, turning_trips(p, vel, goal, t0, v_max, a_max, region), moving)


# the fractions of V_max a moving UAV may turn at, besides its own speed and 0
TURN_SPEEDS = (1.0, 0.75, 0.5, 0.25)
TURN_STEPS = 16  # secant steps for the line a turn ends on
TURN_TOL = 1e-11  # the largest miss of a turn's line [rad] that counts as converged


def turning_trips(
    p: FloatArray,
    vel: FloatArray,
    goal: FloatArray,
    t0: float,
    v_max: float,
    a_max: float,
    region: tuple[float, float] | None = None,
) -> Moves:
    """Each moving UAV's trip to rest at ``goal`` (inside ``region``, or moved onto it): a turn
    at a_max (a constant acceleration vector) from its velocity w to s·u, with u the line from
    where the turn ends, q = p + (w + s·u)·T/2, to the goal, then the least-time straight move
    along u from speed s to rest there. Of s ∈ {|w|} ∪ ``TURN_SPEEDS``·V_max ∪ {0}, and of
    flying on along its line to the goal's projection on it (then from rest; braking where the
    projection is nearer than it can stop), the earliest arrival at the goal is taken, ties to
    the first (its own speed: straight on where the goal is on its line; V_max or a fraction
    of it: the rest of such a turn planned in an earlier slot is the same turn, so it is flown
    as planned). A turn at s > 0 is taken only where it can stop at the goal (|g − q| ≥
    s²/(2·a_max)), its line converged (:func:`_turn_onto`) and, with ``region``, braking
    straight on from anywhere on its arc stops inside (:func:`_brakes_inside`). s = 0 is
    braking to rest straight on, then setting off from rest, and the projection is straight on:
    both stay inside, as every trip's line ends inside."""
    p = np.asarray(p, np.float64)
    vel = np.asarray(vel, np.float64)
    goal = np.asarray(goal, np.float64)
    if region is not None:
        goal = np.clip(goal, 0.0, np.asarray(region, np.float64))
    k = len(p)
    v0 = np.hypot(vel[:, 0], vel[:, 1])
    heading = np.divide(vel, v0[:, None], out=np.zeros_like(vel), where=v0[:, None] > 0)
    stop = v0 * v0 / (2.0 * a_max)
    best = np.full(k, np.inf)
    out: Moves | None = None
    speeds = [("turn", v0)] + [("turn", np.full(k, f * v_max)) for f in TURN_SPEEDS]
    for kind, s in [*speeds, ("brake", np.zeros(k)), ("line", v0)]:
        rest = np.zeros(k)  # the time from rest after it, for the line's projection
        if kind == "line":
            u, turn, q = heading, np.zeros(k), p
            d = np.einsum("kc,kc->k", goal - p, heading)
            if region is not None:
                d = np.minimum(d, edge_distance(p, heading, region))
            d = np.maximum(d, stop)
            rest = travel_time(np.hypot(*(goal - (p + heading * d[:, None])).T), np.zeros(k), v_max, a_max)
            ok = np.ones(k, dtype=bool)
        elif kind == "brake":
            turn = v0 / a_max
            q = p + vel * (turn / 2.0)[:, None]
            delta = goal - q
            d = np.hypot(delta[:, 0], delta[:, 1])
            u = np.where((d > 0)[:, None], delta / np.where(d > 0, d, 1.0)[:, None], heading)
            ok = np.ones(k, dtype=bool)
        else:
            u, turn, q, d, ok = _turn_onto(p, vel, v0, heading, goal, s, a_max)
            need = s * s / (2.0 * a_max)
            ok &= d >= need - 1e-9 * np.maximum(need, 1.0)  # rounding: a trip's own ramp down
            if region is not None:
                accel = (u * s[:, None] - vel) / np.where(turn > 0, turn, 1.0)[:, None]
                inside = _brakes_inside(p, vel, accel, turn, np.maximum(v0, s), a_max, region)
                ok &= (turn == 0) | inside
        d = np.maximum(d, s * s / (2.0 * a_max))
        up, cruise, down, top = _to_rest(d, s, v_max, a_max)
        time = turn + up + cruise + down
        take_it = ok & (time + rest < best - 1e-9)  # ties (to rounding) to the first
        cand = Moves(
            np.full(k, float(t0)), time, up, top, p.copy(), u, q + u * d[:, None], s, down, turn, vel.copy()
        )
        out = cand if out is None else merge(out, cand, take_it)
        best = np.where(take_it, time + rest, best)
    assert out is not None
    return out


def _turn_onto(
    p: FloatArray,
    vel: FloatArray,
    v0: FloatArray,
    heading: FloatArray,
    goal: FloatArray,
    s: FloatArray,
    a_max: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """The turn from ``vel`` onto the line to ``goal`` at speed ``s`` > 0: (u, its length T,
    where it ends q, the distance d along u from q to the goal, converged). u = (cos θ, sin θ)
    with θ a root of F(θ) = ∠(g − q(θ)) − θ (wrapped to ±π): secant steps from the goal's
    direction and the fixed-point step after it, a fixed-point step where the secant's is
    undefined; converged where |F| ≤ ``TURN_TOL`` after ``TURN_STEPS``. A turn of no angle
    (|s·u − w| ≤ 10⁻⁹·|w|) is none: T = 0 and u its heading."""

    def unit(theta: FloatArray) -> FloatArray:
        return np.stack([np.cos(theta), np.sin(theta)], axis=-1)

    def miss(theta: FloatArray) -> FloatArray:
        u = unit(theta)
        turn = np.hypot(*(u * s[:, None] - vel).T) / a_max
        delta = goal - (p + (vel + u * s[:, None]) * (turn / 2.0)[:, None])
        phi = np.where(np.hypot(*delta.T) > 0, np.arctan2(delta[:, 1], delta[:, 0]), theta)
        return np.asarray(np.angle(np.exp(1j * (phi - theta))))

    e = goal - p
    direction = np.where((np.hypot(*e.T) > 0)[:, None], e, heading)
    x0 = np.arctan2(direction[:, 1], direction[:, 0])
    f0 = miss(x0)
    x1 = x0 + f0
    f1 = miss(x1)
    for _ in range(TURN_STEPS):
        den = f1 - f0
        secant = np.abs(den) > 1e-300
        x2 = np.where(secant, x1 - f1 * (x1 - x0) / np.where(secant, den, 1.0), x1 + f1)
        x0, f0 = x1, f1
        x1 = np.where(np.abs(f1) > 0, x2, x1)  # a root found stays
        f1 = miss(x1)
    u = unit(x1)
    dv = np.hypot(*(u * s[:, None] - vel).T)
    none = dv <= 1e-9 * v0
    u = np.where(none[:, None], heading, u)
    turn = np.where(none, 0.0, dv / a_max)
    q = p + (vel + u * s[:, None]) * (turn / 2.0)[:, None]
    d = np.einsum("kc,kc->k", goal - q, u)
    return u, turn, q, d, np.asarray(np.abs(f1) <= TURN_TOL)


def _brakes_inside(
    p: FloatArray,
    w: FloatArray,
    acc: FloatArray,
    turn: FloatArray,
    top: FloatArray,
    a_max: float,
    region: tuple[float, float],
) -> NDArray[np.bool_]:
    """Whether braking straight on at ``a_max`` from anywhere on each arc x(t) = p + w·t +
    acc·t²/2, t ∈ [0, turn], at speeds ≤ ``top``, stops inside the region. The stop, x + v·|v|/(2a),
    is per coordinate at least x_c + min(v_c, 0)·top/(2a) and at most x_c + max(v_c, 0)·top/(2a):
    piecewise quadratics in t, broken where v_c = 0, whose extremes lie at the ends, the break
    and t = −w_c/acc_c − top/(2a), all checked."""
    ok = np.ones(len(p), dtype=bool)
    lag = top / (2.0 * a_max)
    for c in range(2):
        pc, wc, ac = p[:, c], w[:, c], acc[:, c]
        still = -wc / np.where(ac != 0, ac, np.inf)  # where v_c = 0 (never, without acceleration)
        points = [np.zeros_like(turn), turn, still, still - lag, still + lag]
        lo, hi = np.full(len(p), np.inf), np.full(len(p), -np.inf)
        for x in points:
            x = np.clip(np.where(np.isfinite(x), x, 0.0), 0.0, turn)
            pos, v = pc + wc * x + 0.5 * ac * x * x, wc + ac * x
            lo = np.minimum(lo, pos + np.minimum(v, 0.0) * lag)
            hi = np.maximum(hi, pos + np.maximum(v, 0.0) * lag)
        ok &= (lo >= 0.0) & (hi <= float(region[c]))
    return ok


def brake_moves(p: FloatArray, vel: FloatArray, t0: float, a_max: float) -> Moves:
    """Each UAV braking at ``a_max`` from its velocity to rest, straight on (at rest: holding)."""
    p = np.asarray(p, np.float64)
    vel = np.asarray(vel, np.float64)
    v0 = np.hypot(vel[:, 0], vel[:, 1])
    moving = v0 > MOVING_MPS
    v0 = np.where(moving, v0, 0.0)
    u = np.where(moving[:, None], vel / np.where(moving, v0, 1.0)[:, None], 0.0)
    up = v0 / a_max
    z = np.zeros(len(p))
    end = p + u * (v0**2 / (2.0 * a_max))[:, None]
    return Moves(
        np.full(len(p), float(t0)),
        up.copy(),
        up,
        z.copy(),
        p.copy(),
        u,
        end,
        v0,
        z.copy(),
        z.copy(),
        u * v0[:, None],
    )


def edge_distance(p: FloatArray, u: FloatArray, region: tuple[float, float]) -> FloatArray:
    """How far each point ``p`` inside the region [0, W] × [0, H] is from its edge along ``u``."""
    out = np.full(len(p), np.inf)
    for c in range(2):
        size = float(region[c])
        uc = u[:, c]
        pos = np.where(uc > 0, (size - p[:, c]) / np.where(uc > 0, uc, 1.0), np.inf)
        neg = np.where(uc < 0, -p[:, c] / np.where(uc < 0, uc, 1.0), np.inf)
        out = np.minimum(out, np.minimum(pos, neg))
    return np.asarray(np.maximum(out, 0.0))


def _pieces(m: Moves, index: tuple[Any, ...]) -> Moves:
    """The moves' fields with axes added (``index`` for the K axis) so they broadcast."""
    vec = (*index, slice(None))
    return Moves(
        m.t0[index], m.duration[index], m.ramp[index], m.vc[index], m.p0[vec], m.u[vec], m.end[vec],
        m.v0[index], m.down[index], m.turn[index], m.w[vec],
    )  # fmt: skip


GRID = 9  # points per piece the least distance starts its search from
NEWTON = 4  # Newton steps on d|r|²/dt from each


def least_distance(a: Moves, b: Moves, t_from: float, t_to: float) -> FloatArray:
    """The least distance over [t_from, t_to] between each move of ``a`` and each of ``b``:
    (len(a), len(b)). Both positions are piecewise quadratic in t (a move's turn and three
    phases, then rest at its end); on each piece the squared distance is a quartic, minimised from GRID
    points and their Newton steps on its derivative (a cubic), the piece's ends included."""
    ka, kb = len(a.t0), len(b.t0)
    A, B = _pieces(a, (slice(None), None)), _pieces(b, (None, slice(None)))

    def marks(m: Moves) -> FloatArray:
        line = m.t0 + m.turn
        return np.stack(
            np.broadcast_arrays(m.t0, line, line + m.ramp, m.t0 + m.duration - m.down, m.t0 + m.duration), -1
        )

    cuts = np.concatenate(
        [
            np.broadcast_to(marks(A), (ka, kb, 5)),
            np.broadcast_to(marks(B), (ka, kb, 5)),
            np.full((ka, kb, 2), [t_from, t_to]),
        ],
        axis=-1,
    )
    cuts = np.sort(np.clip(cuts, t_from, t_to), axis=-1)
    s, e = cuts[..., :-1], cuts[..., 1:]  # (ka, kb, 11) pieces
    A3, B3 = _pieces(A, (Ellipsis, None)), _pieces(B, (Ellipsis, None))
    # position and velocity are continuous: taken at the piece's start; the acceleration is
    # not, and a phase's end rounds either way, so it is taken at the piece's middle
    mid = (s + e) / 2.0
    pa, va, _ = A3.state(s)
    pb, vb, _ = B3.state(s)
    dp, dv, da = pa - pb, va - vb, A3.accel(mid) - B3.accel(mid)
    span = (e - s)[..., None]
    tau = span * np.linspace(0.0, 1.0, GRID)  # (ka, kb, 11, GRID)
    dp, dv, da = dp[..., None, :], dv[..., None, :], da[..., None, :]
    c3 = 0.5 * np.einsum("...k,...k->...", da, da)
    c2 = 1.5 * np.einsum("...k,...k->...", dv, da)
    c1 = np.einsum("...k,...k->...", dv, dv) + np.einsum("...k,...k->...", dp, da)
    c0 = np.einsum("...k,...k->...", dp, dv)
    x = tau
    for _ in range(NEWTON):
        g = ((c3 * x + c2) * x + c1) * x + c0
        dg = (3.0 * c3 * x + 2.0 * c2) * x + c1
        x = np.clip(x - g / np.where(dg > 0, dg, np.inf), 0.0, span)
    pts = np.concatenate([tau, x], axis=-1)
    r = dp + dv * pts[..., None] + 0.5 * da * pts[..., None] ** 2
    return np.asarray(np.sqrt(np.min(np.einsum("...k,...k->...", r, r), axis=(-2, -1))))


def take(m: Moves, idx: NDArray[np.int64]) -> Moves:
    """The moves of ``m`` at ``idx``."""
    return _pieces(m, (idx,))


def concat(*ms: Moves) -> Moves:
    """The moves of ``ms`` one after another, as one :class:`Moves`."""
    names = ("t0", "duration", "ramp", "vc", "p0", "u", "end", "v0", "down", "turn", "w")
    return Moves(*(np.concatenate([getattr(m, n) for m in ms]) for n in names))


def hold(p: FloatArray, t0: float) -> Moves:
    """No move: every UAV at rest at ``p``."""
    k = len(p)
    z = np.zeros(k)
    p = np.asarray(p, np.float64)
    return Moves(
        np.full(k, float(t0)),
        z.copy(),
        z.copy(),
        z.copy(),
        p.copy(),
        np.zeros((k, 2)),
        p.copy(),
        z.copy(),
        z.copy(),
        z.copy(),
        np.zeros((k, 2)),
    )


def merge(a: Moves, b: Moves, take_b: NDArray[np.bool_]) -> Moves:
    """Each UAV's move from ``b`` where ``take_b``, else from ``a``."""
    m = take_b
    return Moves(
        np.where(m, b.t0, a.t0),
        np.where(m, b.duration, a.duration),
        np.where(m, b.ramp, a.ramp),
        np.where(m, b.vc, a.vc),
        np.where(m[:, None], b.p0, a.p0),
        np.where(m[:, None], b.u, a.u),
        np.where(m[:, None], b.end, a.end),
        np.where(m, b.v0, a.v0),
        np.where(m, b.down, a.down),
        np.where(m, b.turn, a.turn),
        np.where(m[:, None], b.w, a.w),
    )


@dataclass(frozen=True)
class SlotEnergy:
    """The propulsion energy [J] of one slot's move from ``p`` to each of ``cells`` (rest to
    rest, hovering after arrival): what energy-aware planners weigh (``planner.energy_weight``)."""

    model: PowerModel
    slot_s: float
    v_max: float
    a_max: float

    def __call__(self, p: FloatArray, cells: FloatArray) -> FloatArray:
        cells = np.asarray(cells, np.float64).reshape(-1, 2)
        start = np.broadcast_to(np.asarray(p, np.float64), cells.shape)
        moves = slot_moves(start, cells, 0.0, self.slot_s, self.v_max, self.a_max)
        return moves.energy(self.model, 0.0, self.slot_s)
