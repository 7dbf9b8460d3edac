"""A straightforward per-cell Python reference for the ``paper``, ``benchmark`` and ``exact`` plans.

It computes the same plans as ``netsim.planning`` by the book: for every cell,
every user and every point of the user's disk, one scalar segment test against
every building (no spatial index, no culling, no batching), and Algorithm 1 as
nested loops over triples, pairs and singles. It is kept here, not in the
product, as the yardstick of the tests and of ``tools/bench.py plan``.

    from reference_planner import reference_plan
    target, stage, zu, covered = reference_plan(snapshot, planner_section)
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from netsim.config.schema import PlannerSection
from netsim.geometry.polygons import segments_hit_prisms
from netsim.geometry.segments import segments_hit_boxes
from netsim.planning.base import Snapshot
from netsim.planning.coverage import candidate_cells, choose, los_distance_limit, point_sets
from netsim.planning.paper import zone_circle


def _blocked(snap: Snapshot, z: np.ndarray, q: np.ndarray) -> bool:
    """One segment against every building (no index, no culling)."""
    a = np.array([z[0], z[1], snap.altitude_m])
    b = np.array([q[0], q[1], snap.user_height_m])
    boxes = snap.buildings.boxes
    if len(boxes):
        n = len(boxes)
        if segments_hit_boxes(np.tile(a, (n, 1)), np.tile(b, (n, 1)), boxes[:, :3], boxes[:, 3:]).any():
            return True
    pr = snap.buildings.prisms
    if pr is not None and len(pr.tri):
        n = len(pr.tri)
        if segments_hit_prisms(np.tile(a, (n, 1)), np.tile(b, (n, 1)), pr.tri, pr.height).any():
            return True
    return False


def _covered(
    snap: Snapshot, z: np.ndarray, e: np.ndarray, r: float, pts: np.ndarray, h_limit2: float
) -> bool:
    if np.hypot(z[0] - e[0], z[1] - e[1]) > snap.coverage_radius_m - r:
        return False
    for q in pts:
        if (z[0] - q[0]) ** 2 + (z[1] - q[1]) ** 2 > h_limit2:
            return False
        if _blocked(snap, z, q):
            return False
    return True


def _throughput(snap: Snapshot, z: np.ndarray, sets, average: str) -> float:
    total = 0.0
    ch = snap.channel
    dh = snap.altitude_m - snap.user_height_m
    for i in range(len(sets)):
        pts = sets.points[sets.start[i] : sets.start[i + 1]]
        acc, hits = 0.0, 0
        for w in pts:
            d2 = (z[0] - w[0]) ** 2 + (z[1] - w[1]) ** 2
            r = snap.coverage_radius_m  # netsim's tolerance policy, spelled out independently
            if d2 > (r + 1e-9 * max(r, 1.0)) ** 2:
                continue
            los = not _blocked(snap, z, w)
            acc += float(ch.rate_bps(ch.mean_snr_db(np.sqrt(d2 + dh * dh), los)))
            hits += 1
        if hits:
            total += acc / (len(pts) if average == "area" else hits)
    return total


def reference_plan(snap: Snapshot, cfg: PlannerSection):
    """(target, stage, Z_u as a set of (x, y), ids of URLLC users covered from the target).

    The lattice readings only (``coverage``, ``embb_quadrature``, ``candidates = "lattice"``): the
    exact ones have their own oracles (tests/unit/test_exact_coverage.py, test_embb_areas.py)."""
    if cfg.candidates != "lattice" or cfg.coverage != "lattice" or cfg.embb_quadrature != "lattice":
        raise ValueError(
            "reference_plan implements the lattice readings only (coverage, quadrature, candidates)"
        )
    cells = candidate_cells(snap, cfg.cell_m)
    if cfg.kind == "benchmark":
        pos = np.vstack([snap.urllc_pos, snap.embb_pos])
        rad = np.concatenate([snap.urllc_radius, snap.embb_radius])
    else:
        pos, rad = snap.urllc_pos, snap.urllc_radius
    sets = point_sets(pos, rad, cfg.cell_m, snap.buildings)
    limit = los_distance_limit(snap.channel, snap.urllc_rate_bps, cfg.reliability_epsilon)
    dh = snap.altitude_m - snap.user_height_m
    h_limit2 = limit**2 - dh * dh
    n = len(pos)
    cov = np.zeros((len(cells), n), dtype=bool)
    for k, z in enumerate(cells):
        for i in range(n):
            pts = sets.points[sets.start[i] : sets.start[i + 1]]
            cov[k, i] = h_limit2 >= 0 and _covered(snap, z, pos[i], float(rad[i]), pts, h_limit2)
    R = snap.coverage_radius_m
    if cfg.kind == "exact":
        count = cov.sum(axis=1)
        zu = [k for k in range(len(cells)) if count[k] == count.max()]
        stage = "exhaustive" if count.max() > 0 else "none"
    else:
        z_set: set[int] = set()
        stage = "none"
        for size, name in ((3, "triple"), (2, "pair"), (1, "single")):
            for group in combinations(range(n), size):
                g = list(group)
                circle = zone_circle(pos[g], rad[g], cfg.zone)
                if circle is None or circle.radius > R:
                    continue
                du = R - circle.radius
                lim = (du + 1e-9 * max(du, 1.0)) ** 2
                cx, cy = circle.center
                inside = [k for k, z in enumerate(cells) if (z[0] - cx) ** 2 + (z[1] - cy) ** 2 <= lim]
                for k in inside:
                    if all(cov[k, i] for i in g):
                        z_set.add(k)
            if z_set:
                stage = name
                break
        if z_set:
            best = max(int(cov[k].sum()) for k in z_set)
            zu = sorted(k for k in z_set if int(cov[k].sum()) == best)
        else:
            zu = list(range(len(cells)))
    zu_cells = cells[zu]
    if cfg.kind == "benchmark":
        t = np.zeros(len(zu))
    else:
        embb = point_sets(snap.embb_pos, snap.embb_radius, cfg.cell_m, snap.buildings)
        t = np.array([_throughput(snap, z, embb, cfg.embb_average) for z in zu_cells])
    k = zu[choose(zu_cells, t, snap.position)]
    n_urllc = len(snap.urllc_pos)
    covered = tuple(int(i) for i in snap.urllc_ids[cov[k, :n_urllc]])
    return cells[k], stage, {tuple(c) for c in zu_cells.tolist()}, covered
