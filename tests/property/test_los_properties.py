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
