"""The preload of the forkserver that a sweep's local cluster forks its workers from.

A spawned Dask worker starts a fresh interpreter: it imports Dask, numpy, scipy and netsim and
then, at its first run, numba's typing registries and the cached kernels, about 2 s before it
does any work, in every worker of every sweep. With ``forkserver`` the workers are forked from
one clean, single-threaded server process that did all of that once, when the command's first
cluster started: a later cluster in the same process (a second sweep, a worker Dask restarts)
starts in a tenth of a second. The server is started from a fresh interpreter, with none of
the command's threads, which is why a fork from it is safe where a fork from the command (with
Dask's threads running) is not.

This module does its work when the forkserver imports it (``main`` below; the server is the
only process that imports it). It sits outside ``netsim.sweep``, whose package imports numpy:
the server sets the BLAS threads to one before numpy loads. The warm-up runs two 3-second
simulations of the default scenario, one with ``paper`` and one with ``exact``, with no log,
so that the kernels those runs use are loaded; it starts no thread (the compiled kernels split
their work over threads only for batches far larger than these runs make). A failure of it is
ignored: the workers then load what they need themselves, as spawned ones do.
"""

from __future__ import annotations

import os
import signal
import sys

# one run per worker process, one thread each, as the cluster's environment gives a spawned
# worker: set before numpy is imported here (the server starts before Dask sets them)
BLAS_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def warm() -> None:
    """Import what a worker's runs need, and load the kernels of two tiny runs."""
    import distributed.nanny  # a worker's own modules
    import distributed.worker  # noqa: F401

    from netsim.config.loader import validate_mapping
    from netsim.engine import Simulation, build_world
    from netsim.record import NullSink
    from netsim.record.mcap_sink import McapSink  # noqa: F401
    from netsim.sweep import quiet, runner  # noqa: F401

    for kind in ("paper", "exact"):
        sc = validate_mapping(
            {"scenario": {"duration_s": 3.0, "warmup_s": 0.0}, "planner": {"kind": kind}}, "warm-up"
        )
        Simulation(build_world(sc), NullSink()).run()


def main() -> None:
    for name in BLAS_THREADS:
        os.environ[name] = "1"
    # the server keeps the handler its preload leaves for SIGINT, and gives it to every worker
    # it forks: a terminal's Ctrl-C is the command's to handle (see quiet.py)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        warm()
    except Exception:  # a speed-up only: the workers load what they need themselves
        pass


def in_forkserver() -> bool:
    """Is this the forkserver starting? (It runs ``python -c`` with the server's ``main``.)"""
    fs = sys.modules.get("multiprocessing.forkserver")
    return fs is not None and sys.argv == ["-c"] and sys.modules["__main__"].__dict__.get("__file__") is None


if in_forkserver():
    main()
