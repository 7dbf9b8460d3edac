"""Reading a netsim MCAP log back: messages, records and columnar tables, from the log alone.

The reader streams the file (``mcap.stream_reader.StreamReader``), taking every
chunk whole or not at all, with chunk CRCs checked. A file cut short by a killed
run, or damaged part-way, is read up to its last complete chunk with a warning; a
file that is not a netsim log at all is a :class:`LogFormatError` (one line, exit
code 2 at the CLI).

``open_log(path)`` reads every message into memory (``RunLog.messages``);
``open_log(path, stream=True)`` reads only the header and the metadata, and each
``RunLog.records``, ``stream`` or ``table`` call then reads the file again, one
chunk at a time, decoding only the topics asked for: memory is a chunk's plus
what the caller keeps (a megacity log of 1.8 GB is analysed in a few hundred MB).
Every message read is checked the same way in both modes.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import struct
from collections.abc import Collection, Iterator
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
# the log formats this reader reads (netsim.record.mcap_sink.LOG_FORMAT): 7 differs from 8 only
# in the Foxglove scene (the users as spheres in /foxglove/scene), which netsim does not read
READS = ("7", "8")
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
    """A netsim log: its metadata and scenario, and its messages by topic, read into memory
    at once (``open_log(path)``) or streamed from the file on each call (``stream=True``)."""

    path: Path
    metadata: dict[str, str]
    scenario: Scenario
    attachments: dict[str, bytes]
    truncated: bool = False
    problem: str = ""
    _messages: dict[str, list[dict[str, Any]]] | None = field(default=None, repr=False)
    _order: list[tuple[str, dict[str, Any]]] | None = field(default=None, repr=False)
    _warned: bool = field(default=False, repr=False)
    _identity: tuple[int, ...] = field(default=(), repr=False)  # the file's at open (a streamed log)

    @property
    def seed(self) -> int:
        return int(self.metadata["seed"])

    @property
    def planner(self) -> str:
        return self.metadata["planner"]

    @property
    def loaded(self) -> bool:
        """Whether every message is in memory (``messages``, ``order``)."""
        return self._messages is not None

    @property
    def messages(self) -> dict[str, list[dict[str, Any]]]:
        """Every message of a known topic, by topic, as decoded JSON (read into memory on
        first use; a streamed log then holds the whole of it)."""
        return self.load()._messages  # type: ignore[return-value]

    @property
    def order(self) -> list[tuple[str, dict[str, Any]]]:
        """Every message of a known topic as (topic, message), in file order."""
        return self.load()._order  # type: ignore[return-value]

    def load(self) -> RunLog:
        """Read every message into memory (once)."""
        if self._messages is None:
            messages: dict[str, list[dict[str, Any]]] = {}
            order: list[tuple[str, dict[str, Any]]] = []
            for topic, msg, _ in self._scan(None):
                messages.setdefault(topic, []).append(msg)
                order.append((topic, msg))
            self._messages, self._order = messages, order
        return self

    def with_messages(
        self, messages: dict[str, list[dict[str, Any]]], order: list[tuple[str, dict[str, Any]]] | None = None
    ) -> RunLog:
        """A copy of this log holding other messages (a filter's, a test's): ``messages`` by
        topic, which ``stream``, ``first`` and ``table`` of one topic read, and ``order``, the
        file order that ``records`` and ``stream`` of several topics follow (this log's by
        default)."""
        return dataclasses.replace(self, _messages=messages, _order=self.order if order is None else order)

    def stream(
        self, topics: Collection[str] | None = None, arrays: bool = False
    ) -> Iterator[tuple[str, dict[str, Any]]]:
        """(topic, message) of the given topics (all known ones by default), in file order.
        With ``arrays``, a streamed log's number, boolean and string lists come as the numpy
        arrays its check built (a log in memory gives its lists as they are)."""
        topics = _topic_set(topics)
        if arrays and self._order is None:
            return ((t, {**m, **a}) for t, m, a in self._scan(topics))
        if self._messages is not None and topics is not None and len(topics) == 1:
            (topic,) = topics
            return ((topic, m) for m in self._messages.get(topic, []))
        if self._order is not None:
            return ((t, m) for t, m in self._order if topics is None or t in topics)
        return ((t, m) for t, m, _ in self._scan(topics))

    def records(self, topics: Collection[str] | None = None) -> Iterator[Record]:
        """Every message (of the given topics) as its typed record, in the order the engine
        emitted them."""
        topics = _topic_set(topics)
        if self._order is not None:
            for topic, msg in self._order:
                if topics is None or topic in topics:
                    yield to_record(_BY_TOPIC[topic], msg)
            return
        for topic, msg, arrays in self._scan(topics):
            yield to_record(_BY_TOPIC[topic], msg, arrays)

    def first(self, topic: str) -> dict[str, Any] | None:
        """A topic's first message, or None (a streamed log reads only up to it)."""
        if self._messages is not None:
            msgs = self._messages.get(topic)
            return msgs[0] if msgs else None
        if topic not in _BY_TOPIC:  # never in the log: no need to read it through
            return None
        return next((m for _, m in self.stream((topic,))), None)

    def table(self, topic: str) -> dict[str, np.ndarray]:
        """A topic as columns. Array fields are flattened to one row per entity per message,
        with ``time_s`` repeated; scalar fields give one row per message. A streamed log
        builds the columns chunk by chunk, never holding the topic's messages."""
        cols: dict[str, list[Any]] = {}
        keys: list[str] = []
        arrays: list[str] = []
        nested: set[str] = set()
        times: list[int] = []
        lengths: list[int] = []
        for _, msg in self.stream((topic,)):
            if not keys:
                keys = [k for k in msg if k != "time_ns"]
                arrays = [k for k in keys if isinstance(msg[k], list)]
                cols = {k: [] for k in keys}
            times.append(msg["time_ns"])
            if arrays:
                lengths.append(len(msg[arrays[0]]))
                for k in arrays:
                    v = msg[k]
                    if not v:  # no rows (an empty array would change the column's dtype)
                        continue
                    if isinstance(v[0], list):  # lists of lists: an object column
                        nested.add(k)
                        cols[k].extend(v)
                    else:
                        cols[k].append(np.asarray(v))
            for k in keys:
                if k not in arrays:
                    cols[k].append(msg[k])
        if not times:
            return {}
        t = np.array(times) / 1e9
        out: dict[str, np.ndarray] = {}
        if arrays:
            n = np.array(lengths)
            out["time_s"] = np.repeat(t, n)
            for k in arrays:
                if k in nested:
                    col = np.empty(len(cols[k]), dtype=object)
                    col[:] = cols[k]
                    out[k] = col
                else:
                    out[k] = np.concatenate(cols[k]) if cols[k] else np.array([])
            for k in keys:
                if k not in arrays:
                    out[k] = np.repeat(np.array(cols[k]), n)
        else:
            out["time_s"] = t
            for k in keys:
                out[k] = np.array(cols[k])
        return out

    # -- reading ------------------------------------------------------------------------------
    def _scan(
        self, topics: Collection[str] | None
    ) -> Iterator[tuple[str, dict[str, Any], dict[str, np.ndarray]]]:
        """Stream the file: every message of the wanted topics, checked, with its arrays.

        Every message of netsim's topics is decoded and checked on every pass, whatever is
        asked for, so that a log reads the same (the same error, the same cut) whoever reads
        it; only the wanted ones are yielded (and built into records by the caller)."""
        p = self.path
        topics = _topic_set(topics)
        wanted = set(_BY_TOPIC) if topics is None else set(topics) & set(_BY_TOPIC)
        counts = {"users": self.scenario.users.count, "uavs": self.scenario.uavs.count}
        seen: dict[str, int] = {}
        last: dict[str, int] = {}  # each topic's latest time
        try:
            f = open(p, "rb")
        except OSError as exc:
            raise LogFormatError(f"{p}: cannot read: {exc.strerror}") from None
        truncated, problem = False, ""
        known = 0  # messages of netsim's topics in the whole chunks
        with f:
            if self._identity and _identity(f) != self._identity:
                raise LogFormatError(f"{p}: the file changed since it was opened (replaced or rewritten)")
            channels: dict[int, str] = {}
            try:
                for rec in _records(f):
                    if isinstance(rec, Chunk):
                        _check_chunk(rec)
                        decoded = []
                        for r in breakup_chunk(rec, validate_crc=True):  # whole chunk or nothing
                            if isinstance(r, Channel):
                                channels[r.id] = r.topic
                            elif isinstance(r, Message) and channels.get(r.channel_id) in _BY_TOPIC:
                                decoded.append((channels[r.channel_id], orjson.loads(r.data)))
                    elif isinstance(rec, Channel):
                        channels[rec.id] = rec.topic
                        continue
                    elif isinstance(rec, Message) and channels.get(rec.channel_id) in _BY_TOPIC:
                        decoded = [(channels[rec.channel_id], orjson.loads(rec.data))]
                    else:
                        continue
                    known += len(decoded)  # the chunk decoded whole
                    for topic, msg in decoded:
                        arrays: dict[str, np.ndarray] = {}
                        i = seen.get(topic, 0)
                        seen[topic] = i + 1
                        self._check(topic, i, msg, counts, arrays, last)
                        if topic in wanted:
                            yield topic, msg, arrays
            except DAMAGE as exc:
                # A cut or a flipped bit surfaces as one of these (mcap's EndOfFile and CRC
                # errors, struct.error, zstandard.ZstdError, JSON and UTF-8 errors); all mean
                # the same here: what was read before it is whole, the rest is lost. Any
                # other exception is a bug of netsim's and propagates.
                truncated, problem = True, _damage(exc)
        if truncated:
            self.truncated, self.problem = True, problem
            if not self._warned:
                self._warned = True
                log.warning(
                    "%s: incomplete log (%s), read %d messages up to its last whole chunk", p, problem, known
                )

    def _check(
        self,
        topic: str,
        i: int,
        msg: Any,
        counts: dict[str, int],
        arrays: dict[str, np.ndarray],
        last: dict[str, int],
    ) -> None:
        cls = _BY_TOPIC[topic]
        if i == 0 and isinstance(msg, dict):
            missing = [f.name for f in fields(cls) if f.name not in msg]
            if missing:
                raise LogFormatError(
                    f"{self.path}: {topic} lacks {', '.join(missing)}: a log of netsim "
                    f"{self.metadata['version']} in an older format; rerun the scenario to read it "
                    "with this version"
                )
        bad = _message_problem(topic, cls, msg, counts, arrays)
        if bad is None:
            t, before = msg["time_ns"], last.get(topic, -1)
            if t < before or (t == before and topic in _PER_TICK):
                bad = f"time_ns {t} does not follow the previous message's {before} (times only increase)"
            last[topic] = t
        if bad:
            raise LogFormatError(
                f"{self.path}: {topic} message {i}: {bad}: not a log netsim wrote (tampered or "
                "damaged inside a valid chunk)"
            )


