"""The preload of the warm server that a sweep's local cluster forks its workers from.

A spawned Dask worker starts a fresh interpreter: it imports Dask, numpy, scipy and netsim and
then, at its first run, numba's typing registries and the cached kernels, about 2 s before it
does any work, in every worker of every sweep. With a warm server (``netsim/sweep/warm.py``
starts it) the workers are forked from one clean, single-threaded process that did all of that
once: a later cluster of the same Python process (a second sweep, a worker Dask restarts)
starts in a tenth of a second. The server is multiprocessing's forkserver, a fresh interpreter
with none of the command's threads, which is why a fork from it is safe where a fork from the
command (with Dask's threads running) is not.

This module does its work when the server imports it (``main`` below; the server is the only
process that imports it). It sits outside ``netsim.sweep``, whose package imports numpy: the
BLAS threads are set to one before numpy loads. The warm-up runs two 3-second simulations of
the default scenario, one with ``paper`` and one with ``exact``, with no log, so that the
kernels those runs use are loaded; it starts no thread (the compiled kernels split their work
over threads only for batches far larger than these runs make). A failure of it is ignored:
the workers then load what they need themselves, as spawned ones do.

The command starts the server with ``PYTHONSAFEPATH=1`` and ``PYTHONPATH`` set to its own
``sys.path`` (so that the server imports the very netsim the command runs, not one that the
current folder would shadow), and the variables it had before in ``NETSIM_WARM_ENV``: ``main``
puts them back first, so that nothing of the server's start reaches the processes it forks.
"""

from __future__ import annotations

import json
import os
import signal
import sys

# one run per worker process, one thread each, as the cluster's environment gives a spawned
# worker: set before numpy is imported here, and loaded with that setting for good
BLAS_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
MARK = "NETSIM_WARM_ENV"  # the caller's values of the variables it set to start the server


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


def restore_environment(saved: dict[str, str | None]) -> None:
    """Put back the variables the command set for the server's start (None: was unset)."""
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


def main() -> None:
    # a terminal's Ctrl-C is the command's to handle: the server ignores SIGINT from here on, as
    # its forked workers do from their first instant (see quiet.py). (One in the instants
    # before, as Python starts, is a "Fatal Python error" the server prints: a SIG_IGN it would
    # inherit must be set in the command, where another thread would then lose the Ctrl-C.)
    # A SIGTERM to the process group ends it, amid its warm-up too, as the stopped command
    # would (warm.py kills it).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        saved = json.loads(os.environ.pop(MARK, "{}"))
        saved = {str(k): (None if v is None else str(v)) for k, v in dict(saved).items()}
    except (ValueError, TypeError):
        saved = {}
    blas = {name: os.environ.get(name) for name in BLAS_THREADS}
    for name in BLAS_THREADS:
        os.environ[name] = "1"
    try:
        warm()
    except Exception:  # a speed-up only: the workers load what they need themselves
        pass
    finally:
        restore_environment({**blas, **saved})


def in_forkserver() -> bool:
    """Is this the forkserver starting? (It runs ``python -c`` with the server's ``main``.)"""
    fs = sys.modules.get("multiprocessing.forkserver")
    return fs is not None and sys.argv == ["-c"] and sys.modules["__main__"].__dict__.get("__file__") is None


if in_forkserver() and MARK in os.environ:  # netsim's server (warm.py sets MARK), no other
    main()
