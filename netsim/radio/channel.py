"""Air-to-ground mmWave channel: path loss, shadowing, fading, link budget, rate, outage.

Conventions (``docs/model.md``):

- Path loss, eq. (1): PL = α + 10β·log10(d) [dB], d the 3-D distance in m
  (clamped at 1 m, the reference distance of α). Every model here is, at the fleet's one
  altitude, the largest of a few such terms per LoS state (:data:`MODELS`): ``nyu73`` one
  (Table I), ``al_hourani`` free space plus η, ``tr36777_uma`` / ``tr36777_umi`` TR 36.777
  Table B-2 with h_UT the UAV's altitude.
- Link budget, eq. (2): P_rx = P_tx + G_tx + G_rx − PL − ξ [dBm], ξ ~ N(0, σ²) dB
  shadowing when enabled (σ is Table I's σ0).
- Noise: N = −174 + 10·log10(B) + NF [dBm] (thermal noise at 290 K).
- Rate, eq. (3): T = B·log2(1 + SNR·|g|²), B the per-user OFDMA bandwidth.
- Fading normalised E|g|² = 1: Rician with factor K on LoS links, Rayleigh on NLoS.
  2(K+1)|g|² ~ χ'²(2, 2K); Rayleigh |g|² ~ Exp(1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from netsim.config.schema import RadioSection

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

THERMAL_NOISE_DBM_HZ = -174.0
SPEED_OF_LIGHT = 299_792_458.0  # m/s
MODELS = ("nyu73", "al_hourani", "tr36777_uma", "tr36777_umi")

# Al-Hourani, Kandeepan & Lardner, IEEE WCL 3(6), 2014, at 2 GHz: (a, b, η_LoS, η_NLoS [dB])
AL_HOURANI = {
    "suburban": (4.88, 0.43, 0.1, 21.0),
    "urban": (9.61, 0.16, 1.0, 20.0),
    "dense_urban": (12.08, 0.11, 1.6, 23.0),
    "high_rise_urban": (27.23, 0.08, 2.3, 34.0),
}
AL_HOURANI_GHZ = (0.7, 5.8)  # the frequencies the letter's ray-traced fits cover
TR36777_GHZ = 6.0  # TR 36.777 studies LTE bands: above this its aerial models are extrapolated

Terms = tuple[tuple[float, float], ...]  # (α [dB], β): PL = max over terms of α + 10β·log10(d)


def free_space_alpha_db(frequency_ghz: float) -> float:
    """α of free space: FSPL(d) = 20·log10(4π·f·d/c) = α + 20·log10(d) [dB], d in m."""
    return 20.0 * math.log10(4.0 * math.pi * frequency_ghz * 1e9 / SPEED_OF_LIGHT)


@dataclass(frozen=True)
class LosProbability:
    """A model's P_LoS: ``"al_hourani"`` (a, b) of the elevation in degrees, ``"tr36777"``
    (d1, p1) of the ground distance (1 within d1), ``"always"`` 1."""

    kind: str
    p: tuple[float, float] = (0.0, 0.0)

    def __call__(self, d2d_m: ArrayLike, dh_m: float) -> FloatArray:
        d2d = np.asarray(d2d_m, dtype=np.float64)
        if self.kind == "al_hourani":
            a, b = self.p
            theta = np.degrees(np.arctan2(dh_m, d2d))
            return np.asarray(1.0 / (1.0 + a * np.exp(-b * (theta - a))))
        if self.kind == "tr36777":
            d1, p1 = self.p
            far = np.maximum(d2d, d1)
            return np.asarray(np.where(d2d <= d1, 1.0, d1 / far + np.exp(-far / p1) * (1.0 - d1 / far)))
        return np.ones_like(d2d)


def model_terms(r: RadioSection, h_m: float) -> tuple[Terms, float, Terms, float, LosProbability | None]:
    """(LoS terms, σ_LoS, NLoS terms, σ_NLoS, P_LoS) of a radio section with the UAVs at
    ``h_m``: TR 36.777 Tables B-1 and B-2 read with h_UT the UAV's altitude (the aerial end
    of the link) and d the UAV–user distance."""
    f = r.frequency_ghz
    lg = math.log10
    if r.model == "nyu73":
        return (
            ((r.los.alpha_db, r.los.beta),),
            r.los.sigma_db,
            ((r.nlos.alpha_db, r.nlos.beta),),
            r.nlos.sigma_db,
            None,
        )
    if r.model == "al_hourani":
        c = r.al_hourani
        a, b, eta_los, eta_nlos = AL_HOURANI[c.environment]
        a, b = c.a if c.a is not None else a, c.b if c.b is not None else b
        eta_los = c.eta_los_db if c.eta_los_db is not None else eta_los
        eta_nlos = c.eta_nlos_db if c.eta_nlos_db is not None else eta_nlos
        fs = free_space_alpha_db(f)
        return (
            ((fs + eta_los, 2.0),),
            c.sigma_los_db,
            ((fs + eta_nlos, 2.0),),
            c.sigma_nlos_db,
            LosProbability("al_hourani", (a, b)),
        )
    if r.model == "tr36777_uma":
        los = ((28.0 + 20.0 * lg(f), 2.2),)
        nlos = ((-17.5 + 20.0 * lg(40.0 * math.pi * f / 3.0), (46.0 - 7.0 * lg(h_m)) / 10.0),)
        plos = (
            LosProbability("always")
            if h_m > 100.0
            else LosProbability("tr36777", (max(460.0 * lg(h_m) - 700.0, 18.0), 4300.0 * lg(h_m) - 3800.0))
        )
        return los, 4.64 * math.exp(-0.0066 * h_m), nlos, 6.0, plos
    if r.model == "tr36777_umi":
        umi: Terms = ((free_space_alpha_db(f), 2.0), (30.9 + 20.0 * lg(f), (22.25 - 0.5 * lg(h_m)) / 10.0))
        nlos_umi: Terms = (*umi, (32.4 + 20.0 * lg(f), (43.2 - 7.6 * lg(h_m)) / 10.0))
        plos = LosProbability("tr36777", (max(294.05 * lg(h_m) - 432.94, 18.0), 233.98 * lg(h_m) - 0.95))
        return umi, max(5.0 * math.exp(-0.01 * h_m), 2.0), nlos_umi, 8.0, plos
    raise ValueError(f"unknown radio model {r.model!r}")


def frequency_caveat(r: RadioSection) -> str | None:
    """A warning when a model is used outside the frequencies it was fitted at."""
    f = r.frequency_ghz
    lo, hi = AL_HOURANI_GHZ
    if r.model == "al_hourani" and not lo <= f <= hi:
        return (
            f"radio.model = 'al_hourani': its parameter sets were fitted at {lo:g}–{hi:g} GHz; at "
            f"{f:g} GHz only free space scales with f, the excess losses are carried over"
        )
    if r.model.startswith("tr36777") and f > TR36777_GHZ:
        return (
            f"radio.model = {r.model!r}: TR 36.777 studies LTE bands below {TR36777_GHZ:g} GHz; at "
            f"{f:g} GHz its fitted terms are extrapolated (only 20·log10(f) scales)"
        )
    return None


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
    los_terms: Terms
    los_sigma_db: float
    nlos_terms: Terms
    nlos_sigma_db: float
    model: str = "nyu73"
    los_probability: LosProbability | None = None

    @classmethod
    def from_config(cls, r: RadioSection, uav_altitude_m: float = 60.0) -> Channel:
        los, s_los, nlos, s_nlos, plos = model_terms(r, uav_altitude_m)
        return cls(
            r.tx_power_dbm,
            r.tx_gain_dbi,
            r.rx_gain_dbi,
            r.bandwidth_hz,
            r.noise_figure_db,
            r.rician_k,
            r.shadowing,
            los,
            s_los,
            nlos,
            s_nlos,
            r.model,
            plos,
        )

    @property
    def noise_dbm(self) -> float:
        return noise_power_dbm(self.bandwidth_hz, self.noise_figure_db)

    def path_loss_db(self, d_m: ArrayLike, los: ArrayLike) -> FloatArray:
        los_b = np.asarray(los, dtype=bool)
        if len(self.los_terms) == 1 and len(self.nlos_terms) == 1:  # one term per state
            (a_l, b_l), (a_n, b_n) = self.los_terms[0], self.nlos_terms[0]
            return path_loss_db(d_m, np.where(los_b, a_l, a_n), np.where(los_b, b_l, b_n))
        return np.asarray(
            np.where(los_b, terms_loss_db(d_m, self.los_terms), terms_loss_db(d_m, self.nlos_terms))
        )

    def los_range_m(self, pl_max_db: float) -> float:
        """The largest distance at which the LoS path loss is at most ``pl_max_db`` (each
        term rises with d, so the first term to reach it decides)."""
        return min(10.0 ** ((pl_max_db - a) / (10.0 * b)) for a, b in self.los_terms)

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


def terms_loss_db(d_m: ArrayLike, terms: Terms) -> FloatArray:
    """max over terms of α + 10β·log10(d) [dB], d in m (clamped at 1 m)."""
    out = path_loss_db(d_m, terms[0][0], terms[0][1])
    for a, b in terms[1:]:
        out = np.maximum(out, path_loss_db(d_m, a, b))
    return out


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
