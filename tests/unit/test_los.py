"""Line of sight through the spatial index: batched, exact, and index-independent."""

import numpy as np

from netsim.world import Buildings, blocked, inside_footprint, line_of_sight

CITY = Buildings.from_boxes(
    np.array([[100, 100, 0, 120, 120, 30], [200, 50, 0, 210, 90, 60.0]]),
    (400.0, 400.0),
    cell_m=25.0,
)


def test_los_blocked_behind_a_building_and_clear_over_it():
    uav = np.array([[90.0, 110.0, 60.0], [90.0, 110.0, 200.0]])
    ue = np.array([[130.0, 110.0, 1.5], [130.0, 110.0, 1.5]])
    # at 60 m the path to a user just behind the 30 m block is blocked (z = 16 m at x = 120);
    # from 200 m it passes over the roof (z = 51 m at x = 120)
    assert line_of_sight(CITY, uav, ue).tolist() == [False, True]
    # symmetric
    assert line_of_sight(CITY, ue, uav).tolist() == [False, True]


def test_roof_grazing_blocks():
    # from (90, 110, 60) to the far roof edge: the segment touches the roof edge at x = 100
    a = np.array([[80.0, 110.0, 40.0]])
    b = np.array([[100.0, 110.0, 30.0]])
    assert line_of_sight(CITY, a, b).tolist() == [False]


def test_index_matches_brute_force(rng):
    boxes = []
    for _ in range(60):
        x, y = rng.uniform(0, 380, 2)
        w, d = rng.uniform(2, 20, 2)
        boxes.append([x, y, 0, x + w, y + d, rng.uniform(5, 50)])
    boxes = np.array(boxes)
    fine = Buildings.from_boxes(boxes, (400.0, 400.0), cell_m=7.0)
    coarse = Buildings.from_boxes(boxes, (400.0, 400.0), cell_m=400.0)
    a = np.column_stack([rng.uniform(0, 400, (3000, 2)), np.full(3000, 55.0)])
    b = np.column_stack([a[:, :2] + rng.uniform(-60, 60, (3000, 2)), np.full(3000, 1.5)])
    assert np.array_equal(blocked(fine, a, b), blocked(coarse, a, b))
    assert blocked(fine, a, b).any() and not blocked(fine, a, b).all()


def test_inside_footprint_closed():
    pts = np.array([[100.0, 100.0], [110.0, 110.0], [99.9, 100.0], [205.0, 95.0]])
    assert inside_footprint(CITY, pts).tolist() == [True, True, False, False]


def test_empty_city_has_los_everywhere():
    empty = Buildings.from_boxes(np.zeros((0, 6)), (100.0, 100.0))
    a = np.array([[1.0, 1.0, 50.0]])
    assert line_of_sight(empty, a, a + 1).tolist() == [True]