def _topic_set(topics: Collection[str] | str | None) -> frozenset[str] | None:
    """Topics as a set; one topic given as a string is that topic (not its letters)."""
    if topics is None:
        return None
    return frozenset((topics,) if isinstance(topics, str) else topics)


def _damage(exc: BaseException) -> str:
    return (f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__)[:200]


_PER_TICK = ("/ue/state", "/uav/state", "/link/state", "/metrics")  # one message per tick
# topics with one row per entity, ids 0..n-1 in order: (topic, field) -> users or UAVs
_EVERY = {("/ue/state", "id"): "users", ("/uav/state", "id"): "uavs", ("/association", "ue"): "users"}
_KINDS = {"FloatArray": "f", "IntArray": "i", "BoolArray": "b", "tuple[str, ...]": "U"}
_DTYPES = {"FloatArray": np.float64, "IntArray": np.int64, "BoolArray": np.bool_}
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


def _as_array(v: Any, kind: str) -> np.ndarray | None:
    """A JSON list whose items are all of one kind (numbers "f", integers, booleans, strings)
    as an array, or None."""
    try:
        a = np.asarray(v)
    except (ValueError, TypeError, OverflowError):
        return None
    if a.ndim != 1:  # nested lists ([[]] too) are not an array of numbers
        return None
    if a.size == 0:
        return a
    if a.dtype.kind in ("if" if kind == "f" else kind):
        return a
    return None


