"""Reading a netsim MCAP log back: messages, records and columnar tables, from the log alone.

The reader streams the file once (``mcap.stream_reader.StreamReader``), taking
every chunk whole or not at all, with chunk CRCs checked. A file cut short by a
killed run, or damaged part-way, is read up to its last complete chunk with a
warning; a file that is not a netsim log at all is a :class:`LogFormatError`
(one line, exit code 2 at the CLI).
"""

from __future__ import annotations

import json
import logging
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import IO, Any, cast

import numpy as np
import orjson
import zstandard
from mcap.exceptions import McapError
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from netsim.config.loader import validate_mapping
from netsim.config.schema import Scenario
from netsim.errors import NetsimError, printable
from netsim.record.records import ALL_RECORDS, EMBB_STATE, URLLC_STATES, Record

log = logging.getLogger(__name__)

# What damage to a file (a cut, flipped bits) can raise while it is parsed; ValueError covers
# orjson's and UTF-8 decoding errors, EOFError a stream that ends inside a record.
DAMAGE = (McapError, CRCValidationError, struct.error, zstandard.ZstdError, ValueError, EOFError)
READS = ("7",)  # the log formats this reader reads (netsim.record.mcap_sink.LOG_FORMAT)
RECORD_LIMIT = 1 << 30  # no single record of ours comes near 1 GiB; a larger length is corruption
# A chunk's declared uncompressed size is allocated before it is decompressed: it must stay
# within RATIO_LIMIT × its compressed size (+ 1 MiB) and within RECORD_LIMIT. netsim's chunks
# compress 4–6× (JSON of floats); a zstd "bomb" of zeros compresses ~30,000×.
RATIO_LIMIT = 64
_BY_TOPIC: dict[str, type[Record]] = {cls.topic: cls for cls in ALL_RECORDS}


class LogFormatError(NetsimError):
    """A file is missing, unreadable, or not a netsim log."""


@dataclass
class RunLog:
    """A netsim log in memory: metadata, the scenario, and every message by topic."""

    path: Path
    metadata: dict[str, str]
    scenario: Scenario
    attachments: dict[str, bytes]
    messages: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    order: list[tuple[str, dict[str, Any]]] = field(default_factory=list)  # file order
    truncated: bool = False
    problem: str = ""

    @property
    def seed(self) -> int:
        return int(self.metadata["seed"])

    @property
    def planner(self) -> str:
        return self.metadata["planner"]

    def records(self) -> Iterator[Record]:
        """Every message as its typed record, in the order the engine emitted them."""
        for topic, msg in self.order:
            cls = _BY_TOPIC.get(topic)
            if cls is not None:
                yield to_record(cls, msg)

    def table(self, topic: str) -> dict[str, np.ndarray]:
        """A topic as columns. Array fields are flattened to one row per entity per message,
        with ``time_s`` repeated; scalar fields give one row per message."""
        msgs = self.messages.get(topic, [])
        if not msgs:
            return {}
        keys = [k for k in msgs[0] if k != "time_ns"]
        arrays = [k for k in keys if isinstance(msgs[0][k], list)]
        out: dict[str, np.ndarray] = {}
        if arrays:
            lengths = np.array([len(m[arrays[0]]) for m in msgs])
            out["time_s"] = np.repeat(np.array([m["time_ns"] for m in msgs]) / 1e9, lengths)
            for k in arrays:
                flat = [v for m in msgs for v in m[k]]
                out[k] = (
                    np.array(flat, dtype=object) if flat and isinstance(flat[0], list) else np.array(flat)
                )
            for k in keys:
                if k not in arrays:
                    out[k] = np.repeat(np.array([m[k] for m in msgs]), lengths)
        else:
            out["time_s"] = np.array([m["time_ns"] for m in msgs]) / 1e9
            for k in keys:
                out[k] = np.array([m[k] for m in msgs])
        return out


