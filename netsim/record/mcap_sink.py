"""The MCAP sink: every record as one JSON message (with a jsonschema) per topic per tick.

Layout: zstd-compressed chunks, ``log_time = publish_time = `` simulation time
in ns, a chunk closed after every planning epoch so that a killed run loses
at most one epoch. A metadata record ``netsim`` holds the version, the seed,
the planner and the resolved scenario as JSON; the original TOML is attached.
"""

from __future__ import annotations

import json
import queue
import threading
import weakref
from dataclasses import fields
from pathlib import Path
from typing import IO, Any

import mcap.writer
import numpy as np
import orjson
import zstandard
from mcap.writer import CompressionType, Writer

from netsim import __version__
from netsim.outputs import AtomicFile
from netsim.record import foxglove
from netsim.record.foxglove import SceneBuilder
from netsim.record.records import ALL_RECORDS, Record
from netsim.signals import critical

PROFILE = "netsim"
# The log format's version: bumped whenever a topic gains, loses or changes a field.
# 1: netsim before common random numbers (no metadata key); 2: /link/state has shadowing_db
# and fading_db, summaries leave out scenario.warmup_s; 3: /association has intent, /plan
# has planned_users, /metrics has min_uav_distance_m and served_bound; 4: /uav/state has
# power_w and energy_j; 5: /uav/state has battery_fraction and mode, a /uav/event topic;
# 6: /ue/state has outage, a /link/candidates topic, the Foxglove scene; 7: /world/buildings
# has holes; 8: the Foxglove users are a point cloud, /foxglove/users.
LOG_FORMAT = "8"
ZSTD_LEVEL = 1


class _Zstd:
    """What mcap's writer calls to compress a chunk (``zstandard.compress``, always at zstd's
    default level 3, with no option to choose) at :data:`ZSTD_LEVEL` instead. On a tick of the
    megacity (3.4 MB of JSON) level 1 took 10 ms and level 3 31 ms, for 1.24 and 1.28 MB: the
    log's compression ran three times as long for nothing. A compressor per call: the writers
    of several sinks may run at once, and a compressor is not to be shared between threads."""

    @staticmethod
    def compress(data: bytes) -> bytes:
        return zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(data)


# for the whole process: any mcap writer in it (a test's, say) writes level 1 too, which any
# reader reads as before
if getattr(mcap.writer, "zstandard", None) is zstandard:  # mcap's internals as 1.2-1.6 have them
    mcap.writer.zstandard = _Zstd  # type: ignore[assignment]

_ITEM = {
    "FloatArray": {"type": "number"},
    "IntArray": {"type": "integer"},
    "BoolArray": {"type": "boolean"},
    "tuple[str, ...]": {"type": "string"},
}


def _field_schema(name: str, ann: str) -> dict[str, Any]:
    if name == "boxes":
        row = {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 6, "maxItems": 6}
        return {
            "type": "array",
            "items": row,
            "description": "xmin, ymin, zmin, xmax, ymax, zmax [m]; null = +inf",
        }
    if ann in _ITEM:
        return {"type": "array", "items": _ITEM[ann]}
    if ann == "tuple[tuple[int, ...], ...]":
        return {"type": "array", "items": {"type": "array", "items": {"type": "integer"}}}
    pair = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
    if ann == "tuple[FloatArray, ...]":  # per item, a list of [x, y] points
        return {"type": "array", "items": {"type": "array", "items": pair}}
    if ann == "tuple[tuple[FloatArray, ...], ...]":  # per item, a list of rings of [x, y] points
        return {"type": "array", "items": {"type": "array", "items": {"type": "array", "items": pair}}}
    if ann == "int":
        return {"type": "integer"}
    if ann == "float":
        return {"type": "number"}
    raise TypeError(f"no JSON schema for field {name}: {ann}")  # a programming error


def json_schema(cls: type[Record]) -> dict[str, Any]:
    """The jsonschema of a record class's messages."""
    props = {f.name: _field_schema(f.name, str(f.type)) for f in fields(cls)}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": cls.__name__,
        "type": "object",
        "properties": props,
        "required": list(props),
    }


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot encode {type(obj).__name__}")


