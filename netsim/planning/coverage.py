"""The vectorised work shared by the paper's planners: cells, coverage, eMBB throughput.

Definitions (``docs/planners.md``, docs/model.md §8):

- Candidate cells: the UAV's current position e_0 (hovering is always possible),
  then every lattice centre of A = disk(e_0, V_max·Δt) inside the region.
- Q_i: the lattice centres of D_i = disk(e_i, r_i) outside every footprint, plus
  e_i itself (a disk smaller than a cell may hold no centre).
- covered(z, i) ⇔ |z − e_i| ≤ R − r_i (horizontal), and for every q ∈ Q_i the 3-D
  segment from (z, h_UAV) to (q, h_UE) touches no building and the LoS link
  meets R_req on the mean channel (and, if ``reliability_epsilon < 1``, its exact
  Rician outage probability is ≤ ε).
- Algorithm 2: T(z) = Σ_i T_iz with T_iz the mean mean-channel rate over
  D_o(iz) = {w ∈ Q'_i : |w − z| ≤ R} (``overlap``), or that sum over |Q'_i|
  (``area``); T_iz = 0 when D_o is empty. LoS or NLoS by the LoS query.

Every LoS question of a call is one compiled pass (:mod:`netsim.kernels`): for
each (cell, user) pair, only the buildings that can shadow the user's disk from
the cell (exact culls: roof height, bounding box, the building's shadow) are
tested, against each point of the user's set; coverage stops at the first
blocked point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from netsim import kernels
from netsim.geometry.zones import lattice_in_disk, lattice_in_each_disk
from netsim.planning.base import Snapshot
from netsim.radio.channel import Channel
from netsim.tolerances import REL_TIE, slack, within, within_sq
from netsim.world.buildings import Buildings
from netsim.world.los import inside_footprint

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class PointSets:
    """Ground point sets Q_i of several users, flattened: ``points[start[i]:start[i+1]]``."""

    points: FloatArray  # (P, 2)
    start: IntArray  # (n + 1,)
    center: FloatArray  # (n, 2)
    radius: FloatArray  # (n,)

    @property
    def count(self) -> IntArray:
        return np.diff(self.start)

    def __len__(self) -> int:
        return len(self.center)


def candidate_cells(snap: Snapshot, cell: float) -> FloatArray:
    """e_0 first, then the lattice centres of A inside the region: (N, 2)."""
    w, h = snap.region_m
    pts = lattice_in_disk(snap.position, snap.reach_m, cell, (w, h))  # enumerated within the region
    pts = pts[(pts[:, 0] >= 0) & (pts[:, 0] <= w) & (pts[:, 1] >= 0) & (pts[:, 1] <= h)]
    return np.vstack([snap.position[None, :], pts])


def point_sets(pos: FloatArray, radius: FloatArray, cell: float, buildings: Buildings) -> PointSets:
    """Q_i for each user: its position, then the lattice centres of its disk outside footprints."""
    pos = np.asarray(pos, np.float64).reshape(-1, 2)
    radius = np.asarray(radius, np.float64).reshape(-1)
    lat, lat_start = lattice_in_each_disk(pos, radius, cell)
    owner = np.repeat(np.arange(len(pos)), np.diff(lat_start))
    if len(lat):
        free = ~inside_footprint(buildings, lat)
        lat, owner = lat[free], owner[free]
    # each set: e_i, then its free lattice points (owner is sorted, so a stable merge keeps order)
    counts = np.bincount(owner, minlength=len(pos)) + 1
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    points = np.zeros((int(start[-1]), 2))
    points[start[:-1]] = pos
    slot = np.arange(len(lat)) - np.repeat(np.cumsum(counts - 1) - (counts - 1), counts - 1)
    points[start[owner] + 1 + slot] = lat
    return PointSets(points, start, pos, radius)


def expand_pairs(sets: PointSets, pair_set: IntArray) -> tuple[IntArray, IntArray]:
    """For each pair k (a set index), every point of that set: (pair index, point index) flat."""
    count = sets.count[pair_set]
    pair = np.repeat(np.arange(len(pair_set)), count)
    first = np.repeat(sets.start[pair_set], count)
    offs = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    return pair, first + offs


def _query(
    snap: Snapshot, src: FloatArray, sets: PointSets, pair_src: IntArray, pair_set: IntArray
) -> kernels.SetQuery:
    """Segments from UAV positions ``src[pair_src[k]]`` to the points of set ``pair_set[k]``,
    for one compiled pass (netsim.kernels) that tests only the buildings that can shadow the
    pair's disk."""
    return kernels.SetQuery(
        src,
        snap.altitude_m,
        sets.points,
        sets.start,
        sets.center,
        sets.radius,
        snap.user_height_m,
        pair_src,
        pair_set,
        kernels.obstacles(snap.buildings),
    )


