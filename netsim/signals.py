"""SIGINT / SIGTERM as an exception, so that a command can finish its output and exit 130 / 143.

A signal never lands in the middle of a write: code that must not be cut (a log record, the
close of a file) runs under :func:`critical` (the signal is held and raised when the section
ends) or :func:`shielded` (held, and only reported afterwards), so a file is always whole.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived; ``code`` is the conventional exit code (128 + signal)."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


REDELIVER_S = 10.0  # an Interrupted nobody acknowledged by then is delivered again
_depth = 0  # nesting of critical / shielded sections
_pending: int | None = None  # a signal held while in one
_stopping = False  # Interrupted was raised: later signals are held (the command is finishing up)
_raised: int | None = None  # the code of an Interrupted raised and not yet acknowledged


def _raise(signum: int, frame: FrameType | None) -> None:
    global _pending, _stopping
    if _depth > 0 or _stopping:  # never cut a write, nor the clean-up that follows a first signal
        _pending = signum
        return
    if _in_hook(frame):  # raised here it would be dropped too; the hook delivers one again
        return
    raise _interrupt(signum)


def _interrupt(signum: int) -> Interrupted:
    """The Interrupted to raise for ``signum``: later signals held, the watchdog armed, and the
    interruption on record until the command acknowledges it."""
    global _stopping, _raised
    _stopping = True
    _raised = 128 + signum
    _watchdog.arm(signum)
    return Interrupted(128 + signum)


class _Watchdog:
    """Delivers a signal again when the :class:`Interrupted` it raised was swallowed: C code
    that clears a pending exception (an error path that calls ``PyErr_Clear``) would leave the
    command running on with every later signal held, a Ctrl-C that does nothing. A command
    that catches its Interrupted calls :func:`acknowledge`; leaving :func:`interruptible`
    counts too. One thread, started once: a thread is never started from a signal handler
    (that could deadlock on the threading module's own locks)."""

    def __init__(self) -> None:
        self.armed = threading.Event()
        self.done = threading.Event()
        self.signum = 0
        self.again = False  # the signal in flight is its own: not a new interruption
        self.thread: threading.Thread | None = None

    def start(self) -> None:
        if self.thread is None:
            self.thread = threading.Thread(target=self._run, name="netsim-signal-watchdog", daemon=True)
            self.thread.start()

    def arm(self, signum: int) -> None:
        if self.again:  # the one delivery again: once per interruption
            self.again = False
            return
        self.signum = signum
        self.done.clear()
        self.armed.set()

    def disarm(self) -> None:
        self.done.set()

    def _run(self) -> None:
        global _stopping
        while True:
            self.armed.wait()
            self.armed.clear()
            if self.done.wait(REDELIVER_S) or self.armed.is_set():
                continue  # acknowledged, or a new interruption: its own wait
            # still held, and still ours to raise (not after the command's scope ended)
            if _stopping and signal.getsignal(self.signum) is _raise:
                self.again = True
                _stopping = False  # the held state it left behind: let the signal raise again
                os.kill(os.getpid(), self.signum)


_watchdog = _Watchdog()


def acknowledge() -> None:
    """The command has caught its :class:`Interrupted` and is finishing up: the signal need
    not be delivered again."""
    global _raised
    _raised = None
    _watchdog.disarm()


def settle() -> None:
    """A clean-up that may outlast :data:`REDELIVER_S` (a cluster's close) begins: no signal is
    delivered again during it. Unlike :func:`acknowledge` it does not say an Interrupted was
    seen: one that C code swallowed before it still sets the exit code (:func:`unacknowledged`)."""
    _watchdog.disarm()


def unacknowledged() -> Interrupted | None:
    """The interruption raised since :func:`install` that was swallowed (not acknowledged, and
    not seen leaving an :func:`interruptible` block) and not yet delivered again, or None."""
    return None if _raised is None else Interrupted(_raised)


def _unraisable(info: sys.UnraisableHookArgs) -> None:
    """Python drops an exception raised in a ``__del__`` or a weakref callback (printing
    "Exception ignored"): a signal that lands in one (llvmlite's ``__del__`` runs during numba's
    compilation) would be lost with the command half-stopped. Deliver it again instead, a
    moment later, so it is raised where it can be."""
    global _stopping
    if isinstance(info.exc_value, Interrupted):
        _stopping = False
        # from another thread, a moment later: a signal sent from here would be handled here,
        # inside this hook, and dropped again
        again = threading.Timer(0.02, os.kill, (os.getpid(), info.exc_value.code - 128))
        again.daemon = True
        again.start()
        return
    _default_unraisable(info)


_default_unraisable = sys.unraisablehook


def _in_hook(frame: FrameType | None) -> bool:
    """True when the signal landed inside :func:`_unraisable` (or what it calls): an exception
    raised there is dropped by Python ("Exception ignored in sys.unraisablehook"), and the
    command would run on with every later signal held. Seen as a hammered Ctrl-C exiting 0."""
    while frame is not None:
        if frame.f_code is _unraisable.__code__:
            return True
        frame = frame.f_back
    return False


def interruption(exc: BaseException) -> Interrupted | None:
    """The :class:`Interrupted` an exception stands for, if any: a signal that lands while a
    compiled (numba) function runs comes back as a ``SystemError`` ("returned a result with an
    exception set") caused by it, and SimPy re-raises that as a new one caused by the first."""
    seen: set[int] = set()
    todo: list[BaseException | None] = [exc]
    while todo:
        e = todo.pop()
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, Interrupted):
            return e
        todo += [e.__cause__, e.__context__]
    return None


