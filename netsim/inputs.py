"""Reading an input file within a budget: regular files only, and never more than a cap.

A device (``/dev/zero``, ``/dev/urandom``), a FIFO or a socket given where a file is expected
would be read without end or block forever; a huge file would be read whole before any check.
:func:`read_capped` refuses both in one line, before reading. The budgets
(``docs/reliability.md``) are far above any real input.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

SCENARIO_LIMIT = 1 << 20  # a scenario or sweep TOML file: 1 MiB
CITY_LIMIT = 256 << 20  # a GeoJSON city: 256 MiB


class InputError(Exception):
    """The file cannot be an input: the message says why, without the file's name."""


def read_capped(path: str | Path, limit: int) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes; :class:`InputError` or
    ``OSError`` (no such file, no permission) otherwise."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # opening a FIFO does not wait for a writer
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise InputError("is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise InputError("is not a regular file (a device, a FIFO or a socket)")
        if st.st_size > limit:
            raise InputError(f"is {st.st_size:,} bytes, over the {limit:,}-byte limit for this input")
        chunks, size = [], 0
        while size <= limit:
            block = os.read(fd, min(1 << 20, limit + 1 - size))
            if not block:
                break
            chunks.append(block)
            size += len(block)
        if size > limit:  # it grew while we read
            raise InputError(f"is over the {limit:,}-byte limit for this input")
        return b"".join(chunks)
    finally:
        os.close(fd)
