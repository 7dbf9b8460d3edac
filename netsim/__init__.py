"""netsim: a discrete-event simulator of UAV-assisted mmWave networks.

Several UAVs (aerial base stations with ``l`` antennas each) re-plan their
positions every Δt seconds to serve mobile URLLC and eMBB ground users at
73 GHz. See ``docs/`` for the model, the scenario schema and the log format.
"""

from typing import Any

__all__ = ["__version__"]


def __getattr__(name: str) -> Any:
    """``__version__``, looked up when first asked for: importing the package stays light, so
    the CLI installs its signal handlers a moment after the interpreter starts (a Ctrl-C
    during the package metadata's lookup was a KeyboardInterrupt traceback)."""
    if name != "__version__":
        raise AttributeError(f"module 'netsim' has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    try:
        found = version("netsim")
    except PackageNotFoundError:  # running from a source tree without install
        found = "0.0.0+unknown"
    globals()["__version__"] = found
    return found
