"""Path loss, link budget, noise, rate and outage at known points (docs/model.md §6-7)."""

import math

import numpy as np
import pytest

from netsim.config.schema import RadioSection
from netsim.radio import Channel, noise_power_dbm, path_loss_db, rate_bps

CH = Channel.from_config(RadioSection(shadowing=False))


def test_path_loss_eq1_at_known_distances():
    assert path_loss_db(1.0, 69.8, 2.0) == pytest.approx(69.8)
    assert path_loss_db(10.0, 69.8, 2.0) == pytest.approx(89.8)
    assert path_loss_db(100.0, 82.7, 2.69) == pytest.approx(82.7 + 53.8)
    # below the 1 m reference distance the loss is clamped
    assert path_loss_db(0.1, 69.8, 2.0) == pytest.approx(69.8)


def test_noise_power_one_mhz_nf8():
    assert noise_power_dbm(1e6, 8.0) == pytest.approx(-106.0)
    assert noise_power_dbm(100e6, 7.0) == pytest.approx(-174 + 80 + 7)


def test_worst_los_point_meets_10_mbps():
    # h = 150 m, 46 m horizontal: d = 156.9 m gives 10.73 Mbit/s (docs/model.md §6)
    d = math.hypot(150, 46)
    snr = CH.mean_snr_db(d, True)
    assert snr == pytest.approx(30 + 10 - (69.8 + 20 * math.log10(d)) + 106)
    assert CH.rate_bps(snr) / 1e6 == pytest.approx(10.73, abs=0.01)


def test_best_nlos_point_misses_10_mbps():
    snr = CH.mean_snr_db(20.5, False)
    assert CH.rate_bps(snr) / 1e6 == pytest.approx(9.31, abs=0.01)


def test_rate_formula():
    assert rate_bps(1e6, 0.0) == pytest.approx(1e6)  # SNR 1 -> log2(2)
    assert rate_bps(2e6, 10 * math.log10(3), 1.0) == pytest.approx(4e6)
    assert rate_bps(1e6, 30.0, 0.0) == 0.0


def test_exact_outage_at_reference_points():
    edge_low = CH.mean_snr_db(math.hypot(20.5, 46), True)
    edge_high = CH.mean_snr_db(math.hypot(150, 46), True)
    nlos = CH.mean_snr_db(20.5, False)
    assert CH.outage(edge_low, True, 10e6) == pytest.approx(0.027, abs=0.001)
    assert CH.outage(edge_high, True, 10e6) == pytest.approx(0.357, abs=0.001)
    assert CH.outage(nlos, False, 10e6) == pytest.approx(0.80, abs=0.005)


def test_shadowing_off_is_zero_and_on_has_class_sigma():
    los = np.array([True, True, False, False])
    z = np.array([1.0, -0.5, 2.0, -1.0])
    assert np.all(CH.shadowing_db(los, z) == 0)
    on = Channel.from_config(RadioSection(shadowing=True))
    # ξ = σ·z with Table I's σ: 3.1 dB on LoS links, 8.7 dB on NLoS links
    assert on.shadowing_db(los, z) == pytest.approx([3.1, -1.55, 17.4, -8.7])
