"""The random city: boxes that never clash (checked pair by pair), refusals that come at once."""

from __future__ import annotations

import numpy as np
import pytest

from netsim.config.schema import BuildingsSection
from netsim.errors import ConfigError
from netsim.world import buildings
from netsim.world.buildings import _random_boxes


def section(**kw) -> BuildingsSection:
    return BuildingsSection(kind="random", **kw)


def clashes(boxes: np.ndarray, gap: float) -> int:
    """Pairs closer than the gap on both axes, by brute force over every pair."""
    x0, y0, x1, y1 = boxes[:, 0], boxes[:, 1], boxes[:, 3], boxes[:, 4]
    near_x = (x0[:, None] - gap < x1[None, :]) & (x0[None, :] < x1[:, None] + gap)
    near_y = (y0[:, None] - gap < y1[None, :]) & (y0[None, :] < y1[:, None] + gap)
    both = near_x & near_y
    np.fill_diagonal(both, False)
    return int(both.sum()) // 2


@pytest.mark.parametrize(
    ("count", "gap", "sides"), [(150, 4.0, (10.0, 30.0)), (400, 0.0, (2.0, 9.0)), (60, 12.5, (1.0, 40.0))]
)
def test_placed_boxes_never_clash_and_stay_inside(count, gap, sides):
    cfg = section(count=count, min_gap_m=gap, size_m=sides, height_m=(5.0, 9.0))
    boxes = _random_boxes(cfg, (400.0, 300.0), np.random.default_rng(7))
    assert boxes.shape == (count, 6)
    assert clashes(boxes, gap) == 0
    assert boxes[:, 0].min() >= 0 and boxes[:, 1].min() >= 0
    assert boxes[:, 3].max() <= 400.0 and boxes[:, 4].max() <= 300.0
    w, d = boxes[:, 3] - boxes[:, 0], boxes[:, 4] - boxes[:, 1]
    assert w.min() >= sides[0] and w.max() <= sides[1] and d.min() >= sides[0] and d.max() <= sides[1]
    assert np.all(boxes[:, 2] == 0) and boxes[:, 5].min() >= 5.0 and boxes[:, 5].max() <= 9.0


def test_a_count_that_cannot_fit_by_area_is_refused_before_any_draw():
    # 10 m boxes 2 m apart need 12 x 12 m each of the 102 x 102 m grown region: 72 fit, 73 cannot
    cfg = section(count=73, min_gap_m=2.0, size_m=(10.0, 20.0))

    class NoDraws:
        def uniform(self, *a, **k):
            raise AssertionError("drew candidates for a city that cannot fit")

    with pytest.raises(
        ConfigError,
        match=r"73 buildings cannot fit in 100.0 x 100.0 m: .* 1.051e\+04 m², more than the 1.04e\+04 m²",
    ):
        _random_boxes(cfg, (100.0, 100.0), NoDraws())  # type: ignore[arg-type]


def test_a_jammed_placement_stops_after_jam_batches_without_progress(monkeypatch):
    # fits by area (25 boxes of 10 x 10 m in 100 x 100 m), but random placement jams long before
    monkeypatch.setattr(buildings, "JAM_BATCHES", 5)
    cfg = section(count=99, min_gap_m=0.0, size_m=(10.0, 10.0))
    calls = []

    class Counted:
        real = np.random.default_rng(3)

        def uniform(self, *a, **k):
            calls.append(1)
            return self.real.uniform(*a, **k)

    with pytest.raises(ConfigError, match=r"could place only \d+ of 99"):
        _random_boxes(cfg, (100.0, 100.0), Counted())  # type: ignore[arg-type]
    batches = len(calls) // 5  # five draws per batch
    assert batches < 200 * 99 // 64  # stopped well before the attempt budget
    # and the last 5 batches placed nothing: one batch fewer would have been cut short
    assert batches >= 5


def test_progress_resets_the_jam_count(monkeypatch):
    # 300 boxes need at least five batches of 64 candidates; two idle batches in a row end it,
    # so placing in every batch must keep it going
    monkeypatch.setattr(buildings, "JAM_BATCHES", 2)
    cfg = section(count=300, min_gap_m=0.0, size_m=(2.0, 3.0))
    boxes = _random_boxes(cfg, (100.0, 100.0), np.random.default_rng(5))
    assert len(boxes) == 300 and clashes(boxes, 0.0) == 0