def _reset() -> None:
    global _pending, _stopping, _raised
    if not _holding:  # a signal held since the CLI's import stays held (see install)
        _pending = None
    _stopping, _raised = False, None
    _watchdog.again = False
    _watchdog.disarm()


def _unblock() -> set[int]:
    """Let SIGINT and SIGTERM through to this thread; returns the signals blocked before.

    A process inherits its parent's mask of blocked signals across exec, and a handler does
    not unblock its signal: a command started with them blocked (seen under a test runner
    whose worker had them blocked) ran to its end through a SIGTERM and exited 0."""
    if not hasattr(signal, "pthread_sigmask"):
        return set()
    return {int(s) for s in signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)}


_holding = False  # install(hold=True) holds signals until release()


def install(hold: bool = False) -> None:
    """From now on SIGINT and SIGTERM raise :class:`Interrupted` (the CLI's first act). With
    ``hold`` they are held instead, until :func:`release`: the CLI module's own imports run
    before any code that could catch an Interrupted (one raised there was a traceback). A
    signal held so far stays held. A process that multiprocessing started (a Dask worker
    spawned from the console script imports the CLI module as its ``__mp_main__``) is left
    alone: no one there would ever release the hold, and it must die of its SIGTERM."""
    global _depth, _holding, _pending
    if hold and _a_child():
        return
    if hold and not _holding:  # a fresh hold: nothing of an earlier command's is pending
        _pending = None
        _depth += 1
        _holding = True
    _reset()
    _watchdog.start()
    sys.unraisablehook = _unraisable
    for s in SIGNALS:
        signal.signal(s, _raise)
    _unblock()


def _a_child() -> bool:
    """Is this process one that multiprocessing started? (Its children import it first.)"""
    mp = sys.modules.get("multiprocessing")
    return mp is not None and mp.parent_process() is not None


def release() -> None:
    """End the hold of ``install(hold=True)``: a signal that came meanwhile is raised now."""
    global _depth, _holding
    if not _holding:
        return
    _holding = False
    _depth -= 1
    _raise_held()


def _raise_held() -> None:
    """Raise the signal held in a section that has just ended, if it was the outermost."""
    global _pending
    if _depth == 0 and _pending is not None and not _stopping:
        signum, _pending = _pending, None
        raise _interrupt(signum)


def ignore() -> None:
    """SIGINT and SIGTERM are ignored from now on (a command on its way out)."""
    _watchdog.disarm()
    for s in SIGNALS:
        signal.signal(s, signal.SIG_IGN)


@contextmanager
def interruptible() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` (handlers restored after).

    An Interrupted swallowed (C code that clears the error) and not yet delivered again by the
    watchdog is raised where the block begins, if it was swallowed before, and where it ends,
    if in it: a command must not finish with exit 0 after a signal told it to stop. One that
    leaves the block as an exception is out in the open, its catcher's to handle."""
    global _raised
    before = unacknowledged()
    if before is not None:
        raise before
    release()  # a hold since the CLI's import ends where a scope begins (its signal raised here)
    _reset()
    _watchdog.start()
    old = {s: signal.signal(s, _raise) for s in SIGNALS}
    blocked = _unblock() & {int(s) for s in SIGNALS}
    try:
        yield
    except BaseException as exc:
        if interruption(exc) is not None:
            _raised = None
        raise
    finally:
        _watchdog.disarm()  # an Interrupted that leaves the block was not swallowed
        for s, h in old.items():
            signal.signal(s, h)
        if blocked:  # as it was: blocked again (a signal that came meanwhile has been raised)
            signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
    swallowed = unacknowledged()
    if swallowed is not None:
        raise swallowed


@contextmanager
def critical() -> Iterator[None]:
    """A section no signal cuts: one that arrives is raised as :class:`Interrupted` at its end."""
    global _depth
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
    _raise_held()


class Held:
    """What :func:`shielded` held: ``code`` is 128 + the signal, or 0 if none came."""

    code = 0


@contextmanager
def shielded() -> Iterator[Held]:
    """Like :func:`critical`, but a signal is only recorded in the yielded :class:`Held`
    (for closing a file while already stopping: the second Ctrl-C must not cut the close)."""
    global _depth, _pending
    held = Held()
    _depth += 1
    try:
        yield held
    finally:
        _depth -= 1
        if _depth == 0 and _pending is not None:
            held.code, _pending = 128 + _pending, None
