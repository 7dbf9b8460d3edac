"""The rotary-wing propulsion model against the numbers of Zeng, Xu and Zhang (2019) and a
direct evaluation typed here from the paper's formula, and the energy of a speed profile
against adaptive quadrature and the closed form of a cruise."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from netsim.config import apply_overrides, validate_mapping
from netsim.engine import Simulation, build_world
from netsim.planning.base import Plan
from netsim.record import MemorySink, MetricsRecord, UavState
from netsim.vehicle import FixedWing, RotaryWing, direct_moves, linear_profile_energy


def direct_power(v: float) -> float:
    """P(V) evaluated straight from the paper's formula with its Table I numbers."""
    w, rho, r, om, b, c, sfp, k, delta = 20.0, 1.225, 0.4, 300.0, 4, 0.0157, 0.0151, 0.1, 0.012
    s = b * c / (math.pi * r)
    a = math.pi * r * r
    p0 = delta / 8 * rho * s * a * om**3 * r**3
    pi_ = (1 + k) * w**1.5 / math.sqrt(2 * rho * a)
    v0 = math.sqrt(w / (2 * rho * a))
    u_tip = om * r
    d0 = sfp / (s * a)
    return (
        p0 * (1 + 3 * v**2 / u_tip**2)
        + pi_ * math.sqrt(math.sqrt(1 + v**4 / (4 * v0**4)) - v**2 / (2 * v0**2))
        + 0.5 * d0 * rho * s * a * v**3
    )


def test_the_papers_figures():
    m = RotaryWing()
    assert float(m.power_w(0.0)) == pytest.approx(168.5, abs=0.15)  # hover
    v_min = m.min_power_speed_mps()
    assert v_min == pytest.approx(10.2, abs=0.05)
    assert float(m.power_w(v_min)) == pytest.approx(126.0, abs=0.2)
    # the derived terms by hand: s = 4·0.0157/(0.4π), A = 0.16π, U_tip = 120 m/s
    assert m.solidity == pytest.approx(0.0628 / (0.4 * math.pi))
    assert m.disc_area_m2 == pytest.approx(0.16 * math.pi)
    assert m.tip_speed_mps == pytest.approx(120.0)


@pytest.mark.parametrize("v", [0.0, 0.5, 3.0, 4.03, 10.2, 18.0, 30.0, 60.0])
def test_power_equals_the_direct_evaluation(v):
    assert float(RotaryWing().power_w(v)) == pytest.approx(direct_power(v), rel=1e-12)


def test_monotone_beyond_the_least_power_speed_and_below_it():
    m = RotaryWing()
    v_min = m.min_power_speed_mps()
    above = m.power_w(np.linspace(v_min + 0.01, 60.0, 500))
    below = m.power_w(np.linspace(0.0, v_min - 0.01, 500))
    assert np.all(np.diff(above) > 0) and np.all(np.diff(below) < 0)


def test_best_range_speed_minimises_energy_per_metre():
    m = RotaryWing()
    v = m.best_range_speed_mps()
    grid = np.linspace(0.5, 60.0, 20_000)
    per_m = m.power_w(grid) / grid
    assert v == pytest.approx(grid[np.argmin(per_m)], abs=0.01)
    assert v > m.min_power_speed_mps()


def test_energy_of_a_cruise_and_of_an_acceleration():
    m = RotaryWing()
    # a cruise: exactly P(V)·T
    assert linear_profile_energy(m, 7.0, 7.0, 3.0) == float(m.power_w(7.0)) * 3.0
    assert linear_profile_energy(m, 7.0, 3.0, 0.0) == 0.0
    # constant acceleration from rest to 10 m/s in 2 s: against adaptive quadrature
    exact, _ = quad(lambda t: direct_power(5.0 * t), 0.0, 2.0, epsabs=0, epsrel=1e-13)
    assert linear_profile_energy(m, 0.0, 10.0, 2.0) == pytest.approx(exact, rel=1e-11)
    # and additive: the two halves of a deceleration sum to the whole
    whole = linear_profile_energy(m, 12.0, 2.0, 4.0)
    halves = linear_profile_energy(m, 12.0, 7.0, 2.0) + linear_profile_energy(m, 7.0, 2.0, 2.0)
    assert whole == pytest.approx(halves, rel=1e-12)


@pytest.mark.parametrize(
    ("field", "value"),
    [("weight_n", 0.0), ("rotor_radius_m", -1.0), ("air_density", math.nan), ("blades", 0)],
)
def test_bad_parameters_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        RotaryWing(**{field: value})


def test_bad_speeds_are_refused():
    with pytest.raises(ValueError):
        RotaryWing().power_w([-1.0])
    with pytest.raises(ValueError):
        linear_profile_energy(RotaryWing(), 1.0, 2.0, -3.0)


# -- in the engine: the energy of every tick, recorded and summarised ---------------------------------

TICK = 0.5


def scenario(*overrides: str):
    """A small run; the paper's constant-speed motion unless an override bounds acceleration."""
    base = (
        "scenario.duration_s=12.0",
        "scenario.warmup_s=3.0",
        "users.count=6",
        "uavs.count=2",
        "uavs.max_accel_mps2=inf",
    )
    return validate_mapping(apply_overrides({}, [*base, *overrides]), "<test>")


class _StepOnce:
    """UAV 0 moves 12.5 m east in the first slot (4.1667 m/s for 3 s), then every UAV stays."""

    name = "step"
    all_urllc = False

    def plan(self, snap):
        if snap.uav == 0 and snap.time_s == 0.0:
            return Plan(target=snap.position + np.array([12.5, 0.0]), stage="step")
        return Plan(target=snap.position.copy(), stage="step")


def run(sc, planner=None):
    sink = MemorySink()
    result = Simulation(build_world(sc), sink, planner=planner).run()
    return sink, result.summary


def test_a_known_move_costs_its_closed_form_and_the_log_and_summary_agree():
    sc = scenario("uavs.energy.comm_w=7.5")
    sink, summary = run(sc, _StepOnce())
    states = sink.topic(UavState.topic)
    hover, cruise = direct_power(0.0) + 7.5, direct_power(12.5 / 3.0) + 7.5
    for rec in states:
        t = rec.time_ns / 1e9
        # UAV 0: the first slot (6 ticks) at 12.5/3 m/s, hovering after it; UAV 1 hovers
        moving = t < 3.0
        assert rec.power_w[0] == pytest.approx(cruise if moving else hover, rel=1e-12)
        assert rec.power_w[1] == pytest.approx(hover, rel=1e-12)
        done = t + TICK  # each record's energy runs to the end of the tick it stands for
        e0 = cruise * min(done, 3.0) + hover * max(done - 3.0, 0.0)
        assert rec.energy_j[0] == pytest.approx(e0, rel=1e-12)
        assert rec.energy_j[1] == pytest.approx(hover * done, rel=1e-12)
    # the summary: the measured 9 s (after a 3 s warm-up) of both UAVs
    measured = (hover * 9.0) + (hover * 9.0)
    assert summary.energy_total_kj == pytest.approx(measured / 1e3, rel=1e-12)
    assert summary.energy_per_uav_kj == pytest.approx(measured / 2e3, rel=1e-12)
    mbit = sum(r.sum_bps for r in sink.topic(MetricsRecord.topic) if r.time_ns >= 3e9) * TICK / 1e6
    assert summary.energy_per_mbit_j == pytest.approx(measured / mbit, rel=1e-12)