def los_distance_limit(channel: Channel, rate_req_bps: float, epsilon: float) -> float:
    """Largest 3-D distance at which a LoS link meets R_req on the mean channel and,
    for ε < 1, has exact Rician outage ≤ ε (outage and rate are monotone in distance)."""
    gamma = 2.0 ** (rate_req_bps / channel.bandwidth_hz) - 1.0  # SNR needed with |g|² = 1
    snr_needed = gamma
    if epsilon < 1.0:
        k = channel.rician_k
        from scipy import stats  # imported here: scipy.stats costs ~0.4 s at start-up

        x_eps = stats.ncx2.ppf(epsilon, 2, 2 * k) / (2 * (k + 1)) if k > 0 else -np.log1p(-epsilon)
        snr_needed = max(gamma, gamma / x_eps) if x_eps > 0 else np.inf
    budget = channel.tx_power_dbm + channel.tx_gain_dbi + channel.rx_gain_dbi - channel.noise_dbm
    pl_max = budget - 10.0 * np.log10(snr_needed)
    return float(10.0 ** ((pl_max - channel.los_alpha_db) / (10.0 * channel.los_beta)))


def _coverable(
    snap: Snapshot, cells: FloatArray, center: FloatArray, radius: FloatArray, d3_limit: float
) -> tuple[BoolArray, FloatArray, float]:
    """An empty coverage matrix (N, n), the horizontal distance from each cell to each disk's
    centre where the disk is within R − r_i of the cell (−1 elsewhere, and everywhere when no
    LoS link can meet the rate at the altitude), and the squared horizontal rate limit."""
    cov = np.zeros((len(cells), len(center)), dtype=bool)
    dh = snap.altitude_m - snap.user_height_m
    h_limit2 = d3_limit**2 - dh * dh
    if len(cells) == 0 or len(center) == 0 or h_limit2 < 0:
        return cov, np.full(cov.shape, -1.0), h_limit2
    d = np.hypot(cells[:, None, 0] - center[None, :, 0], cells[:, None, 1] - center[None, :, 1])
    return cov, np.where(within(d, snap.coverage_radius_m - radius[None, :]), d, -1.0), h_limit2


def coverage_matrix(snap: Snapshot, cells: FloatArray, sets: PointSets, d3_limit: float) -> BoolArray:
    """covered(z, i) for every cell z and user i of ``sets``: (N, n)."""
    cov, d, h_limit2 = _coverable(snap, cells, sets.center, sets.radius, d3_limit)
    zi, ui = np.nonzero(d >= 0)
    if len(zi) == 0:
        return cov
    # rate: every point of Q_i within the horizontal limit (sure when its farthest point is)
    sure = d[zi, ui] + sets.radius[ui] <= np.sqrt(h_limit2)
    limit2 = np.where(sure, -1.0, h_limit2)
    bad = kernels.sets_blocked(_query(snap, cells, sets, zi, ui), limit2)
    cov[zi[~bad], ui[~bad]] = True
    return cov


def coverage_matrix_exact(
    snap: Snapshot, cells: FloatArray, center: FloatArray, radius: FloatArray, d3_limit: float
) -> BoolArray:
    """covered(z, i) for every cell z and disk i, exactly (``planner.coverage = "exact"``): the
    disk within R − r_i of z, its farthest point within the rate's LoS distance, and the disk
    minus the footprints clear of every building's shadow cast from z
    (:func:`netsim.kernels.disks_shadowed`). No lattice of the disk, so no sliver of shadow
    between lattice points is missed."""
    center = np.asarray(center, np.float64).reshape(-1, 2)
    radius = np.asarray(radius, np.float64).reshape(-1)
    n = len(center)
    cov, d, h_limit2 = _coverable(snap, cells, center, radius, d3_limit)
    # and the farthest point of the disk (at d + r) within the rate's distance
    zi, ui = np.nonzero((d >= 0) & within(d + radius[None, :], np.sqrt(max(h_limit2, 0.0))))
    if len(zi) == 0:
        return cov
    query = kernels.SetQuery(
        cells,
        snap.altitude_m,
        center,
        np.arange(n + 1, dtype=np.int64),
        center,
        radius,
        snap.user_height_m,
        zi,
        ui,
        kernels.obstacles(snap.buildings),
    )
    bad = kernels.disks_shadowed(query, snap.buildings.ground)
    cov[zi[~bad], ui[~bad]] = True
    return cov


def embb_throughput(
    snap: Snapshot, cells: FloatArray, sets: PointSets, average: str, cell: float, method: str = "auto"
) -> FloatArray:
    """T(z) of Algorithm 2 for each cell (bit/s): (N,).

    ``method = "direct"`` sums over every (cell, point) pair; ``"lattice"`` (the
    default for more than a few cells) uses that cells and points lie on one
    lattice: a point's rate is a table look-up by its lattice offset from the cell
    (LoS or NLoS by the segment test, in one compiled pass over the pairs), and
    only the off-lattice points (e_0, e_i) are evaluated directly. Both give the
    same T up to float rounding (~1e-12 relative).
    """
    if method == "direct" or len(cells) < 64 or len(sets) == 0:
        return _embb_direct(snap, cells, sets, average)
    return _embb_lattice(snap, cells, sets, average, cell)