def encode(record: Record) -> bytes:
    """One record as compact JSON (numpy arrays natively, via orjson).

    orjson calls ``_default`` (Python) for what it cannot encode itself, e.g. a strided array;
    a signal landing there raises :class:`~netsim.signals.Interrupted` inside that call, and
    orjson reports it as a TypeError caused by it: it is re-raised as itself, so that SIGINT and
    SIGTERM still finish the log and exit 130 / 143."""
    try:
        return orjson.dumps(record.as_dict(), default=_default, option=orjson.OPT_SERIALIZE_NUMPY)
    except TypeError as exc:
        cause = exc.__cause__
        if isinstance(cause, BaseException) and not isinstance(cause, Exception):
            raise cause from None
        raise


def scenario_inputs(loaded: Any) -> list[Path]:
    """The files a scenario reads: itself, its city file and its mobility trace."""
    sc = loaded.config
    found = [Path(loaded.source)]
    if sc.buildings.kind == "file" and sc.buildings.file:
        found.append(Path(sc.buildings.file))
    if sc.users.mobility == "trace" and sc.users.trace.file:
        found.append(Path(sc.users.trace.file))
    return found


_FLUSH, _STOP = object(), object()
IN_FLIGHT = 8  # messages handed to the writing thread and not yet written, at most


class _Failure:
    """What the writing thread hit, for the command's thread to raise."""

    error: BaseException | None = None


def _drain(q: queue.Queue[Any], writer: Writer, failure: _Failure) -> None:
    """The writing thread: the queue's messages into the writer, in order, until told to stop;
    each item is marked done (an epoch's end waits for its flush)."""
    while True:
        item = q.get()
        try:
            if item is _STOP:
                return
            if failure.error is not None:
                continue  # the file is lost: keep draining, so that nobody waits on a full queue
            if item is _FLUSH:
                writer.flush()
            else:
                writer.add_message(item[0], log_time=item[1], publish_time=item[1], data=item[2])
        except BaseException as exc:  # raised in the command's thread by the next write
            failure.error = exc
        finally:
            q.task_done()


def _stop(q: queue.Queue[Any], thread: threading.Thread) -> None:
    """Let the thread write what it was handed, then end it: at the close, at an abandon, or
    for a sink nobody closed, when it is collected or the interpreter exits."""
    q.put(_STOP)
    if threading.current_thread() is not thread:
        thread.join()


