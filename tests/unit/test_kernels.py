"""The compiled kernels against the numpy tests they replace, bit for bit.

The cities and segments are drawn on a coarse lattice (halves of a metre, roofs at
half and three quarters of the source height), so grazing contacts, segments along
faces, axis-parallel segments and shadow edges through lattice points are common:
exactly the cases where a different order of operations, or a cull without a
margin, would change an answer.
"""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from netsim import kernels
from netsim.geometry import segments_hit_boxes
from netsim.geometry.polygons import segments_hit_prisms
from netsim.planning.coverage import PointSets, point_sets
from netsim.world import Buildings, blocked
from netsim.world.buildings import GridIndex

SRC_Z, PT_Z = 60.0, 0.0
ROOT = Path(__file__).resolve().parents[2]


def lattice_city(rng, n, size=60.0, tall=False):
    x0 = rng.integers(0, int(2 * size) - 20, n) / 2
    y0 = rng.integers(0, int(2 * size) - 20, n) / 2
    w = rng.integers(1, 20, n) / 2
    d = rng.integers(1, 20, n) / 2
    roof = rng.choice([30.0, 45.0, np.inf if tall else 45.0, 60.0 if tall else 30.0], n)
    boxes = np.column_stack([x0, y0, np.zeros(n), x0 + w, y0 + d, roof])
    return Buildings.from_boxes(boxes, (size, size), cell_m=float(rng.choice([3.0, 7.5, 100.0])))


def lattice_points(rng, n, size=60.0, z=None):
    xy = rng.integers(0, int(2 * size), (n, 2)) / 2
    if z is None:
        return xy
    return np.column_stack([xy, np.full(n, z)])


@pytest.mark.parametrize("seed", range(6))
def test_blocked_segments_equal_the_numpy_slab_test(seed):
    rng = np.random.default_rng(seed)
    city = lattice_city(rng, 25, tall=seed % 2 == 1)
    n = 3000
    p = lattice_points(rng, n, z=SRC_Z)
    q = lattice_points(rng, n, z=PT_Z)
    # some axis-parallel, vertical and degenerate segments, and some at roof height
    q[:300, 0] = p[:300, 0]
    q[300:600, :2] = p[300:600, :2]
    q[600:700] = p[600:700]
    p[700:900, 2] = q[700:900, 2] = 30.0
    boxes = city.boxes
    every = segments_hit_boxes(
        np.repeat(p, len(boxes), 0),
        np.repeat(q, len(boxes), 0),
        np.tile(boxes[:, :3], (n, 1)),
        np.tile(boxes[:, 3:], (n, 1)),
    ).reshape(n, len(boxes))
    assert np.array_equal(blocked(city, p, q), every.any(axis=1))
    # ground paths (footprints only)
    every2 = segments_hit_boxes(
        np.repeat(p[:, :2], len(boxes), 0),
        np.repeat(q[:, :2], len(boxes), 0),
        np.tile(boxes[:, [0, 1]], (n, 1)),
        np.tile(boxes[:, [3, 4]], (n, 1)),
    ).reshape(n, len(boxes))
    assert np.array_equal(blocked(city, p[:, :2], q[:, :2]), every2.any(axis=1))


def _on_a_cell_line(cell, short):
    """x = k · cell (a double) where x / cell is k but x · (1 / cell) lands a cell short of it
    (``short``) or, the other way, where x / cell falls just below k and the product is k."""
    for k in range(1, 1000):
        x = k * cell
        q, m = math.floor(x / cell), math.floor(x * (1.0 / cell))
        if (q == k and m < k) if short else (q < k and m == k):
            return x
    raise AssertionError(cell)


def _both_ways(city, p, q):
    """The segments as ground paths and in 3-D at ground level."""
    z = np.full((len(p), 1), PT_Z)
    return blocked(city, p, q).tolist(), blocked(city, np.hstack([p, z]), np.hstack([q, z])).tolist()


