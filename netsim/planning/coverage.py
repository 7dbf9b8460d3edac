"""The vectorised work shared by the paper's planners: cells, coverage, eMBB throughput.

Definitions (``docs/planners.md``, MODEL.md §8):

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

Every LoS question of a call is one batched query: for each (cell, user) pair,
the buildings whose index cells meet the bounding box of the cell and the
user's disk are the only ones tested, against each point of the user's set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal, stats

from netsim.geometry.polygons import segments_hit_prisms
from netsim.geometry.segments import segments_hit_boxes
from netsim.geometry.zones import lattice_in_disk
from netsim.planning.base import Snapshot
from netsim.radio.channel import Channel
from netsim.world.buildings import Buildings
from netsim.world.los import inside_footprint

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

REL_TIE = 1e-9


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
    pts = lattice_in_disk(snap.position, snap.reach_m, cell)
    w, h = snap.region_m
    pts = pts[(pts[:, 0] >= 0) & (pts[:, 0] <= w) & (pts[:, 1] >= 0) & (pts[:, 1] <= h)]
    return np.vstack([snap.position[None, :], pts])


def point_sets(pos: FloatArray, radius: FloatArray, cell: float, buildings: Buildings) -> PointSets:
    """Q_i for each user: lattice centres of its disk outside footprints, plus its position."""
    chunks: list[FloatArray] = []
    for e, r in zip(pos, radius, strict=True):
        lat = lattice_in_disk(e, float(r), cell)
        if len(lat):
            lat = lat[~inside_footprint(buildings, lat)]
        chunks.append(np.vstack([e[None, :], lat]))
    counts = np.array([len(c) for c in chunks], dtype=np.int64)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    points = np.vstack(chunks) if chunks else np.zeros((0, 2))
    return PointSets(
        points, start, np.asarray(pos, np.float64).reshape(-1, 2), np.asarray(radius, np.float64)
    )


def expand_pairs(sets: PointSets, pair_set: IntArray) -> tuple[IntArray, IntArray]:
    """For each pair k (a set index), every point of that set: (pair index, point index) flat."""
    count = sets.count[pair_set]
    pair = np.repeat(np.arange(len(pair_set)), count)
    first = np.repeat(sets.start[pair_set], count)
    offs = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
    return pair, first + offs


def grouped_blocked(
    buildings: Buildings,
    src: FloatArray,
    src_z: float,
    sets: PointSets,
    pt_z: float,
    pair_src: IntArray,
    pair_set: IntArray,
) -> tuple[IntArray, IntArray]:
    """Batched LoS from sources to whole point sets.

    For pairs k = (source ``pair_src[k]``, set ``pair_set[k]``), returns the
    blocked segments (source at ``src_z``) → (point of the set at ``pt_z``) as
    (pair index, index of the point within its set); a pair may repeat.
    Only (pair, building) combinations that pass :func:`can_shadow` are tested.
    """
    out_pair: list[IntArray] = []
    out_local: list[IntArray] = []
    if len(pair_set) == 0 or len(buildings) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    s = src[pair_src]
    c = sets.center[pair_set]
    r = sets.radius[pair_set][:, None] + 1e-9
    lo = np.minimum(s, c - r)
    hi = np.maximum(s, c + r)
    for kind in ("boxes", "prisms"):
        if kind == "boxes":
            index = buildings.index
            if len(buildings.boxes) == 0:
                continue
        else:
            if buildings.prisms is None:
                continue
            index = buildings.prisms.index
        q_pair, bld = index.candidates_in_boxes(lo, hi)
        if len(q_pair) == 0:
            continue
        width = np.int64(bld.max()) + 1
        key = np.unique(q_pair * width + bld)
        q_pair, bld = key // width, key % width
        bounds = buildings.boxes[bld] if kind == "boxes" else buildings.prisms.bounds[bld]  # type: ignore[union-attr]
        keep = can_shadow(s[q_pair], src_z, c[q_pair], r[q_pair, 0], pt_z, bounds)
        q_pair, bld = q_pair[keep], bld[keep]
        if len(q_pair) == 0:
            continue
        n_pts = sets.count[pair_set[q_pair]]
        cand = np.repeat(np.arange(len(q_pair)), n_pts)
        local = np.arange(int(n_pts.sum())) - np.repeat(np.cumsum(n_pts) - n_pts, n_pts)
        pts = sets.start[pair_set[q_pair]][cand] + local
        a = np.column_stack([s[q_pair][cand], np.full(len(cand), src_z)])
        b = np.column_stack([sets.points[pts], np.full(len(cand), pt_z)])
        b_idx = bld[cand]
        if kind == "boxes":
            box = buildings.boxes[b_idx]
            hit = segments_hit_boxes(a, b, box[:, :3], box[:, 3:])
        else:
            pr = buildings.prisms
            assert pr is not None
            hit = segments_hit_prisms(a, b, pr.tri[b_idx], pr.height[b_idx])
        out_pair.append(q_pair[cand[hit]])
        out_local.append(local[hit])
    if not out_pair:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(out_pair), np.concatenate(out_local)


def can_shadow(
    src: FloatArray,
    src_z: float,
    centre: FloatArray,
    radius: FloatArray,
    pt_z: float,
    box: FloatArray,
) -> BoolArray:
    """Can building ``box`` block any segment from the source to a point of disk(centre, radius)?

    Two exact necessary conditions, so culling with them never changes a result:

    - plan view: every such segment lies in the capsule of radius ``radius`` around
      the segment source→centre, so the footprint must come within ``radius`` of it;
    - height: a segment descending from ``src_z`` to ``pt_z`` over a horizontal run L
      is above a roof of height H until the fraction t_H = (src_z − H)/(src_z − pt_z),
      so the footprint's farthest point from the source must be at least t_H·L away,
      with L ≥ |centre − source| − radius.
    """
    lo, hi = box[:, [0, 1]], box[:, [3, 4]]
    d_far = np.hypot(
        np.maximum(np.abs(lo[:, 0] - src[:, 0]), np.abs(hi[:, 0] - src[:, 0])),
        np.maximum(np.abs(lo[:, 1] - src[:, 1]), np.abs(hi[:, 1] - src[:, 1])),
    )
    run = np.hypot(centre[:, 0] - src[:, 0], centre[:, 1] - src[:, 1]) - radius
    with np.errstate(invalid="ignore"):
        t_h = (src_z - box[:, 5]) / (src_z - pt_z)
    high_enough = (t_h > 0) & (t_h * run > d_far * (1 + 1e-12) + 1e-9)
    return ~high_enough & (_segment_box_distance(src, centre, lo, hi) <= radius * (1 + 1e-12) + 1e-9)


def _point_box_distance(p: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    dx = np.maximum(np.maximum(lo[:, 0] - p[:, 0], 0.0), p[:, 0] - hi[:, 0])
    dy = np.maximum(np.maximum(lo[:, 1] - p[:, 1], 0.0), p[:, 1] - hi[:, 1])
    return np.hypot(dx, dy)


def _point_segment_distance(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    ab = b - a
    den = np.sum(ab * ab, axis=1)
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    foot = a + ab * t[:, None]
    return np.hypot(p[:, 0] - foot[:, 0], p[:, 1] - foot[:, 1])


def _segment_box_distance(a: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """Plan-view distance between segments a→b and axis-aligned rectangles (0 if they meet)."""
    d = np.minimum(_point_box_distance(a, lo, hi), _point_box_distance(b, lo, hi))
    for cx, cy in (
        (lo[:, 0], lo[:, 1]),
        (hi[:, 0], lo[:, 1]),
        (hi[:, 0], hi[:, 1]),
        (lo[:, 0], hi[:, 1]),
    ):
        d = np.minimum(d, _point_segment_distance(np.column_stack([cx, cy]), a, b))
    meets = segments_hit_boxes(a, b, lo, hi)
    return np.where(meets, 0.0, d)


def los_distance_limit(channel: Channel, rate_req_bps: float, epsilon: float) -> float:
    """Largest 3-D distance at which a LoS link meets R_req on the mean channel and,
    for ε < 1, has exact Rician outage ≤ ε (outage and rate are monotone in distance)."""
    gamma = 2.0 ** (rate_req_bps / channel.bandwidth_hz) - 1.0  # SNR needed with |g|² = 1
    snr_needed = gamma
    if epsilon < 1.0:
        k = channel.rician_k
        x_eps = stats.ncx2.ppf(epsilon, 2, 2 * k) / (2 * (k + 1)) if k > 0 else -np.log1p(-epsilon)
        snr_needed = max(gamma, gamma / x_eps) if x_eps > 0 else np.inf
    budget = channel.tx_power_dbm + channel.tx_gain_dbi + channel.rx_gain_dbi - channel.noise_dbm
    pl_max = budget - 10.0 * np.log10(snr_needed)
    return float(10.0 ** ((pl_max - channel.los_alpha_db) / (10.0 * channel.los_beta)))


def coverage_matrix(snap: Snapshot, cells: FloatArray, sets: PointSets, d3_limit: float) -> BoolArray:
    """covered(z, i) for every cell z and user i of ``sets``: (N, n)."""
    n_cells, n = len(cells), len(sets)
    cov = np.zeros((n_cells, n), dtype=bool)
    if n_cells == 0 or n == 0:
        return cov
    dh = snap.altitude_m - snap.user_height_m
    h_limit2 = d3_limit**2 - dh * dh
    if h_limit2 < 0:
        return cov
    d = np.hypot(cells[:, None, 0] - sets.center[None, :, 0], cells[:, None, 1] - sets.center[None, :, 1])
    ok = d <= snap.coverage_radius_m - sets.radius[None, :]
    zi, ui = np.nonzero(ok)
    if len(zi) == 0:
        return cov
    # rate: the farthest point of Q_i must be within the horizontal limit
    sure = d[zi, ui] + sets.radius[ui] <= np.sqrt(h_limit2)
    good = np.ones(len(zi), dtype=bool)
    unsure = np.flatnonzero(~sure)
    if len(unsure):
        pair, point = expand_pairs(sets, ui[unsure])
        far = np.sum((cells[zi[unsure]][pair] - sets.points[point]) ** 2, axis=1) > h_limit2
        bad = np.zeros(len(unsure), dtype=bool)
        bad[pair[far]] = True
        good[unsure[bad]] = False
    zi, ui = zi[good], ui[good]
    bpair, _ = grouped_blocked(snap.buildings, cells, snap.altitude_m, sets, snap.user_height_m, zi, ui)
    seen = np.zeros(len(zi), dtype=bool)
    seen[bpair] = True
    cov[zi[~seen], ui[~seen]] = True
    return cov


def embb_throughput(
    snap: Snapshot, cells: FloatArray, sets: PointSets, average: str, cell: float, method: str = "auto"
) -> FloatArray:
    """T(z) of Algorithm 2 for each cell (bit/s): (N,).

    ``method = "direct"`` sums over every (cell, point) pair; ``"lattice"`` (the
    default for more than a few cells) uses that cells and points lie on one
    lattice: the LoS-rate sums and the counts |D_o| are one FFT convolution per
    user with a kernel of rates by lattice offset, then the few blocked points
    are corrected exactly and the off-lattice points (e_0, e_i) are added
    directly. Both give the same T up to float rounding (~1e-12 relative).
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
    on_lattice = np.all(np.abs((idx + 0.5) * cell - cells) <= 1e-9 * np.maximum(1.0, np.abs(cells)), axis=1)
    lat = np.flatnonzero(on_lattice)
    off = np.flatnonzero(~on_lattice)
    total = np.zeros(len(cells))
    if len(off):
        total[off] = _embb_direct(snap, cells[off], sets, average)
    if len(lat) == 0:
        return total
    k_r = int(np.floor(R / cell)) + 1
    lo = idx[lat].min(axis=0) - k_r
    shape = tuple(int(v) for v in (idx[lat].max(axis=0) + k_r - lo + 1))
    # kernel of LoS rates (real part) and of D_o membership (imaginary part), by lattice offset
    off_k = np.arange(-k_r, k_r + 1)
    gx, gy = np.meshgrid(off_k * cell, off_k * cell, indexing="ij")
    d2k = gx * gx + gy * gy
    inside_k = d2k <= R * R * (1 + 1e-12)
    rate_k = np.where(inside_k, ch.rate_bps(ch.mean_snr_db(np.sqrt(d2k + dh * dh), True)), 0.0)
    kernel = (rate_k + 1j * inside_k)[None, :, :]
    grid = np.zeros((n, *shape))
    for i in range(n):
        pts = sets.points[sets.start[i] + 1 : sets.start[i + 1]]  # the lattice points of Q'_i
        if len(pts) == 0:
            continue
        pi = np.rint(pts / cell - 0.5).astype(np.int64) - lo
        ok = np.all((pi >= 0) & (pi < np.array(shape)), axis=1)
        grid[i, pi[ok, 0], pi[ok, 1]] = 1.0
    conv = signal.fftconvolve(grid, kernel, mode="same", axes=(1, 2))
    ci = idx[lat] - lo
    los_sum = conv[:, ci[:, 0], ci[:, 1]].real.T  # (cells, users)
    count = np.rint(conv[:, ci[:, 0], ci[:, 1]].imag.T)
    # the user's own position e_i (point 0 of its set), and the exact corrections for blocked points
    zc = cells[lat]
    d2e = (zc[:, None, 0] - sets.center[None, :, 0]) ** 2 + (zc[:, None, 1] - sets.center[None, :, 1]) ** 2
    e_in = d2e <= R * R * (1 + 1e-12)
    zi, ui = np.nonzero(d2e <= (R + sets.radius[None, :] + 1e-9) ** 2)
    bpair, blocal = grouped_blocked(snap.buildings, zc, snap.altitude_m, sets, snap.user_height_m, zi, ui)
    e_los = np.ones_like(e_in)
    own = blocal == 0
    e_los[zi[bpair[own]], ui[bpair[own]]] = False
    e_rate = np.where(e_in, ch.rate_bps(ch.mean_snr_db(np.sqrt(d2e + dh * dh), e_los)), 0.0)
    sums = los_sum + e_rate
    count = count + e_in
    # blocked lattice points inside D_o: replace their LoS rate by the NLoS one (each once)
    key = np.unique(bpair[~own] * (np.int64(sets.points.shape[0]) + 1) + blocal[~own])
    bp, bl = key // (sets.points.shape[0] + 1), key % (sets.points.shape[0] + 1)
    w = sets.points[sets.start[ui[bp]] + bl]
    z = zc[zi[bp]]
    d2 = np.sum((z - w) ** 2, axis=1)
    inside = d2 <= R * R * (1 + 1e-12)
    bp, d2 = bp[inside], d2[inside]
    dist = np.sqrt(d2 + dh * dh)
    delta = ch.rate_bps(ch.mean_snr_db(dist, True)) - ch.rate_bps(ch.mean_snr_db(dist, False))
    np.subtract.at(sums, (zi[bp], ui[bp]), delta)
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
    near = d <= snap.coverage_radius_m + sets.radius[ui] + 1e-9
    zi, ui = zi[near], ui[near]
    pair, point = expand_pairs(sets, ui)
    first = np.concatenate([[0], np.cumsum(sets.count[ui])[:-1]]).astype(np.int64)
    bpair, blocal = grouped_blocked(snap.buildings, cells, snap.altitude_m, sets, snap.user_height_m, zi, ui)
    blocked = np.zeros(len(pair), dtype=bool)
    blocked[first[bpair] + blocal] = True
    d2 = np.sum((cells[zi][pair] - sets.points[point]) ** 2, axis=1)
    inside = d2 <= snap.coverage_radius_m**2 * (1 + 1e-12)  # the points of D_o(iz)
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
    idx = idx[disp <= dmin + REL_TIE * max(dmin, 1.0)]
    order = np.lexsort((cells[idx, 1], cells[idx, 0]))
    return int(idx[order[0]])