class McapSink:
    """Writes records to an MCAP file. Use :meth:`open`; call :meth:`close` to finish it.

    The log is written as ``NAME.partial`` and renamed to its name by :meth:`close`
    (:class:`netsim.outputs.AtomicFile`); records and the close are never cut by a signal.

    The messages are encoded here and written by a thread of the sink's own, in order (the
    same bytes as writing them in place): the chunks' compression and checksums, which let
    other threads run, overlap the simulation. At most :data:`IN_FLIGHT` messages wait, and
    the end of each epoch waits for its flush, so that a killed run keeps every finished
    slot as before; an error of the thread's (a full disk) is raised by the next write, the
    epoch's end or the close.
    """

    def __init__(self, stream: IO[bytes], path: Path, atomic: AtomicFile | None = None) -> None:
        self.path = path
        self.atomic = atomic
        self.stream = stream
        self.writer = Writer(stream, compression=CompressionType.ZSTD)
        self.writer.start(profile=PROFILE, library=f"netsim {__version__}")
        self.channels: dict[str, int] = {}
        for cls in ALL_RECORDS:
            schema_id = self.writer.register_schema(
                name=f"netsim.{cls.__name__}",
                encoding="jsonschema",
                data=json.dumps(json_schema(cls)).encode(),
            )
            self.channels[cls.topic] = self.writer.register_channel(
                topic=cls.topic, message_encoding="json", schema_id=schema_id
            )
        self.messages = 0
        self.closed = False
        self.scene: SceneBuilder | None = None
        self._queue: queue.Queue[Any] = queue.Queue(IN_FLIGHT)
        self._failure = _Failure()
        self._stop: weakref.finalize[Any, Any] | None = None  # ends the thread, once

    def _hand(self, item: Any) -> None:
        if self.closed:
            raise RuntimeError(f"{self.path}: the log is closed")
        if self._failure.error is not None:
            raise self._failure.error
        if self._stop is None:
            args = (self._queue, self.writer, self._failure)
            thread = threading.Thread(target=_drain, args=args, name="netsim-log", daemon=True)
            thread.start()
            self._stop = weakref.finalize(self, _stop, self._queue, thread)
        self._queue.put(item)

    def add_scene(self, scene: SceneBuilder) -> None:
        """Also write the run as a Foxglove 3-D scene (netsim.record.foxglove)."""
        for name, topics in (
            (foxglove.SCHEMA_NAME, (foxglove.BUILDINGS_TOPIC, foxglove.SCENE_TOPIC)),
            (foxglove.CLOUD_SCHEMA_NAME, (foxglove.USERS_TOPIC,)),
        ):
            schema = json.dumps(foxglove.message_schema(name)).encode()
            schema_id = self.writer.register_schema(name=name, encoding="jsonschema", data=schema)
            for topic in topics:
                self.channels[topic] = self.writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=schema_id
                )
        self.scene = scene

    @classmethod
    def open(cls, path: Path, loaded: Any, force: bool = False) -> McapSink:
        """Create the partial file (and its folder) now, so an unwritable path, an input given
        as the output or an existing log fails before the run."""
        atomic = AtomicFile(path, scenario_inputs(loaded), force=force, what="log")
        sink = cls(atomic.stream, path, atomic)
        sc = loaded.config
        if sc.log.foxglove:
            sink.add_scene(SceneBuilder(sc.uavs.coverage_radius_m, cap_m=2.0 * sc.uavs.altitude_m))
        sink.writer.add_metadata(
            "netsim",
            {
                "version": __version__,
                "log_format": LOG_FORMAT,
                "seed": str(sc.scenario.seed),
                "planner": sc.planner.kind,
                "scenario": sc.model_dump_json(),
                "source": loaded.source,
                "overrides": json.dumps(list(loaded.overrides)),
            },
        )
        sink.writer.add_attachment(
            create_time=0,
            log_time=0,
            name=Path(loaded.source).name,
            media_type="application/toml",
            data=loaded.text.encode(),
        )
        return sink

    @property
    def partial(self) -> Path | None:
        """Where the log is while it is written (None once it is in place, or if not atomic)."""
        return None if self.atomic is None or self.atomic.committed else self.atomic.partial

    def emit(self, record: Record) -> None:
        self._write(record.topic, record.time_ns, encode(record))
        for topic, message in self.scene.take(record) if self.scene is not None else ():
            self._write(topic, record.time_ns, orjson.dumps(message))

    def _write(self, topic: str, time_ns: int, data: bytes) -> None:
        with critical():
            self._hand((self.channels[topic], time_ns, data))
            self.messages += 1

    def epoch_done(self, time_ns: int) -> None:
        with critical():
            self._hand(_FLUSH)
            self._queue.join()  # the slot is in the file now, as when written in place
            if self._failure.error is not None:
                raise self._failure.error

    def abandon(self) -> None:
        """Stop writing without finishing the file (its run failed): the writing thread ends
        and the partial file is closed where it is."""
        if self.closed:
            return
        self.closed = True
        if self._stop is not None:
            self._stop()
        self.stream.close()

    def close(self) -> None:
        """Finish the file (summary, footer) and move it into place; a signal that arrives
        meanwhile is raised once the file is whole."""
        if self.closed:
            return
        with critical():
            self.closed = True
            if self._stop is not None:
                self._stop()
            if self._failure.error is not None:
                raise self._failure.error
            self.writer.finish()
            if self.atomic is not None:
                self.atomic.commit()
            else:
                self.stream.close()
