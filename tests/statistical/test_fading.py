"""Fading and outage against theory: large n, fixed seed, tolerances (never golden numbers)."""

import numpy as np
import pytest
from scipy import stats

from netsim.radio import gain_cdf, outage_probability, rate_bps, sample_power_gain

N = 200_000


@pytest.mark.parametrize("los", [True, False])
@pytest.mark.parametrize("k", [0.0, 2.0, 10.0])
def test_unit_mean_and_cdf(los, k, rng):
    g = sample_power_gain(np.full(N, los), k, rng)
    assert g.mean() == pytest.approx(1.0, abs=4 / np.sqrt(N) * g.std())
    ks = stats.kstest(g, lambda x: gain_cdf(x, los, k))
    assert ks.pvalue > 1e-3


def test_rician_k2_variance_matches_theory(rng):
    # Var|g|^2 = (1 + 2K) / (K + 1)^2 for unit-mean Rician power
    g = sample_power_gain(np.ones(N, bool), 2.0, rng)
    assert g.var() == pytest.approx(5 / 9, rel=0.03)


@pytest.mark.parametrize(("snr_db", "los"), [(32.3, True), (42.0, True), (28.0, False), (36.0, False)])
def test_outage_against_monte_carlo(snr_db, los, rng):
    g = sample_power_gain(np.full(N, los), 2.0, rng)
    mc = np.mean(rate_bps(1e6, snr_db, g) < 10e6)
    exact = float(outage_probability(snr_db, los, 10e6, 1e6, 2.0))
    se = np.sqrt(exact * (1 - exact) / N)
    assert abs(mc - exact) < 5 * se + 1e-4
