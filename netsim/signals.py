"""SIGINT / SIGTERM as an exception, so that a command can finish its output and exit 130 / 143."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived; ``code`` is the conventional exit code (128 + signal)."""

    def __init__(self, code: int) -> None:
        super().__init__(code)
        self.code = code


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(128 + signum)


@contextmanager
def interruptible() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` (handlers restored after)."""
    old = {s: signal.signal(s, _raise) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
