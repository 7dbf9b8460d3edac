"""Air-to-ground mmWave channel: path loss, shadowing, fading, link budget, rate, outage.

Conventions (``docs/model.md``):

- Path loss, eq. (1): PL = α + 10β·log10(d) [dB], d the 3-D distance in m
  (clamped at 1 m, the reference distance of α).
- Link budget, eq. (2): P_rx = P_tx + G_tx + G_rx − PL − ξ [dBm], ξ ~ N(0, σ²) dB
  shadowing when enabled (σ is Table I's σ0).
- Noise: N = −174 + 10·log10(B) + NF [dBm] (thermal noise at 290 K).
- Rate, eq. (3): T = B·log2(1 + SNR·|g|²), B the per-user OFDMA bandwidth.
- Fading normalised E|g|² = 1: Rician with factor K on LoS links, Rayleigh on NLoS.
  2(K+1)|g|² ~ χ'²(2, 2K); Rayleigh |g|² ~ Exp(1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netsim.config.schema import RadioSection

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

THERMAL_NOISE_DBM_HZ = -174.0


@dataclass(frozen=True)
class Channel:
    """The link budget of a scenario, as plain numbers (picklable, immutable)."""

    tx_power_dbm: float
    tx_gain_dbi: float
    rx_gain_dbi: float
    bandwidth_hz: float
    noise_figure_db: float
    rician_k: float
    shadowing: bool
    los_alpha_db: float
    los_beta: float
    los_sigma_db: float
    nlos_alpha_db: float
    nlos_beta: float
    nlos_sigma_db: float

    @classmethod
    def from_config(cls, r: RadioSection) -> Channel:
        return cls(
            r.tx_power_dbm,
            r.tx_gain_dbi,
            r.rx_gain_dbi,
            r.bandwidth_hz,
            r.noise_figure_db,
            r.rician_k,
            r.shadowing,
            r.los.alpha_db,
            r.los.beta,
            r.los.sigma_db,
            r.nlos.alpha_db,
            r.nlos.beta,
            r.nlos.sigma_db,
        )

    @property
    def noise_dbm(self) -> float:
        return noise_power_dbm(self.bandwidth_hz, self.noise_figure_db)

    def path_loss_db(self, d_m: ArrayLike, los: ArrayLike) -> FloatArray:
        los_b = np.asarray(los, dtype=bool)
        alpha = np.where(los_b, self.los_alpha_db, self.nlos_alpha_db)
        beta = np.where(los_b, self.los_beta, self.nlos_beta)
        return path_loss_db(d_m, alpha, beta)

    def mean_snr_db(self, d_m: ArrayLike, los: ArrayLike, shadow_db: ArrayLike = 0.0) -> FloatArray:
        """Mean-channel SNR (|g|² = 1) [dB] at 3-D distance ``d_m``."""
        prx = self.tx_power_dbm + self.tx_gain_dbi + self.rx_gain_dbi - self.path_loss_db(d_m, los)
        return np.asarray(prx - np.asarray(shadow_db, dtype=np.float64) - self.noise_dbm)

    def shadowing_db(self, los: BoolArray, z: ArrayLike) -> FloatArray:
        """Log-normal shadowing ξ = σ·z [dB] per link from standard normals ``z``
        (σ of the link's LoS state); zeros when shadowing is off."""
        z = np.asarray(z, dtype=np.float64)
        if not self.shadowing:
            return np.zeros(len(z))
        return np.asarray(np.where(los, self.los_sigma_db, self.nlos_sigma_db) * z)

    def gain(self, los: BoolArray, x: FloatArray) -> FloatArray:
        """|g|² per link, E|g|² = 1, from two standard normals per link ``x`` (n, 2):
        Rician(K) where ``los``, Rayleigh elsewhere (:func:`power_gain`)."""
        return power_gain(np.asarray(los, dtype=bool), self.rician_k, x)

    def rate_bps(self, snr_db: ArrayLike, gain: ArrayLike = 1.0) -> FloatArray:
        return rate_bps(self.bandwidth_hz, snr_db, gain)

    def outage(self, snr_db: ArrayLike, los: ArrayLike, rate_req_bps: float) -> FloatArray:
        return outage_probability(snr_db, los, rate_req_bps, self.bandwidth_hz, self.rician_k)


def path_loss_db(d_m: ArrayLike, alpha_db: ArrayLike, beta: ArrayLike) -> FloatArray:
    """Path loss, eq. (1): PL = α + 10β·log10(d) [dB], d in m (clamped at 1 m)."""
    d = np.maximum(np.asarray(d_m, dtype=np.float64), 1.0)
    return np.asarray(np.asarray(alpha_db) + 10.0 * np.asarray(beta) * np.log10(d))


def noise_power_dbm(bandwidth_hz: float, noise_figure_db: float) -> float:
    """Thermal noise over B: N = −174 + 10·log10(B) + NF [dBm]."""
    return THERMAL_NOISE_DBM_HZ + 10.0 * float(np.log10(bandwidth_hz)) + noise_figure_db


def rate_bps(bandwidth_hz: float, snr_db: ArrayLike, gain: ArrayLike = 1.0) -> FloatArray:
    """Shannon rate, eq. (3): T = B·log2(1 + SNR·|g|²) [bit/s]."""
    snr = np.power(10.0, np.asarray(snr_db, dtype=np.float64) / 10.0)
    return np.asarray(bandwidth_hz * np.log2(1.0 + snr * np.asarray(gain)))


def power_gain(los: BoolArray, k: float, x: FloatArray) -> FloatArray:
    """|g|² with unit mean from two standard normals per link, ``x`` of shape (n, 2).

    g = √(K/(K+1))·e^{jφ} + √(1/(K+1))·CN(0, 1) on LoS (φ is irrelevant to |g|),
    g = CN(0, 1) on NLoS. The same two normals serve either state, so a link's
    fading draw does not depend on its LoS state, only its law does.
    """
    h = np.asarray(x, dtype=np.float64) * np.sqrt(0.5)
    k_eff = np.where(los, k, 0.0)
    los_amp = np.sqrt(k_eff / (k_eff + 1.0))
    diff = np.sqrt(1.0 / (k_eff + 1.0))
    return np.asarray((los_amp + diff * h[:, 0]) ** 2 + (diff * h[:, 1]) ** 2)


def sample_power_gain(los: BoolArray, k: float, rng: np.random.Generator) -> FloatArray:
    """|g|² samples from a classic generator (:func:`power_gain` of fresh normals)."""
    return power_gain(los, k, rng.standard_normal((len(los), 2)))


def gain_cdf(x: ArrayLike, los: ArrayLike, k: float) -> FloatArray:
    """P(|g|² ≤ x): noncentral χ² for Rician (via 2(K+1)|g|²), exponential for Rayleigh."""
    from scipy import stats  # imported here: scipy.stats costs ~0.4 s at start-up

    x = np.asarray(x, dtype=np.float64)
    los_b = np.broadcast_to(np.asarray(los, dtype=bool), x.shape)
    rice = stats.ncx2.cdf(2.0 * (k + 1.0) * x, df=2, nc=2.0 * k) if k > 0 else 1.0 - np.exp(-x)
    return np.asarray(np.where(los_b, rice, 1.0 - np.exp(-np.maximum(x, 0.0))))


def snr_needed(rate_req_bps: float, bandwidth_hz: float) -> float:
    """2^{R_req/B} − 1: the SNR (linear) at which B·log2(1 + SNR) reaches R_req."""
    return float(2.0 ** (rate_req_bps / bandwidth_hz) - 1.0)


def outage_probability(
    snr_db: ArrayLike, los: ArrayLike, rate_req_bps: float, bandwidth_hz: float, k: float
) -> FloatArray:
    """Exact P(rate < R_req) = F_{|g|²}((2^{R_req/B} − 1) / SNR̄), SNR̄ = ``snr_db``."""
    snr = np.power(10.0, np.asarray(snr_db, dtype=np.float64) / 10.0)
    threshold = snr_needed(rate_req_bps, bandwidth_hz) / snr
    return gain_cdf(threshold, los, k)
