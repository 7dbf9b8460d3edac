"""The mmWave air-to-ground channel: path loss, shadowing, fading, rate and outage."""

from netsim.radio.channel import (
    Channel,
    gain_cdf,
    noise_power_dbm,
    outage_probability,
    path_loss_db,
    rate_bps,
    sample_power_gain,
)

__all__ = [
    "Channel",
    "gain_cdf",
    "noise_power_dbm",
    "outage_probability",
    "path_loss_db",
    "rate_bps",
    "sample_power_gain",
]
