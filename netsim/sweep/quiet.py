"""A Dask worker preload for the sweep's local cluster: the worker ignores SIGINT and dies of
SIGTERM (the default, whatever an import set), and its
compiled kernels use one thread (``NETSIM_THREADS=1``, unless set: the workers already take
the cores).

A terminal's Ctrl-C goes to the whole process group, the workers too; the command handles it
(it stops the cluster and keeps every finished row) and the workers die of the cluster's
SIGTERM. Without this each worker also raised the interrupt in its own loop and printed a
traceback, and warned of each run the closing cluster cancelled (those warnings are silenced
too: a cancelled run is the interrupt's doing, and its row is simply not written), and the
error with a traceback that a worker logs when its heartbeat finds the scheduler gone (the
command closing the cluster; seen once in about 20 interrupted sweeps). A worker forked from
the warm server (``warm.py``) ignores SIGINT from its first instant, as the server does; a
spawned one (where that server is not used) can still get a Ctrl-C in the second or so before
the preload runs (the worker importing).
"""

from __future__ import annotations

import logging
import os
import signal
from typing import Any


def closing_noise(record: logging.LogRecord) -> bool:
    """False for what a worker logs when the cluster closes under it: its heartbeat failing
    to reach the scheduler (the command, interrupted, has closed it)."""
    return not str(record.msg).startswith("Failed to communicate with scheduler during heartbeat")


def dask_setup(worker: Any) -> None:  # the preload hook Dask calls in each worker process
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the cluster's SIGTERM ends it at once
    os.environ.setdefault("NETSIM_THREADS", "1")
    from netsim import kernels  # already imported with this module's package: set it now

    kernels.set_threads()
    logging.getLogger("distributed.worker.state_machine").setLevel(logging.ERROR)
    logging.getLogger("distributed.worker").addFilter(closing_noise)