def test_no_propulsion_model_leaves_the_communication_power():
    sink, summary = run(scenario("uavs.energy.model='none'", "uavs.energy.comm_w=5.0"))
    last = sink.topic(UavState.topic)[-1]
    assert np.all(last.power_w == 5.0) and np.allclose(last.energy_j, 5.0 * 12.0, rtol=1e-12)
    assert summary.energy_total_kj == pytest.approx(2 * 5.0 * 9.0 / 1e3)


def test_a_move_capped_at_vmax_costs_p_vmax_for_the_whole_slot():
    """A target 45 m away with V_max = 10 m/s: 10 m/s for the first slot (30 m), then the
    remaining 15 m at 5 m/s in the second."""

    class Far:
        name = "far"
        all_urllc = False

        def plan(self, snap):
            if snap.uav == 0 and snap.time_s == 0.0:
                self.goal = snap.position + np.array([45.0, 0.0])
            return Plan(target=self.goal.copy() if snap.uav == 0 else snap.position.copy(), stage="far")

    sink, _ = run(scenario("region.size_m=[1000.0, 1000.0]"), Far())
    for rec in sink.topic(UavState.topic):
        t = rec.time_ns / 1e9
        want = direct_power(10.0) if t < 3.0 else direct_power(5.0) if t < 6.0 else direct_power(0.0)
        assert rec.power_w[0] == pytest.approx(want, rel=1e-12), t


def test_a_uav_arriving_inside_a_tick_moves_then_hovers():
    """The engine's tick energy on hand-set moves: 1.2 m at 4 m/s from t = 0 is 0.3 s of flight
    and 0.2 s of hover in a 0.5 s tick; a move of 5 m at 4 m/s flies the whole tick."""
    sim = Simulation(build_world(scenario("uavs.energy.comm_w=2.0")), MemorySink())
    start = np.array([[100.0, 100.0], [200.0, 200.0]])
    sim.state.moves = direct_moves(start, start + np.array([[1.2, 0.0], [0.0, 5.0]]), 0.0, 4.0, math.inf)
    got = sim.tick_energy()
    want0 = direct_power(4.0) * 0.3 + direct_power(0.0) * 0.2 + 2.0 * 0.5
    want1 = direct_power(4.0) * 0.5 + 2.0 * 0.5
    assert got == pytest.approx([want0, want1], rel=1e-12)


# -- kinematics: rest-to-rest moves under a_max, positions and energy by hand ----------------------


def _trapezoid(a: float, tau: float, slot: float):
    """s(t) and V(t) of a slot's move typed here: up at a for tau, cruise a·tau, down at a."""
    vc = a * tau

    def s(t: float) -> float:
        if t <= tau:
            return a * t * t / 2
        if t <= slot - tau:
            return a * tau * tau / 2 + vc * (t - tau)
        return vc * (slot - tau) - a * (slot - t) ** 2 / 2

    def v(t: float) -> float:
        return a * t if t <= tau else vc if t <= slot - tau else a * (slot - t)

    return s, v


class _East:
    """UAV 0 asks for ``d`` metres east in the first slot, then every UAV stays."""

    name = "east"
    all_urllc = False

    def __init__(self, d: float) -> None:
        self.d = d

    def plan(self, snap):
        if snap.uav == 0 and snap.time_s == 0.0:
            self.goal = snap.position + np.array([self.d, 0.0])
        return Plan(target=self.goal.copy() if snap.uav == 0 else snap.position.copy(), stage="east")


@pytest.mark.parametrize(
    ("accel", "d", "a", "tau"),
    [
        # V_max/a = 2 s > Δt/2: a triangle; 9 m needs a = 9/1.5² = 4 m/s² (≤ 5), peak 6 m/s
        ("5.0", 9.0, 4.0, 1.5),
        # V_max/a = 1 s: ramps of 1 s; 12.5 m needs vc = 12.5/2 = 6.25 m/s, a = 6.25 m/s²
        ("10.0", 12.5, 6.25, 1.0),
    ],
)
def test_a_move_under_bounded_acceleration_follows_its_trapezoid(accel, d, a, tau):
    sc = scenario(f"uavs.max_accel_mps2={accel}", "region.size_m=[1000.0, 1000.0]")
    sink, _ = run(sc, _East(d))
    s, v = _trapezoid(a, tau, 3.0)
    states = sink.topic(UavState.topic)
    x0 = states[0].x[0]
    for rec in states:
        t = rec.time_ns / 1e9
        if t <= 3.0:
            assert rec.x[0] - x0 == pytest.approx(s(t), abs=1e-9), t
            assert rec.vx[0] == pytest.approx(v(t) if t < 3.0 else 0.0, abs=1e-9), t
        if t < 3.0:  # each tick's energy against adaptive quadrature of P(V(t))
            want, _ = quad(lambda x: direct_power(v(x)), t, t + TICK, points=[tau, 3.0 - tau], epsrel=1e-12)
            assert rec.power_w[0] * TICK == pytest.approx(want, rel=1e-9), t
        else:
            assert rec.power_w[0] == pytest.approx(direct_power(0.0), rel=1e-12)
    assert states[6].x[0] - x0 == d  # at the slot's end, on the target to the bit (x0 + d)


def test_a_target_beyond_the_reach_is_approached_by_the_reach_and_the_uav_stops():
    """a = 5 m/s², V_max = 10 m/s, Δt = 3 s: the reach is 5·3²/4 = 11.25 m at a peak 7.5 m/s;
    a target 45 m away takes four slots (11.25 each), at rest at every slot boundary."""
    sink, _ = run(scenario("uavs.max_accel_mps2=5.0", "region.size_m=[1000.0, 1000.0]"), _East(45.0))
    states = sink.topic(UavState.topic)
    x0 = states[0].x[0]
    for k, rec in enumerate(states[::6][:5]):
        assert rec.x[0] - x0 == pytest.approx(min(11.25 * k, 45.0), abs=1e-9)
        assert rec.vx[0] == 0.0
    peak = max(r.vx[0] for r in states)
    assert peak <= 7.5 + 1e-12


def test_planners_are_given_the_reach_of_the_speed_profile():
    from netsim.vehicle import slot_reach

    assert slot_reach(10.0, math.inf, 3.0) == 30.0  # V_max·Δt
    assert slot_reach(10.0, 5.0, 3.0) == pytest.approx(11.25)  # a·Δt²/4
    assert slot_reach(10.0, 20.0, 3.0) == pytest.approx(25.0)  # V_max·(Δt − V_max/a)
    sim = Simulation(build_world(scenario("uavs.max_accel_mps2=20.0")), MemorySink())
    assert sim.fleet_snapshot().uav_reach.tolist() == pytest.approx([25.0, 25.0])


def test_direct_moves_are_least_time_trapezoids_and_triangles():
    from netsim.vehicle import direct_moves

    p = np.zeros((2, 2))
    m = direct_moves(p, np.array([[100.0, 0.0], [0.0, 4.0]]), 10.0, 10.0, 5.0)
    # 100 m at 10 m/s, a = 5: ramps of 2 s (10 m each), 80 m of cruise in 8 s: 12 s in all
    assert m.duration[0] == pytest.approx(12.0) and m.vc[0] == 10.0
    # 4 m is too short for 10 m/s (needs 20): a triangle to √(4·5) = 4.47 m/s, 2·√(4/5) s
    assert m.vc[1] == pytest.approx(math.sqrt(20.0)) and m.duration[1] == pytest.approx(2 * math.sqrt(0.8))
    assert m.position(22.0).tolist() == [[100.0, 0.0], [0.0, 4.0]]
    assert m.position(16.0)[0, 0] == pytest.approx(50.0)  # halfway at half time (symmetric)
    assert m.position(11.0)[0, 0] == pytest.approx(2.5)  # ½·5·1²


