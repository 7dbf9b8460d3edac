"""netsim: a discrete-event simulator of UAV-assisted mmWave networks.

Several UAVs (aerial base stations with ``l`` antennas each) re-plan their
positions every Δt seconds to serve mobile URLLC and eMBB ground users at
73 GHz. See ``docs/`` for the model, the scenario schema and the log format.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("netsim")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
