"""The exception hierarchy of netsim.

Every error a user can cause derives from :class:`NetsimError`; the CLI turns
it into one line and exit code 2.
"""

from __future__ import annotations

MAX_ECHO = 300  # characters of a user's text that an error message repeats


def printable(text: str, limit: int = MAX_ECHO) -> str:
    """``text`` safe for one terminal line: control characters (newlines, ANSI escapes) shown
    as escapes, and at most ``limit`` characters (a multi-megabyte value is not echoed back)."""
    safe = "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)
    return safe if len(safe) <= limit else f"{safe[:limit]}… ({len(text):,} characters)"


class NetsimError(Exception):
    """Base class of every error netsim raises on purpose."""


class OutputError(NetsimError):
    """An output (log, table, plot) cannot be written."""


class ConfigError(NetsimError):
    """A scenario (or override) is malformed, out of range or impossible.

    Parameters
    ----------
    key:
        Dotted key path of the offending value (``"uavs.antennas"``), or
        ``None`` when the error is not about one key (a TOML syntax error).
    message:
        What is wrong, with the bad value.
    source:
        The file the value came from, filled in by the loader.
    """

    MAX_LISTED = 20  # more errors than this are counted, not listed

    def __init__(
        self,
        key: str | None,
        message: str,
        source: str | None = None,
        more: tuple[tuple[str | None, str], ...] = (),
    ) -> None:
        self.key = key
        self.message = message
        self.source = source
        self.more = more  # further (key, message) pairs of the same file, each its own line
        super().__init__(self.one_line())

    def _line(self, key: str | None, message: str) -> str:
        return ": ".join(printable(p) for p in (self.source, key, message) if p)

    def one_line(self) -> str:
        """The first error's line, then one line for each further error (up to a cap)."""
        lines = [self._line(self.key, self.message)]
        lines += [self._line(k, m) for k, m in self.more[: self.MAX_LISTED - 1]]
        if len(self.more) >= self.MAX_LISTED:
            lines.append(self._line(None, f"and {len(self.more) - self.MAX_LISTED + 1} more error(s)"))
        return "\n".join(lines)

    def with_source(self, source: str) -> ConfigError:
        return ConfigError(self.key, self.message, source, self.more)