# -- the battery: reserve, return, landing, swap ------------------------------------------------------


def test_a_uav_at_its_reserve_returns_lands_and_comes_back_after_its_swap():
    """Two hovering UAVs 100 m from the base (200, 200) with 1.5 Wh (5,400 J) and a 40 % reserve:
    at 168.4 W they have drawn the 60 % (3,240 J) after 19.2 s, so both leave at the 21 s epoch;
    home is 100 m at 10 m/s with 5 m/s² ramps (2 s each way, 10 m each): 12 s, landing at 33 s;
    a 1.5 s swap has them take off at the first epoch after 34.5 s, 36 s, fully charged, for
    the posts they left (100 m back, 12 s): on station, in service again, at 48 s."""
    from netsim.record import UavEvent

    sc = scenario(
        "scenario.duration_s=51.0",
        "planner.kind='hover'",
        "uavs.battery_wh=1.5",
        "uavs.reserve_fraction=0.4",
        "uavs.base=[200.0, 200.0]",
        "uavs.swap_s=1.5",
        "uavs.max_accel_mps2=5.0",
    )
    sink, _ = run(sc)
    events = [
        (e.time_ns / 1e9, name, float(b))
        for e in sink.topic(UavEvent.topic)
        for name, b in zip(e.event, e.battery_fraction, strict=True)
    ]
    hover = direct_power(0.0)
    at_return = 1.0 - 42 * TICK * hover / 5400.0  # 42 ticks of hover drawn by t = 21 s
    home = 2 * quad(lambda t: direct_power(5.0 * t), 0.0, 2.0, epsrel=1e-13)[0] + 8 * direct_power(10.0)
    want = [(21.0, "return"), (33.0, "land"), (36.0, "takeoff"), (48.0, "on_station")]
    assert [(t, n) for t, n, _ in events] == [e for e in want for _ in range(2)]
    assert [b for _, _, b in events[:2]] == pytest.approx([at_return] * 2, rel=1e-12)
    assert [b for _, _, b in events[2:4]] == pytest.approx([at_return - home / 5400.0] * 2, rel=1e-9)
    assert [b for _, _, b in events[4:6]] == [1.0, 1.0]
    by_t = {r.time_ns / 1e9: r for r in sink.topic(UavState.topic)}
    assert by_t[20.5].mode == ("air", "air") and by_t[21.0].mode == ("returning", "returning")
    assert by_t[32.5].mode == ("returning", "returning") and by_t[33.0].mode == ("landed", "landed")
    assert by_t[36.0].mode == ("outbound", "outbound") and by_t[48.0].mode == ("air", "air")
    for t in (33.0, 34.5, 36.0):
        assert by_t[t].x.tolist() == [200.0, 200.0] and by_t[t].y.tolist() == [200.0, 200.0]
    assert by_t[48.0].x.tolist() == [100.0, 300.0] and by_t[48.0].y.tolist() == [200.0, 200.0]
    assert by_t[27.0].x.tolist() == pytest.approx([150.0, 250.0])  # halfway home at half time
    # on the ground nothing is drawn; the flight home costs its profile's energy, exactly
    assert by_t[33.0].power_w.tolist() == [0.0, 0.0] and by_t[35.5].power_w.tolist() == [0.0, 0.0]
    assert by_t[32.5].energy_j - by_t[20.5].energy_j == pytest.approx([home, home], rel=1e-9)
    for t, rec in by_t.items():  # out of service: no users
        assert np.all(rec.served[[m != "air" for m in rec.mode]] == 0), t
        if 21.0 <= t < 48.0:  # back on station at 48 s, an epoch: associated at once
            assert rec.served.tolist() == [0, 0]


def test_a_uav_that_cannot_reach_home_is_lost_where_its_battery_runs_out():
    sc = scenario(
        "scenario.duration_s=30.0",
        "planner.kind='hover'",
        "uavs.battery_wh=0.25",  # 900 J: 5.3 s of hover; the reserve (450 J) reached at 2.7 s
        "uavs.reserve_fraction=0.5",
        "uavs.base=[0.0, 0.0]",  # 224 m away: 22 s of flight, more than the 395 J left pays for
    )
    from netsim.record import UavEvent

    sink, _ = run(sc)
    names = [n for e in sink.topic(UavEvent.topic) for n in e.event]
    assert names == ["return", "return", "depleted", "depleted"]
    last = sink.topic(UavState.topic)[-1]
    assert last.mode == ("lost", "lost") and last.power_w.tolist() == [0.0, 0.0]
    assert last.energy_j.tolist() == pytest.approx([900.0, 900.0], rel=1e-12)  # all it had, no more
    assert last.battery_fraction.tolist() == pytest.approx([0.0, 0.0], abs=1e-12)
    assert last.z.tolist() == [0.0, 0.0]  # on the ground
    events = [
        (e.time_ns, n, float(b))
        for e in sink.topic(UavEvent.topic)
        for n, b in zip(e.event, e.battery_fraction, strict=True)
    ]
    assert [b for _, n, b in events if n == "depleted"] == [0.0, 0.0]


def test_a_uav_lost_at_a_tick_serves_no_one_from_that_tick():
    """Users of a UAV that runs out mid-slot are dropped at once: no link through it is
    measured, and it counts no served users, from the tick it is lost."""
    from netsim.record import LinkState, UavEvent

    sc = scenario(
        "scenario.duration_s=30.0",
        "uavs.battery_wh=0.25",  # 900 J: out after 5.3 s of flight, mid-slot
        "uavs.reserve_fraction=0.0",  # never returns: flies until it is lost
        "users.count=20",
    )
    sink, _ = run(sc)
    lost = [
        (e.time_ns, int(u))
        for e in sink.topic(UavEvent.topic)
        for u, n in zip(e.uav, e.event, strict=True)
        if n == "depleted"
    ]
    assert len(lost) == 2 and any(t % 3_000_000_000 != 0 for t, _ in lost)  # inside a slot
    states = {r.time_ns: r for r in sink.topic(UavState.topic)}
    links = {r.time_ns: r for r in sink.topic(LinkState.topic)}
    assert any(states[t - 500_000_000].served[j] > 0 for t, j in lost)  # one was serving
    for t, j in lost:
        for tt, link in links.items():
            if tt >= t:
                assert j not in link.uav.tolist() and states[tt].served[j] == 0


def test_each_event_carries_the_charge_at_that_event():
    """swap_s = 0: a UAV lands and takes off at the same instant; the landing shows the
    charge it came home with, the take-off a full battery."""
    from netsim.record import UavEvent

    sc = scenario(
        "scenario.duration_s=45.0",
        "planner.kind='hover'",
        "uavs.battery_wh=1.5",
        "uavs.reserve_fraction=0.4",
        "uavs.base=[200.0, 200.0]",
        "uavs.swap_s=0.0",
        "uavs.max_accel_mps2=5.0",
    )
    sink, _ = run(sc)
    got = {
        (e.time_ns / 1e9, n): float(b)
        for e in sink.topic(UavEvent.topic)
        for n, b in zip(e.event, e.battery_fraction, strict=True)
    }
    assert got[(33.0, "land")] < 0.4 and got[(33.0, "takeoff")] == 1.0


