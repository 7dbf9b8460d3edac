"""Closed slab test: hand cases, grazing contact, roofs, degenerate directions, infinite boxes."""

import numpy as np
import pytest

from netsim.geometry import points_in_boxes, segments_hit_boxes

BOX = (np.array([0.0, 0.0, 0.0]), np.array([10.0, 10.0, 20.0]))


def hit(p, q, box=BOX):
    lo, hi = box
    return bool(segments_hit_boxes(np.array([p], float), np.array([q], float), lo[None], hi[None])[0])


@pytest.mark.parametrize(
    ("p", "q", "expected"),
    [
        ((-5, 5, 1.5), (15, 5, 1.5), True),  # straight through
        ((-5, 5, 1.5), (-1, 5, 50), False),  # ends before the box
        ((-5, -5, 1.5), (-5, 15, 60), False),  # passes beside
        ((10, -5, 1.5), (10, 15, 1.5), True),  # grazes the x = 10 face
        ((-5, 15, 1.5), (15, -5, 1.5), True),  # diagonal through
        ((-5, 5, 20), (15, 5, 20), True),  # runs along the roof
        ((-5, 5, 21), (15, 5, 21), False),  # just above the roof
        ((5, 5, 20), (5, 5, 60), True),  # starts on the roof
        ((5, 5, 20.5), (5, 5, 60), False),  # vertical, above the roof
        ((-10, 0, 30), (0, 0, 20), True),  # touches the roof corner edge exactly
        ((-10, 0, 30), (0, 0, 20.0001), False),  # misses the corner by a hair
        ((20, 20, 1.5), (10, 10, 1.5), True),  # ends on the vertical edge
    ],
)
def test_hand_cases(p, q, expected):
    assert hit(p, q) is expected
    assert hit(q, p) is expected  # symmetric


def test_infinite_height_box_blocks_at_any_altitude():
    box = (np.array([0.0, 0.0, 0.0]), np.array([10.0, 10.0, np.inf]))
    assert hit((-5, 5, 1.5), (15, 5, 1e6), box)
    assert not hit((-5, -5, 1.5), (-5, 15, 1e6), box)


def test_two_d_segments():
    lo, hi = np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]])
    assert segments_hit_boxes(np.array([[-1.0, 0.5]]), np.array([[2.0, 0.5]]), lo, hi)[0]
    assert not segments_hit_boxes(np.array([[-1.0, 1.5]]), np.array([[2.0, 1.5]]), lo, hi)[0]
    assert segments_hit_boxes(np.array([[0.5, 0.5]]), np.array([[0.5, 0.5]]), lo, hi)[0]  # a point inside


def test_points_in_boxes_closed():
    lo, hi = np.zeros((3, 2)), np.ones((3, 2))
    x = np.array([[1.0, 1.0], [0.5, 0.2], [1.0001, 0.5]])
    assert points_in_boxes(x, lo, hi).tolist() == [True, True, False]
