"""Exact LoS areas for Algorithm 2 (``planner.embb_quadrature = "polar"``): the areas against
shapely's exact polygon areas, the rate integrals against Monte Carlo, the building-free table
against the direct quadrature, and what the planner makes of them."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from city_helpers import HU, H, blocked_by_prisms, random_city
from planning_helpers import CHANNEL, cfg, snapshot

from netsim import kernels
from netsim.planning import make_planner
from netsim.planning.coverage import (
    POLAR_MAX_PANEL_RAD,
    POLAR_NODES,
    POLAR_WEIGHTS,
    candidate_cells,
    embb_throughput,
    embb_throughput_polar,
    point_sets,
    rate_primitives,
)
from netsim.world.buildings import Buildings

R = 46.0
QUAD = (POLAR_NODES, POLAR_WEIGHTS, POLAR_MAX_PANEL_RAD)
# rate ≡ 1: the "rate integrals" are then the LoS and the NLoS areas themselves
STEP = R / 8
UNIT = (
    (np.arange(9) * STEP) ** 2 / 2,
    np.arange(9) * STEP,
    (np.arange(9) * STEP) ** 2 / 2,
    np.arange(9) * STEP,
    STEP,
)


def integrals(city, src, centers, radii, tables, marks=False):
    """area_integrals for every (source, disk) pair."""
    src = np.asarray(src, float).reshape(-1, 2)
    centers = np.asarray(centers, float).reshape(-1, 2)
    n = len(centers)
    zi, ui = np.repeat(np.arange(len(src)), n), np.tile(np.arange(n), len(src))
    q = kernels.SetQuery(
        src,
        H,
        centers,
        np.arange(n + 1),
        centers,
        np.asarray(radii, float),
        HU,
        zi,
        ui,
        kernels.obstacles(city),
    )
    return kernels.area_integrals(q, city.ground, R, tables, QUAD, marks).reshape(len(src), n, 3)


def shadow_union(src, rings, heights):
    """The ground a building hides from src, built with shapely alone: the footprint, the roof
    projected from the source, and each wall's projection between them (a building as tall as
    the source: projected 10⁴ times as far, beyond any disk here)."""
    parts = []
    for ring, h in zip(rings, heights, strict=True):
        if h <= HU:
            continue
        f = (H - HU) / (H - h) if h < H else 1e4
        roof = src + f * (ring - src)
        parts += [shapely.Polygon(ring), shapely.Polygon(roof)]
        for e in range(len(ring)):
            a, b = ring[e], ring[(e + 1) % len(ring)]
            parts.append(shapely.convex_hull(shapely.MultiPoint([a, b, roof[e], roof[(e + 1) % len(ring)]])))
    return shapely.union_all(parts) if parts else shapely.Polygon()


@pytest.mark.parametrize("polygons", [False, True], ids=["boxes", "polygons"])
def test_los_and_nlos_areas_equal_exact_polygon_areas(polygons):
    """Random cities (thin poles, towers above the UAV, an L, a triangle): the NLoS and the
    free areas of D_o agree with shapely's areas of (disk ∩ disk(z, R)) minus the footprints,
    split by the union of the shadows, to 1e-4 of the disk."""
    rng = np.random.default_rng(21 if polygons else 22)
    checked = partial = 0
    for _ in range(15):
        city, rings, heights = random_city(rng, polygons)
        feet = shapely.union_all([shapely.Polygon(r) for r in rings])
        src = rng.uniform(0, 100, (3, 2))
        centers = rng.uniform(0, 100, (6, 2))
        radii = rng.uniform(0.5, 8, 6)
        got = integrals(city, src, centers, radii, UNIT)
        for s in range(3):
            shade = shadow_union(src[s], rings, heights)
            reach = shapely.Point(src[s]).buffer(R, quad_segs=2048)
            for i in range(6):
                disk = shapely.Point(centers[i]).buffer(radii[i], quad_segs=2048)
                d_o = disk.intersection(reach).difference(feet)
                nlos = d_o.intersection(shade).area
                tol = 1e-4 * np.pi * radii[i] ** 2
                assert got[s, i, 2] == pytest.approx(d_o.area, abs=tol)
                assert got[s, i, 1] == pytest.approx(nlos, abs=tol)
                assert got[s, i, 0] == pytest.approx(d_o.area - nlos, abs=tol)
                checked += 1
                partial += 0.01 < nlos < d_o.area - 0.01
    assert checked == 270 and partial > 10  # disks split between LoS and NLoS are exercised


def test_areas_in_dense_clusters_where_shadows_cross_other_footprints():
    """Clusters of 2–8 boxes (thin poles among them) in 40 m × 40 m, the UAV among them: one
    building's shadow edge crosses another's footprint inside the disk, a kink the panels must
    be split at. Areas within 1e-4 of the disk (the worst seen is 1.5e-5; without those splits
    it was 1.1e-3)."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(40):
        nb = int(rng.integers(2, 9))
        lo = rng.uniform(80, 120, (nb, 2))
        size = np.where(
            rng.random((nb, 2)) < 0.3, rng.uniform(0.1, 0.6, (nb, 2)), rng.uniform(1, 12, (nb, 2))
        )
        boxes = np.column_stack([lo, np.zeros(nb), lo + size, rng.uniform(1, 38, nb)])
        keep: list[int] = []
        for i in range(nb):  # footprints apart
            if all(
                (boxes[i, 0] > boxes[j, 3])
                | (boxes[j, 0] > boxes[i, 3])
                | (boxes[i, 1] > boxes[j, 4])
                | (boxes[j, 1] > boxes[i, 4])
                for j in keep
            ):
                keep.append(i)
        boxes = boxes[keep]
        city = Buildings.from_boxes(boxes, (200.0, 200.0))
        rings = [np.array([[b[0], b[1]], [b[3], b[1]], [b[3], b[4]], [b[0], b[4]]]) for b in boxes]
        feet = shapely.union_all([shapely.Polygon(r) for r in rings])
        src = rng.uniform(85, 115, 2)
        centers, radii = rng.uniform(85, 125, (3, 2)), rng.uniform(1, 12, 3)
        got = integrals(city, src, centers, radii, UNIT)[0]
        shade = shadow_union(src, rings, boxes[:, 5])
        reach = shapely.Point(src).buffer(R, quad_segs=2048)
        for i in range(3):
            d_o = (
                shapely.Point(centers[i])
                .buffer(radii[i], quad_segs=2048)
                .intersection(reach)
                .difference(feet)
            )
            nlos = d_o.intersection(shade).area
            err = np.abs(got[i] - [d_o.area - nlos, nlos, d_o.area]).max() / (np.pi * radii[i] ** 2)
            worst = max(worst, err)
    assert worst < 1e-4


