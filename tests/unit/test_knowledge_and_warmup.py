"""What the planner knows (planner.radius_source) and what is measured (scenario.warmup_s)."""

import itertools

import numpy as np
import pytest

from netsim.engine import Simulation, build_world
from netsim.errors import ConfigError
from netsim.planning import make_planner
from netsim.record import MemorySink, MetricsRecord, UavState, UeState


class Recorder:
    """Wraps a planner and keeps every snapshot's radii by user id."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name
        self.radii: dict[float, dict[int, float]] = {}

    def plan(self, snap):
        got = self.radii.setdefault(snap.time_s, {})
        for ids, r in ((snap.urllc_ids, snap.urllc_radius), (snap.embb_ids, snap.embb_radius)):
            got.update({int(i): float(v) for i, v in zip(ids, r, strict=True)})
        return self.inner.plan(snap)


def _run(sc):
    rec = Recorder(make_planner(sc.planner))
    sink = MemorySink()
    Simulation(build_world(sc), sink, planner=rec).run()
    ue = {r.time_ns / 1e9: r for r in sink.topic(UeState.topic)}
    return rec.radii, ue


COMMON = (
    "scenario.duration_s=30.0",
    "users.count=25",
    "users.speed_mps=2.0",
    "users.random_waypoint.pause_s=30.0",  # long pauses on short legs: the slot's speed is often 0
    "users.placement='hotspots'",
    "users.hotspot_radius_m=30.0",
    "uavs.placement='hotspots'",
    "buildings.count=5",
    "planner.kind='centroid'",
)


def test_slot_radius_is_the_coming_slots_speed_times_dt(make_scenario):
    radii, ue = _run(make_scenario(*COMMON, "planner.radius_source='slot'"))
    zero = 0
    for t, by_user in radii.items():
        v = np.hypot(ue[t].vx, ue[t].vy)  # the logged velocity at an epoch is the coming slot's
        for i, r in by_user.items():
            assert r == pytest.approx(v[i] * 3.0)
            zero += r == 0.0
    assert zero > 0  # a pausing user is known to stay put: the oracle


def test_max_radius_is_vmax_dt(make_scenario):
    radii, _ = _run(make_scenario(*COMMON, "planner.radius_source='max'"))
    values = {r for by_user in radii.values() for r in by_user.values()}
    assert values == {6.0}  # 2 m/s x 3 s


def test_last_radius_is_the_last_slots_displacement(make_scenario):
    radii, ue = _run(make_scenario(*COMMON, "planner.radius_source='last'"))
    for t, by_user in radii.items():
        for i, r in by_user.items():
            if t == 0.0:
                assert r == 6.0  # no slot yet: the worst case
            else:
                prev = ue[t - 3.0]
                assert r == pytest.approx(np.hypot(ue[t].x[i] - prev.x[i], ue[t].y[i] - prev.y[i]))


def test_the_radius_source_changes_the_plans(make_scenario):
    base = ("scenario.duration_s=30.0", "users.count=35", "planner.kind='exact'", "buildings.count=20")
    flown = []
    for source in ("slot", "max"):
        sink = MemorySink()
        Simulation(build_world(make_scenario(*base, f"planner.radius_source='{source}'")), sink).run()
        flown.append([tuple(np.round(r.target_x, 6)) for r in sink.topic(UavState.topic)])
    assert flown[0] != flown[1]


def test_warmup_is_run_and_recorded_but_not_measured(make_scenario):
    sc = make_scenario("scenario.duration_s=12.0", "scenario.warmup_s=6.0", "users.count=15")
    sink = MemorySink()
    s = Simulation(build_world(sc), sink).run().summary
    metrics = sink.topic(MetricsRecord.topic)
    assert len(metrics) == 24  # all 12 s are recorded
    kept = [m for m in metrics if m.time_ns >= 6_000_000_000]
    assert s.ticks == 12 and s.simulated_s == 6.0 and s.warmup_s == 6.0
    assert s.mean_sum_mbps == pytest.approx(sum(m.sum_bps for m in kept) / 12 / 1e6)
    served = sum(m.served for m in kept) / (12 * 15)
    assert s.served_fraction == pytest.approx(served)
    uav = [r for r in sink.topic(UavState.topic) if r.time_ns >= 6_000_000_000]
    flown = sum(np.hypot(b.x - a.x, b.y - a.y).sum() for a, b in itertools.pairwise(uav))
    assert s.distance_flown_m == pytest.approx(flown)


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        (("scenario.duration_s=12.0", "scenario.warmup_s=12.0"), "scenario.warmup_s"),
        (("scenario.duration_s=12.0", "scenario.warmup_s=4.5"), "scenario.warmup_s"),
        (("users.random_waypoint.min_speed_mps=0.0",), "users.random_waypoint.min_speed_mps"),
    ],
)
def test_bad_warmup_and_start_are_refused_with_the_key(make_scenario, overrides, key):
    with pytest.raises(ConfigError) as err:
        make_scenario(*overrides)
    assert err.value.key == key


@pytest.mark.parametrize(
    ("duration", "warmup"), [(3.0, 0.0), (12.0, 6.0), (15.0, 6.0), (60.0, 30.0), (600.0, 30.0)]
)
def test_default_warmup(make_scenario, duration, warmup):
    # 30 s, or the first half of a shorter run in whole Δt = 3 s epochs
    assert make_scenario(f"scenario.duration_s={duration}").scenario.warmup_s == warmup


@pytest.mark.parametrize(
    ("epoch", "duration", "warmup"), [(4.0, 80.0, 28.0), (7.0, 70.0, 28.0), (50.0, 300.0, 50.0)]
)
def test_default_warmup_is_whole_epochs_whatever_the_epoch(make_scenario, epoch, duration, warmup):
    # 30 s rounded down to whole epochs (at least one): 7 x 4 s, 4 x 7 s, 1 x 50 s
    sc = make_scenario(f"scenario.epoch_s={epoch}", f"scenario.duration_s={duration}", "scenario.tick_s=1.0")
    assert sc.scenario.warmup_s == warmup
