"""The standard air-to-ground channels at hand-computed points: Al-Hourani et al. (2014) and
3GPP TR 36.777 Annex B (UMa-AV, UMi-AV). Angles in degrees, losses in dB (10·log10 of power,
20·log10 of distance and frequency), fc in GHz; the worked numbers are in the comments."""

from __future__ import annotations

import numpy as np
import pytest

from netsim.config.schema import RadioSection
from netsim.engine import build_world
from netsim.engine.simulation import Simulation
from netsim.errors import ConfigError
from netsim.radio.channel import Channel, free_space_alpha_db
from netsim.record.sink import MemorySink, NullSink


def channel(model, h=100.0, f=2.0, **al):
    return Channel.from_config(
        RadioSection(model=model, frequency_ghz=f, shadowing=False, **({"al_hourani": al} if al else {})), h
    )


def test_free_space_at_2_ghz_and_100_m():
    # 4π·f/c = 4π·2e9/299 792 458 = 83.834 /m; 20·log10(83.834·100) = 78.468 dB
    assert free_space_alpha_db(2.0) + 20 * np.log10(100.0) == pytest.approx(78.468383, abs=1e-6)


def test_al_hourani_urban_losses_are_free_space_plus_eta():
    ch = channel("al_hourani", environment="urban")  # η_LoS = 1 dB, η_NLoS = 20 dB
    assert ch.path_loss_db(100.0, True) == pytest.approx(79.468383, abs=1e-6)
    assert ch.path_loss_db(100.0, False) == pytest.approx(98.468383, abs=1e-6)


@pytest.mark.parametrize(
    ("environment", "theta_deg", "want"),
    [
        # 1/(1 + 9.61·exp(−0.16·(45 − 9.61))) = 1/(1 + 9.61·0.0034727) = 0.967692
        ("urban", 45.0, 0.9676919),
        # 1/(1 + 9.61·exp(−0.16·10.39)) = 1/(1 + 1.82273) = 0.354251 (in radians it would be ~0.09)
        ("urban", 20.0, 0.3542512),
        ("suburban", 10.0, 0.6494118),  # 1/(1 + 4.88·exp(−0.43·5.12))
        ("high_rise_urban", 60.0, 0.3356547),  # 1/(1 + 27.23·exp(−0.08·32.77))
    ],
)
def test_al_hourani_los_probability_of_the_elevation_in_degrees(environment, theta_deg, want):
    ch = channel("al_hourani", environment=environment)
    dh = 100.0
    d2d = dh / np.tan(np.radians(theta_deg))
    assert float(ch.los_probability(d2d, dh)) == pytest.approx(want, abs=1e-7)


def test_al_hourani_parameters_can_be_set_one_by_one():
    ch = channel("al_hourani", environment="urban", eta_nlos_db=30.0, a=4.88, b=0.43)
    assert ch.path_loss_db(100.0, False) == pytest.approx(108.468383, abs=1e-6)
    assert float(ch.los_probability(100.0 / np.tan(np.radians(10.0)), 100.0)) == pytest.approx(
        0.6494118, abs=1e-7
    )


def test_tr36777_uma_av_path_loss():
    ch = channel("tr36777_uma", h=100.0)
    # LoS: 28 + 22·log10(200) + 20·log10(2) = 28 + 50.6227 + 6.0206 = 84.6433 dB
    assert ch.path_loss_db(200.0, True) == pytest.approx(84.643260, abs=1e-6)
    # NLoS: −17.5 + (46 − 7·log10(100))·log10(200) + 20·log10(40π·2/3) = −17.5 + 73.633 + 38.462
    assert ch.path_loss_db(200.0, False) == pytest.approx(94.595332, abs=1e-6)
    # σ_SF LoS = 4.64·exp(−0.0066·100) = 2.3982 dB; NLoS 6 dB
    assert (ch.los_sigma_db, ch.nlos_sigma_db) == (pytest.approx(2.398190, abs=1e-6), 6.0)