def test_rate_integrals_agree_with_monte_carlo():
    """∫ rate dA over the LoS and the NLoS part against 40,000 uniform points of the disk
    (footprints and LoS by shapely): within 5 standard errors."""
    rng = np.random.default_rng(3)
    tables = rate_primitives(CHANNEL, H - HU, R)
    ch = CHANNEL
    split = 0
    for trial in range(10):
        city, rings, heights = random_city(rng, trial % 2 == 1)
        shapes = [shapely.Polygon(r) for r in rings]
        feet = shapely.union_all(shapes)
        src = rng.uniform(20, 80, 2)
        centers = rng.uniform(0, 100, (4, 2))
        radii = rng.uniform(2, 8, 4)
        got = integrals(city, src, centers, radii, tables)[0]
        for i in range(4):
            m = 40_000
            ang, rr = rng.uniform(0, 2 * np.pi, m), radii[i] * np.sqrt(rng.uniform(0, 1, m))
            pts = centers[i] + np.column_stack([rr * np.cos(ang), rr * np.sin(ang)])
            free = ~shapely.intersects_xy(feet, pts[:, 0], pts[:, 1]) & (np.hypot(*(pts - src).T) <= R)
            hidden = np.zeros(m, bool)
            hidden[free] = blocked_by_prisms(pts[free], src, shapes, heights)
            dist = np.sqrt(np.sum((pts - src) ** 2, axis=1) + (H - HU) ** 2)
            area = np.pi * radii[i] ** 2
            for col, sample in (
                (0, np.where(free & ~hidden, ch.rate_bps(ch.mean_snr_db(dist, True)), 0.0)),
                (1, np.where(free & hidden, ch.rate_bps(ch.mean_snr_db(dist, False)), 0.0)),
            ):
                se = area * sample.std() / np.sqrt(m)
                assert abs(got[i, col] - area * sample.mean()) <= 5 * se + 1e-9 * area * 1e7
            split += got[i, 0] > 0 and got[i, 1] > 0
    assert split >= 3