def test_a_segment_ending_on_a_cell_line_finds_the_building_beyond_it():
    """The index's cells are found by multiplying by 1 / cell size, which can land a cell short
    of the quotient's (cells of 3.3 m: x = 7 · 3.3 as a double gives x / 3.3 = 7 but
    x · (1 / 3.3) < 7) or a cell beyond it (cells of 1.1 m: 15 · 1.1 / 1.1 < 15 but the product
    is 15). A building whose face is that cell line, and a segment that ends on the face, touch
    (grazing contact blocks): only the range's margin finds the building, at either end of the
    range, for boxes and for polygon buildings (prisms)."""
    x = _on_a_cell_line(3.3, short=True)
    assert x == 7 * 3.3 and x / 3.3 == 7.0 and x * (1.0 / 3.3) < 7.0  # the case itself
    city = Buildings.from_boxes(np.array([[x, 10.0, 0.0, x + 5.0, 20.0, 30.0]]), (60.0, 60.0), cell_m=3.3)
    assert city.index.cell_m == 3.3
    p = np.array([[10.0, 15.0], [10.0, 25.0]])  # the second passes beside the box
    q = np.array([[x, 15.0], [x, 25.0]])
    assert _both_ways(city, p, q) == ([True, False], [True, False])
    # the range's low end: a box whose far face is the cell line, a segment that starts on it
    x = _on_a_cell_line(1.1, short=False)
    assert x == 15 * 1.1 and x / 1.1 < 15.0 and x * (1.0 / 1.1) == 15.0
    city = Buildings.from_boxes(np.array([[x - 5.0, 10.0, 0.0, x, 20.0, 30.0]]), (60.0, 60.0), cell_m=1.1)
    p, q = np.array([[x, 15.0], [x, 25.0]]), np.array([[x + 10.0, 15.0], [x + 10.0, 25.0]])
    assert _both_ways(city, p, q) == ([True, False], [True, False])
    # a polygon building (two triangles) with its west wall on a cell line of its index
    x = _on_a_cell_line(3.3, short=True)
    square = np.array([[x, 10.0], [x + 5.0, 10.0], [x + 5.0, 20.0], [x, 20.0]])
    city = Buildings.from_polygons([square], np.array([30.0]), (60.0, 60.0))
    pr = city.prisms
    city = dataclasses.replace(
        city, prisms=dataclasses.replace(pr, index=GridIndex.build(pr.bounds, (60.0, 60.0), 3.3))
    )
    p, q = np.array([[10.0, 15.0], [10.0, 25.0]]), np.array([[x, 15.0], [x, 25.0]])
    assert _both_ways(city, p, q) == ([True, False], [True, False])


def test_a_segment_far_out_of_the_city_still_finds_its_buildings():
    """A coordinate 10¹⁹ cells out (numba's floor of a float is an int64, which wrapped to cell
    0 before the clip to the grid): the segment from inside a tall box out to it is blocked."""
    city = Buildings.from_boxes(np.array([[50.0, 50.0, 0.0, 60.0, 60.0, np.inf]]), (60.0, 60.0), cell_m=3.3)
    p, q = np.array([[55.0, 55.0]]), np.array([[1e20, 55.0]])
    assert _both_ways(city, p, q) == ([True], [True])
    assert blocked(city, np.array([[55.0, 55.0, 30.0]]), np.array([[55.0, 1e20, 30.0]])).tolist() == [True]


def polygon_city(rng, n=12, heights=(30.0, 45.0)):
    """Simple polygons with lattice vertices (some fail the simplicity check and are skipped)."""
    good = []
    for _ in range(n):
        c = rng.integers(10, 110, 2) / 2
        k = int(rng.integers(3, 7))
        ang = np.sort(rng.uniform(0, 2 * np.pi, k))
        rad = rng.integers(2, 12, k) / 2
        poly = np.round((c + np.column_stack([np.cos(ang), np.sin(ang)]) * rad[:, None]) * 2) / 2
        try:
            Buildings.from_polygons([poly], np.array([30.0]), (60.0, 60.0))
        except ValueError:
            continue
        good.append(poly)
    return Buildings.from_polygons(good, rng.choice(heights, len(good)), (60.0, 60.0))


