"""replay: turns a netsim MCAP log into a Rerun recording (a timeline of the run).

This package reads logs through ``netsim.log`` and is the only place that
imports ``rerun``. ``save_rrd`` writes a recording with its default blueprint;
``replay_command`` is the body of ``netsim replay``.
"""

from replay.app import replay_command
from replay.convert import blueprint, save_rrd, write_recording

__all__ = ["blueprint", "replay_command", "save_rrd", "write_recording"]
