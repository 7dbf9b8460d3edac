"""A netsim log → a Rerun recording: one timeline of trajectories, coverage and throughput.

Everything is logged in columns (``send_columns``), one call per entity per batch of
ticks (the log is streamed a batch at a time, :data:`BATCH_USER_TICKS`; the time
series, a few numbers per tick, are sent whole at the end), never one call per
entity per tick. Entity paths and colours are
documented in ``docs/replay.md``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
from rerun.components import LineStrip3DBatch

from netsim.log.reader import RunLog

APP_ID = "netsim"
GREEN = (46, 204, 64)
RED = (230, 57, 70)
BLUE = (52, 120, 246)
GREY = (150, 150, 150)
ORANGE = (255, 140, 0)
LOS_GREEN = (60, 200, 120)
NLOS_ORANGE = (255, 160, 60)
INTENT = (255, 220, 0)  # the plan's association: the targets' yellow
CIRCLE = np.linspace(0, 2 * np.pi, 49)
TRAIL_EPOCHS = 40  # a UAV's trail: its positions at the last 40 planning epochs, then now


@dataclass(frozen=True)
class Timeline:
    """The two timelines of every per-tick column: ``sim_time`` (duration) and ``tick``."""

    time_ns: np.ndarray
    first_tick: int = 0  # the tick number of time_ns[0]

    def indexes(self, rows: np.ndarray | None = None) -> list[rr.TimeColumn]:
        t = self.time_ns if rows is None else self.time_ns[rows]
        ticks = self.first_tick + np.searchsorted(self.time_ns, t)
        return [
            rr.TimeColumn("sim_time", duration=t.astype("timedelta64[ns]")),
            rr.TimeColumn("tick", sequence=ticks),
        ]


def blueprint() -> rrb.Blueprint:
    """The default layout: the 3-D world beside the time series and the event log."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="world", origin="/world"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="throughput [Mbit/s]", origin="/metrics/throughput"),
                rrb.TimeSeriesView(name="URLLC satisfied (fraction)", origin="/metrics/urllc_satisfaction"),
                rrb.TimeSeriesView(name="users served per UAV", origin="/metrics/served"),
                rrb.TimeSeriesView(name="served against the upper bound", origin="/metrics/bound"),
                rrb.TimeSeriesView(name="least UAV separation [m]", origin="/metrics/separation"),
                rrb.TimeSeriesView(name="UAV power [W]", origin="/metrics/power"),
                rrb.TimeSeriesView(name="battery (state of charge)", origin="/metrics/battery"),
                rrb.TextLogView(name="events", origin="/events"),
                row_shares=[3, 2, 2, 2, 2, 2, 2, 2],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


EVENT_TEXT = {  # /uav/event → the event log (docs/replay.md)
    "return": ("UAV {j} at its reserve ({pct:.0f}% left): leaves service for the base", "WARN"),
    "land": ("UAV {j} landed at the base ({pct:.0f}% left): its battery is being swapped", "INFO"),
    "takeoff": ("UAV {j} takes off with a full battery for the post it left", "INFO"),
    "on_station": ("UAV {j} is back at its post: in service again", "INFO"),
    "depleted": ("UAV {j} ran out of battery aloft: lost", "ERROR"),
}


def charge_colors(fraction: np.ndarray, mode: np.ndarray) -> np.ndarray:
    """RGB per UAV by state of charge: red (empty) through yellow (half) to green (full);
    grey for a UAV on the ground (landed or lost)."""
    f = np.clip(fraction, 0.0, 1.0)[:, None]
    red, yellow, green = (np.array(c, float) for c in (RED, (240, 200, 40), GREEN))
    rgb = np.where(f < 0.5, red + (yellow - red) * (2 * f), yellow + (green - yellow) * (2 * f - 1))
    rgb[(mode == "landed") | (mode == "lost")] = GREY
    return np.asarray(np.round(rgb), np.uint8)