@pytest.mark.parametrize("seed", range(4))
def test_prism_kernel_equals_the_numpy_prism_test(seed):
    rng = np.random.default_rng(100 + seed)
    city = polygon_city(rng)
    pr = city.prisms
    n = 2000
    p = lattice_points(rng, n, z=SRC_Z)
    q = lattice_points(rng, n, z=PT_Z)
    q[:200, 1] = p[:200, 1]
    t = len(pr.tri)
    every = segments_hit_prisms(
        np.repeat(p, t, 0), np.repeat(q, t, 0), np.tile(pr.tri, (n, 1, 1)), np.tile(pr.height, n)
    ).reshape(n, t)
    assert np.array_equal(blocked(city, p, q), every.any(axis=1))


def brute_force_points(city, src, sets: PointSets, pair_src, pair_set):
    """Per (pair, point): any building hit, by the numpy slab and prism tests over every one."""
    out = []
    boxes, pr = city.boxes, city.prisms
    for s, i in zip(pair_src, pair_set, strict=True):
        pts = sets.points[sets.start[i] : sets.start[i + 1]]
        m = len(pts)
        hit = np.zeros(m, bool)
        if len(boxes):
            a = np.tile(np.append(src[s], SRC_Z), (m * len(boxes), 1))
            b = np.column_stack([np.repeat(pts, len(boxes), 0), np.full(m * len(boxes), PT_Z)])
            h = segments_hit_boxes(a, b, np.tile(boxes[:, :3], (m, 1)), np.tile(boxes[:, 3:], (m, 1)))
            hit |= h.reshape(m, len(boxes)).any(axis=1)
        if pr is not None:
            t = len(pr.tri)
            a = np.tile(np.append(src[s], SRC_Z), (m * t, 1))
            b = np.column_stack([np.repeat(pts, t, 0), np.full(m * t, PT_Z)])
            h = segments_hit_prisms(a, b, np.tile(pr.tri, (m, 1, 1)), np.tile(pr.height, m))
            hit |= h.reshape(m, t).any(axis=1)
        out.append(hit)
    return np.concatenate(out) if out else np.zeros(0, bool)


@pytest.mark.parametrize("seed", range(12))
def test_point_set_kernels_never_cull_a_hit(seed):
    """The shortlists and shadow culls are exact: same answers as testing every building
    (boxes, boxes as tall as the UAV or infinitely tall, and polygon prisms)."""
    rng = np.random.default_rng(200 + seed)
    city = (
        polygon_city(rng, heights=(30.0, 45.0, 60.0))
        if seed >= 8
        else lattice_city(rng, 20, tall=seed % 3 == 2)
    )
    users = lattice_points(rng, 12)
    radius = rng.integers(0, 12, 12) / 2
    sets = point_sets(users, radius, 1.0, city)
    src = lattice_points(rng, 40)
    pair_src = np.repeat(np.arange(len(src)), len(users))
    pair_set = np.tile(np.arange(len(users)), len(src))
    obs = kernels.obstacles(city)
    q = kernels.SetQuery(
        src, SRC_Z, sets.points, sets.start, sets.center, sets.radius, PT_Z, pair_src, pair_set, obs
    )
    per_point = kernels.points_blocked(q)
    expected = brute_force_points(city, src, sets, pair_src, pair_set)
    assert np.array_equal(per_point, expected)
    per_set = kernels.sets_blocked(q)
    first = np.concatenate([[0], np.cumsum(sets.count[pair_set])[:-1]])
    assert np.array_equal(per_set, np.logical_or.reduceat(expected, first))


def test_shadow_cull_keeps_a_grazing_contact():
    """A roof edge whose shadow passes exactly through a lattice point still blocks it."""
    # source above (0, 0); roof at half the height: the shadow of the roof edge x = 10
    # lies at x = 20 on the ground, through the point (20, 0.5).
    city = Buildings.from_boxes(np.array([[5.0, -5.0, 0.0, 10.0, 5.0, 30.0]]), (60.0, 60.0))
    sets = PointSets(np.array([[20.0, 0.5]]), np.array([0, 1]), np.array([[20.0, 0.5]]), np.array([0.0]))
    obs = kernels.obstacles(city)
    q = kernels.SetQuery(
        np.array([[0.0, 0.5]]),
        SRC_Z,
        sets.points,
        sets.start,
        sets.center,
        sets.radius,
        PT_Z,
        np.array([0]),
        np.array([0]),
        obs,
    )
    hit = kernels.points_blocked(q)
    assert hit.tolist() == [True]
    a, b = np.array([[0.0, 0.5, SRC_Z]]), np.array([[20.0, 0.5, PT_Z]])
    assert segments_hit_boxes(a, b, city.boxes[:, :3], city.boxes[:, 3:]).tolist() == [True]


