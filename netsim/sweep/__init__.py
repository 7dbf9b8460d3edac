"""Monte Carlo sweeps: grids of runs over seeds, serially or on Dask."""

from netsim.sweep.runner import run_sweep, run_task
from netsim.sweep.spec import Sweep, Task, load_sweep

__all__ = ["Sweep", "Task", "load_sweep", "run_sweep", "run_task"]
