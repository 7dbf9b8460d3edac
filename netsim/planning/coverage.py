"""The vectorised work shared by the paper's planners: candidates, coverage, eMBB throughput.

Definitions (``docs/planners.md``, docs/model.md §8), each with its lattice reading kept
for comparison:

- Candidates: the UAV's current position e_0 (hovering is always possible), every
  lattice centre of A = disk(e_0, reach) inside the region, and (``candidates =
  "vertices"``) the vertices of the arrangement of the users' coverable disks and A.
- covered(z, i) (``coverage = "exact"``): |z − e_i| ≤ R − r_i (horizontal), the disk's
  farthest point within the rate's LoS distance, and the disk minus the footprints clear
  of every building's shadow cast from z. The lattice reading tests the 3-D segment from
  (z, h_UAV) to each q ∈ Q_i (the lattice centres of D_i outside the footprints, plus
  e_i) instead. With ``reliability_epsilon < 1`` the LoS distance is the one at which the
  exact Rician outage probability is ε.
- Algorithm 2 (``embb_quadrature = "polar"``): T(z) = Σ_i T_iz with T_iz the integral of
  the mean-channel rate over D_o(iz) = (D_i minus the footprints) ∩ disk(z, R), LoS
  outside the shadows and NLoS inside, over |D_o| (``overlap``) or |D_i minus the
  footprints| (``area``); 0 when D_o is empty. The lattice reading averages over the
  points of Q'_i within R of z instead.

Every LoS question of a call is one compiled pass (:mod:`netsim.kernels`): for each
(cell, user) pair, only the buildings that can shadow the user's disk from the cell
(exact culls: roof height, bounding box, the building's shadow) are looked at.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from netsim import kernels
from netsim.geometry.zones import lattice_in_disk, lattice_in_each_disk
from netsim.planning.base import Snapshot
from netsim.radio.channel import Channel, snr_needed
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


def arrangement_vertices(
    snap: Snapshot, center: FloatArray, radius: FloatArray, d3_limit: float
) -> FloatArray:
    """The points of A that make the optimum over A independent of the lattice's offset, as far
    as the distance conditions of covered(z, i) go (``planner.candidates = "vertices"``).

    z can cover user i only inside the disk F_i = disk(e_i, ρ_i), ρ_i = min(R, h_max) − r_i
    (R horizontal; h_max the horizontal reach of the rate at the altitude). Every non-empty
    intersection of some F_i with A = disk(e_0, reach) and the region is convex, and its
    leftmost point (the lowest, if several) is the leftmost point of one of those disks, a
    point where two of their circles cross, where a circle crosses an edge of the region, or a
    corner; so these points (inside A and the region) meet every set of users that some point
    of A is within reach of, however small the set's lens. LoS is tested at them like at cells."""
    center = np.asarray(center, np.float64).reshape(-1, 2)
    radius = np.asarray(radius, np.float64).reshape(-1)
    dh = snap.altitude_m - snap.user_height_m
    h_max = np.sqrt(max(d3_limit**2 - dh * dh, 0.0))
    rho = np.minimum(snap.coverage_radius_m, h_max) - radius
    keep = rho >= 0
    return disk_arrangement(snap, center[keep], rho[keep])