_KINDS = {"FloatArray": "f", "IntArray": "i", "BoolArray": "b", "tuple[str, ...]": "U"}
_ID_RANGES = {  # (topic, field) -> the ids' range: users or UAVs, and whether -1 (none) is allowed
    ("/ue/state", "id"): ("users", False),
    ("/uav/state", "id"): ("uavs", False),
    ("/link/state", "ue"): ("users", False),
    ("/link/state", "uav"): ("uavs", False),
    ("/association", "ue"): ("users", False),
    ("/association", "uav"): ("uavs", True),
    ("/plan", "uav"): ("uavs", False),
    ("/uav/event", "uav"): ("uavs", False),
    ("/link/candidates", "ue"): ("users", False),
    ("/link/candidates", "uav"): ("uavs", False),
}
_WORDS = {  # (topic, field) -> the only strings netsim writes there
    ("/ue/state", "kind"): frozenset({"urllc", "embb"}),
    ("/ue/state", "outage"): frozenset({*URLLC_STATES, EMBB_STATE}),
    ("/uav/state", "mode"): frozenset({"air", "returning", "landed", "lost", "outbound"}),
    ("/uav/event", "event"): frozenset({"return", "land", "takeoff", "on_station", "depleted"}),
}


def _array_kind(v: Any, kind: str) -> bool:
    """A JSON list whose items are all of one kind: numbers ("f"), integers, booleans, strings."""
    try:
        a = np.asarray(v)
    except (ValueError, TypeError, OverflowError):
        return False
    if a.ndim != 1:  # nested lists ([[]] too) are not an array of numbers
        return False
    if a.size == 0:
        return True
    if kind == "f":
        return a.dtype.kind in "if"
    return a.dtype.kind == kind


def _pairs(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(q, list) and len(q) == 2 and _array_kind(q, "f") for q in v)


def _message_problem(topic: str, cls: type[Record], msg: Any, counts: dict[str, int]) -> str | None:
    """What is wrong with one decoded message, or None: types, equal lengths, ids in range."""
    if not isinstance(msg, dict):
        return "not an object"
    t = msg.get("time_ns")
    if type(t) is not int or t < 0:
        return "time_ns: not a non-negative integer"
    extra = sorted(set(msg) - {f.name for f in fields(cls)})
    if extra:  # netsim writes exactly its schema's fields
        return f"a field the schema does not have ({printable(extra[0], 40)!r})"
    lengths: set[int] = set()
    for f in fields(cls):
        if f.name == "time_ns":
            continue
        v, ann = msg.get(f.name), str(f.type)
        if ann == "int":
            ok = type(v) is int and v >= 0
        elif ann == "float":
            ok = type(v) in (int, float)
        elif f.name == "boxes":
            ok = isinstance(v, list) and all(
                isinstance(r, list) and len(r) == 6 and all(x is None or type(x) in (int, float) for x in r)
                for r in v
            )
        elif ann in _KINDS:
            ok = isinstance(v, list) and _array_kind(v, _KINDS[ann])
        elif ann == "tuple[tuple[int, ...], ...]":
            ok = isinstance(v, list) and all(isinstance(x, list) and _array_kind(x, "i") for x in v)
        elif ann == "tuple[tuple[FloatArray, ...], ...]":
            ok = isinstance(v, list) and all(
                isinstance(x, list) and all(_pairs(r) and len(r) >= 3 for r in x) for x in v
            )
        elif ann in ("tuple[FloatArray, ...]",):
            ok = isinstance(v, list) and all(_pairs(x) for x in v)
            if ok and f.name == "footprints":  # each a polygon: at least 3 corners
                ok = all(len(x) >= 3 for x in cast(list[Any], v))
        else:  # a field type this check does not know: a programming error
            raise TypeError(f"no payload check for {cls.__name__}.{f.name}: {ann}")
        if not ok:
            return f"{f.name}: not the type its schema says"
        if isinstance(v, list):
            lengths.add(len(v))
        words = _WORDS.get((topic, f.name))
        if words is not None and isinstance(v, list):
            odd = next((x for x in v if x not in words), None)
            if odd is not None:
                return f"{f.name}: {printable(str(odd), 40)!r} is none of {', '.join(sorted(words))}"
        rng = _ID_RANGES.get((topic, f.name))
        if rng is not None and v:
            a = np.asarray(v, dtype=np.int64)
            lo = -1 if rng[1] else 0
            if a.min() < lo or a.max() >= counts[rng[0]]:
                return f"{f.name}: an id outside 0..{counts[rng[0]] - 1} ({rng[0]} of the scenario)"
    if len(lengths) > 1:
        return f"arrays of different lengths ({', '.join(map(str, sorted(lengths)))})"
    return None


