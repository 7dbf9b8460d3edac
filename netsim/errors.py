"""The exception hierarchy of netsim.

Every error a user can cause derives from :class:`NetsimError`; the CLI turns
it into one line and exit code 2.
"""

from __future__ import annotations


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

    def __init__(self, key: str | None, message: str, source: str | None = None) -> None:
        self.key = key
        self.message = message
        self.source = source
        super().__init__(self.one_line())

    def one_line(self) -> str:
        parts = [p for p in (self.source, self.key) if p]
        return ": ".join([*parts, self.message])

    def with_source(self, source: str) -> ConfigError:
        return ConfigError(self.key, self.message, source)
