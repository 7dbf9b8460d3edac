"""The ``exact`` planner: the paper's objective without its approximations.

covered(z, i) is computed once per epoch for every candidate cell of A and
every served URLLC user; Z_u is the argmax of the covered count over *all* of
A (no triple loop, no conservative zone D_u), then Algorithm 2 picks the cell
of Z_u with the best eMBB throughput, ties broken by minimum displacement. It
never covers fewer URLLC users than ``paper`` on the same snapshot: ``paper``'s
Z is a subset of A and both use the same covered(z, i).
"""

from __future__ import annotations

import time

import numpy as np

from netsim.config.schema import PlannerSection
from netsim.planning.base import Plan, Snapshot
from netsim.planning.coverage import (
    candidate_cells,
    choose,
    coverage_matrix,
    embb_throughput,
    los_distance_limit,
    point_sets,
)


class Exact:
    """Exhaustive argmax of covered URLLC users over A, then Algorithm 2."""

    name = "exact"

    def __init__(self, cfg: PlannerSection) -> None:
        self.cfg = cfg

    def plan(self, snap: Snapshot) -> Plan:
        t0 = time.perf_counter()
        cfg = self.cfg
        cells = candidate_cells(snap, cfg.cell_m)
        urllc = point_sets(snap.urllc_pos, snap.urllc_radius, cfg.cell_m, snap.buildings)
        limit = los_distance_limit(snap.channel, snap.urllc_rate_bps, cfg.reliability_epsilon)
        cov = coverage_matrix(snap, cells, urllc, limit)
        count = cov.sum(axis=1)
        best = int(count.max()) if len(count) else 0
        zu = np.flatnonzero(count == best)
        stage = "exhaustive" if best > 0 else "none"
        embb = point_sets(snap.embb_pos, snap.embb_radius, cfg.cell_m, snap.buildings)
        t = embb_throughput(snap, cells[zu], embb, cfg.embb_average, cfg.cell_m)
        k = zu[choose(cells[zu], t, snap.position)]
        return Plan(
            target=cells[k].copy(),
            stage=stage,
            zone_size=len(cells),
            best_size=len(zu),
            urllc_covered=tuple(int(i) for i in snap.urllc_ids[cov[k]]),
            embb_throughput_bps=float(t[np.flatnonzero(zu == k)[0]]),
            candidates=cells[zu].copy(),
            wall_time_s=time.perf_counter() - t0,
        )