def _circles(cx: np.ndarray, cy: np.ndarray, r: np.ndarray, z: float) -> np.ndarray:
    """(n, 49, 3): a closed circle of radius r[i] about (cx[i], cy[i]) at height z, per i."""
    cx, cy, r = (np.asarray(a, float)[:, None] for a in (cx, cy, r))
    x, y = cx + r * np.cos(CIRCLE), cy + r * np.sin(CIRCLE)
    return np.stack([x, y, np.full_like(x, z)], axis=-1)


def _segments(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, 2, 3): the segments a[i] to b[i] (each (n, 3))."""
    return np.stack([a, b], axis=1).reshape(-1, 2, 3)


@functools.cache
def _strip_type() -> pa.DataType:
    """Rerun's Arrow type for line strips (as its own conversion builds it)."""
    return LineStrip3DBatch(np.zeros((0, 2, 3), np.float32)).as_arrow_array().type


def strip_array(points: np.ndarray, counts: np.ndarray) -> pa.Array:
    """Line strips as Rerun's Arrow array, built at once: ``points`` (N, 3), strip i its next
    ``counts[i]`` points (Rerun's own conversion takes one small array per strip)."""
    kind = _strip_type()
    xyz = pa.array(np.ascontiguousarray(points, np.float32).reshape(-1), pa.float32())
    values = pa.FixedSizeListArray.from_arrays(xyz, type=kind.value_type)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    return pa.ListArray.from_arrays(pa.array(offsets), values, type=kind)


def _strip_columns(rows: list[np.ndarray]) -> Any:
    """LineStrips3D columns, one row per item of ``rows``, each an (n, P, 3) array of n strips
    of P points (P may differ between rows)."""
    full = [r for r in rows if len(r)]
    points = np.concatenate([r.reshape(-1, 3) for r in full]) if full else np.zeros((0, 3))
    counts = np.concatenate([np.full(len(r), r.shape[1]) for r in full]) if full else np.zeros(0, int)
    return rr.LineStrips3D.columns(strips=strip_array(points, counts)).partition([len(r) for r in rows])


# a batch of ticks is logged at a time (one send_columns call per entity per batch): the
# replay holds a batch's messages, about this many user-ticks, never the whole log's
BATCH_USER_TICKS = 200_000
SERIES_KEYS = (  # the /metrics fields the time series show
    "sum_bps",
    "urllc_bps",
    "embb_bps",
    "urllc_satisfied",
    "urllc_total",
    "min_uav_distance_m",
    "served_bound",
    "served",
)
TOPICS = ("/ue/state", "/uav/state", "/link/state", "/metrics", "/plan", "/association", "/uav/event")


@dataclass
class Batch:
    """Consecutive ticks' messages: ``ue`` and ``uav`` one per tick (``times``), the others
    as they came; a message belongs to the first tick at or after its time."""

    times: list[int] = field(default_factory=list)
    by_topic: dict[str, list[dict[str, Any]]] = field(default_factory=lambda: {t: [] for t in TOPICS})

    def split(self, after: int) -> Batch:
        """Move the messages later than ``after`` (a tick's time) into a new batch."""
        rest = Batch()
        for topic, msgs in self.by_topic.items():
            rest.by_topic[topic] = [m for m in msgs if m["time_ns"] > after]
            self.by_topic[topic] = [m for m in msgs if m["time_ns"] <= after]
        return rest


def batches(run: RunLog, ticks: int) -> Iterator[Batch]:
    """The log's messages of :data:`TOPICS` in batches of ``ticks`` ticks, in file order."""
    cur = Batch()
    for topic, msg in run.stream(TOPICS, arrays=True):
        if topic == "/ue/state" and len(cur.times) == ticks:
            rest = cur.split(cur.times[-1])
            yield cur
            cur = rest
        if topic == "/ue/state":
            cur.times.append(msg["time_ns"])
        cur.by_topic[topic].append(msg)
    yield cur


