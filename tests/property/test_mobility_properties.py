"""Mobility invariants (Hypothesis): users stay in the region, out of buildings, under v_max."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from netsim.config import apply_overrides, validate_mapping
from netsim.engine import build_world
from netsim.world import inside_footprint

CAMPUS = Path(__file__).resolve().parents[2] / "scenarios" / "data" / "campus.geojson"
MODELS = ["random_waypoint", "random_walk", "gauss_markov", "constant_velocity"]


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32),
    speed=st.one_of(st.just(0.0), st.floats(1e-3, 5.0)),  # the schema's speeds: 0 or at least 1 mm/s
    placement=st.sampled_from(["uniform", "hotspots"]),
    kind=st.sampled_from(["random", "manhattan", "file"]),
    start=st.sampled_from(["stationary", "uniform"]),
)
def test_users_stay_in_region_out_of_buildings_under_vmax(model, seed, speed, placement, kind, start):
    # a stationary random waypoint needs a minimum speed > 0; the uniform start takes 0 too
    v_min = min(0.2, speed) if start == "stationary" else 0.0
    data = apply_overrides(
        {},
        [
            f"users.mobility='{model}'",
            f"scenario.seed={seed}",
            f"users.speed_mps={speed}",
            f"users.placement='{placement}'",
            f"buildings.kind='{kind}'",
            "buildings.count=12",
            "users.count=25",
            "region.size_m=[300.0, 300.0]",
            f"users.start='{start}'",
            f"users.random_waypoint.min_speed_mps={v_min}",
            "users.random_walk.min_speed_mps=0.0",
            f"buildings.file='{CAMPUS}'",
        ],
    )
    sc = validate_mapping(data, "<test>")
    w = build_world(sc)
    pos = w.ue_pos.copy()
    slot = sc.scenario.epoch_s
    assert np.all((pos >= 0) & (pos <= 300)) and not inside_footprint(w.buildings, pos).any()
    for k in range(25):
        vel = w.mobility.step(pos, slot, w.draws, k)
        assert np.all(np.hypot(vel[:, 0], vel[:, 1]) <= speed + 1e-9)
        # check the whole slot path at sub-steps, as the engine's ticks see it
        for frac in (0.25, 0.5, 0.75, 1.0):
            mid = pos + vel * slot * frac
            assert np.all((mid >= -1e-9) & (mid <= 300 + 1e-9))
            assert not inside_footprint(w.buildings, mid).any()
        pos = pos + vel * slot