def _only(words: frozenset[str], v: Any) -> bool:
    """A JSON list of these words only."""
    try:
        return isinstance(v, list) and words.issuperset(v)
    except TypeError:  # an unhashable item (a list, an object)
        return False


def _array_kind(v: Any, kind: str) -> bool:
    return _as_array(v, kind) is not None


def _pairs(v: Any) -> bool:
    """A JSON list of [x, y] number pairs (an (n, 2) array)."""
    if not isinstance(v, list):
        return False
    if not v:
        return True
    try:
        a = np.asarray(v)
    except (ValueError, TypeError, OverflowError):  # ragged
        return False
    return a.ndim == 2 and a.shape[1] == 2 and a.dtype.kind in "if"


def _message_problem(
    topic: str,
    cls: type[Record],
    msg: Any,
    counts: dict[str, int],
    arrays: dict[str, np.ndarray] | None = None,
) -> str | None:
    """What is wrong with one decoded message, or None: types, equal lengths, ids in range.
    The number, boolean and string arrays it checks are kept in ``arrays`` (for
    :func:`to_record`, which then need not build them again)."""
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
        words = _WORDS.get((topic, f.name))
        if ann == "int":
            ok = type(v) is int and v >= 0
        elif ann == "float":
            ok = type(v) in (int, float)
        elif f.name == "boxes":
            ok = isinstance(v, list) and all(
                isinstance(r, list) and len(r) == 6 and all(x is None or type(x) in (int, float) for x in r)
                for r in v
            )
        elif ann == "tuple[str, ...]" and words is not None and _only(words, v):
            ok = True  # netsim's own words, so all strings (a string array costs more to build)
        elif ann in _KINDS:
            a = _as_array(v, _KINDS[ann]) if isinstance(v, list) else None
            ok = a is not None
            if a is not None and arrays is not None:
                arrays[f.name] = a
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
        if words is not None and isinstance(v, list) and not words.issuperset(v):
            odd = next((x for x in v if x not in words), None)
            if odd is not None:
                return f"{f.name}: {printable(str(odd), 40)!r} is none of {', '.join(sorted(words))}"
        every = _EVERY.get((topic, f.name))
        if every is not None and isinstance(v, list):
            a = arrays[f.name] if arrays is not None and f.name in arrays else np.asarray(v)
            if len(a) != counts[every] or (len(a) and not np.array_equal(a, np.arange(len(a)))):
                n = counts[every]
                return f"{f.name}: not the ids 0..{n - 1}, one each, in order ({every} of the scenario)"
        rng = _ID_RANGES.get((topic, f.name))
        if rng is not None and v:
            a = np.asarray(v, dtype=np.int64) if arrays is None or f.name not in arrays else arrays[f.name]
            lo = -1 if rng[1] else 0
            if a.min() < lo or a.max() >= counts[rng[0]]:
                return f"{f.name}: an id outside 0..{counts[rng[0]] - 1} ({rng[0]} of the scenario)"
    if len(lengths) > 1:
        return f"arrays of different lengths ({', '.join(map(str, sorted(lengths)))})"
    return None


