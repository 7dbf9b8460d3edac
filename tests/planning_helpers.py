"""Snapshot factories shared by the planner tests."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from netsim.config.schema import PlannerSection, RadioSection
from netsim.planning import Snapshot
from netsim.radio import Channel
from netsim.world import Buildings

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))

CHANNEL = Channel.from_config(RadioSection(shadowing=False))


def snapshot(
    position=(100.0, 100.0),
    reach=10.0,
    urllc=(),
    embb=(),
    boxes=(),
    altitude=60.0,
    coverage=46.0,
    region=(400.0, 400.0),
):
    """urllc / embb: sequences of (x, y, r)."""
    u = np.array(urllc, dtype=float).reshape(-1, 3)
    e = np.array(embb, dtype=float).reshape(-1, 3)
    return Snapshot(
        time_s=0.0,
        uav=0,
        position=np.array(position, float),
        altitude_m=altitude,
        reach_m=reach,
        coverage_radius_m=coverage,
        epoch_s=3.0,
        user_height_m=1.5,
        region_m=region,
        urllc_rate_bps=10e6,
        buildings=Buildings.from_boxes(np.array(boxes, float).reshape(-1, 6), region),
        channel=CHANNEL,
        urllc_pos=u[:, :2],
        urllc_radius=u[:, 2],
        urllc_ids=np.arange(len(u)),
        embb_pos=e[:, :2],
        embb_radius=e[:, 2],
        embb_ids=np.arange(len(u), len(u) + len(e)),
    )


def random_snapshot(
    rng: np.random.Generator, n_urllc: int, n_embb: int, n_buildings: int, reach: float = 6.0
):
    centre = rng.uniform(120, 280, 2)
    boxes = []
    for _ in range(n_buildings):
        x, y = centre + rng.uniform(-70, 70, 2)
        w, d = rng.uniform(4, 20, 2)
        boxes.append([x, y, 0, x + w, y + d, rng.uniform(10, 55)])
    urllc = [(*(centre + rng.uniform(-45, 45, 2)), rng.uniform(0, 6)) for _ in range(n_urllc)]
    embb = [(*(centre + rng.uniform(-45, 45, 2)), rng.uniform(0, 6)) for _ in range(n_embb)]
    return snapshot(position=centre, reach=reach, urllc=urllc, embb=embb, boxes=boxes)


def cfg(kind: str, **kw) -> PlannerSection:
    return PlannerSection(kind=kind, **kw)
