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


_depth = 0  # nesting of critical / shielded sections
_pending: int | None = None  # a signal held while in one
_stopping = False  # Interrupted was raised: later signals are held (the command is finishing up)


def _raise(signum: int, frame: FrameType | None) -> None:
    global _pending, _stopping
    if _depth > 0 or _stopping:  # never cut a write, nor the clean-up that follows a first signal
        _pending = signum
        return
    if _in_hook(frame):  # raised here it would be dropped too; the hook delivers one again
        return
    _stopping = True
    raise Interrupted(128 + signum)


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
    global _pending, _stopping
    _pending, _stopping = None, False


def install() -> None:
    """From now on SIGINT and SIGTERM raise :class:`Interrupted` (the CLI's first act)."""
    _reset()
    sys.unraisablehook = _unraisable
    for s in SIGNALS:
        signal.signal(s, _raise)


def ignore() -> None:
    """SIGINT and SIGTERM are ignored from now on (a command on its way out)."""
    for s in SIGNALS:
        signal.signal(s, signal.SIG_IGN)


@contextmanager
def interruptible() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` (handlers restored after)."""
    _reset()
    old = {s: signal.signal(s, _raise) for s in SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextmanager
def critical() -> Iterator[None]:
    """A section no signal cuts: one that arrives is raised as :class:`Interrupted` at its end."""
    global _depth, _pending, _stopping
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
    if _depth == 0 and _pending is not None and not _stopping:
        signum, _pending, _stopping = _pending, None, True
        raise Interrupted(128 + signum)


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