def _check_payloads(messages: dict[str, list[Any]], scenario: Scenario) -> str | None:
    """The first malformed message of a known topic, as 'topic message i: what', or None."""
    counts = {"users": scenario.users.count, "uavs": scenario.uavs.count}
    for topic, msgs in messages.items():
        cls = _BY_TOPIC.get(topic)
        if cls is None:
            continue
        for i, msg in enumerate(msgs):
            problem = _message_problem(topic, cls, msg, counts)
            if problem:
                return f"{topic} message {i}: {problem}"
    return None


def to_record(cls: type[Record], msg: dict[str, Any]) -> Record:
    """Rebuild a typed record from its decoded JSON (lists become numpy arrays)."""
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        v = msg[f.name]
        ann = str(f.type)
        if f.name == "boxes":  # JSON has no infinity: null is an infinitely tall building
            rows = [[np.inf if x is None else x for x in row] for row in v]
            kwargs[f.name] = np.array(rows, dtype=np.float64).reshape(-1, 6)
        elif ann == "FloatArray":
            kwargs[f.name] = np.array(v, dtype=np.float64)
        elif ann == "IntArray":
            kwargs[f.name] = np.array(v, dtype=np.int64)
        elif ann == "BoolArray":
            kwargs[f.name] = np.array(v, dtype=bool)
        elif ann == "tuple[str, ...]":
            kwargs[f.name] = tuple(v)
        elif ann == "tuple[tuple[int, ...], ...]":
            kwargs[f.name] = tuple(tuple(x) for x in v)
        elif ann == "tuple[FloatArray, ...]":
            kwargs[f.name] = tuple(np.array(x, dtype=np.float64).reshape(-1, 2) for x in v)
        elif ann == "tuple[tuple[FloatArray, ...], ...]":
            kwargs[f.name] = tuple(tuple(np.array(r, dtype=np.float64).reshape(-1, 2) for r in x) for x in v)
        else:
            kwargs[f.name] = v
    return cls(**kwargs)


class _Capped:
    """A binary file whose reads never ask for more than what is left of it: a corrupt length
    inside a record (an attachment's, a string's) then reads short instead of making Python
    allocate the length it claims. (Not an ``io.RawIOBase``: mcap would wrap that in a
    ``BufferedReader``, whose ``read(n)`` allocates n bytes first.)"""

    def __init__(self, f: Any, size: int) -> None:
        self._f, self._left = f, size

    def read(self, n: int | None = -1) -> bytes:
        data = self._f.read(self._left if n is None or n < 0 else min(n, self._left))
        self._left -= len(data)
        return bytes(data)


class ChunkTooLarge(McapError):
    """A chunk declares more uncompressed bytes than netsim ever writes: damage or a bomb."""


def _check_chunk(chunk: Chunk) -> None:
    declared, packed = chunk.uncompressed_size, len(chunk.data)
    bound = min(RECORD_LIMIT, RATIO_LIMIT * packed + (1 << 20))
    if declared > bound:
        raise ChunkTooLarge(
            f"a chunk declares {declared} bytes from {packed} compressed, over netsim's bound of "
            f"{bound} ({RATIO_LIMIT}x + 1 MiB)"
        )
    if chunk.compression == "zstd":
        # zstandard allocates what the frame itself declares, whatever the chunk says: a flipped
        # bit in the frame's header can ask for exabytes (a MemoryError, not a damaged log)
        framed = zstandard.frame_content_size(chunk.data)  # −1: not declared; ZstdError: no frame
        if framed != -1 and framed != declared:
            raise ChunkTooLarge(f"a chunk's zstd frame declares {framed} bytes, the chunk {declared}")


def open_log(path: str | Path) -> RunLog:
    """Read a netsim log. Raises :class:`LogFormatError` when it cannot be one."""
    p = Path(path)
    if p.is_dir():
        raise LogFormatError(f"{p}: is a directory, not a log")
    if p.exists() and not p.is_file():  # a device or a FIFO: endless, or a reader that waits
        raise LogFormatError(f"{p}: is not a regular file (a device, a FIFO or a socket)")
    try:
        f = open(p, "rb")
    except FileNotFoundError:
        raise LogFormatError(f"{p}: no such file") from None
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read: {exc.strerror}") from None
    with f:
        return _read(p, f)


