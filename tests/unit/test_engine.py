"""The SimPy loop: the documented order of events at one instant, kinematics, determinism."""

import numpy as np

from netsim.engine import Phase, Simulation, build_world
from netsim.engine.simulation import at
from netsim.record import (
    AssociationRecord,
    MemorySink,
    MetricsRecord,
    PlanRecord,
    UavState,
    UeState,
)


def test_phase_events_run_in_phase_order_not_creation_order(env):
    seen = []

    def proc(phase):
        yield at(env, 5, phase)
        seen.append((env.now, phase))

    for phase in reversed(Phase):
        env.process(proc(phase))
    env.run()
    assert seen == [(5, p) for p in Phase]


def test_order_at_epochs_and_ticks(make_scenario):
    sc = make_scenario("scenario.duration_s=6.0", "uavs.count=2", "users.count=6", "buildings.count=3")
    sim = Simulation(build_world(sc), MemorySink(), trace=True)
    sim.run()
    events = sim.state.events
    at0 = [(p, u) for t, p, u in events if t == 0]
    assert at0 == [
        ("move", -1),
        ("associate", -1),
        ("plan", 0),
        ("plan", 1),
        ("collect", -1),
        ("measure", -1),
    ]
    at500 = [p for t, p, _ in events if t == 500]
    assert at500 == ["move", "measure"]
    assert max(t for t, _, _ in events) == 5500  # last tick before the 6 s end
    assert [p for t, p, _ in events if t == 3000][:2] == ["move", "associate"]


def test_record_counts_and_uav_kinematics(make_scenario):
    sc = make_scenario("scenario.duration_s=30.0", "users.count=10", "uavs.max_speed_mps=4.0")
    sink = MemorySink()
    Simulation(build_world(sc), sink).run()
    ticks = round(30.0 / sc.scenario.tick_s)
    epochs = round(30.0 / sc.scenario.epoch_s)
    assert len(sink.topic(MetricsRecord.topic)) == ticks
    assert len(sink.topic(UeState.topic)) == ticks
    assert len(sink.topic(AssociationRecord.topic)) == epochs
    assert len(sink.topic(PlanRecord.topic)) == epochs
    uav = sink.topic(UavState.topic)
    xy = np.array([np.column_stack([r.x, r.y]) for r in uav])
    step = np.hypot(*np.diff(xy, axis=0).transpose(2, 0, 1))
    assert step.max() <= 4.0 * sc.scenario.tick_s + 1e-9
    assert np.all((xy >= 0) & (xy <= 400))


def test_antenna_cap_and_single_association(make_scenario):
    sc = make_scenario(
        "users.count=30",
        "uavs.count=2",
        "uavs.antennas=3",
        "users.placement='hotspots'",
        "uavs.placement='hotspots'",
        "users.hotspots=2",
    )
    sink = MemorySink()
    Simulation(build_world(sc), sink).run()
    for rec in sink.topic(AssociationRecord.topic):
        counts = np.bincount(rec.uav[rec.uav >= 0], minlength=2)
        assert counts.max() <= 3
        assert len(rec.ue) == len(set(rec.ue.tolist()))
    assert any((r.uav >= 0).sum() == 6 for r in sink.topic(AssociationRecord.topic))


def _payload(records):
    out = []
    for r in records:
        d = r.as_dict()
        d.pop("wall_time_s", None)
        out.append(
            (
                r.topic,
                repr({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()}),
            )
        )
    return out


def test_same_seed_same_records_different_seed_different(make_scenario):
    def records(seed):
        sc = make_scenario(f"scenario.seed={seed}", "users.count=12")
        sink = MemorySink()
        Simulation(build_world(sc), sink).run()
        return _payload(sink.records)

    a, b, c = records(4), records(4), records(5)
    assert a == b
    assert a != c


def test_uav_reaches_reachable_target_exactly(make_scenario):
    sc = make_scenario("users.count=5", "planner.kind='centroid'")
    sink = MemorySink()
    Simulation(build_world(sc), sink).run()
    uavs = sink.topic(UavState.topic)
    plans = sink.topic(PlanRecord.topic)
    # at each epoch after the first, a UAV whose target was within V_max*dt sits on it
    per_epoch = round(sc.scenario.epoch_s / sc.scenario.tick_s)
    for e in range(1, len(plans)):
        prev, now = plans[e - 1], uavs[e * per_epoch]
        start = uavs[(e - 1) * per_epoch]
        reach = sc.uavs.max_speed_mps * sc.scenario.epoch_s
        d = np.hypot(prev.target_x - start.x, prev.target_y - start.y)
        ok = d <= reach - 1e-9
        assert np.allclose(now.x[ok], prev.target_x[ok]) and np.allclose(now.y[ok], prev.target_y[ok])
