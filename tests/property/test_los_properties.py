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
