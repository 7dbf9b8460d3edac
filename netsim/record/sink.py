"""Where records go: the :class:`Sink` protocol, an in-memory sink and a fan-out."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol

from netsim.record.records import Record


class Sink(Protocol):
    """Receives every record of a run, in simulation-time order."""

    def emit(self, record: Record) -> None: ...

    def epoch_done(self, time_ns: int) -> None:
        """Called after the last tick of each planning slot (a good moment to flush)."""
        ...

    def close(self) -> None: ...


class NullSink:
    """Discards every record (runs whose only product is the summary)."""

    def emit(self, record: Record) -> None:
        pass

    def epoch_done(self, time_ns: int) -> None:
        pass

    def close(self) -> None:
        pass


class MemorySink:
    """Keeps every record in a list (tests, small runs)."""

    def __init__(self) -> None:
        self.records: list[Record] = []

    def emit(self, record: Record) -> None:
        self.records.append(record)

    def epoch_done(self, time_ns: int) -> None:
        pass

    def close(self) -> None:
        pass

    def topic(self, name: str) -> list[Record]:
        return [r for r in self.records if r.topic == name]


class TeeSink:
    """Sends every record to several sinks, in order."""

    def __init__(self, sinks: Iterable[Sink]) -> None:
        self.sinks = list(sinks)

    def emit(self, record: Record) -> None:
        for s in self.sinks:
            s.emit(record)

    def epoch_done(self, time_ns: int) -> None:
        for s in self.sinks:
            s.epoch_done(time_ns)

    def close(self) -> None:
        for s in self.sinks:
            s.close()
