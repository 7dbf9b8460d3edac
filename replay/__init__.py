"""replay: turns a netsim MCAP log into a Rerun recording (timeline of a run).

This package reads logs through ``netsim.log`` and is the only place that
imports ``rerun``; the converter itself lands with the replay issue.
"""

__all__: list[str] = []