@dataclass
class Carry:
    """What one batch leaves the next: the series (small: a number per tick, or per UAV per
    tick), the trails' recent epochs, the last association and URLLC state."""

    first_tick: int = 0  # the batch's first tick, counted from the run's first
    tick_times: list[int] = field(default_factory=list)  # every tick's time so far
    kinds: np.ndarray | None = None
    intent_styled: bool = False
    trail: dict[int, np.ndarray] = field(default_factory=dict)  # epoch tick -> (K, 3)
    previous_uav: np.ndarray | None = None
    previous_ok: np.ndarray | None = None
    metric_rows: list[int] = field(default_factory=list)  # the tick of each /metrics message
    metrics: list[tuple[float, ...]] = field(default_factory=list)  # its SERIES_KEYS
    uav_ticks: list[np.ndarray] = field(default_factory=list)  # per tick: (served, power, charge) x K


def write_recording(run: RunLog, rec: rr.RecordingStream, batch_ticks: int | None = None) -> None:
    """Log the whole run into ``rec`` (a stream already connected to a sink), a batch of
    ticks at a time (``batch_ticks``; by default about :data:`BATCH_USER_TICKS` user-ticks)."""
    sc = run.scenario
    w, h = sc.region.size_m
    outline = np.array([[0, 0, 0], [w, 0, 0], [w, h, 0], [0, h, 0], [0, 0, 0]], dtype=float)
    rec.log("world/region", rr.LineStrips3D([outline], colors=[GREY]), static=True)
    _buildings(run, rec)
    size = batch_ticks or max(1, BATCH_USER_TICKS // max(sc.users.count, 1))
    carry = Carry()
    for batch in batches(run, size):
        _whole_ticks(batch)
        if batch.times:
            _write_batch(run, rec, batch, carry)
            carry.first_tick += len(batch.times)
            carry.tick_times += batch.times
    if carry.tick_times:
        _write_series(run, rec, carry)


def _whole_ticks(batch: Batch) -> None:
    """Keep the ticks that have both their users' and their UAVs' state (a log cut between
    the two, as a killed run's often is, ends with a tick that has only the first)."""
    uav_at = {m["time_ns"]: m for m in batch.by_topic["/uav/state"]}
    ue = [m for m in batch.by_topic["/ue/state"] if m["time_ns"] in uav_at]
    batch.by_topic["/ue/state"] = ue
    batch.by_topic["/uav/state"] = [uav_at[m["time_ns"]] for m in ue]
    batch.times = [m["time_ns"] for m in ue]


def _buildings(run: RunLog, rec: rr.RecordingStream) -> None:
    first = run.first("/world/buildings")
    if first is None:
        return
    boxes = np.array([[np.nan if v is None else v for v in b] for b in first["boxes"]], dtype=float)
    boxes = boxes.reshape(-1, 6)
    top = np.where(np.isfinite(boxes[:, 5]), boxes[:, 5], run.scenario.uavs.altitude_m * 1.5)
    lo, hi = boxes[:, :3], np.column_stack([boxes[:, 3:5], top])
    rec.log(
        "world/buildings",
        rr.Boxes3D(mins=lo, sizes=hi - lo, colors=[(120, 120, 130, 200)], fill_mode="solid"),
        static=True,
    )
    rings = [np.asarray(f, float).reshape(-1, 2) for f in first["footprints"]]
    flat = np.concatenate(rings) if rings else np.zeros((0, 2))
    points = np.column_stack([flat, np.full(len(flat), 0.05)])
    strips = strip_array(points, np.array([len(r) for r in rings], int))
    rec.log("world/footprints", rr.LineStrips3D(strips, colors=[(80, 80, 80)]), static=True)


def _write_batch(run: RunLog, rec: rr.RecordingStream, batch: Batch, carry: Carry) -> None:
    sc = run.scenario
    msgs = batch.by_topic
    ue_msgs, uav_msgs, link_msgs = msgs["/ue/state"], msgs["/uav/state"], msgs["/link/state"]
    times = np.array(batch.times, dtype=np.int64)
    tl = Timeline(times, carry.first_tick)
    n_ticks = len(times)
    k0 = carry.first_tick

    # -- users: positions coloured by class and state ----------------------------------------
    n_users = len(ue_msgs[0]["id"])
    if carry.kinds is None:
        carry.kinds = np.array(ue_msgs[0]["kind"])
    kinds = carry.kinds
    ok = np.zeros((n_ticks, n_users), dtype=bool)
    tick_of = {t: k for k, t in enumerate(times.tolist())}
    for m in link_msgs:
        k = tick_of.get(m["time_ns"])
        if k is not None and len(m["ue"]):
            ok[k, m["ue"]] = m["urllc_ok"]
    ux = np.array([m["x"] for m in ue_msgs])
    uy = np.array([m["y"] for m in ue_msgs])
    uz = np.array([m["z"] for m in ue_msgs])
    color = np.where(kinds[None, :] == "urllc", 0, 2) + np.where(ok, 0, 1) * (kinds[None, :] == "urllc")
    palette = np.array([GREEN, RED, BLUE], dtype=np.uint8)
    pos = np.stack([ux, uy, uz], axis=-1).reshape(-1, 3)
    cols = rr.Points3D.columns(
        positions=pos, colors=palette[color.reshape(-1)], radii=np.full(len(pos), 1.5)
    ).partition([n_users] * n_ticks)
    rec.send_columns("world/users", indexes=tl.indexes(), columns=cols)

    # -- UAVs, their trails and coverage discs -----------------------------------------------
    ax = np.array([m["x"] for m in uav_msgs])
    ay = np.array([m["y"] for m in uav_msgs])
    az = np.array([m["z"] for m in uav_msgs])
    k_uav = ax.shape[1]
    upos = np.stack([ax, ay, az], axis=-1).reshape(-1, 3)
    charge = np.array([m["battery_fraction"] for m in uav_msgs], float).reshape(n_ticks, k_uav)
    mode = np.array([m["mode"] for m in uav_msgs]).reshape(n_ticks, k_uav)
    if math.isfinite(sc.uavs.battery_wh):  # coloured by charge, labelled with it; grey on the ground
        labels = [f"UAV {j} {100 * charge[k, j]:.0f}%" for k in range(n_ticks) for j in range(k_uav)]
        ucolors = charge_colors(charge.reshape(-1), mode.reshape(-1))
    else:
        labels = [f"UAV {j}" for j in range(k_uav)] * n_ticks
        ucolors = np.tile(np.array(ORANGE, np.uint8), (len(upos), 1))
    rec.send_columns(
        "world/uavs",
        indexes=tl.indexes(),
        columns=rr.Points3D.columns(
            positions=upos,
            colors=ucolors,
            radii=np.full(len(upos), 3.0),
            labels=labels,
        ).partition([k_uav] * n_ticks),
    )
    carry.uav_ticks += [np.array([m["served"], m["power_w"], m["battery_fraction"]], float) for m in uav_msgs]
    per_epoch = max(1, round(sc.scenario.epoch_s / sc.scenario.tick_s))
    trails = []
    for k in range(n_ticks):  # the last TRAIL_EPOCHS epochs: the recording stays linear in ticks
        tick = k0 + k
        first = max(0, (tick // per_epoch - TRAIL_EPOCHS) * per_epoch)
        here = np.column_stack([ax[k], ay[k], az[k]])
        past = [carry.trail[t] for t in range(first, tick, per_epoch)]
        trails.append(np.stack([*past, here], axis=1))  # (K, points, 3)
        if tick % per_epoch == 0:
            carry.trail[tick] = here
        for t in [t for t in carry.trail if t < first]:
            del carry.trail[t]
    rec.send_columns("world/trails", indexes=tl.indexes(), columns=_strip_columns(trails))
    radius = np.full(k_uav, sc.uavs.coverage_radius_m)
    discs = [_circles(ax[k], ay[k], radius, 0.1) for k in range(n_ticks)]
    rec.send_columns("world/coverage", indexes=tl.indexes(), columns=_strip_columns(discs))

    # -- links, coloured by LoS ----------------------------------------------------------------
    link_rows, link_strips, link_colors = [], [], []
    for m in link_msgs:
        k = tick_of.get(m["time_ns"])
        if k is None:
            continue
        ue, uav = np.asarray(m["ue"], np.int64), np.asarray(m["uav"], np.int64)
        strips = _segments(
            np.column_stack([ax[k, uav], ay[k, uav], az[k, uav]]),
            np.column_stack([ux[k, ue], uy[k, ue], uz[k, ue]]),
        )
        link_rows.append(k)
        link_strips.append(strips)
        link_colors += [LOS_GREEN if v else NLOS_ORANGE for v in m["los"]]
    if link_rows:
        segs = np.concatenate(link_strips)
        flat = strip_array(segs.reshape(-1, 3), np.full(len(segs), 2))
        cols = rr.LineStrips3D.columns(strips=flat, colors=np.array(link_colors, np.uint8).reshape(-1, 3))
        rec.send_columns(
            "world/links",
            indexes=tl.indexes(np.array(link_rows)),
            columns=cols.partition([len(r) for r in link_strips]),
        )

    # -- per epoch: URLLC uncertainty discs, targets, the zone Z_u and its stage --------------
    rows = np.searchsorted(times, np.array([m["time_ns"] for m in msgs["/plan"]], dtype=np.int64))
    rows = rows[rows < n_ticks]
    if len(rows):
        urllc = kinds == "urllc"
        vx = np.array([m["vx"] for m in ue_msgs])
        vy = np.array([m["vy"] for m in ue_msgs])
        r_i = np.hypot(vx, vy) * sc.scenario.epoch_s
        unc = [_circles(ux[k, urllc], uy[k, urllc], np.maximum(r_i[k, urllc], 0.3), 0.15) for k in rows]
        rec.send_columns("world/uncertainty", indexes=tl.indexes(rows), columns=_strip_columns(unc))
        plans = msgs["/plan"][: len(rows)]
        tpos = np.concatenate(
            [
                np.column_stack([p["target_x"], p["target_y"], np.full(len(p["uav"]), sc.uavs.altitude_m)])
                for p in plans
            ]
        )
        # the objective's tiers as the target's label: URLLC covered, users planned for, eMBB T
        tlab = [
            f"→{u} {s}: {len(c)} URLLC covered, {len(n)} users, T {t / 1e6:.0f} Mbit/s"
            for p in plans
            for u, s, c, n, t in zip(
                p["uav"],
                p["stage"],
                p["urllc_covered"],
                p["planned_users"],
                p["embb_throughput_bps"],
                strict=True,
            )
        ]
        rec.send_columns(
            "world/plan/targets",
            indexes=tl.indexes(rows),
            columns=rr.Points3D.columns(
                positions=tpos,
                labels=tlab,
                colors=np.tile(np.array((255, 220, 0), np.uint8), (len(tpos), 1)),
                radii=np.full(len(tpos), 2.0),
            ).partition([len(p["uav"]) for p in plans]),
        )
        # the association each plan is for (joint: the one it intends), target to user
        intent = []
        for k, p in zip(rows, plans, strict=True):
            per = [len(users) for users in p["planned_users"]]
            them = np.array([u for users in p["planned_users"] for u in users], np.int64)
            tx, ty = np.repeat(p["target_x"], per), np.repeat(p["target_y"], per)
            intent.append(
                _segments(
                    np.column_stack([tx, ty, np.full(len(them), sc.uavs.altitude_m)]),
                    np.column_stack([ux[k, them], uy[k, them], np.full(len(them), 0.3)]),
                )
            )
        rec.send_columns("world/plan/intent", indexes=tl.indexes(rows), columns=_strip_columns(intent))
        if not carry.intent_styled:
            carry.intent_styled = True
            rec.log("world/plan/intent", rr.LineStrips3D.from_fields(colors=[INTENT]), static=True)
        zone_pts = [
            np.concatenate([np.array(c, dtype=float).reshape(-1, 2) for c in p["candidates"]]) for p in plans
        ]
        zpos = np.concatenate([np.column_stack([z, np.full(len(z), 0.2)]) for z in zone_pts])
        rec.send_columns(
            "world/plan/zone",
            indexes=tl.indexes(rows),
            columns=rr.Points3D.columns(
                positions=zpos,
                radii=np.full(len(zpos), 0.35),
                colors=np.tile(np.array((255, 220, 0, 90), np.uint8), (len(zpos), 1)),
            ).partition([len(z) for z in zone_pts]),
        )

    # -- the series' values: sent whole at the end (a few numbers per tick) --------------------
    rows_m = np.searchsorted(times, np.array([m["time_ns"] for m in msgs["/metrics"]], dtype=np.int64))
    met = [
        m for m, r in zip(msgs["/metrics"], rows_m.tolist(), strict=True) if r < n_ticks
    ]  # not after the last
    carry.metric_rows += (k0 + rows_m[rows_m < n_ticks]).tolist()
    carry.metrics += [tuple(float(m[k]) for k in SERIES_KEYS) for m in met]

    # -- events: handovers, URLLC outages, the end of the warm-up -----------------------------------
    ev_rows, ev_text, ev_level = [], [], []
    prev = carry.previous_uav
    for m in msgs["/association"]:
        uav = np.array(m["uav"])
        k = tick_of.get(m["time_ns"])
        if prev is not None and k is not None:
            for i in np.flatnonzero((prev >= 0) & (uav >= 0) & (prev != uav)):
                ev_rows.append(k)
                ev_text.append(f"handover: user {i} from UAV {prev[i]} to UAV {uav[i]}")
                ev_level.append("INFO")
        if m["intent"] == 2 and k is not None:
            ev_rows.append(k)
            ev_text.append("the plan's association was infeasible from its targets: the engine's own instead")
            ev_level.append("WARN")
        prev = uav
    carry.previous_uav = prev
    for m in msgs["/uav/event"]:
        k = tick_of.get(m["time_ns"])
        if k is None:
            continue
        for j, what, frac in zip(m["uav"], m["event"], m["battery_fraction"], strict=True):
            text, level = EVENT_TEXT.get(what, ("{j}: " + what, "INFO"))
            ev_rows.append(k)
            ev_text.append(text.format(j=j, pct=100 * frac))
            ev_level.append(level)
    urllc_ids = np.flatnonzero(kinds == "urllc")
    before = carry.previous_ok
    for k in range(n_ticks):
        if before is not None:
            for i in urllc_ids[before[urllc_ids] & ~ok[k, urllc_ids]]:
                ev_rows.append(k)
                ev_text.append(f"outage: URLLC user {i} lost its guarantee")
                ev_level.append("WARN")
        before = ok[k]
    carry.previous_ok = before
    warmup = sc.scenario.warmup_s
    k_measure = tick_of.get(round(warmup * 1e9))
    if warmup > 0 and k_measure is not None:
        ev_rows.append(k_measure)
        ev_text.append(f"measurement starts: the first {warmup:g} s were the warm-up, in no metric")
        ev_level.append("INFO")
    if ev_rows:
        order = np.argsort(ev_rows, kind="stable")
        rows_a = np.array(ev_rows)[order]
        rec.send_columns(
            "events",
            indexes=tl.indexes(rows_a),
            columns=rr.TextLog.columns(text=[ev_text[i] for i in order], level=[ev_level[i] for i in order]),
        )


def _write_series(run: RunLog, rec: rr.RecordingStream, carry: Carry) -> None:
    """The time series, whole: throughput, URLLC satisfaction, separation, the bound, and per
    UAV its users, power and charge."""
    sc = run.scenario
    tl = Timeline(np.array(carry.tick_times, dtype=np.int64))
    mrows = np.array(carry.metric_rows, dtype=np.int64)
    met = {k: np.array([m[c] for m in carry.metrics]) for c, k in enumerate(SERIES_KEYS)}
    names = {"sum": "sum_bps", "urllc": "urllc_bps", "embb": "embb_bps"}
    colors = {"sum": (30, 30, 30), "urllc": GREEN, "embb": BLUE}
    for name, key in names.items():
        path = f"metrics/throughput/{name}"
        rec.log(path, rr.SeriesLines(names=name, colors=[colors[name]]), static=True)
        rec.send_columns(path, indexes=tl.indexes(mrows), columns=rr.Scalars.columns(scalars=met[key] / 1e6))
    total = met["urllc_total"]
    sat = np.divide(met["urllc_satisfied"], total, out=np.ones(len(total)), where=total > 0)
    rec.log(
        "metrics/urllc_satisfaction", rr.SeriesLines(names="URLLC satisfied", colors=[GREEN]), static=True
    )
    rec.send_columns(
        "metrics/urllc_satisfaction", indexes=tl.indexes(mrows), columns=rr.Scalars.columns(scalars=sat)
    )
    sep = met["min_uav_distance_m"]
    if np.any(sep >= 0):
        rec.log("metrics/separation/least", rr.SeriesLines(names="least UAV distance (m)"), static=True)
        rec.send_columns(
            "metrics/separation/least", indexes=tl.indexes(mrows), columns=rr.Scalars.columns(scalars=sep)
        )
        floor = np.full(len(sep), sc.uavs.min_separation_m)
        rec.log("metrics/separation/required", rr.SeriesLines(names="uavs.min_separation_m"), static=True)
        rec.send_columns(
            "metrics/separation/required",
            indexes=tl.indexes(mrows),
            columns=rr.Scalars.columns(scalars=floor),
        )
    bound = met["served_bound"]
    if np.any(bound >= 0):
        for name, vals in (("served", met["served"]), ("upper bound", bound)):
            path = f"metrics/bound/{name.replace(' ', '_')}"
            rec.log(path, rr.SeriesLines(names=name), static=True)
            rec.send_columns(path, indexes=tl.indexes(mrows), columns=rr.Scalars.columns(scalars=vals))
    per_uav = np.stack(carry.uav_ticks)  # (ticks, 3, K)
    series = [("served", per_uav[:, 0]), ("power", per_uav[:, 1])]
    if math.isfinite(sc.uavs.battery_wh):
        series.append(("battery", per_uav[:, 2]))
    for j in range(per_uav.shape[2]):
        for name, table in series:
            rec.log(f"metrics/{name}/uav_{j}", rr.SeriesLines(names=f"UAV {j}"), static=True)
            rec.send_columns(
                f"metrics/{name}/uav_{j}",
                indexes=tl.indexes(),
                columns=rr.Scalars.columns(scalars=table[:, j]),
            )


def save_rrd(run: RunLog, out: Path, batch_ticks: int | None = None) -> Path:
    """Write the run's recording, with its default blueprint, to an .rrd file."""
    out.parent.mkdir(parents=True, exist_ok=True)
    rec_id = f"{run.path.stem}-{run.seed}"
    with rr.RecordingStream(APP_ID, recording_id=rec_id) as rec:
        rec.save(str(out), default_blueprint=blueprint())
        write_recording(run, rec, batch_ticks)
    return out