def test_tr36777_umi_av_path_loss_is_the_larger_of_its_terms():
    ch = channel("tr36777_umi", h=100.0)
    # LoS: max(FSPL = 84.489, 30.9 + (22.25 − 0.5·2)·log10(200) + 6.0206 = 85.8175) dB
    assert ch.path_loss_db(200.0, True) == pytest.approx(85.817487, abs=1e-6)
    # NLoS: max(LoS, 32.4 + (43.2 − 7.6·2)·log10(200) + 6.0206 = 102.8494) dB
    assert ch.path_loss_db(200.0, False) == pytest.approx(102.849440, abs=1e-6)
    # at 2 m the free-space term is the larger (the fitted term falls below free space)
    assert ch.path_loss_db(2.0, True) == pytest.approx(
        free_space_alpha_db(2.0) + 20 * np.log10(2.0), abs=1e-9
    )
    assert channel("tr36777_umi", h=50.0).los_sigma_db == pytest.approx(3.032653, abs=1e-6)  # 5·e^−0.5
    assert channel("tr36777_umi", h=100.0).los_sigma_db == 2.0  # max(5·e^−1, 2)


def test_tr36777_los_probabilities():
    # UMa-AV, h = 50 m: p1 = 4300·log10(50) − 3800 = 3505.57, d1 = 460·log10(50) − 700 = 81.53 m
    uma = channel("tr36777_uma", h=50.0)
    assert float(uma.los_probability(200.0, 48.5)) == pytest.approx(0.9671501, abs=1e-7)
    assert float(uma.los_probability(81.0, 48.5)) == 1.0  # within d1
    assert float(channel("tr36777_uma", h=150.0).los_probability(5000.0, 148.5)) == 1.0  # above 100 m
    # UMi-AV, h = 60 m: p1 = 233.98·log10(60) − 0.95 = 415.10, d1 = 294.05·log10(60) − 432.94 = 89.93 m
    umi = channel("tr36777_umi", h=60.0)
    assert float(umi.los_probability(300.0, 58.5)) == pytest.approx(0.6396750, abs=1e-7)


def test_frequency_enters_every_model_that_has_it():
    # 20·log10(73/28) = 8.3233 dB more at 73 GHz, LoS and NLoS alike
    for model in ("al_hourani", "tr36777_uma", "tr36777_umi"):
        lo, hi = channel(model, f=28.0), channel(model, f=73.0)
        for los in (True, False):
            assert hi.path_loss_db(150.0, los) - lo.path_loss_db(150.0, los) == pytest.approx(
                8.323297, abs=1e-6
            )


def test_the_nyu_model_is_the_papers_eq_1():
    ch = Channel.from_config(RadioSection(shadowing=False))
    # Table I: α = 69.8, β = 2.0 (LoS); α = 82.7, β = 2.69 (NLoS); PL = α + 10β·log10(d)
    assert ch.path_loss_db(100.0, True) == pytest.approx(69.8 + 40.0)
    assert ch.path_loss_db(100.0, False) == pytest.approx(82.7 + 53.8)
    assert ch.los_probability is None
    assert ch.los_range_m(109.8) == pytest.approx(100.0)


def test_los_range_inverts_the_los_loss_of_every_model():
    for model in ("al_hourani", "tr36777_uma", "tr36777_umi"):
        ch = channel(model, h=60.0, f=28.0)
        d = ch.los_range_m(110.0)
        assert ch.path_loss_db(d, True) == pytest.approx(110.0, abs=1e-9)


