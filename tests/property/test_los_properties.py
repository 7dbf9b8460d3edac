"""Line of sight invariants over random cities and segments (Hypothesis)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from netsim.world import Buildings, blocked

coord = st.floats(0, 200, allow_nan=False)


@st.composite
def city(draw):
    n = draw(st.integers(0, 12))
    rows = []
    for _ in range(n):
        x, y = draw(coord), draw(coord)
        w, d = draw(st.floats(0.5, 40)), draw(st.floats(0.5, 40))
        rows.append([x, y, 0.0, min(x + w, 200), min(y + d, 200), draw(st.floats(1, 80))])
    cell = draw(st.floats(3, 250))
    return Buildings.from_boxes(np.array(rows).reshape(-1, 6), (200.0, 200.0), cell_m=cell)


def segs(draw, dim, n):
    p = np.array([[draw(coord) for _ in range(dim)] for _ in range(n)], float)
    q = np.array([[draw(coord) for _ in range(dim)] for _ in range(n)], float)
    return p, q


@settings(max_examples=400, deadline=None)
@given(city(), st.data())
def test_los_symmetric_and_index_exact(b, data):
    p, q = segs(data.draw, 3, 8)
    forward = blocked(b, p, q)
    assert np.array_equal(forward, blocked(b, q, p))
    everything = Buildings.from_boxes(b.boxes, b.size_m, cell_m=1000.0)
    assert np.array_equal(forward, blocked(everything, p, q))


@settings(max_examples=300, deadline=None)
@given(city(), st.data())
def test_sub_segment_of_a_clear_segment_is_clear(b, data):
    p, q = segs(data.draw, 3, 4)
    t0 = data.draw(st.floats(0, 1))
    t1 = data.draw(st.floats(0, 1))
    a = p + (q - p) * min(t0, t1)
    c = p + (q - p) * max(t0, t1)
    clear = ~blocked(b, p, q)
    assert not np.any(clear & blocked(b, a, c))


@st.composite
def star_city(draw):
    """Star-shaped (hence simple) polygons: sorted angles, random radii."""
    polys, heights = [], []
    for _ in range(draw(st.integers(1, 5))):
        cx, cy = draw(st.floats(40, 160)), draw(st.floats(40, 160))
        m = draw(st.integers(3, 9))
        ang = np.sort(np.array([draw(st.floats(0, 2 * np.pi)) for _ in range(m)]))
        gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))
        if gaps.min() < 0.05 or gaps.max() >= np.pi * 0.95:  # star-shaped only if every gap < π
            ang = np.linspace(0, 2 * np.pi, m, endpoint=False)
        rad = np.array([draw(st.floats(3, 35)) for _ in range(m)])
        polys.append(np.column_stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)]))
        heights.append(draw(st.floats(1, 60)))
    return Buildings.from_polygons(polys, np.array(heights), (200.0, 200.0))


@settings(max_examples=200, deadline=None)
@given(star_city(), st.data())
def test_polygon_los_symmetric_and_index_exact(b, data):
    p, q = segs(data.draw, 3, 8)
    forward = blocked(b, p, q)
    assert np.array_equal(forward, blocked(b, q, p))
    assert b.prisms is not None
    heights = b.footprint_heights
    brute = np.zeros(len(p), bool)
    # brute force: every triangle against every segment, no index
    from netsim.geometry.polygons import segments_hit_prisms

    for k in range(len(b.prisms.tri)):
        tri = np.repeat(b.prisms.tri[k][None], len(p), axis=0)
        brute |= segments_hit_prisms(p, q, tri, np.full(len(p), heights[b.prisms.owner[k]]))
    assert np.array_equal(forward, brute)


def _by_every_box(b, p, q):
    """The numpy slab test of every segment against every box: no index, no culling."""
    from netsim.geometry import segments_hit_boxes

    m, n = len(p), len(b.boxes)
    hit = segments_hit_boxes(
        np.repeat(p, n, axis=0),
        np.repeat(q, n, axis=0),
        np.tile(b.boxes[:, :3], (m, 1)),
        np.tile(b.boxes[:, 3:], (m, 1)),
    )
    return hit.reshape(m, n).any(axis=1)


def test_segments_that_graze_the_tallest_roof_from_above():
    """Only the part of a segment at or below the tallest roof can touch a building, so the
    broad phase looks there only: contact exactly at that height (a roof's corner, its edge,
    its plane), on the index's cell lines, is still found."""
    boxes = np.array(
        [[10, 10, 0, 20, 20, 30], [20, 0, 0, 25, 5, 12], [40, 40, 0, 45, 45, 30], [25, 50, 0, 35, 55, 30]],
        float,
    )
    b = Buildings.from_boxes(boxes, (60.0, 60.0), cell_m=5.0)
    p = np.array([
        [30, 30, 40], [0, 20, 30], [25, 15, 60], [30, 15, 30], [20, 20, 90], [60, 60, 30.000001],
        [40, 45, 31], [0, 0, 30], [35, 35, 50], [45, 50, 60], [15, 52, 20],
    ], float)  # fmt: skip
    q = np.array([
        [10, 10, 20], [40, 20, 30], [15, 15, 30], [20, 15, 30], [20, 20, 30], [0, 0, 30.000001],
        [50, 45, 29], [60, 0, 30], [40, 40, 30], [45, 45, 30], [35, 52, 40],
    ], float)  # fmt: skip
    # the last: below the roofs only up to x = 25, a cell line, where it touches the last box's
    # edge and leaves for the air above it
    want = _by_every_box(b, p, q)
    assert want.tolist() == [True, True, True, True, True, False, True, False, True, True, True]
    assert blocked(b, p, q).tolist() == want.tolist()
    assert blocked(b, q, p).tolist() == want.tolist()


@settings(max_examples=200, deadline=None)
@given(city(), st.data())
def test_los_equals_every_box_with_one_end_above_the_city(b, data):
    """A UAV above every roof and a user on the ground: the segments the height cut shortens."""
    n = 8
    top = float(b.boxes[:, 5].max()) if len(b.boxes) else 10.0
    ground = np.array([[data.draw(coord), data.draw(coord), data.draw(st.floats(0, 3))] for _ in range(n)])
    air = np.array(
        [[data.draw(coord), data.draw(coord), top + data.draw(st.floats(0, 50))] for _ in range(n)]
    )
    assert np.array_equal(blocked(b, air, ground), _by_every_box(b, air, ground))