def disk_arrangement(snap: Snapshot, center: FloatArray, rho: FloatArray) -> FloatArray:
    """The leftmost point of every non-empty intersection of some of the disks (center, rho),
    A and the region can contain, inside A and the region (see :func:`arrangement_vertices`)."""
    c = np.vstack([snap.position[None, :], center])
    rr = np.concatenate([[snap.reach_m], rho])
    pts = [c - np.column_stack([rr, np.zeros(len(rr))])]  # each disk's leftmost point
    i, j = np.triu_indices(len(c), k=1)
    delta = c[j] - c[i]
    d = np.hypot(delta[:, 0], delta[:, 1])
    meet = (d > 0) & (d <= rr[i] + rr[j]) & (d >= np.abs(rr[i] - rr[j]))
    i, j, delta, d = i[meet], j[meet], delta[meet], d[meet]
    a = (d * d + rr[i] ** 2 - rr[j] ** 2) / (2 * d)
    h = np.sqrt(np.maximum(rr[i] ** 2 - a * a, 0.0))
    u = delta / d[:, None]
    base = c[i] + a[:, None] * u
    perp = np.column_stack([-u[:, 1], u[:, 0]]) * h[:, None]
    pts += [base + perp, base - perp]
    # and the region's edges: where each circle crosses the lines x = 0, x = w, y = 0, y = h,
    # and the corners (an intersection clipped by the region has its leftmost point there)
    w, hgt = snap.region_m
    for axis, value in ((0, 0.0), (0, w), (1, 0.0), (1, hgt)):
        off = value - c[:, axis]
        half = np.sqrt(np.maximum(rr * rr - off * off, 0.0))
        hit = np.abs(off) <= rr
        for sign in (-1.0, 1.0):
            p = np.empty((int(hit.sum()), 2))
            p[:, axis] = value
            p[:, 1 - axis] = c[hit, 1 - axis] + sign * half[hit]
            pts.append(p)
    pts.append(np.array([[0.0, 0.0], [w, 0.0], [0.0, hgt], [w, hgt]]))
    out = np.vstack(pts)
    in_a = within(np.hypot(out[:, 0] - snap.position[0], out[:, 1] - snap.position[1]), snap.reach_m)
    inside = in_a & (out[:, 0] >= 0) & (out[:, 0] <= w) & (out[:, 1] >= 0) & (out[:, 1] <= hgt)
    keep_pts = out[inside]
    z = np.unique(keep_pts[:, 0] + 1j * keep_pts[:, 1])  # sorted by (x, y), exact duplicates gone
    return np.column_stack([z.real, z.imag])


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
    gamma = snr_needed(rate_req_bps, channel.bandwidth_hz)  # SNR needed with |g|² = 1
    need = gamma
    if epsilon < 1.0:
        k = channel.rician_k
        from scipy import stats  # imported here: scipy.stats costs ~0.4 s at start-up

        x_eps = stats.ncx2.ppf(epsilon, 2, 2 * k) / (2 * (k + 1)) if k > 0 else -np.log1p(-epsilon)
        need = max(gamma, gamma / x_eps) if x_eps > 0 else np.inf
    budget = channel.tx_power_dbm + channel.tx_gain_dbi + channel.rx_gain_dbi - channel.noise_dbm
    pl_max = budget - 10.0 * np.log10(need)
    return float(channel.los_range_m(pl_max))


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


# The polar quadrature of ``planner.embb_quadrature = "polar"``: 4 Gauss–Legendre nodes per
# angular panel, panels split at the integrand's known kinks and no wider than π/4.
POLAR_NODES, POLAR_WEIGHTS = np.polynomial.legendre.leggauss(4)
POLAR_MAX_PANEL_RAD = np.pi / 4
TABLE_STEPS = 1024  # samples of the rate primitive over [0, reach] (cubic Hermite between)