@pytest.mark.parametrize(
    ("sets", "key"),
    [
        (("radio.frequency_ghz=28",), "radio.frequency_ghz"),  # nyu73 is a 73 GHz fit
        (("radio.los_state='statistical'",), "radio.los_state"),  # nyu73 has no P_LoS
        (("radio.model='tr36777_uma'", "uavs.altitude_m=20"), "uavs.altitude_m"),  # aerial: h > 22.5 m
        (("radio.model='tr36777_umi'", "uavs.altitude_m=400"), "uavs.altitude_m"),
    ],
)
def test_a_model_outside_what_it_was_defined_for_is_refused(make_scenario, sets, key):
    with pytest.raises(ConfigError) as err:
        make_scenario(*sets)
    assert err.value.key == key


# --- LoS drawn from P_LoS: one uniform per (user, UAV, epoch), common to every planner ----------


def statistical(make_scenario, *sets):
    sc = make_scenario(
        "radio.model='al_hourani'", "radio.los_state='statistical'", "buildings.kind='none'", *sets
    )
    return Simulation(build_world(sc), NullSink())


def test_a_links_state_is_its_draw_against_p_los(make_scenario):
    sim = statistical(make_scenario, "users.count=4000", "uavs.count=1")
    n = 4000
    ue, uav = np.arange(n), np.zeros(n, dtype=np.int64)
    dh = sim.sc.uavs.altitude_m - sim.sc.users.height_m
    a = np.tile([0.0, 0.0, sim.sc.uavs.altitude_m], (n, 1))
    b = np.column_stack(
        [np.full(n, dh / np.tan(np.radians(20.0))), np.zeros(n), np.full(n, sim.sc.users.height_m)]
    )
    los = sim.link_los(ue, uav, a, b)
    u = sim.world.draws.uniform("los_state", ue, time=0, sub=uav)[:, 0]
    assert np.array_equal(los, u < 0.3542512)  # urban at 20°
    # the share of LoS links is P_LoS (binomial: σ = sqrt(p(1 − p)/n) = 0.0076)
    assert abs(los.mean() - 0.3542512) < 4 * np.sqrt(0.354 * 0.646 / n)
    # nearer (higher elevation) the same draws only turn NLoS links to LoS
    near = b.copy()
    near[:, 0] /= 3
    closer = sim.link_los(ue, uav, a, near)
    assert np.all(closer >= los) and closer.mean() > los.mean()


def test_statistical_los_is_the_same_for_every_planner_on_one_seed(make_scenario):
    runs = {}
    for kind in ("hover", "centroid"):
        sc = make_scenario(
            "radio.model='tr36777_umi'",
            "radio.los_state='statistical'",
            "uavs.altitude_m=30",
            "buildings.kind='none'",
            "scenario.duration_s=30",
            f"planner.kind='{kind}'",
        )
        sink = MemorySink()
        Simulation(build_world(sc), sink).run()
        runs[kind] = sink.topic("/link/state")
    draws = build_world(make_scenario("buildings.kind='none'")).draws
    for recs in runs.values():
        checked = 0
        for r in recs:
            epoch = int(r.time_ns // 3_000_000_000)
            u = draws.uniform("los_state", r.ue, time=epoch, sub=r.uav)[:, 0]
            d2d = np.sqrt(np.maximum(r.distance_m**2 - (30.0 - 1.5) ** 2, 0.0))
            p = Channel.from_config(RadioSection(model="tr36777_umi"), 30.0).los_probability(d2d, 28.5)
            assert np.array_equal(r.los, u < p)
            checked += len(r.ue)
        assert checked > 0


def test_a_model_used_beyond_its_fitted_band_says_so_once():
    from netsim.radio.channel import frequency_caveat

    assert frequency_caveat(RadioSection(model="al_hourani", frequency_ghz=2.0)) is None
    assert "fitted at 0.7–5.8 GHz" in frequency_caveat(RadioSection(model="al_hourani", frequency_ghz=73.0))
    assert frequency_caveat(RadioSection(model="tr36777_uma", frequency_ghz=3.5)) is None
    assert "below 6 GHz" in frequency_caveat(RadioSection(model="tr36777_umi", frequency_ghz=28.0))
    assert frequency_caveat(RadioSection()) is None  # nyu73 at its own 73 GHz