# -- the fixed-wing model (Zeng & Zhang 2017) -----------------------------------------------------------


def test_fixed_wing_coefficients_from_the_physical_parameters():
    """c1 = ½ρC_D0·S and c2 = 2W²/(π e0 A_R ρ S) by hand; the defaults give the paper's
    c1 = 9.26e-4 and c2 = 2250, whose least-power and best-range speeds are (c2/3c1)^¼ = 30.0
    and (c2/c1)^¼ = 39.5 m/s."""
    from netsim.vehicle import FixedWing

    m = FixedWing()
    assert m.c1 == pytest.approx(0.5 * 1.225 * 0.00589 * 0.2566, rel=1e-12)
    assert m.c2 == pytest.approx(2 * 100.0**2 / (math.pi * 0.9 * 10.0 * 1.225 * 0.2566), rel=1e-12)
    assert m.c1 == pytest.approx(9.26e-4, rel=1e-3) and m.c2 == pytest.approx(2250.0, rel=1e-3)
    grid = np.linspace(m.stall_speed_mps, 80.0, 200_001)
    p = m.level_power_w(grid)
    assert m.min_power_speed_mps() == pytest.approx(grid[np.argmin(p)], abs=1e-3)
    assert m.best_range_speed_mps() == pytest.approx(grid[np.argmin(p / grid)], abs=1e-3)
    assert m.min_power_speed_mps() == pytest.approx(30.0, abs=0.05)
    assert m.best_range_speed_mps() == pytest.approx(39.5, abs=0.05)
    assert float(m.level_power_w(30.0)) == pytest.approx(9.26e-4 * 27000 + 2250 / 30, rel=2e-3)


def test_fixed_wing_refuses_speeds_below_stall_and_loiters_to_hold_a_position():
    from netsim.vehicle import FixedWing

    m = FixedWing()
    stall = math.sqrt(2 * 100.0 / (1.225 * 0.2566 * 1.2))
    assert m.stall_speed_mps == pytest.approx(stall, rel=1e-12)
    with pytest.raises(ValueError, match="stall"):
        m.level_power_w(stall * 0.99)
    # holding a position: the 30 m circle at its least-power speed, with the turn's induced power
    g = 9.80665
    grid = np.linspace(stall, 200.0, 400_001)
    circle = m.c1 * grid**3 + m.c2 / grid * (1 + grid**4 / (g**2 * 30.0**2))
    assert float(m.power_w(0.0)) == pytest.approx(circle.min(), rel=1e-6)
    assert float(m.power_w(5.0)) == float(m.power_w(0.0))  # below stall: still loitering
    assert float(m.power_w(35.0)) == pytest.approx(float(m.level_power_w(35.0)), rel=1e-15)


def test_the_fixed_wing_model_in_a_run():
    from netsim.vehicle import FixedWing

    sink, summary = run(scenario("uavs.energy.model='fixed_wing'", "planner.kind='hover'"))
    loiter = float(FixedWing().power_w(0.0))
    last = sink.topic(UavState.topic)[-1]
    assert last.power_w.tolist() == pytest.approx([loiter, loiter], rel=1e-12)
    assert summary.energy_total_kj == pytest.approx(2 * loiter * 9.0 / 1e3, rel=1e-12)


# -- energy-aware planning: the selection rule and the slot energy it weighs ----------------------------


def test_slot_energy_of_a_move_against_quadrature():
    """A slot's move of 9 m with a = 5 m/s², V_max = 10 m/s, Δt = 3 s is the triangle of
    peak 6 m/s (4 m/s² for 1.5 s each way); of 0 m, hover for the slot."""
    from netsim.vehicle import SlotEnergy

    e = SlotEnergy(RotaryWing(), 3.0, 10.0, 5.0)
    got = e(np.array([10.0, 10.0]), np.array([[19.0, 10.0], [10.0, 10.0]]))
    tri = 2 * quad(lambda t: direct_power(4.0 * t), 0.0, 1.5, epsrel=1e-13)[0]
    assert got.tolist() == pytest.approx([tri, 3.0 * direct_power(0.0)], rel=1e-11)


def test_choose_weighs_throughput_against_energy():
    """net = T·Δt/10⁶ − λ·E [Mbit]: with T = 100, 110, 111 Mbit/s and E = 505, 450, 520 J over
    3 s, λ = 0 takes the best T (111), λ = 0.01 still does (327.8 > 325.5), λ = 1 takes the
    second (−120 against −205 and −187); equal net values go to the least energy."""
    from netsim.planning.coverage import choose

    cells = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    score = np.array([100e6, 110e6, 111e6])
    energy = np.array([505.0, 450.0, 520.0])
    origin = np.zeros(2)
    assert choose(cells, score, origin) == 2
    assert choose(cells, score, origin, energy, 0.0, 3.0) == 2
    assert choose(cells, score, origin, energy, 0.01, 3.0) == 2
    assert choose(cells, score, origin, energy, 1.0, 3.0) == 1
    # a tie on net value (0 − 10 = 3 − 13) goes to the least energy, though it is farther
    tie = choose(cells[[2, 0]], np.array([0.0, 1e6]), origin, np.array([10.0, 13.0]), 1.0, 3.0)
    assert tie == 0


@pytest.mark.parametrize("kind", ["paper", "exact"])
def test_per_uav_planners_with_a_dominant_energy_weight_take_the_cheapest_cell_of_their_zone(kind):
    """λ = 10⁴ Mbit/J: every eMBB gain is dwarfed, so of Z_u (the plan's candidates: URLLC
    coverage is never traded) the target is the cell whose slot costs least; λ = 0 keeps the
    paper's choice, which costs no less."""
    from netsim.planning import make_planner
    from netsim.vehicle import SlotEnergy

    sc = validate_mapping(
        apply_overrides(
            {}, ["users.count=12", "uavs.count=1", f"planner.kind='{kind}'", "planner.cell_m=4.0"]
        ),
        "<test>",
    )
    sim = Simulation(build_world(sc), MemorySink())
    sim.state.serving[:] = 0
    energy = SlotEnergy(RotaryWing(), 3.0, 10.0, 5.0)
    base = dataclasses.replace(sim.snapshot(0), move_energy=energy)
    blind = make_planner(sc.planner).plan(base)
    aware = make_planner(sc.planner).plan(dataclasses.replace(base, energy_weight=1e4))
    assert len(aware.candidates) > 1
    e_cand = energy(base.position, aware.candidates)
    e_aware = float(energy(base.position, aware.target[None, :])[0])
    assert e_aware == pytest.approx(float(e_cand.min()), rel=1e-9)
    assert aware.urllc_covered == blind.urllc_covered or len(aware.urllc_covered) == len(blind.urllc_covered)
    assert e_aware <= float(energy(base.position, blind.target[None, :])[0]) + 1e-9


