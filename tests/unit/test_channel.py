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


def test_link_budget_gains_by_hand():
    # 30 dBm + 10 dBi + 3 dBi − (69.8 + 20·log10(100)) − (−174 + 60 + 8) = 39.2 dB
    ch = Channel.from_config(RadioSection(rx_gain_dbi=3.0))
    assert float(ch.mean_snr_db(100.0, True)) == pytest.approx(30 + 10 + 3 - 109.8 + 106, abs=1e-12)
    assert float(ch.mean_snr_db(100.0, True, 2.5)) == pytest.approx(39.2 - 2.5, abs=1e-12)


def test_power_gain_from_given_normals_by_hand():
    from netsim.radio.channel import power_gain

    # K = 2: |√(2/3) + √(1/3)·√½·x0|² + |√(1/3)·√½·x1|²; Rayleigh: ½(x0² + x1²)
    x = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 2.0]])
    los = np.array([True, True, False])
    a, d = np.sqrt(2 / 3), np.sqrt(1 / 3) * np.sqrt(0.5)
    want = [(a + d) ** 2, a**2 + d**2, 0.5 * (1 + 4)]
    assert power_gain(los, 2.0, x) == pytest.approx(want, rel=1e-12)
    assert want[0] == pytest.approx(1.5)  # (√(2/3) + √(1/6))² = 3/2


@pytest.mark.parametrize("k", [0.5, 2.0, 6.0])
def test_rician_cdf_against_its_density(k):
    """F(x) = ∫₀ˣ (K+1)e^{−K} e^{−(K+1)t} I₀(2√(K(K+1)t)) dt, by quadrature (an independent
    oracle for the noncentral-χ² form the code uses)."""
    from scipy import integrate, special

    from netsim.radio.channel import gain_cdf

    def pdf(t):
        return (k + 1) * np.exp(-k - (k + 1) * t) * special.i0(2 * np.sqrt(k * (k + 1) * t))

    for x in (0.1, 0.7, 2.0):
        want = integrate.quad(pdf, 0, x, epsabs=1e-13)[0]
        assert float(gain_cdf(x, True, k)) == pytest.approx(want, rel=1e-8)
    assert float(gain_cdf(0.7, False, k)) == pytest.approx(1 - np.exp(-0.7), rel=1e-12)


def test_outage_closed_form():
    # R = B: the rate needs SNR·|g|² ≥ 2¹ − 1 = 1; at 0 dB mean SNR on Rayleigh, P = 1 − e^{−1}
    from netsim.radio.channel import outage_probability

    assert float(outage_probability(0.0, False, 1e6, 1e6, 2.0)) == pytest.approx(1 - np.exp(-1), rel=1e-12)
    # 3 dB (×1.995) and R = 2B: threshold (2² − 1)/10^0.3
    p = float(outage_probability(3.0, False, 2e6, 1e6, 2.0))
    assert p == pytest.approx(1 - np.exp(-3 / 10**0.3), rel=1e-12)


def test_the_channel_draws_its_gain_with_its_own_k():
    from netsim.radio.channel import power_gain

    x = np.array([[1.0, 0.0], [0.3, -0.4]])
    los = np.array([True, False])
    ch = Channel.from_config(RadioSection(rician_k=2.0))
    assert ch.gain(los, x) == pytest.approx(power_gain(los, 2.0, x), rel=1e-15)
    assert float(ch.gain(los, x)[0]) == pytest.approx(1.5, rel=1e-12)  # by hand, above