@lru_cache(maxsize=32)
def rate_primitives(
    channel: Channel, dh: float, reach: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """G(ρ) = ∫₀^ρ rate(√(s² + dh²))·s ds for LoS and NLoS (mean channel) at ``TABLE_STEPS + 1``
    points of [0, reach], each step integrated by 8-point Gauss–Legendre, and G' = rate·ρ
    (cached: one table per channel, altitude and reach; the arrays are read-only)."""
    step = max(reach, 1e-9) / TABLE_STEPS
    rho = np.arange(TABLE_STEPS + 1) * step
    x, w = np.polynomial.legendre.leggauss(8)
    s = rho[:-1, None] + 0.5 * (x[None, :] + 1.0) * step
    out: list[FloatArray] = []
    for los in (True, False):
        f = channel.rate_bps(channel.mean_snr_db(np.sqrt(s * s + dh * dh), los)) * s
        g = np.concatenate([[0.0], np.cumsum(0.5 * step * (f * w).sum(axis=1))])
        dg = channel.rate_bps(channel.mean_snr_db(np.sqrt(rho * rho + dh * dh), los)) * rho
        out += [kernels.ro(g), kernels.ro(dg)]
    return out[0], out[1], out[2], out[3], step


FREE_NODES = 48  # per segment of a user's building-free table over the distance


def _lagrange4(values: FloatArray, row: IntArray, x: FloatArray) -> FloatArray:
    """Cubic (4-point Lagrange) interpolation in rows ``values[row]`` of (rows, M + 1), sampled
    at the integers 0..M, at the real positions ``x`` in [0, M]."""
    m = values.shape[1] - 1
    j = np.clip(np.floor(x).astype(np.int64) - 1, 0, m - 3)
    t = x - j
    flat = values.reshape(-1)
    at = row * (m + 1) + j
    y0, y1, y2, y3 = flat[at], flat[at + 1], flat[at + 2], flat[at + 3]
    t1, t2, t3 = t - 1, t - 2, t - 3
    return (-y0 * t1 * t2 * t3 + 3 * y1 * t * t2 * t3 - 3 * y2 * t * t1 * t3 + y3 * t * t1 * t2) / 6


ARC_NODES, ARC_WEIGHTS = np.polynomial.legendre.leggauss(16)


def _free_tables(
    snap: Snapshot, radius: FloatArray, tables: tuple[Any, ...]
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per user, its disk's mean LoS rate and area within R of a point z at distance d from the
    centre with no building near: on [0, d_a] (d_a = |R − r|: the disk inside the circle, or
    the circle inside the disk), uniform in d, and on [d_a, R + r], uniform in s with
    d = d_a + (R + r − d_a)(1 − cos πs)/2 (the lens's area goes as a 3/2 power at both ends,
    a cube in s). Returns (d_a, d_b, mean (n, 2, M + 1), area (n, 2, M + 1)).

    Each node in closed form about z: the circle of radius ρ about z lies inside the disk over
    an angle Θ(ρ) = 2π for ρ ≤ r − d and 2·arccos((ρ² + d² − r²)/(2ρd)) for |d − r| ≤ ρ ≤ d + r,
    so ∫ rate dA = 2π·G(min(r − d, R)) + ∫ rate(ρ)·ρ·Θ(ρ) dρ over the arcs up to R (16-point
    Gauss–Legendre in u, ρ = lo + (hi − lo)(1 − cos u)/2, which absorbs Θ's square roots at
    both ends), and the area the same with rate ≡ 1."""
    m, R = FREE_NODES, snap.coverage_radius_m
    ch, dh = snap.channel, snap.altitude_m - snap.user_height_m
    d_a, d_b = np.abs(R - radius), R + radius
    k = np.arange(m + 1) / m
    d = np.stack(
        [d_a[:, None] * k, d_a[:, None] + (d_b - d_a)[:, None] * (1 - np.cos(np.pi * k)) / 2], axis=1
    )
    r = np.broadcast_to(radius[:, None, None], d.shape)
    full = np.clip(r - d, 0.0, R)  # the circles about z wholly inside the disk
    rate_full = 2 * np.pi * kernels.primitive_at(tables, full)
    area_full = np.pi * full * full
    lo, hi = np.maximum(np.abs(d - r), full), np.minimum(d + r, R)
    u = (ARC_NODES + 1.0) * (np.pi / 2)  # u in [0, π]
    span = np.maximum(hi - lo, 0.0)[..., None]
    rho = lo[..., None] + span * (1 - np.cos(u)) / 2
    jac = span * np.sin(u) / 2 * (np.pi / 2) * ARC_WEIGHTS
    with np.errstate(invalid="ignore", divide="ignore"):
        x = (rho * rho + (d * d - r * r)[..., None]) / (2 * rho * d[..., None])
    theta = 2 * np.arccos(np.clip(np.nan_to_num(x, nan=1.0, posinf=1.0, neginf=-1.0), -1.0, 1.0))
    rate = ch.rate_bps(ch.mean_snr_db(np.sqrt(rho * rho + dh * dh), True))
    area = area_full + (rho * theta * jac).sum(axis=-1)
    total = rate_full + (rate * rho * theta * jac).sum(axis=-1)
    edge = ch.rate_bps(ch.mean_snr_db(np.hypot(R, dh), True))  # the lens shrinks to a point at R
    mean = np.where(area > 0, total / np.where(area > 0, area, 1.0), edge)
    return d_a, d_b, mean, area


_FREE_CACHE: OrderedDict[tuple[Any, ...], tuple[FloatArray, FloatArray]] = OrderedDict()
FREE_CACHE_SIZE = 4096  # users' tables kept (each 2 × 2 × 49 floats): a user keeps r over a leg


def _free_tables_cached(
    snap: Snapshot, radius: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """:func:`_free_tables`, each user's table kept by (channel, altitude, R, r): a pure function
    of its key (the rate primitive over exactly [0, R]), so what a run gets never depends on
    what ran before it in the process."""
    R = snap.coverage_radius_m
    dh = snap.altitude_m - snap.user_height_m
    keys = [(snap.channel, dh, R, float(r)) for r in radius]
    miss = [i for i, k in enumerate(keys) if k not in _FREE_CACHE]
    if miss:
        tables = rate_primitives(snap.channel, dh, R)
        _, _, mean, area = _free_tables(snap, radius[miss], tables)
        for j, i in enumerate(miss):
            _FREE_CACHE[keys[i]] = (mean[j], area[j])
    for k in keys:
        _FREE_CACHE.move_to_end(k)
    while len(_FREE_CACHE) > FREE_CACHE_SIZE:
        _FREE_CACHE.popitem(last=False)
    mean = np.stack([_FREE_CACHE[k][0] for k in keys])
    area = np.stack([_FREE_CACHE[k][1] for k in keys])
    return np.abs(R - radius), R + radius, mean, area


def _from_free_tables(
    free: tuple[FloatArray, FloatArray, FloatArray, FloatArray], user: IntArray, d: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Mean LoS rate and area for pairs (user, distance d) from :func:`_free_tables`."""
    d_a, d_b, mean, area = free
    a, b = d_a[user], d_b[user]
    first = d <= a
    x = np.where(
        first, d / np.where(a > 0, a, 1.0), np.arccos(np.clip(1 - 2 * (d - a) / (b - a), -1, 1)) / np.pi
    )
    x = np.clip(x, 0.0, 1.0) * FREE_NODES
    row = 2 * user + np.where(first, 0, 1)
    m_out = _lagrange4(mean.reshape(-1, FREE_NODES + 1), row, x)
    a_out = np.maximum(_lagrange4(area.reshape(-1, FREE_NODES + 1), row, x), 0.0)
    return m_out, a_out


def embb_throughput_polar(
    snap: Snapshot, cells: FloatArray, center: FloatArray, radius: FloatArray, average: str
) -> FloatArray:
    """T(z) = Σ_i T_iz for each cell (bit/s): (N,), from :func:`embb_pair_throughput`."""
    zi, _, t = embb_pair_throughput(snap, cells, center, radius, average)
    return np.bincount(zi, weights=t, minlength=len(cells)).astype(np.float64)


def embb_pair_throughput(
    snap: Snapshot,
    cells: FloatArray,
    center: FloatArray,
    radius: FloatArray,
    average: str,
    pairs: tuple[IntArray, IntArray] | None = None,
) -> tuple[IntArray, IntArray, FloatArray]:
    """T_iz of Algorithm 2 (bit/s) for the (cell, user) pairs ``pairs`` (default: every pair
    whose disks overlap), as (cell index, user index, T_iz), from exact LoS and NLoS areas
    (``planner.embb_quadrature = "polar"``): T_iz = ∫ rate dA over D_o(iz) = D_i ∩ disk(z, R)
    minus the footprints, LoS where the point is outside every building's shadow cast from
    z, divided by |D_o| (``overlap``) or by |D_i minus the footprints| (``area``); 0 when
    D_o is empty. A standing user (r_i = 0) counts the rate at its position (0 inside a
    footprint, where D_o is empty too).

    The angle about z is integrated by Gauss–Legendre panels split at the integrand's kinks
    and the radius exactly (:func:`netsim.kernels.area_integrals`); a pair that no footprint
    and no shadow reaches is read from its user's building-free table over the distance
    (cubic interpolation). docs/planners.md states the measured error."""
    center = np.asarray(center, np.float64).reshape(-1, 2)
    radius = np.asarray(radius, np.float64).reshape(-1)
    n = len(center)
    none = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    if len(cells) == 0 or n == 0:
        return none
    R = snap.coverage_radius_m
    dh = snap.altitude_m - snap.user_height_m
    if pairs is None:
        d = np.hypot(cells[:, None, 0] - center[None, :, 0], cells[:, None, 1] - center[None, :, 1])
        zi, ui = np.nonzero(within(d, R + radius[None, :]))
        dz = d[zi, ui]
    else:
        zi, ui = (np.asarray(a, np.int64) for a in pairs)
        dz = np.hypot(cells[zi, 0] - center[ui, 0], cells[zi, 1] - center[ui, 1])
    if len(zi) == 0:
        return none
    # one table serves every plan of a run: every point integrated is within R of z
    tables = rate_primitives(snap.channel, dh, R)
    quad = (POLAR_NODES, POLAR_WEIGHTS, POLAR_MAX_PANEL_RAD)
    obs = kernels.obstacles(snap.buildings)
    ground = snap.buildings.ground
    sets = np.arange(n + 1, dtype=np.int64)

    def integrals(
        src: FloatArray, reach: float, pair_src: IntArray, pair_set: IntArray, marks: bool
    ) -> FloatArray:
        q = kernels.SetQuery(
            src, snap.altitude_m, center, sets, center, radius, snap.user_height_m, pair_src, pair_set, obs
        )
        return kernels.area_integrals(q, ground, reach, tables, quad, marks)

    out = integrals(cells, R, zi, ui, True)
    rate = out[:, 0] + out[:, 1]
    area = out[:, 2]
    free = np.isnan(out[:, 0])
    mean = np.zeros(0)
    if free.any():
        mean, lens = _from_free_tables(_free_tables_cached(snap, radius), ui[free], dz[free])
        rate[free], area[free] = mean * lens, lens
    standing = radius[ui] == 0.0
    if standing.any():
        ch = snap.channel
        los = out[standing, 0] > 0
        on_ground = out[standing, 0] + out[standing, 1] > 0  # not inside a footprint
        dist = np.sqrt(dz[standing] ** 2 + dh * dh)
        rate[standing] = np.where(
            within(dz[standing], R) & on_ground, ch.rate_bps(ch.mean_snr_db(dist, los)), 0.0
        )
        area[standing] = 1.0
    if average == "area":
        own = np.arange(n, dtype=np.int64)
        whole = integrals(center, float(radius.max()) + 1.0, own, own, False)[:, 2]
        denom = np.where(radius > 0, whole, 1.0)[ui]
    else:
        denom = area
    t = np.where(denom > 0, rate / np.where(denom > 0, denom, 1.0), 0.0)
    if average != "area" and free.any():
        # the mean over the lens, however thin (its interpolated area may round to 0 near R + r)
        t[free] = np.where(dz[free] < R + radius[ui[free]], mean, 0.0)
    return zi, ui, t


def choose(
    cells: FloatArray,
    score: FloatArray,
    origin: FloatArray,
    energy: FloatArray | None = None,
    weight: float = 0.0,
    slot_s: float = 1.0,
) -> int:
    """Index of the best cell: max score (relative tolerance 1e-9), then the smallest
    displacement from ``origin`` (same tolerance), then the smallest (x, y).

    Energy-aware (``weight`` λ > 0 and each cell's slot ``energy`` [J]): max of the net value
    score·slot_s/10⁶ − λ·energy [Mbit] (score in bit/s) instead, then the least energy, then
    as above."""
    idx = np.arange(len(cells))
    if energy is not None and weight > 0:
        net = score * (slot_s / 1e6) - weight * energy
        top = float(net.max())
        idx = np.flatnonzero(net >= top - REL_TIE * max(abs(top), 1e-300))
        e = energy[idx]
        idx = idx[e <= float(e.min()) + REL_TIE * max(abs(float(e.min())), 1e-300)]
    else:
        best = float(score.max())
        idx = np.flatnonzero(score >= best - REL_TIE * max(abs(best), 1e-300))
    disp = np.hypot(cells[idx, 0] - origin[0], cells[idx, 1] - origin[1])
    dmin = float(disp.min())
    idx = idx[within(disp, dmin)]  # a length: the policy's slack on lengths
    order = np.lexsort((cells[idx, 1], cells[idx, 0]))
    return int(idx[order[0]])