def test_a_fixed_wing_ramp_through_stall_is_integrated_on_either_side():
    """P jumps at stall (loitering below, level flight above): a ramp from 0 to 40 m/s over
    4 s is cut where it crosses stall, so the energy matches quadrature split there, and a
    return flight's energy over a tick too."""
    from netsim.vehicle import FixedWing
    from netsim.vehicle.power import ramp_energy

    m = FixedWing()
    stall = m.stall_speed_mps
    loiter = float(m.power_w(0.0))

    def p(v: float) -> float:
        return loiter if v < stall else m.c1 * v**3 + m.c2 / v

    t_stall = stall / 10.0  # V(t) = 10 t
    want = quad(lambda t: p(10.0 * t), 0.0, 4.0, points=[t_stall], epsrel=1e-13)[0]
    got = ramp_energy(m, np.array([0.0]), np.array([40.0]), np.array([4.0]))[0]
    assert got == pytest.approx(want, rel=1e-10)
    down = ramp_energy(m, np.array([40.0]), np.array([0.0]), np.array([4.0]))[0]
    assert down == pytest.approx(want, rel=1e-10)  # the same ramp backwards
    # and a ramp wholly on one side is not cut
    above = quad(lambda t: p(30.0 + t), 0.0, 5.0, epsrel=1e-13)[0]
    assert ramp_energy(m, np.array([30.0]), np.array([35.0]), np.array([5.0]))[0] == pytest.approx(
        above, rel=1e-12
    )


# -- trips: a UAV that carries its speed from one slot to the next ---------------------------------
V, A = 12.0, 5.0  # the suburb's V_max and a_max: 2.4 s and 14.4 m to reach V_max, as to stop


def test_a_trip_from_rest_is_the_least_time_profile_and_carries_its_speed():
    from netsim.vehicle.motion import trip_moves

    m = trip_moves(np.zeros((1, 2)), np.zeros((1, 2)), np.array([[100.0, 0.0]]), 0.0, V, A)
    # up 2.4 s (14.4 m), cruise (100 − 28.8)/12 = 5.933 s, down 2.4 s: 10.733 s in all
    assert m.duration[0] == pytest.approx(2.4 + 71.2 / 12.0 + 2.4)
    # at the slot's end (3 s): 14.4 m + 0.6 s at 12 m/s = 21.6 m, not the 11.25 m rest to rest
    assert m.position(3.0)[0] == pytest.approx([21.6, 0.0])
    assert m.speed(3.0)[0] == pytest.approx(12.0)
    assert m.position(1.0)[0, 0] == pytest.approx(2.5)  # ½·5·1²
    assert m.position(9.733333333)[0, 0] == pytest.approx(100.0 - 2.5, abs=1e-6)  # 1 s before the end
    assert m.position(20.0)[0].tolist() == [100.0, 0.0]
    # the next slot's trip from where it is, as it is: the same profile, the same arrival
    p, v = m.position(3.0), m.velocity(3.0)
    n = trip_moves(p, v, np.array([[100.0, 0.0]]), 3.0, V, A)
    assert n.t0[0] + n.duration[0] == pytest.approx(m.duration[0])
    assert n.position(6.0)[0] == pytest.approx([57.6, 0.0])  # 21.6 + 36
    assert n.ramp[0] == 0.0 and n.v0[0] == pytest.approx(12.0)


def test_a_short_trip_is_a_triangle_and_a_moving_uav_turns_onto_the_line_to_its_goal():
    from netsim.vehicle.motion import trip_moves

    # 10 m from rest: up to √(10·5) = 7.07 m/s and down, 2·√(10/5) = 2.83 s
    m = trip_moves(np.zeros((1, 2)), np.zeros((1, 2)), np.array([[0.0, 10.0]]), 0.0, V, A)
    assert m.vc[0] == pytest.approx(math.sqrt(50.0)) and m.duration[0] == pytest.approx(2 * math.sqrt(2.0))
    east = np.array([[V, 0.0]])
    # a quarter turn at speed: from 12 m/s east to 12 m/s north at 5 m/s² takes |Δv|/a =
    # 12·√2/5 = 3.394 s and ends at q = (w + v)/2·T = (6, 6)·3.394 = (20.36, 20.36); a goal 50 m
    # north of q is on the line the turn ends on: 36 m of cruise after it, then 2.4 s down
    turn = 12.0 * math.sqrt(2.0) / 5.0
    q = 6.0 * turn
    m = trip_moves(np.zeros((1, 2)), east, np.array([[q, q + 50.0]]), 0.0, V, A)
    assert m.turn[0] == pytest.approx(turn)
    assert m.position(turn)[0] == pytest.approx([q, q]) and m.velocity(turn)[0] == pytest.approx([0.0, V])
    # halfway through the turn the velocity is (6, 6), the speed 8.49: x = 12·1.697 − 5.09
    half = turn / 2.0
    assert m.velocity(half)[0] == pytest.approx([6.0, 6.0])
    assert m.position(half)[0] == pytest.approx([V * half - 6.0 / turn * half**2, 6.0 / turn * half**2])
    assert m.duration[0] == pytest.approx(turn + (50.0 - 14.4) / V + 2.4)
    assert m.end[0] == pytest.approx([q, q + 50.0])
    # a goal 50 m east and 30 m north: it turns at speed and gets there in 6.18 s, where
    # braking first (2.4 s to (14.4, 0), then 46.55 m from rest) takes 8.68 s, and flying to
    # the goal's projection on its line, then 30 m from rest, 10.27 s
    m = trip_moves(np.zeros((1, 2)), east, np.array([[50.0, 30.0]]), 0.0, V, A)
    assert m.end[0] == pytest.approx([50.0, 30.0]) and m.v0[0] == V
    assert 0.0 < m.turn[0] < 2.4 and m.duration[0] < 2.4 * 3 + (math.hypot(35.6, 30.0) - 28.8) / V - 2.0
    # a goal 20 m to its side: a turn at 12 m/s would swing it too wide; it turns slower (at
    # ¾ of V_max) and gets there in 6.28 s, where braking first (to (14.4, 0), then a triangle
    # over |(−14.4, 20)| = 24.64 m, 2·√(24.64/5)) takes 2.4 + 4.44 = 6.84 s
    m = trip_moves(np.zeros((1, 2)), east, np.array([[0.0, 20.0]]), 0.0, V, A)
    assert m.v0[0] < V and m.end[0] == pytest.approx([0.0, 20.0])
    assert m.duration[0] < 2.4 + 2.0 * math.sqrt(math.hypot(14.4, 20.0) / 5.0) - 0.5
    # a goal 14.9 m ahead and a little to the side, nearer than it can stop at 12 m/s: a turn
    # down to 6 m/s onto the line to it arrives in 2.48 s (the turn's line found where plain
    # fixed-point steps on it converge too slowly, and braking first would win, in 3.64 s)
    m = trip_moves(
        np.array([[401.008, 245.858]]),
        np.array([[11.0961, 4.5692]]),
        np.array([[415.475, 249.788]]),
        0.0,
        V,
        A,
    )
    assert m.v0[0] == 6.0 and m.duration[0] == pytest.approx(2.481, abs=1e-3)
    # a goal behind it: it decelerates through 0 at (14.4, 0) and comes back at speed, past
    # its start at 4.8 s, to rest at (−20, 0): 4.8 + (20 − 14.4)/12 + 2.4 = 7.667 s
    m = trip_moves(np.zeros((1, 2)), east, np.array([[-20.0, 0.0]]), 0.0, V, A)
    assert m.position(2.4)[0] == pytest.approx([14.4, 0.0])
    assert m.speed(2.4)[0] == pytest.approx(0.0, abs=1e-12)
    assert m.position(4.8)[0] == pytest.approx([0.0, 0.0], abs=1e-12) and m.speed(4.8)[0] == pytest.approx(V)
    assert m.duration[0] == pytest.approx(4.8 + 5.6 / V + 2.4) and m.end[0] == pytest.approx([-20.0, 0.0])
    # nearer than it can stop (14.4 m): through (14.4, 0), then a triangle back over 9.4 m
    m = trip_moves(np.zeros((1, 2)), east, np.array([[5.0, 0.0]]), 0.0, V, A)
    assert m.position(2.4)[0] == pytest.approx([14.4, 0.0])
    assert m.duration[0] == pytest.approx(2.4 + 2.0 * math.sqrt(9.4 / 5.0))
    assert m.end[0] == pytest.approx([5.0, 0.0])
    # a goal beyond the region's edge is moved onto it (20 m to go, 14.4 m to stop)
    m = trip_moves(np.array([[100.0, 5.0]]), east, np.array([[300.0, 5.0]]), 0.0, V, A, (120.0, 50.0))
    assert m.end[0] == pytest.approx([120.0, 5.0])
    assert m.duration[0] == pytest.approx(5.6 / 12.0 + 2.4)
    # flying south at 12 m/s, 15.4 m from the low edge (its brake takes 14.4 m), a goal north-east
    # of it: a turn at any speed needs less than a_max to stop southward, and would take it
    # past the edge; it brakes straight to (100, 1), then flies the 49.41 m to the goal from rest
    south = np.array([[0.0, -V]])
    goal = np.array([[140.0, 30.0]])
    m = trip_moves(np.array([[100.0, 15.4]]), south, goal, 0.0, V, A, (1000.0, 1000.0))
    assert m.v0[0] == 0.0 and m.turn[0] == pytest.approx(2.4)
    assert m.position(2.4)[0] == pytest.approx([100.0, 1.0])
    assert m.duration[0] == pytest.approx(3 * 2.4 + (math.hypot(40.0, 29.0) - 28.8) / V)
    # …without a region it turns at speed; and so it does 5 m from the edge flying along it,
    # for a goal away from the edge (every brake from the turn stops inside)
    assert trip_moves(np.array([[100.0, 15.4]]), south, goal, 0.0, V, A).v0[0] > 0.0
    m = trip_moves(np.array([[100.0, 5.0]]), east, np.array([[150.0, 100.0]]), 0.0, V, A, (1000.0, 1000.0))
    assert m.v0[0] == V and m.end[0] == pytest.approx([150.0, 100.0])