def test_the_building_free_table_equals_the_direct_quadrature():
    """Pairs that no building reaches are read from a per-user table over the distance; the
    answer equals the direct quadrature to 2e-6 across the lens's kinks (d = |R − r|, R + r)."""
    snap = snapshot(position=(200.0, 200.0), reach=30.0, embb=[(200.0, 200.0, 5.0), (230.0, 190.0, 60.0)])
    cells = np.column_stack([np.linspace(150, 260, 4001), np.full(4001, 200.0)])
    fast = embb_throughput_polar(snap, cells, snap.embb_pos, snap.embb_radius, "overlap")
    n = len(snap.embb_pos)
    zi, ui = np.repeat(np.arange(len(cells)), n), np.tile(np.arange(n), len(cells))
    q = kernels.SetQuery(
        cells,
        snap.altitude_m,
        snap.embb_pos,
        np.arange(n + 1),
        snap.embb_pos,
        snap.embb_radius,
        snap.user_height_m,
        zi,
        ui,
        kernels.obstacles(snap.buildings),
    )
    tables = rate_primitives(CHANNEL, snap.altitude_m - snap.user_height_m, 92.0)
    out = kernels.area_integrals(q, snap.buildings.ground, R, tables, QUAD).reshape(len(cells), n, 3)
    direct = np.where(out[..., 2] > 0, out[..., 0] / np.where(out[..., 2] > 0, out[..., 2], 1), 0).sum(axis=1)
    assert np.max(np.abs(fast - direct) / direct.max()) < 2e-6


def test_a_standing_user_counts_its_own_rate():
    """r = 0: the rate at the user's position, NLoS when it stands in a shadow."""
    wall = [[110.0, 90.0, 0.0, 112.0, 110.0, 50.0]]  # taller than the UAV: an unbounded shadow
    snap = snapshot(position=(100.0, 100.0), embb=[(130.0, 100.0, 0.0), (70.0, 100.0, 0.0)], boxes=wall)
    t = embb_throughput_polar(snap, snap.position[None, :], snap.embb_pos, snap.embb_radius, "overlap")
    d = np.hypot(30.0, 58.5)
    nlos = CHANNEL.rate_bps(CHANNEL.mean_snr_db(d, False))
    los = CHANNEL.rate_bps(CHANNEL.mean_snr_db(d, True))
    assert t[0] == pytest.approx(nlos + los, rel=1e-12)


def test_a_standing_user_inside_a_footprint_or_on_the_edge_of_reach():
    """Inside a footprint there is no ground: 0, as for a disk wholly inside it. At d = R·(1 +
    5e-10), within the length tolerance of R, the user counts, on LoS in open ground."""
    box = [[125.0, 95.0, 0.0, 135.0, 105.0, 20.0]]
    snap = snapshot(position=(100.0, 100.0), embb=[(130.0, 100.0, 0.0), (130.0, 100.0, 0.5)], boxes=box)
    t = embb_throughput_polar(snap, snap.position[None, :], snap.embb_pos, snap.embb_radius, "overlap")
    assert t[0] == 0.0
    edge = snapshot(position=(100.0, 100.0), embb=[(100.0 + 46.0 * (1 + 5e-10), 100.0, 0.0)])
    t = embb_throughput_polar(edge, edge.position[None, :], edge.embb_pos, edge.embb_radius, "overlap")
    assert t[0] == pytest.approx(CHANNEL.rate_bps(CHANNEL.mean_snr_db(np.hypot(46.0, 58.5), True)), rel=1e-6)


def test_polar_and_a_fine_lattice_agree():
    """The lattice mean converges to the exact one as cells shrink: with 0.1 m cells, T(z)
    agrees to 1 % on a city with shadows across the disks."""
    boxes = [[115.0, 95.0, 0.0, 125.0, 105.0, 30.0], [80.0, 120.0, 0.0, 90.0, 135.0, 45.0]]
    snap = snapshot(
        position=(100.0, 100.0), reach=4.0, embb=[(135.0, 101.0, 6.0), (88.0, 140.0, 5.0)], boxes=boxes
    )
    cells = candidate_cells(snap, 2.0)[:6]
    exact = embb_throughput_polar(snap, cells, snap.embb_pos, snap.embb_radius, "overlap")
    sets = point_sets(snap.embb_pos, snap.embb_radius, 0.1, snap.buildings)
    fine = embb_throughput(snap, cells, sets, "overlap", 0.1, method="direct")
    np.testing.assert_allclose(fine, exact, rtol=1e-2)


def test_the_quadrature_choice_reaches_the_plan():
    snap = snapshot(embb=[(112.0, 100.0, 1.3)], boxes=[[105.0, 99.0, 0.0, 106.0, 100.6, 50.0]])
    polar = make_planner(cfg("paper", embb_quadrature="polar")).plan(snap)
    lattice = make_planner(cfg("paper", embb_quadrature="lattice")).plan(snap)
    assert polar.embb_throughput_bps != lattice.embb_throughput_bps


