"""The warm server a sweep's local cluster forks its workers from (``netsim/warmup.py``).

A sweep on a local cluster starts the server first, before it imports Dask, so that the server
warms up while the command does, and has Dask fork every worker from it
(``distributed.worker.multiprocessing-method = "forkserver"`` for the cluster's life). When the
sweep ends the server is stopped, and nothing of it is left in the Python process: within
:func:`warm_server` it is kept instead, for every sweep run there (a study script, the bench).

The server is multiprocessing's forkserver, which Python 3.11 starts as ``python -c`` with its
default ``sys.path``: the current folder first, so that a folder named ``netsim`` or a
``netsim.py`` there, or another checkout first on the caller's path, would give the workers
another netsim than the command's. It is started with ``PYTHONSAFEPATH=1`` and ``PYTHONPATH``
set to the caller's ``sys.path``, and the cluster's workers are checked to run the command's
netsim (else the sweep spawns its workers, as where there is no forkserver, ``-E`` or a path
that ``PYTHONPATH`` cannot carry). A forkserver the caller started before is left alone: the
workers are then spawned. A sweep stopped early kills the server, which may be amid its
warm-up (tens of seconds with a cold numba cache) and would outlive the command; a server
that dies while the cluster starts makes the sweep start it again with spawned workers. While
a cluster uses the server, multiprocessing's preload list is empty, so a server it starts
again after this one died (for a worker Dask restarts) imports nothing with its default path;
the last cluster on the server stops whichever server holds the slot (:func:`release`).
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Generator
from typing import Any

from netsim.warmup import MARK, restore_environment

MODULE = "netsim.warmup"
_lock = threading.Lock()
_ours: dict[str, Any] = {"pid": None, "previous": None, "held": 0, "users": 0}


def _forkserver() -> Any:
    """multiprocessing's process-wide forkserver, or None where the platform has none."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return None
    from multiprocessing import forkserver

    return forkserver._forkserver  # the one every "forkserver" context of the process forks from


def caller_path() -> list[str] | None:
    """The caller's ``sys.path`` as absolute entries (``""`` is the current folder), or None
    where ``PYTHONPATH`` cannot carry it to the server."""
    if sys.flags.ignore_environment:  # -E / -I: the server would ignore PYTHONPATH too
        return None
    path = [os.path.abspath(p) if p else os.getcwd() for p in sys.path]
    return None if any(os.pathsep in p for p in path) else path


@contextlib.contextmanager
def _server_environment(path: list[str]) -> Generator[None, None, None]:
    """The variables the server starts with; the server puts the caller's values back."""
    names = ("PYTHONSAFEPATH", "PYTHONPATH")
    saved = {name: os.environ.get(name) for name in (*names, MARK)}
    os.environ[MARK] = json.dumps({name: saved[name] for name in names})
    os.environ["PYTHONSAFEPATH"] = "1"
    os.environ["PYTHONPATH"] = os.pathsep.join(path)
    try:
        yield
    finally:
        restore_environment(saved)


def acquire() -> bool:
    """Netsim's warm server for one cluster, started or found running; False where the workers
    are to be spawned. After every True, :func:`release` once the cluster has closed."""
    fs, path = _forkserver(), caller_path()
    if fs is None or path is None:
        return False
    with _lock:
        if fs._forkserver_pid is not None and _ours["pid"] is None:
            return False  # the caller's own forkserver: not netsim's to change
        if _ours["pid"] is None:
            _ours["previous"] = fs._preload_modules
        fs._preload_modules = [MODULE]
        with _server_environment(path):
            fs.ensure_running()  # a no-op where it runs; again where it died
        _ours["pid"] = fs._forkserver_pid
        _ours["users"] += 1
        return True


def after_dask() -> None:
    """Once the server runs, and again after Dask's first use of the forkserver sets a preload
    list of its own: while netsim holds the process's forkserver the list is empty, so that a
    server multiprocessing starts again (this one having died) imports nothing with its default
    path, which puts the current folder first; its workers then import netsim with the caller's
    path, cold but right."""
    fs = _forkserver()
    if fs is not None and _ours["previous"] is not None:
        fs._preload_modules = []


def release(kill: bool = False) -> None:
    """One cluster done with the server: the last stops it, unless :func:`warm_server` keeps it
    (``kill``: the sweep was stopped, and the server may be amid its warm-up; with no other
    cluster on it, it is killed even then)."""
    with _lock:
        _ours["users"] -= 1
        last = not _ours["users"] and (kill or not _ours["held"])
    if last:
        stop_server(kill)


def stop_server(kill: bool = False) -> None:
    """Stop the process's forkserver if netsim holds it (its own, or the one multiprocessing
    started again for it), and give multiprocessing back the preload list it had before. The
    server exits when its pipe closes and the workers it forked are gone; one amid its warm-up
    (which it finishes first), or left after 2 s, is killed (at once with ``kill``)."""
    fs = _forkserver()
    if fs is None:
        return
    with _lock, fs._lock:
        if _ours["pid"] is None:
            return
        pid = fs._forkserver_pid
        if pid is not None:
            from multiprocessing import util

            if kill:
                _kill(pid)
            with contextlib.suppress(OSError, TypeError):
                os.close(fs._forkserver_alive_fd)
            deadline = time.monotonic() + 2.0
            while not _reaped(pid) and time.monotonic() < deadline:
                time.sleep(0.01)
            if not _reaped(pid):
                _kill(pid)
                with contextlib.suppress(ChildProcessError):
                    os.waitpid(pid, 0)
            address = fs._forkserver_address
            if address and not util.is_abstract_socket_namespace(address):
                with contextlib.suppress(OSError):
                    os.unlink(address)
            fs._forkserver_pid = fs._forkserver_alive_fd = fs._forkserver_address = None
            if hasattr(fs, "_forkserver_authkey"):  # Python 3.14
                fs._forkserver_authkey = None
        fs._preload_modules = _ours["previous"]
        _ours.update(pid=None, previous=None)


def _kill(pid: int) -> None:
    with contextlib.suppress(OSError):
        os.kill(pid, signal.SIGKILL)


def _reaped(pid: int) -> bool:
    try:
        return os.waitpid(pid, os.WNOHANG)[0] == pid
    except ChildProcessError:  # reaped already
        return True


@contextlib.contextmanager
def warm_server() -> Generator[None, None, None]:
    """Keep one warm server for every sweep on a local cluster run within this block: the first
    starts it, and the later ones start their workers in a tenth of a second. Within the block
    the process's forkserver is netsim's (a pool of the caller's own on ``forkserver`` would be
    forked from it too), and the workers have the environment the process had when the server
    started; it is stopped when the block ends."""
    with _lock:
        _ours["held"] += 1
    try:
        yield
    finally:
        with _lock:
            _ours["held"] -= 1
            last = not _ours["held"] and not _ours["users"]
        if last:
            stop_server()


def netsim_origin() -> str:
    """Where this process's netsim comes from (run in each worker: the command's?)."""
    import netsim

    return os.path.dirname(os.path.abspath(netsim.__file__))