def test_los_is_the_same_on_any_number_of_threads():
    """A big batch is split over the threads (prange, one segment per iteration): the answers
    are the serial ones, segment for segment, on one thread or two."""
    from netsim import kernels
    from netsim.config.schema import BuildingsSection
    from netsim.world import generate_buildings

    rng = np.random.default_rng(3)
    city = generate_buildings(
        BuildingsSection(count=300, size_m=(10.0, 30.0), height_m=(10.0, 40.0)), (800.0, 800.0), rng
    )
    n = kernels.PARALLEL_MIN + 1234
    ue = np.column_stack([rng.uniform(0, 800, (n, 2)), np.full(n, 1.5)])
    uav = np.column_stack([np.clip(ue[:, :2] + rng.uniform(-60, 60, (n, 2)), 0, 800), np.full(n, 100.0)])
    p, q, obs = kernels.ro(uav), kernels.ro(ue), kernels.obstacles(city)
    serial = kernels._blocked_serial(p, q, obs)
    assert 0 < serial.sum() < n  # some blocked, some clear
    before = kernels.threads()
    try:
        for t in (1, 2):
            kernels.set_threads(t)
            assert np.array_equal(kernels.blocked_segments(p, q, obs), serial), t
            assert np.array_equal(kernels._blocked_parallel(p, q, obs), serial), t
            assert np.array_equal(kernels._boxes_blocked_parallel(p, q, *obs[:6]), serial), t
            assert np.array_equal(kernels._boxes_blocked_serial(p, q, *obs[:6]), serial), t
    finally:
        kernels.set_threads(before)


@pytest.mark.parametrize(("env", "want"), [(None, "1"), ("2", "2")])
def test_a_sweep_worker_uses_one_thread_unless_told(env, want):
    """The workers already take the cores: each one's kernels run on one thread, unless
    NETSIM_THREADS says otherwise (the worker preload), also in the thread a task runs on:
    numba's own count is per thread, and a Dask worker runs its tasks on a pool of its own
    (so the count is set in the thread that splits a kernel's work, when it does)."""
    import os
    import subprocess
    import sys

    code = """
from concurrent.futures import ThreadPoolExecutor
import numba
from netsim import kernels
from netsim.sweep import quiet
quiet.dask_setup(None)
def task():
    split = kernels._split(10**6, 1)
    return kernels.threads(), numba.get_num_threads() if split else 1
with ThreadPoolExecutor(1) as pool:
    print(*pool.submit(task).result())
"""
    environ = {k: v for k, v in os.environ.items() if k != "NETSIM_THREADS"}
    if env is not None:
        environ["NETSIM_THREADS"] = env
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=environ, timeout=120
    )
    assert out.stdout.split() == [want, want], out.stderr