def to_record(cls: type[Record], msg: dict[str, Any], arrays: dict[str, np.ndarray] | None = None) -> Record:
    """Rebuild a typed record from its decoded JSON (lists become numpy arrays; ``arrays``,
    those :func:`_message_problem` built, are used as they are)."""
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        v = msg[f.name]
        ann = str(f.type)
        if arrays and f.name in arrays and ann in _DTYPES:
            kwargs[f.name] = arrays[f.name].astype(_DTYPES[ann], copy=False)
        elif f.name == "boxes":  # JSON has no infinity: null is an infinitely tall building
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


def open_log(path: str | Path, stream: bool = False) -> RunLog:
    """Read a netsim log. Raises :class:`LogFormatError` when it cannot be one. With
    ``stream``, only the header and the metadata are read now (the messages on each call of
    ``records``, ``stream`` or ``table``, where a malformed one raises the same error)."""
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
        run = _head(p, f)
        run._identity = _identity(f)
    return run if stream else run.load()


def _identity(f: Any) -> tuple[int, ...]:
    """What tells a file from another put in its place: device, inode, size, change time."""
    st = os.fstat(f.fileno())
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def _records(f: Any) -> Iterator[Any]:
    """The file's records, chunks whole; no record, and no field in one, can be longer than the
    file, so a corrupt length never makes us allocate more."""
    size = os.fstat(f.fileno()).st_size
    reader = StreamReader(
        cast(IO[bytes], _Capped(f, size)),
        emit_chunks=True,
        validate_crcs=True,
        record_size_limit=min(RECORD_LIMIT, size),
    )
    return iter(reader.records)


def _head(p: Path, f: Any) -> RunLog:
    """The header and the metadata, checked, and the attachments that come before the first
    chunk (netsim writes them all there; a file whose metadata is elsewhere is read to its
    end for it)."""
    header: Header | None = None
    metadata: dict[str, str] | None = None
    attachments: dict[str, bytes] = {}
    truncated, problem = False, ""
    try:
        for rec in _records(f):
            if isinstance(rec, Header):
                header = rec
            elif isinstance(rec, Metadata) and rec.name == "netsim":
                metadata = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                attachments[rec.name] = bytes(rec.data)
            elif isinstance(rec, (Chunk, Message)) and header is not None and metadata is not None:
                break
    except DAMAGE as exc:
        truncated, problem = True, _damage(exc)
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
    return RunLog(p, metadata, scenario, attachments, truncated, problem)
