"""Steady state: users start in their mobility model's stationary regime, so nothing drifts.

Each test is a hypothesis test with a stated false-alarm rate (α), on statistics that are
independent across seeds (or users), never a hand-picked tolerance. Each has a positive
control: the transient start (``users.start = "uniform"``) must be detected by the same test,
or the test would have no power and prove nothing.
"""

import numpy as np
import pytest
from scipy import stats

from netsim.config import apply_overrides, validate_mapping
from netsim.engine import Simulation, build_world
from netsim.record import MemorySink, MetricsRecord, UeState

ALPHA = 0.01  # false-alarm rate of each test below
SIDE = 200.0


def _scenario(start: str, seed: int, *extra: str):
    data = apply_overrides(
        {},
        [
            f"users.start='{start}'",
            f"scenario.seed={seed}",
            f"region.size_m=[{SIDE}, {SIDE}]",
            "users.speed_mps=2.0",
            "users.random_waypoint.min_speed_mps=0.5",
            "users.random_waypoint.pause_s=6.0",
            "users.min_separation_m=0.0",
            *extra,
        ],
    )
    return validate_mapping(data, "<test>")


def _drift(start: str, seeds: range) -> tuple[float, float]:
    """Paired t-test p-values (served fraction, mean distance from the home hotspot's centre)
    of the last third of a run against its first third, one pair per seed (seeds are
    independent). The setting is the paper's: users walk random waypoints in hotspots wider
    than R, under UAVs hovering over the hotspots' centres; slow users (≤ 0.5 m/s) make the
    transient of a uniform start last about a third of the run."""
    served, centre = [], []
    users = 200
    for seed in seeds:
        sc = _scenario(
            start,
            seed,
            f"users.count={users}",
            "users.speed_mps=0.5",
            "users.random_waypoint.min_speed_mps=0.25",
            "users.random_waypoint.pause_s=3.0",
            "users.placement='hotspots'",
            "users.hotspot_radius_m=70.0",
            "region.size_m=[400.0, 400.0]",
            "uavs.placement='hotspots'",
            f"uavs.antennas={users}",
            "buildings.count=10",
            "planner.kind='hover'",
            "scenario.duration_s=180.0",
            "scenario.tick_s=3.0",
        )
        world = build_world(sc)
        home = world.allocator.centres[world.allocator.home]
        sink = MemorySink()
        Simulation(world, sink).run()
        frac = np.array([r.served / users for r in sink.topic(MetricsRecord.topic)])
        states = sink.topic(UeState.topic)
        dist = np.array([np.hypot(r.x - home[:, 0], r.y - home[:, 1]).mean() for r in states])
        third = len(frac) // 3
        served.append(frac[-third:].mean() - frac[:third].mean())
        centre.append(dist[-third:].mean() - dist[:third].mean())
    return stats.ttest_1samp(served, 0.0).pvalue, stats.ttest_1samp(centre, 0.0).pvalue


def test_hover_sees_no_drift_between_the_first_and_last_third():
    p_served, p_centre = _drift("stationary", range(1, 21))
    # two tests at α each: the family's false-alarm rate is at most 2α (Bonferroni)
    assert p_served > ALPHA and p_centre > ALPHA, (p_served, p_centre)


def test_the_transient_start_is_detected_by_the_same_test():
    p_served, p_centre = _drift("uniform", range(1, 21))
    assert p_served < ALPHA and p_centre < ALPHA, (p_served, p_centre)


N = 3000  # users per sample; a sample is one half of 2N users of one seed (one city, one set of hotspots)


def _long_run_state(extra: tuple[str, ...]):
    """Users N..2N−1: positions and next-slot speeds after 1,800 s (600 slots) from the
    transient start."""
    w = build_world(_scenario("uniform", 5, f"users.count={2 * N}", *extra))
    pos = w.ue_pos.copy()
    for k in range(600):
        pos = pos + w.mobility.step(pos, 3.0, w.draws, k) * 3.0
    speed = np.hypot(*w.mobility.step(pos, 3.0, w.draws, 600).T)
    return pos[N:], speed[N:], w.ue_pos[:N]


def _start_state(extra: tuple[str, ...]):
    """Users 0..N−1 at the stationary start, and their next-slot speeds."""
    w = build_world(_scenario("stationary", 5, f"users.count={2 * N}", *extra))
    speed = np.hypot(*w.mobility.step(w.ue_pos.copy(), 3.0, w.draws, 0).T)
    return w.ue_pos[:N], speed[:N]


@pytest.mark.parametrize(
    "extra",
    [
        ("buildings.count=0",),
        ("buildings.count=12", "users.placement='hotspots'", "users.hotspot_radius_m=60.0"),
    ],
    ids=["open", "hotspots-and-buildings"],
)
def test_random_waypoint_start_has_the_long_run_law(extra):
    """The perfect-simulation start against 1,800 s of the model itself, on disjoint users
    (independent samples): two-sample KS on the distance from the centre, on x and on movers'
    speeds, and a two-proportion z-test on the paused fraction, each at α. The uniform start
    must fail the first."""
    pos_a, speed_a = _start_state(extra)
    pos_b, speed_b, pos_u = _long_run_state(extra)

    def centre(p):
        return np.hypot(*(p - SIDE / 2).T)

    assert stats.ks_2samp(centre(pos_a), centre(pos_b)).pvalue > ALPHA
    assert stats.ks_2samp(pos_a[:, 0], pos_b[:, 0]).pvalue > ALPHA
    assert stats.ks_2samp(speed_a[speed_a > 0], speed_b[speed_b > 0]).pvalue > ALPHA
    pa, pb = (speed_a == 0).mean(), (speed_b == 0).mean()
    pool = (pa + pb) / 2
    z = (pa - pb) / np.sqrt(pool * (1 - pool) * 2 / N)
    assert 2 * stats.norm.sf(abs(z)) > ALPHA
    # positive control: the uniform placement is not the stationary law
    assert stats.ks_2samp(centre(pos_u), centre(pos_b)).pvalue < ALPHA