def _embb_lattice(
    snap: Snapshot, cells: FloatArray, sets: PointSets, average: str, cell: float
) -> FloatArray:
    n = len(sets)
    R = snap.coverage_radius_m
    ch = snap.channel
    dh = snap.altitude_m - snap.user_height_m
    idx = np.rint(cells / cell - 0.5).astype(np.int64)
    on_lattice = np.all(np.abs((idx + 0.5) * cell - cells) <= slack(cells), axis=1)
    lat = np.flatnonzero(on_lattice)
    off = np.flatnonzero(~on_lattice)
    total = np.zeros(len(cells))
    if len(off):
        total[off] = _embb_direct(snap, cells[off], sets, average)
    if len(lat) == 0:
        return total
    k_r = int(np.floor(R / cell)) + 1
    # rates by lattice offset (cell to point), LoS and NLoS, inside D_o only
    off_k = np.arange(-k_r, k_r + 1) * cell
    d2k = off_k[:, None] ** 2 + off_k[None, :] ** 2
    inside_k = within_sq(d2k, R)
    dist_k = np.sqrt(d2k + dh * dh)
    rate_los = np.where(inside_k, ch.rate_bps(ch.mean_snr_db(dist_k, True)), 0.0)
    rate_nlos = np.where(inside_k, ch.rate_bps(ch.mean_snr_db(dist_k, False)), 0.0)
    zc = cells[lat]
    d2e = (zc[:, None, 0] - sets.center[None, :, 0]) ** 2 + (zc[:, None, 1] - sets.center[None, :, 1]) ** 2
    e_in = within_sq(d2e, R)
    zi, ui = np.nonzero(within_sq(d2e, R + sets.radius[None, :]))
    point_idx = np.rint(sets.points / cell - 0.5).astype(np.int64)
    pair_sum, pair_count, own_blocked = kernels.lattice_sums(
        _query(snap, zc, sets, zi, ui), idx[lat], point_idx, (rate_los, rate_nlos, inside_k)
    )
    sums = np.zeros((len(lat), n))
    count = np.zeros((len(lat), n))
    sums[zi, ui] = pair_sum
    count[zi, ui] = pair_count
    # the user's own position e_i (point 0 of its set, off the lattice)
    e_los = np.ones_like(e_in)
    e_los[zi[own_blocked], ui[own_blocked]] = False
    sums += np.where(e_in, ch.rate_bps(ch.mean_snr_db(np.sqrt(d2e + dh * dh), e_los)), 0.0)
    count += e_in
    denom = np.broadcast_to(sets.count[None, :], sums.shape) if average == "area" else np.maximum(count, 1)
    t = np.where(count > 0, sums / denom, 0.0)
    total[lat] = t.sum(axis=1)
    return total


def _embb_direct(snap: Snapshot, cells: FloatArray, sets: PointSets, average: str) -> FloatArray:
    n_cells, n = len(cells), len(sets)
    total = np.zeros(n_cells)
    if n_cells == 0 or n == 0:
        return total
    zi = np.repeat(np.arange(n_cells), n)
    ui = np.tile(np.arange(n), n_cells)
    # keep only pairs whose disk reaches within R of the cell
    d = np.hypot(cells[zi, 0] - sets.center[ui, 0], cells[zi, 1] - sets.center[ui, 1])
    near = within(d, snap.coverage_radius_m + sets.radius[ui])
    zi, ui = zi[near], ui[near]
    pair, point = expand_pairs(sets, ui)
    blocked = kernels.points_blocked(_query(snap, cells, sets, zi, ui))
    d2 = np.sum((cells[zi][pair] - sets.points[point]) ** 2, axis=1)
    inside = within_sq(d2, snap.coverage_radius_m)  # the points of D_o(iz)
    sub_pair = pair[inside]
    dh = snap.altitude_m - snap.user_height_m
    dist = np.sqrt(d2[inside] + dh * dh)
    ch = snap.channel
    rate = ch.rate_bps(ch.mean_snr_db(dist, ~blocked[inside]))
    sums = np.bincount(sub_pair, weights=rate, minlength=len(zi))
    hits = np.bincount(sub_pair, minlength=len(zi))
    if average == "area":
        denom = sets.count[ui].astype(np.float64)
    else:
        denom = np.maximum(hits, 1).astype(np.float64)
    t_iz = np.where(hits > 0, sums / denom, 0.0)
    np.add.at(total, zi, t_iz)
    return total


def choose(cells: FloatArray, score: FloatArray, origin: FloatArray) -> int:
    """Index of the best cell: max score (relative tolerance 1e-9), then the smallest
    displacement from ``origin`` (same tolerance), then the smallest (x, y)."""
    best = float(score.max())
    tie = score >= best - REL_TIE * max(abs(best), 1e-300)
    idx = np.flatnonzero(tie)
    disp = np.hypot(cells[idx, 0] - origin[0], cells[idx, 1] - origin[1])
    dmin = float(disp.min())
    idx = idx[within(disp, dmin)]  # a length: the policy's slack on lengths
    order = np.lexsort((cells[idx, 1], cells[idx, 0]))
    return int(idx[order[0]])