def test_braking_and_the_acceleration_never_exceed_a_max():
    from netsim.vehicle.motion import brake_moves, trip_moves

    b = brake_moves(np.zeros((2, 2)), np.array([[V, 0.0], [0.0, 0.0]]), 0.0, A)
    assert b.end.ravel().tolist() == pytest.approx([14.4, 0.0, 0.0, 0.0])
    assert b.position(1.2)[0, 0] == pytest.approx(12.0 * 1.2 - 2.5 * 1.44)
    assert b.speed(2.4).tolist() == [0.0, 0.0]
    rng = np.random.default_rng(3)
    n = 400
    p = rng.uniform(20, 280, (n, 2))
    vel = rng.uniform(-8.4, 8.4, (n, 2)) * rng.integers(0, 2, (n, 1))
    # half of them flying toward the low edge, 1–1.5 times their braking distance from it:
    # turning away takes room
    vel[::2, 1] = -np.abs(vel[::2, 1])
    p[::2, 1] = np.hypot(*vel[::2].T) ** 2 / (2.0 * A) * rng.uniform(1.0, 1.5, n // 2)
    goal = rng.uniform(0, 300, (n, 2))
    m = trip_moves(p, vel, goal, 0.0, V, A, (300.0, 300.0))
    assert np.sum(m.turn > 0) >= 10  # turns at speed among them
    xs, _ = _check_trips(m, vel, 300.0)
    assert xs[-1] == pytest.approx(goal, abs=1e-6)  # at its goal


def _check_trips(m, vel, size):
    """The bounds and the consistency of trips in a square region (sampled every 10 ms over 40 s):
    V ≤ V_max, |Δv| ≤ a_max·Δt, the speed they had at the start, at rest at their end, inside,
    braking from every instant stopping inside, the velocity the positions' derivative and
    the path the integral of the speed. Returns the positions and speeds."""
    dt = 1e-2
    t = np.arange(0.0, 40.0 + dt / 2, dt)
    xs = np.stack([m.position(x) for x in t])  # (T, K, 2)
    vs = np.stack([m.velocity(x) for x in t])
    s = np.hypot(vs[..., 0], vs[..., 1])
    assert s.max() <= V + 1e-9
    assert np.all(np.hypot(*np.moveaxis(np.diff(vs, axis=0), -1, 0)) <= A * dt + 1e-9)  # |Δv| ≤ a_max·dt
    assert s[0] == pytest.approx(np.hypot(vel[:, 0], vel[:, 1]))  # the speed it had
    assert xs[-1] == pytest.approx(m.end, abs=1e-9) and np.all(s[-1] == 0.0)  # at rest at its end
    assert np.all((xs >= -1e-9) & (xs <= size + 1e-9))  # inside the region all the way (to rounding)
    # and from every instant braking straight on stops inside it (what the engine does to a
    # moving UAV that loses its goal, or reaches its reserve)
    stops = xs + vs * (s / (2.0 * A))[..., None]
    assert np.all((stops >= -1e-9) & (stops <= size + 1e-9))
    # the velocity is the derivative of the position (central differences), and the path's
    # length is the integral of the speed (trapezoid rule on 10 ms steps)
    mid = (xs[2:] - xs[:-2]) / (2 * dt)
    assert np.median(np.hypot(*np.moveaxis(mid - vs[1:-1], -1, 0))) < 1e-9
    assert np.quantile(np.hypot(*np.moveaxis(mid - vs[1:-1], -1, 0)), 0.99) < A * dt
    path = np.hypot(*np.moveaxis(np.diff(xs, axis=0), -1, 0)).sum(axis=0)
    assert path == pytest.approx(np.trapezoid(s, t, axis=0), abs=2e-3)
    return xs, s


def test_a_uav_that_may_not_turn_flies_on_to_its_goals_projection_where_that_is_sooner():
    """UAVs flying toward the low edge, 1–1.3 times the braking distance of their southward speed
    from it, with goals ahead of them near the edge: where no turn brakes inside and flying on
    to the goal's projection on its line (clipped to the edge, at least its brake), then from
    rest, is sooner than braking first, the trip is straight on and stops there."""
    from netsim.vehicle.motion import travel_time, trip_moves

    rng = np.random.default_rng(1)
    n = 400
    vel = rng.uniform(-12, 12, (n, 2))
    vel *= np.minimum(1.0, V / np.hypot(*vel.T))[:, None]
    vel[:, 1] = -np.abs(vel[:, 1])
    speed = np.hypot(*vel.T)
    p = np.c_[rng.uniform(50, 250, n), -vel[:, 1] * speed / (2 * A) * rng.uniform(1.0, 1.3, n)]
    goal = np.clip(p + vel * rng.uniform(2, 20, (n, 1)) + rng.normal(0, 10, (n, 2)), 0.0, 300.0)
    m = trip_moves(p, vel, goal, 0.0, V, A, (300.0, 300.0))
    _check_trips(m, vel, 300.0)
    on = np.hypot(*(m.end - goal).T) > 1e-6
    assert on.sum() >= 3
    heading = vel[on] / speed[on, None]
    ahead = np.einsum("kc,kc->k", goal[on] - p[on], heading)
    edge = -p[on, 1] / heading[:, 1]  # they fly south: the low edge comes first or at all
    side = np.where(heading[:, 0] > 0, (300.0 - p[on, 0]) / heading[:, 0], -p[on, 0] / heading[:, 0])
    d = np.maximum(np.minimum(ahead, np.minimum(edge, side)), speed[on] ** 2 / (2 * A))
    assert m.end[on] == pytest.approx(p[on] + heading * d[:, None], abs=1e-9)
    assert np.all(m.turn[on] == 0.0)
    # …sooner than braking first: the brake, then from rest to the goal
    stop = p[on] + vel[on] * (speed[on] / (2 * A))[:, None]
    first = speed[on] / A + travel_time(np.hypot(*(goal[on] - stop).T), np.zeros(on.sum()), V, A)
    then = travel_time(np.hypot(*(goal[on] - m.end[on]).T), np.zeros(on.sum()), V, A)
    assert np.all(m.duration[on] + then < first)


def test_travel_time_by_hand():
    from netsim.vehicle.motion import travel_time, trip_moves

    got = travel_time(np.array([100.0, 100.0, 10.0, 5.0]), np.array([0.0, 12.0, 0.0, 12.0]), V, A)
    expected = [
        10.7333333,  # 2.4 + 71.2/12 + 2.4
        (100.0 - 14.4) / 12.0 + 2.4,  # at V_max already: cruise and down
        2.0 * math.sqrt(2.0),  # a triangle
        2.4 + 2.0 * math.sqrt(9.4 / 5.0),  # cannot stop in 5 m: brakes (14.4 m), comes back 9.4 m
    ]
    assert got == pytest.approx(expected, rel=1e-7)
    # a UAV that cannot fly (V_max 0) never gets there, and a trip of one only stops
    assert travel_time(np.array([5.0, 0.0]), np.zeros(2), 0.0, A).tolist() == [math.inf, 0.0]
    m = trip_moves(np.zeros((1, 2)), np.array([[2.0, 0.0]]), np.array([[50.0, 0.0]]), 0.0, 0.0, A)
    assert m.end[0] == pytest.approx([0.4, 0.0])  # braking from 2 m/s: 4/(2·5) m


def test_least_distance_of_any_two_moves_against_dense_sampling():
    from netsim.vehicle.motion import brake_moves, least_distance, slot_moves, trip_moves

    rng = np.random.default_rng(11)
    for trial in range(18):
        # slots that start at 0 and later (177 s: a phase's end, t0 + ramp − t0, rounds below
        # the ramp there, and a piece must not take the phase before it for its own)
        t0 = 0.0 if trial < 6 else float(rng.integers(1, 200) * 3)
        t = np.linspace(t0, t0 + 3.0, 6001)
        pa, pb = rng.uniform(0, 40, (3, 2)), rng.uniform(0, 40, (4, 2))
        va = rng.uniform(-8.4, 8.4, (3, 2)) * rng.integers(0, 2, (3, 1))
        a = trip_moves(pa, va, rng.uniform(0, 80, (3, 2)), t0, V, A)
        if trial % 3 == 0:
            b = slot_moves(pb, rng.uniform(0, 40, (4, 2)), t0, 3.0, V, A)
        elif trial % 3 == 1:
            b = brake_moves(pb, rng.uniform(-8.4, 8.4, (4, 2)), t0, A)
        else:
            b = trip_moves(pb, rng.uniform(-8.4, 8.4, (4, 2)), rng.uniform(0, 80, (4, 2)), t0, V, A)
        got = least_distance(a, b, t0, t0 + 3.0)
        xa = np.stack([a.position(x) for x in t])
        xb = np.stack([b.position(x) for x in t])
        sampled = np.sqrt(((xa[:, :, None] - xb[:, None]) ** 2).sum(-1)).min(axis=0)
        # never above the sampled least (it is a distance the pair reaches), and within the
        # samples' spacing below it (relative speed ≤ 24 m/s, 0.5 ms apart: 6 mm)
        assert np.all(got <= sampled + 1e-9)
        assert np.all(got >= sampled - 6e-3)
    # head on: 0 and 40 m apart, both from 12 m/s toward each other, braking: they stop at
    # 14.4 and 25.6 m, 11.2 m apart, the least distance
    b2 = brake_moves(np.array([[0.0, 0.0], [40.0, 0.0]]), np.array([[V, 0.0], [-V, 0.0]]), 0.0, A)
    one, two = dataclasses.replace(b2), dataclasses.replace(b2)
    got = least_distance(one, two, 0.0, 3.0)
    assert got[0, 1] == pytest.approx(11.2)


def test_a_slots_energy_of_a_trip_against_adaptive_quadrature():
    from netsim.vehicle.motion import trip_moves

    model = RotaryWing()
    m = trip_moves(
        np.zeros((2, 2)), np.array([[5.0, 0.0], [V, 0.0]]), np.array([[60.0, 0.0], [20.0, 0.0]]), 0.0, V, A
    )
    for lo, hi in ((0.0, 3.0), (0.5, 1.7), (3.0, 6.0), (0.0, 12.0)):
        got = m.energy(model, lo, hi)
        for j in range(2):
            ref = quad(
                lambda x, j=j: float(model.power_w(m.speed(x)[j])), lo, hi, points=_kinks(m, j), limit=200
            )[0]
            assert got[j] == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize(
    ("model", "scale"), [(RotaryWing(), 1.0), (FixedWing(), 2.5)], ids=["rotary", "fixed-wing"]
)
def test_a_turns_energy_against_quadrature_of_the_speed_from_the_positions(model, scale):
    """Turns at speed (a quarter turn, a half turn, a slow one; for the fixed wing 2.5 times
    as fast, so that each turn's speed dips through its 23 m/s stall): the energy of windows
    across the turn against adaptive quadrature of P(|dx/dt|), the speed taken from the
    positions by central differences."""
    from netsim.vehicle.motion import trip_moves

    vel = np.array([[V, 0.0], [V, 0.0], [8.0, 6.0]]) * scale
    goal = np.array([[20.36467529817257, 70.36467529817257], [-40.0, 12.0], [-10.0, 60.0]]) * scale**2
    m = trip_moves(np.zeros((3, 2)), vel, goal, 0.0, V * scale, A)
    assert np.all(m.turn > 0)
    slowest = [float(np.min(m.speed(np.linspace(0.0, m.turn[j], 200)[:, None])[:, j])) for j in range(3)]
    assert scale == 1.0 or max(slowest) < 23.0 < V * scale  # every fixed-wing turn crosses its stall

    def speed(x, j):
        h = 1e-6
        return float(np.hypot(*(m.position(x + h)[j] - m.position(x - h)[j]))) / (2 * h)

    for lo, hi in ((0.0, 3.0), (0.5, 1.7), (2.0, 6.0), (0.0, 12.0)):
        got = m.energy(model, lo, hi)
        for j in range(3):
            power = lambda x, j=j: float(model.power_w(speed(x, j)))  # noqa: E731
            ref = quad(power, lo, hi, points=_kinks(m, j, model), limit=400)[0]
            assert got[j] == pytest.approx(ref, rel=1e-6)


def _kinks(m, j, model=None):
    t0 = m.t0[j] + m.turn[j]
    turn = [m.t0[j], t0]
    if m.turn[j] > 0:  # the least speed of the turn, and where it crosses a stall
        w, a = m.w[j], m.turn_accel[j]
        turn.append(m.t0[j] - float(w @ a) / float(a @ a))
        for v in getattr(model, "kinks_mps", ()):
            c = float(w @ w) - v * v
            disc = float(w @ a) ** 2 - float(a @ a) * c
            if disc > 0:
                turn += [m.t0[j] + (-float(w @ a) + sg * math.sqrt(disc)) / float(a @ a) for sg in (-1, 1)]
    return [*turn, t0 + m.ramp[j], m.t0[j] + m.duration[j] - m.down[j], m.t0[j] + m.duration[j]]


class _TripEast:
    """UAV 0 on a trip to 100 m east of where it starts, until ``until`` s; then no goal."""

    name = "trip"
    all_urllc = False

    def __init__(self, until: float) -> None:
        self.until = until
        self.start: np.ndarray | None = None

    def plan(self, snap):
        if snap.uav == 0 and self.start is None:
            self.start = snap.position.copy()
        if snap.uav == 0 and snap.time_s < self.until:
            assert self.start is not None
            return Plan(target=snap.position.copy(), stage="trip", goal=self.start + np.array([100.0, 0.0]))
        return Plan(target=snap.position.copy(), stage="trip")


def _east(sink):
    states = sink.topic(UavState.topic)
    x0 = states[0].x[0]
    return {round(r.time_ns / 1e9, 3): (r.x[0] - x0, r.vx[0], r.y[0] - states[0].y[0]) for r in states}


def test_the_engine_flies_a_trip_across_slots_at_speed():
    """V_max 12, a_max 5, Δt 3 s: 100 m in 10.733 s (rest to rest a slot, 9 slots of 11.25 m)."""
    sc = scenario("uavs.max_accel_mps2=5.0", "uavs.max_speed_mps=12.0", "region.size_m=[1000.0, 1000.0]")
    sink, _ = run(sc, _TripEast(until=math.inf))
    got = _east(sink)
    # by hand: up 2.4 s to 12 m/s (14.4 m), cruise until 8.333 s, down 2.4 s
    assert got[3.0][:2] == pytest.approx((21.6, 12.0))
    assert got[6.0][:2] == pytest.approx((57.6, 12.0))
    assert got[9.0][:2] == pytest.approx((14.4 + 71.2 + 8.0 - 2.5 * (2 / 3) ** 2, 12.0 - 5.0 * (2 / 3)))
    assert got[11.5][:2] == pytest.approx((100.0, 0.0), abs=1e-9)
    assert all(abs(y) < 1e-9 for _, _, y in got.values())


class _TripTurn(_TripEast):
    """UAV 0 on a trip east until 6 s (at 57.6 m, 12 m/s), then to a goal it reaches by a
    quarter turn at speed: 20.36 m east and 20.36 + 50 m north of where it is then."""

    def plan(self, snap):
        plan = super().plan(snap)
        if snap.uav == 0 and snap.time_s >= 6.0:
            assert self.start is not None
            q = 6.0 * 12.0 * math.sqrt(2.0) / 5.0
            return dataclasses.replace(plan, goal=self.start + np.array([57.6 + q, q + 50.0]))
        return plan


def test_the_engine_flies_a_turn_at_speed():
    """From 12 m/s east at 6 s to 12 m/s north at 6 + 3.394 s, at a constant acceleration of
    5 m/s² along (−1, 1)/√2, never slower than 8.49 m/s (halfway), by hand."""
    sc = scenario("uavs.max_accel_mps2=5.0", "uavs.max_speed_mps=12.0", "region.size_m=[1000.0, 1000.0]")
    sink, _ = run(sc, _TripTurn(until=math.inf))
    states = sink.topic(UavState.topic)
    x0, y0 = states[0].x[0], states[0].y[0]
    got = {round(r.time_ns / 1e9, 3): (r.x[0] - x0, r.y[0] - y0, r.vx[0], r.vy[0]) for r in states}
    turn = 12.0 * math.sqrt(2.0) / 5.0
    a = 5.0 / math.sqrt(2.0)
    assert got[6.0] == pytest.approx((57.6, 0.0, 12.0, 0.0))
    assert got[7.0] == pytest.approx((57.6 + 12.0 - a / 2, a / 2, 12.0 - a, a))  # 1 s into the turn
    q = 6.0 * turn
    after = 9.5 - 6.0 - turn  # 0.106 s north at 12 m/s after the turn
    assert got[9.5] == pytest.approx((57.6 + q, q + 12.0 * after, 0.0, 12.0))
    speeds = [math.hypot(v[2], v[3]) for t, v in got.items() if 6.0 <= t <= 9.5]
    assert min(speeds) >= 6.0 * math.sqrt(2.0) - 1e-9


def test_a_moving_uav_without_a_goal_brakes_to_rest_then_plans_from_rest():
    sc = scenario("uavs.max_accel_mps2=5.0", "uavs.max_speed_mps=12.0", "region.size_m=[1000.0, 1000.0]")
    sink, _ = run(sc, _TripEast(until=6.0))  # the goal dropped at 6 s, at 57.6 m and 12 m/s
    got = _east(sink)
    assert got[7.0][:2] == pytest.approx((57.6 + 12.0 - 2.5, 7.0))  # 1 s into braking at 5 m/s²
    assert got[9.0][:2] == pytest.approx((72.0, 0.0))  # 14.4 m on, at rest from 8.4 s
    assert got[11.5][:2] == pytest.approx((72.0, 0.0))


def test_a_uav_at_its_reserve_on_a_trip_brakes_then_leaves_from_rest():
    """A 2 Wh battery left at 10 %: the reserve (720 J) falls between 5.5 and 6 s. At the 6 s
    epoch UAV 1, hovering, leaves for base; UAV 0, at 12 m/s on its trip, brakes (14.4 m) and
    leaves at 9 s, at rest: its speed never jumps."""
    from netsim.record.records import UavEvent

    sc = scenario(
        "uavs.max_accel_mps2=5.0",
        "uavs.max_speed_mps=12.0",
        "region.size_m=[1000.0, 1000.0]",
        "uavs.battery_wh=2.0",
        "uavs.reserve_fraction=0.9",
        "scenario.duration_s=30.0",
    )
    sink, _ = run(sc, _TripEast(until=math.inf))
    events = [(e.time_ns / 1e9, int(e.uav[0]), e.event[0]) for e in sink.topic(UavEvent.topic)]
    assert events[:2] == [(6.0, 1, "return"), (9.0, 0, "return")]
    got = _east(sink)
    assert got[6.0][:2] == pytest.approx((57.6, 12.0))
    assert got[9.0][:2] == pytest.approx((72.0, 0.0))
    states = sink.topic(UavState.topic)
    v = np.array([[r.vx[0], r.vy[0]] for r in states])
    assert np.all(np.hypot(*np.diff(v, axis=0).T) <= 5.0 * TICK + 1e-9)