def test_a_run_starts_no_kernel_threads_it_does_not_split_work_over():
    """numba's threads start when its count is first read or set; a process with threads it
    never uses may lose a signal to them (the interrupted serial sweep of test_faults.py ran
    to its end once they were started at every run). A run whose batches are all small, and
    a change of the setting, start none."""
    import subprocess
    import sys

    code = """
from numba.np.ufunc import parallel
from netsim import kernels
from netsim.cli import main
kernels.set_threads(2)
try:
    main(["run", "scenarios/urban.toml", "--duration", "6", "--no-log", "-q", "--threads", "2"])
except SystemExit:
    pass
print(parallel._is_initialized)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.stdout.split()[-1:] == ["False"], out.stderr


def test_a_sweep_worker_keeps_quiet_about_its_closing_cluster_only():
    """The preload drops the traceback a worker logs when its heartbeat finds the scheduler
    gone (an interrupted sweep closing its cluster), and nothing else the worker logs."""
    import subprocess
    import sys

    code = (
        "import logging; logging.basicConfig()\n"
        "from netsim.sweep import quiet; quiet.dask_setup(None)\n"
        "log = logging.getLogger('distributed.worker')\n"
        "try:\n    raise OSError('Stream is closed')\n"
        "except OSError:\n    log.exception('Failed to communicate with scheduler during heartbeat.')\n"
        "log.error('Compute Failed: a real error')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "heartbeat" not in out.stderr and "Stream is closed" not in out.stderr
    assert "Compute Failed: a real error" in out.stderr


@pytest.mark.parametrize("seed", range(10))
def test_the_per_disk_lists_equal_a_test_of_every_box(seed):
    # boxes of mixed widths (one very wide) over a long street, disks among them, and disks
    # placed so that a box's edge lies exactly on the grown disk's box: the binary searches
    # by x0 lose no box and add none, in ascending order per disk
    from netsim.kernels import XSweep, _per_disk

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 400))
    x0 = rng.uniform(0, 2000, n)
    y0 = rng.uniform(0, 100, n)
    w = rng.choice([1.0, 10.0, 30.0], n)
    w[rng.integers(0, n)] = 400.0
    box = np.column_stack([x0, y0, x0 + w, y0 + rng.uniform(1, 30, n)])
    m = int(rng.integers(1, 20))
    center = np.column_stack([rng.uniform(0, 2000, m), rng.uniform(0, 100, m)])
    radius = rng.uniform(0, 40, m)
    grow = np.zeros(m)
    center[0, 0] = box[0, 2] + radius[0]  # touches box 0's right side exactly
    if m > 1:
        center[1, 0] = box[-1, 0] - radius[1]  # and the last box's left side
    if m > 2:  # a point disk on a box's lower left corner
        center[2], radius[2] = box[n // 2, :2], 0.0
    start, items = _per_disk(box, XSweep.of(box), center, radius, grow)
    for i in range(m):
        r = radius[i]
        want = np.flatnonzero(
            (box[:, 0] <= center[i, 0] + r)
            & (box[:, 2] >= center[i, 0] - r)
            & (box[:, 1] <= center[i, 1] + r)
            & (box[:, 3] >= center[i, 1] - r)
        )
        np.testing.assert_array_equal(items[start[i] : start[i + 1]], want)
    # one point disk on a box's upper right corner: the box touches the disks' bounds there
    j = int(rng.integers(0, n))
    start, items = _per_disk(box, XSweep.of(box), box[j : j + 1, 2:4], np.zeros(1), np.zeros(1))
    assert j in items.tolist()


@pytest.mark.parametrize("seed", range(10))
def test_the_pairs_near_hold_every_pair_in_range_once_in_order(seed):
    # users and UAVs anywhere (negative coordinates too), pairs at exactly r, on cell lines
    # and at r plus the tolerance: every pair within r (+ the slack) is there, once, with
    # i ascending and then j, as np.nonzero of the whole matrix gives them
    from netsim.kernels import pairs_near
    from netsim.tolerances import within

    rng = np.random.default_rng(seed)
    r = float(rng.choice([0.5, 46.0, 300.0]))
    a = rng.uniform(-500, 500, (int(rng.integers(1, 300)), 2))
    b = rng.uniform(-500, 500, (int(rng.integers(1, 40)), 2))
    b[0] = a[0] + [r, 0.0]  # exactly r apart, along x
    a[-1] = np.round(a[-1] / r) * r  # on a cell line
    b[-1] = a[-1] - [0.0, r * (1 + 5e-10)]  # within r's slack
    ui, uj = pairs_near(a, b, r)
    d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1])
    got = set(zip(ui.tolist(), uj.tolist(), strict=True))
    want = set(zip(*[x.tolist() for x in np.nonzero(within(d, r))], strict=True))
    assert want <= got and len(got) == len(ui)
    assert np.all(np.diff(ui * len(b) + uj) > 0)


def test_no_cells_for_radii_or_places_they_cannot_hold():
    from netsim.kernels import pairs_near

    a, b = np.zeros((3, 2)), np.ones((2, 2))
    assert pairs_near(a, b, 0.0) is None and pairs_near(a, b, np.inf) is None
    assert pairs_near(np.full((1, 2), np.nan), b, 5.0) is None
    assert pairs_near(np.full((1, 2), 1e300), b, 5.0) is None
    ui, uj = pairs_near(np.zeros((0, 2)), b, 5.0)
    assert len(ui) == len(uj) == 0