def _read(p: Path, f: Any) -> RunLog:
    header: Header | None = None
    metadata: dict[str, str] | None = None
    attachments: dict[str, bytes] = {}
    channels: dict[int, str] = {}
    messages: dict[str, list[dict[str, Any]]] = {}
    order: list[tuple[str, dict[str, Any]]] = []
    truncated, problem = False, ""

    def keep(topic: str, msg: dict[str, Any]) -> None:
        messages.setdefault(topic, []).append(msg)
        order.append((topic, msg))

    def take(rec: Any) -> None:
        nonlocal header, metadata
        if isinstance(rec, Header):
            header = rec
        elif isinstance(rec, Metadata) and rec.name == "netsim":
            metadata = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            attachments[rec.name] = bytes(rec.data)
        elif isinstance(rec, Channel):
            channels[rec.id] = rec.topic
        elif isinstance(rec, Message):
            topic = channels.get(rec.channel_id)
            if topic in _BY_TOPIC:
                keep(topic, orjson.loads(rec.data))

    try:
        # no record, and no field in one, can be longer than the file: a corrupt length never
        # makes us allocate more
        size = os.fstat(f.fileno()).st_size
        reader = StreamReader(
            cast(IO[bytes], _Capped(f, size)),
            emit_chunks=True,
            validate_crcs=True,
            record_size_limit=min(RECORD_LIMIT, size),
        )
        for rec in reader.records:
            if isinstance(rec, Chunk):
                _check_chunk(rec)
                inner = breakup_chunk(rec, validate_crc=True)  # whole chunk or nothing
                decoded = []
                for r in inner:
                    if isinstance(r, Channel):
                        channels[r.id] = r.topic
                    elif isinstance(r, Message) and channels.get(r.channel_id) in _BY_TOPIC:
                        decoded.append((channels[r.channel_id], orjson.loads(r.data)))
                for topic, msg in decoded:
                    keep(topic, msg)
            else:
                take(rec)
    except DAMAGE as exc:
        # A cut or a flipped bit surfaces as one of these (mcap's EndOfFile and CRC errors,
        # struct.error, zstandard.ZstdError, JSON and UTF-8 errors); all mean the same thing
        # here: what was read before it is whole, the rest is lost. Any other exception is a
        # bug of netsim's and propagates.
        truncated, problem = True, (f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__)[:200]
    if header is None:
        raise LogFormatError(f"{p}: not an MCAP file")
    if header.profile != "netsim" or metadata is None:
        raise LogFormatError(f"{p}: an MCAP file, but not a netsim log (profile {header.profile!r})")
    for key in ("version", "seed", "planner", "scenario"):
        if key not in metadata:
            raise LogFormatError(f"{p}: netsim metadata lacks {key!r}")
    if not metadata["seed"].isdigit():
        seed = printable(metadata["seed"], 40)
        raise LogFormatError(f"{p}: netsim metadata: seed {seed!r} is not a number")
    fmt = metadata.get("log_format", "1")
    if fmt not in READS:
        raise LogFormatError(
            f"{p}: log format {fmt} (written by netsim {metadata['version']}); this netsim reads "
            f"format {', '.join(READS)}: rerun the scenario to read it with this version"
        )
    try:
        scenario = validate_mapping(json.loads(metadata["scenario"]), f"{p} (metadata)")
    except (NetsimError, json.JSONDecodeError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LogFormatError(f"{p}: the scenario in the metadata is not valid ({first})") from None
    for topic, msgs in messages.items():
        cls = _BY_TOPIC.get(topic)
        head: Any = msgs[0] if msgs else None  # not an object: the payload check below says so
        missing: list[str] = (
            [f.name for f in fields(cls) if f.name not in head] if cls and isinstance(head, dict) else []
        )
        if missing:
            raise LogFormatError(
                f"{p}: {topic} lacks {', '.join(missing)}: a log of netsim {metadata['version']} "
                "in an older format; rerun the scenario to read it with this version"
            )
    bad = _check_payloads(messages, scenario)
    if bad:
        raise LogFormatError(f"{p}: {bad}: not a log netsim wrote (tampered or damaged inside a valid chunk)")
    if truncated:
        n = sum(len(v) for v in messages.values())
        log.warning("%s: incomplete log (%s), read %d messages up to its last whole chunk", p, problem, n)
    return RunLog(p, metadata, scenario, attachments, messages, order, truncated, problem)