def test_the_table_cache_never_changes_an_answer():
    """Users' building-free tables are kept across plans (and runs in one worker): T(z) is the
    same, bit for bit, with a cold cache and after other snapshots filled it."""
    from netsim.planning import coverage

    snap = snapshot(position=(200.0, 200.0), reach=10.0, embb=[(210.0, 200.0, 3.0), (190.0, 215.0, 5.5)])
    cells = candidate_cells(snap, 1.0)
    coverage._FREE_CACHE.clear()
    cold = embb_throughput_polar(snap, cells, snap.embb_pos, snap.embb_radius, "overlap")
    coverage._FREE_CACHE.clear()  # then another plan with the same r = 3 m fills it first
    other = snapshot(position=(200.0, 200.0), reach=10.0, embb=[(205.0, 200.0, 3.0), (150.0, 200.0, 80.0)])
    embb_throughput_polar(other, candidate_cells(other, 1.0), other.embb_pos, other.embb_radius, "overlap")
    warm = embb_throughput_polar(snap, cells, snap.embb_pos, snap.embb_radius, "overlap")
    assert len(coverage._FREE_CACHE) >= 3 and cold.tobytes() == warm.tobytes()


def test_a_thin_lens_counts_its_mean_rate_whether_or_not_a_building_is_near():
    """1 mm inside d = R + r the lens is a sliver whose mean rate is the rate at R: the same
    from the building-free table and from the direct quadrature (a box beside the disk)."""
    rate_at_r = CHANNEL.rate_bps(CHANNEL.mean_snr_db(np.hypot(46.0, 58.5), True))
    for boxes in ([], [[250.0, 150.0, 0.0, 251.0, 151.0, 5.0]]):
        snap = snapshot(position=(100.0, 100.0), embb=[(100.0 + 106.0 - 1e-3, 100.0, 60.0)], boxes=boxes)
        t = embb_throughput_polar(snap, snap.position[None, :], snap.embb_pos, snap.embb_radius, "overlap")
        assert t[0] == pytest.approx(rate_at_r, rel=1e-4)


def test_the_area_average_with_a_standing_user_among_moving_ones():
    """``area``: each moving user's integral over its whole free disk, a standing user its rate
    (a unit point mass); with no building both equal the ``overlap`` values where the disk is
    wholly within R."""
    snap = snapshot(position=(100.0, 100.0), embb=[(110.0, 100.0, 0.0), (90.0, 105.0, 3.0)])
    z = snap.position[None, :]
    area = embb_throughput_polar(snap, z, snap.embb_pos, snap.embb_radius, "area")
    overlap = embb_throughput_polar(snap, z, snap.embb_pos, snap.embb_radius, "overlap")
    assert area[0] == pytest.approx(overlap[0], rel=1e-9) and area[0] > 0


def _pole_row(n):
    """n thin poles (0.3 m, 20 m tall) in a row east of the source, every 1.2 m: a ray along
    the row crosses every footprint and every shadow, 4n interval ends on one ray."""
    x0 = 102.0 + 1.2 * np.arange(n)
    boxes = np.column_stack(
        [x0, np.full(n, 99.85), np.zeros(n), x0 + 0.3, np.full(n, 100.15), np.full(n, 20.0)]
    )
    return Buildings.from_boxes(boxes, (200.0, 200.0)), boxes


def test_a_ray_through_a_row_of_many_poles_against_shapely():
    """30 poles on one ray: 120 interval ends along it (the ray's buffer once held only 62:
    a write past its end, found by NUMBA_BOUNDSCHECK=1 and seen as a rare segfault)."""
    city, boxes = _pole_row(30)
    src, centers, radii = np.array([100.0, 100.0]), np.array([[120.0, 100.0]]), np.array([20.0])
    got = integrals(city, src, centers, radii, UNIT)[0, 0]
    rings = [np.array([[b[0], b[1]], [b[3], b[1]], [b[3], b[4]], [b[0], b[4]]]) for b in boxes]
    feet = shapely.union_all([shapely.Polygon(r) for r in rings])
    shade = shadow_union(src, rings, boxes[:, 5])
    reach = shapely.Point(src).buffer(R, quad_segs=2048)
    d_o = shapely.Point(centers[0]).buffer(radii[0], quad_segs=2048).intersection(reach).difference(feet)
    nlos = d_o.intersection(shade).area
    tol = 1e-4 * np.pi * radii[0] ** 2
    assert got.tolist() == pytest.approx([d_o.area - nlos, nlos, d_o.area], abs=tol)


def test_a_ray_through_a_row_of_many_poles_stays_in_its_buffers():
    """The same row with the kernels as plain Python (NUMBA_DISABLE_JIT=1), where every
    index is checked: no write past a buffer's end."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    code = (
        "import numpy as np\n"
        "import test_embb_areas as t\n"
        "city, _ = t._pole_row(30)\n"
        "out = t.integrals(city, [100.0, 100.0], [[120.0, 100.0]], [20.0], t.UNIT)\n"
        "print(float(out[0, 0, 2]))\n"
    )
    env = {
        **os.environ,
        "NUMBA_DISABLE_JIT": "1",
        "PYTHONPATH": os.pathsep.join([str(here), str(here.parent)]),
    }
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600, cwd=here
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert float(r.stdout.split()[-1]) > 0
