"""Mobility traces: users that follow recorded paths (``users.mobility = "trace"``).

Four formats are read (``users.trace.format``; docs/inputs.md has an example of each):

- ``ns2``: ns-2 ``setdest`` movement files as ns-3's ``Ns2MobilityHelper`` reads them:
  ``$node_(i) set X_ x`` / ``Y_`` / ``Z_`` give the start, ``$ns_ at t "$node_(i) setdest x y
  s"`` starts a straight move toward (x, y) at s m/s from wherever the node is at t (a later
  setdest interrupts it). ``$god_`` lines and comments are skipped.
- ``bonnmotion``: BonnMotion ``.movements`` (or ``.movements.gz``), one line per node, each a
  sequence of waypoints ``t x y`` (2-D) or ``t x y z`` (3-D).
- ``sumo_fcd``: SUMO floating-car data (``sumo --fcd-output``): ``<timestep time=...>``
  elements holding ``<vehicle|person|container id=... x=... y=...>``.
- ``csv``: a header naming ``id,t,x,y`` (any order) and, optionally, ``class`` (``urllc`` or
  ``embb``).

Every format becomes the same thing: per node, knots (t, x, y) with t strictly increasing,
and positions between knots interpolated linearly (the path of a setdest move is such a
line). A node stays at its first knot before it and at its last after it. Users are the nodes
in order of their ids (numerically when every id is a whole number). Heights (z) are dropped:
users stand at ``users.height_m``. A malformed trace is refused with the file and the line.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import re
from array import array
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from netsim.errors import ConfigError, printable
from netsim.inputs import InputError, read_capped

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

KEY = "users.trace.file"
TRACE_LIMIT = 256 << 20  # bytes of a trace file (and of a .gz once decompressed): 256 MiB
MAX_KNOTS = 10_000_000  # waypoints in one trace: ~160 B each at the peak of reading (docs/reliability.md)
SNAP = 1e-9  # a setdest that arrives within SNAP·max(1, t) of the next command's t has arrived
CLASSES = {"urllc": True, "embb": False}


class TraceError(ConfigError):
    """A trace file is malformed: the file, the line and what is wrong."""

    def __init__(self, path: str, message: str, line: int | None = None, key: str = KEY) -> None:
        where = f"{path}: line {line}" if line is not None else path
        super().__init__(key, f"{where}: {message}")


@dataclass(frozen=True)
class Trace:
    """Knots of every node, grouped by node: node i's are ``[start[i], start[i + 1])``."""

    ids: tuple[str, ...]
    start: IntArray  # (N + 1,)
    t: FloatArray  # (M,) [s], strictly increasing within a node
    xy: FloatArray  # (M, 2) [m]
    line: IntArray  # (M,) the line of the file each knot came from
    urllc: BoolArray | None  # a class per node (the csv class column), else None
    path: str

    @property
    def count(self) -> int:
        return len(self.ids)

    def top_speed_mps(self, lo: float = -math.inf, hi: float = math.inf) -> FloatArray:
        """Each node's fastest speed between two knots on the pieces of its path within trace
        times [lo, hi] (0 for a node that does not move there)."""
        n = self.count
        out = np.zeros(n)
        if len(self.t) < 2:
            return out
        node = np.repeat(np.arange(n), np.diff(self.start))
        same = (node[1:] == node[:-1]) & (self.t[:-1] < hi) & (self.t[1:] > lo)
        step = np.hypot(*np.diff(self.xy, axis=0).T) / np.where(same, np.diff(self.t), 1.0)
        np.maximum.at(out, node[1:][same], step[same])
        return out


# -- reading ----------------------------------------------------------------------------------


class _Knots:
    """Knots as they are read, in compact arrays (8 bytes a number, not a Python tuple each)."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.codes: dict[str, int] = {}
        self.node = array("q")
        self.t = array("d")
        self.x = array("d")
        self.y = array("d")
        self.line = array("q")

    def code(self, ident: str) -> int:
        c = self.codes.get(ident)
        if c is None:
            c = self.codes[ident] = len(self.codes)
        return c

    def add(self, node: int, t: float, x: float, y: float, line: int) -> None:
        if len(self.t) >= MAX_KNOTS:
            raise TraceError(self.path, f"more than {MAX_KNOTS:,} waypoints (the limit for one trace)", line)
        if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(y)):
            raise TraceError(self.path, "time and coordinates must be finite numbers", line)
        if t < 0:
            raise TraceError(self.path, f"negative time {t:g} s", line)
        self.node.append(node)
        self.t.append(t)
        self.x.append(x)
        self.y.append(y)
        self.line.append(line)


# a decimal number as the formats write one (ASCII digits; no "1_0", no other scripts' digits);
# nan and inf pass here and are refused as not finite
_NUMBER = re.compile(
    r"\s*[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\s*|\s*[+-]?(nan|inf|infinity)\s*", re.ASCII | re.I
)


def _number(text: str, path: str, line: int, what: str) -> float:
    if not _NUMBER.fullmatch(text):
        raise TraceError(path, f"{what} is not a number: {printable(text, 40)!r}", line)
    return float(text)


def _decoded(path: str, raw: bytes) -> Iterator[str]:
    """The lines of a text file, decoded one at a time (no copy of the whole text)."""
    for n, line in enumerate(io.BytesIO(raw), start=1):
        if n == 1 and line.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte order mark (Excel's "CSV UTF-8")
            line = line[3:]
        try:
            yield line.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise TraceError(path, f"not UTF-8 text (byte {exc.start} of the line)", n) from None


def _bytes(path: str) -> bytes:
    try:
        raw = read_capped(path, TRACE_LIMIT)
    except FileNotFoundError:
        raise TraceError(path, "no such file") from None
    except InputError as exc:
        raise TraceError(path, str(exc)) from None
    except OSError as exc:
        raise TraceError(path, f"cannot read: {exc.strerror or exc}") from None
    if raw[:2] == b"\x1f\x8b":  # gzip (BonnMotion writes .movements.gz)
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(raw)) as gz:
                raw = gz.read(TRACE_LIMIT + 1)
        except (OSError, EOFError) as exc:
            raise TraceError(path, f"damaged gzip data ({exc})") from None
        if len(raw) > TRACE_LIMIT:
            raise TraceError(path, f"decompresses to over the {TRACE_LIMIT:,}-byte limit for a trace")
    return raw


def _read_csv(path: str) -> tuple[_Knots, dict[int, bool] | None]:
    kn = _Knots(path)
    reader = csv.reader(_decoded(path, _bytes(path)))
    try:
        header = next(reader)
    except StopIteration:
        raise TraceError(path, "empty file: a header id,t,x,y is needed", 1) from None
    except csv.Error as exc:
        raise TraceError(path, f"not CSV ({exc})", 1) from None
    names = [h.strip().lower() for h in header]
    twice = sorted({c for c in names if names.count(c) > 1 and c in ("id", "t", "x", "y", "class")})
    if twice:
        raise TraceError(path, f"the header names column {', '.join(twice)} twice", 1)
    missing = [c for c in ("id", "t", "x", "y") if c not in names]
    if missing:
        raise TraceError(path, f"the header has no column {', '.join(missing)} (it needs id,t,x,y)", 1)
    col = {c: names.index(c) for c in ("id", "t", "x", "y")}
    cls_col = names.index("class") if "class" in names else None
    classes: dict[int, bool] | None = {} if cls_col is not None else None
    width = len(names)
    try:
        for row in reader:
            n = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != width:
                raise TraceError(path, f"{len(row)} fields where the header has {width}", n)
            ident = row[col["id"]].strip()
            if not ident:
                raise TraceError(path, "empty id", n)
            node = kn.code(ident)
            t, x, y = (_number(row[col[c]], path, n, c) for c in ("t", "x", "y"))
            kn.add(node, t, x, y, n)
            if classes is not None and cls_col is not None:
                word = row[cls_col].strip().lower()
                if word not in CLASSES:
                    raise TraceError(path, f"class must be urllc or embb (got {printable(word, 40)!r})", n)
                if classes.setdefault(node, CLASSES[word]) != CLASSES[word]:
                    raise TraceError(path, f"node {printable(ident, 40)} changes class", n)
    except csv.Error as exc:
        raise TraceError(path, f"not CSV ({exc})", reader.line_num) from None
    return kn, classes


def params_path(movements: str | Path) -> Path:
    """BonnMotion's ``NAME.params`` beside ``NAME.movements`` or ``NAME.movements.gz``."""
    p = Path(movements)
    return p.with_name(p.name.removesuffix(".gz").removesuffix(".movements") + ".params")


def bonnmotion_dims(path: str) -> int | None:
    """2 or 3 from the ``.params`` file BonnMotion writes beside its movements (``J=3D``), or
    None when there is none."""
    params = params_path(path)
    try:
        text = read_capped(params, 1 << 20).decode("utf-8", "replace")
    except (OSError, InputError):
        return None
    for row in text.splitlines():
        key, _, value = row.partition("=")
        if key.strip() == "J":
            dims = {"2D": 2, "3D": 3}.get(value.strip().upper())
            if dims is None:
                raise TraceError(
                    str(params),
                    f"J={printable(value.strip(), 20)}: BonnMotion's J is 2D or 3D",
                    key="users.trace.dims",
                )
            return dims
    return 2


def _lines(path: str, raw: bytes) -> Iterator[tuple[int, str]]:
    """(line number, line), decoded one at a time."""
    return enumerate(_decoded(path, raw), start=1)


def _waypoint_rows(path: str, raw: bytes) -> Iterator[tuple[int, list[str]]]:
    for n, row in _lines(path, raw):
        r = row.split()
        if r and not r[0].startswith("#"):
            yield n, r


def _read_bonnmotion(path: str, dims: int | str) -> _Knots:
    kn = _Knots(path)
    raw = _bytes(path)
    d = dims if isinstance(dims, int) else bonnmotion_dims(path)
    if d is None:  # the line lengths decide: a first pass over them
        fits = {3, 4}
        for n, r in _waypoint_rows(path, raw):
            if len(r) % 3 and len(r) % 4:
                raise TraceError(
                    path, f"{len(r)} numbers are neither 2-D (t x y) nor 3-D (t x y z) waypoints", n
                )
            fits -= {k for k in (3, 4) if len(r) % k}
        if len(fits) != 1:
            raise TraceError(
                path,
                "cannot tell 2-D (t x y) from 3-D (t x y z) waypoints: there is no .params file "
                "beside it; set users.trace.dims",
                key="users.trace.dims",
            )
        d = 2 if 3 in fits else 3
    per = d + 1
    shape = "t x y z" if d == 3 else "t x y"
    node = -1
    for node, (n, r) in enumerate(_waypoint_rows(path, raw)):
        if len(r) % per:
            raise TraceError(path, f"{len(r)} numbers is not a whole number of {d}-D waypoints ({shape})", n)
        values = [_number(v, path, n, "a waypoint value") for v in r]
        for j in range(0, len(values), per):
            kn.add(node, values[j], values[j + 1], values[j + 2], n)
    kn.codes = {str(i): i for i in range(node + 1)}
    return kn


_NS2_SET = re.compile(r"^\$node_\((\d+)\)\s+set\s+([XYZ])_\s+(\S+)$")
_NS2_AT = re.compile(r'^\$ns_\s+at\s+(\S+)\s+"\s*(.*?)\s*"$')
_NS2_DEST = re.compile(r"^\$node_\((\d+)\)\s+setdest\s+(\S+)\s+(\S+)\s+(\S+)$")


class _Ns2Node:
    """One ns-2 node as its commands arrive: knots so far, the last command's time."""

    def __init__(self) -> None:
        self.xyz: dict[str, float] = {}
        self.line = 0
        self.t: list[float] = []
        self.p: list[tuple[float, float]] = []
        self.lines: list[int] = []
        self.last = -math.inf

    def begin(self, path: str, node: int, n: int) -> None:
        if "X" not in self.xyz or "Y" not in self.xyz:
            raise TraceError(
                path, f"unknown node {node}: no $node_({node}) set X_ and Y_ before its first setdest", n
            )
        self.t, self.p, self.lines = [0.0], [(self.xyz["X"], self.xyz["Y"])], [self.line]

    def setdest(self, t: float, dest: tuple[float, float], speed: float, n: int) -> None:
        """A straight move from where the node is at t toward ``dest`` at ``speed``."""
        tl, pl = self.t[-1], self.p[-1]
        if abs(t - tl) <= SNAP * max(1.0, t) and len(self.t) > 1 and t > self.t[-2]:
            self.t[-1] = t  # arrived just as the command comes: the knot is at the command's time
            here = pl
        elif t >= tl:  # standing at its last knot since tl
            if t > tl:
                self.t.append(t)
                self.p.append(pl)
                self.lines.append(n)
            here = pl
        else:  # interrupted mid-move: cut the move at t
            t0, p0 = self.t[-2], self.p[-2]
            f = (t - t0) / (tl - t0)
            here = (p0[0] + f * (pl[0] - p0[0]), p0[1] + f * (pl[1] - p0[1]))
            self.t[-1], self.p[-1], self.lines[-1] = t, here, n
        dist = math.hypot(dest[0] - here[0], dest[1] - here[1])
        if speed > 0 and dist > 0:
            self.t.append(t + dist / speed)
            self.p.append(dest)
            self.lines.append(n)


def _read_ns2(path: str) -> _Knots:
    nodes: dict[int, _Ns2Node] = {}
    for n, line in _lines(path, _bytes(path)):
        row = line.strip()
        if not row or row.startswith("#") or "$god_" in row:
            continue
        m = _NS2_SET.match(row)
        if m:
            node, axis = int(m.group(1)), m.group(2)
            st = nodes.setdefault(node, _Ns2Node())
            if st.t:
                raise TraceError(
                    path, f"$node_({node}) set {axis}_ after its first setdest (a jump): not supported", n
                )
            st.xyz[axis] = _number(m.group(3), path, n, f"{axis}_")
            st.line = st.line or n
            continue
        m = _NS2_AT.match(row)
        if not m:
            raise TraceError(path, f"not an ns-2 mobility command: {printable(row, 60)!r}", n)
        t = _number(m.group(1), path, n, "the time")
        d = _NS2_DEST.match(m.group(2))
        if not d:
            raise TraceError(
                path, f"only setdest is supported after $ns_ at: {printable(m.group(2), 60)!r}", n
            )
        node = int(d.group(1))
        x, y, s = (_number(d.group(k), path, n, w) for k, w in ((2, "x"), (3, "y"), (4, "the speed")))
        if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(y) and math.isfinite(s)):
            raise TraceError(path, "time, coordinates and speed must be finite numbers", n)
        if t < 0 or s < 0:
            raise TraceError(path, f"negative {'time' if t < 0 else 'speed'}", n)
        if node not in nodes:
            raise TraceError(path, f"unknown node {node}: no $node_({node}) set X_ and Y_ before", n)
        st = nodes[node]
        if t < st.last:
            raise TraceError(path, f"time goes back for node {node}: {t:g} s after {st.last:g} s", n)
        if not st.t:
            st.begin(path, node, n)
        st.last = t
        st.setdest(t, (x, y), s, n)
    kn = _Knots(path)
    for node in sorted(nodes):
        st = nodes[node]
        if not st.t:
            st.begin(path, node, st.line)
        code = kn.code(str(node))
        for t, (x, y), n in zip(st.t, st.p, st.lines, strict=True):
            kn.add(code, t, x, y, n)
    return kn


def _read_sumo(path: str) -> _Knots:
    import xml.parsers.expat as expat

    kn = _Knots(path)
    data = _bytes(path)
    parser = expat.ParserCreate()
    now: list[float] = []

    def line() -> int:
        return int(parser.CurrentLineNumber)

    def doctype(*_: Any) -> None:  # no DTDs: nothing can expand an entity
        raise TraceError(path, "a DOCTYPE is not allowed in an FCD file", line())

    def start(tag: str, attrs: dict[str, str]) -> None:
        name = tag.rsplit(":", 1)[-1]  # <s:timestep> with a namespace prefix is a timestep too
        if name == "timestep":
            if "time" not in attrs:
                raise TraceError(path, "<timestep> without time", line())
            now[:] = [_number(attrs["time"], path, line(), "time")]
        elif name in ("vehicle", "person", "container"):
            if not now:
                raise TraceError(path, f"<{name}> outside a <timestep>", line())
            for a in ("id", "x", "y"):
                if a not in attrs:
                    raise TraceError(path, f"<{name}> without {a}", line())
            node = kn.code(f"{name}\x00{attrs['id']}")  # SUMO keeps an id space per kind
            kn.add(
                node,
                now[0],
                _number(attrs["x"], path, line(), "x"),
                _number(attrs["y"], path, line(), "y"),
                line(),
            )

    def end(tag: str) -> None:
        if tag.rsplit(":", 1)[-1] == "timestep":
            now.clear()

    parser.StartDoctypeDeclHandler = doctype
    parser.EntityDeclHandler = doctype
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise TraceError(path, f"not XML ({expat.ErrorString(exc.code)})", exc.lineno) from None
    # an id is shown as it is, or as "person:ann" where a vehicle has the same id
    kinds: dict[str, int] = {}
    for key in kn.codes:
        ident = key.split("\x00", 1)[1]
        kinds[ident] = kinds.get(ident, 0) + 1
    kn.codes = {
        (k.split("\x00", 1)[1] if kinds[k.split("\x00", 1)[1]] == 1 else k.replace("\x00", ":")): c
        for k, c in kn.codes.items()
    }
    return kn


def _order(idents: Iterable[str]) -> list[str]:
    ids = list(idents)
    if all(re.fullmatch(r"-?\d+", i) for i in ids):
        return sorted(ids, key=int)
    return sorted(ids)


def _assemble(kn: _Knots, classes: dict[int, bool] | None) -> Trace:
    path = kn.path
    if not kn.codes:
        raise TraceError(path, "no waypoints: the trace has no node")
    ids = _order(kn.codes)
    rank = np.empty(len(ids), dtype=np.int64)
    rank[[kn.codes[i] for i in ids]] = np.arange(len(ids))
    node = rank[np.frombuffer(kn.node, dtype=np.int64)]
    t = np.frombuffer(kn.t, dtype=np.float64)
    xy = np.column_stack([np.frombuffer(kn.x, dtype=np.float64), np.frombuffer(kn.y, dtype=np.float64)])
    line = np.frombuffer(kn.line, dtype=np.int64)
    order = np.argsort(node, kind="stable")  # by node, file order within a node
    node, t, xy, line = node[order], t[order], xy[order], line[order]
    same = node[1:] == node[:-1]
    dt = np.diff(t)
    back = np.flatnonzero(same & (dt < 0))
    if len(back):
        k = back[0] + 1
        raise TraceError(
            path, f"time goes back for node {ids[node[k]]}: {t[k]:g} s after {t[k - 1]:g} s", int(line[k])
        )
    tie = same & (dt == 0)
    moved = tie & np.any(xy[1:] != xy[:-1], axis=1)
    if moved.any():
        k = np.flatnonzero(moved)[0] + 1
        raise TraceError(path, f"node {ids[node[k]]} is at two places at {t[k]:g} s (a jump)", int(line[k]))
    keep = np.concatenate([[True], ~tie])  # a repeated waypoint is dropped
    node, t, xy, line = node[keep], t[keep], xy[keep], line[keep]
    start = np.searchsorted(node, np.arange(len(ids) + 1)).astype(np.int64)
    urllc = None
    if classes is not None:
        urllc = np.array([classes[kn.codes[i]] for i in ids], dtype=bool)
    return Trace(tuple(ids), start, np.ascontiguousarray(t), np.ascontiguousarray(xy), line, urllc, path)


def read_trace(path: str, fmt: str, dims: int | str = "auto") -> Trace:
    """Read a trace file of a format (:data:`netsim.config.schema.TRACE_FORMATS`)."""
    classes = None
    if fmt == "csv":
        kn, classes = _read_csv(path)
    elif fmt == "bonnmotion":
        kn = _read_bonnmotion(path, dims)
    elif fmt == "ns2":
        kn = _read_ns2(path)
    elif fmt == "sumo_fcd":
        kn = _read_sumo(path)
    else:
        raise ConfigError("users.trace.format", f"unknown trace format {fmt!r}")
    return _assemble(kn, classes)


# -- following a trace ------------------------------------------------------------------------


class TraceMobility:
    """Users on a trace's paths: sim time t is trace time ``t + start_s``, coordinates are
    the trace's plus ``offset``. :meth:`at` moves on; :meth:`ahead` looks forward without."""

    def __init__(self, trace: Trace, start_s: float = 0.0, offset: tuple[float, float] = (0.0, 0.0)) -> None:
        self.trace = trace
        self.start_s = float(start_s)
        self.xy = trace.xy + np.asarray(offset, dtype=np.float64)
        self.first = trace.start[:-1]
        self.end = trace.start[1:]
        self._cursor = self.first - 1  # the last knot at or before the trace time, per node
        self._time = -math.inf

    def _seek(self, tt: float) -> IntArray:
        t = self.trace.t
        return np.array(
            [
                a + np.searchsorted(t[a:b], tt, side="right") - 1
                for a, b in zip(self.first, self.end, strict=True)
            ],
            dtype=np.int64,
        )

    def _advance(self, cursor: IntArray, tt: float) -> IntArray:
        t = self.trace.t
        c = cursor.copy()
        for _ in range(64):  # a step past more knots than this: search each node instead
            nxt = c + 1
            move = (nxt < self.end) & (t[np.minimum(nxt, len(t) - 1)] <= tt)
            if not move.any():
                return c
            c[move] += 1
        return self._seek(tt)

    def _positions(self, cursor: IntArray, tt: float) -> FloatArray:
        t, xy = self.trace.t, self.xy
        c = np.maximum(cursor, self.first)  # before its first knot a node stands there
        nxt = np.minimum(c + 1, self.end - 1)
        span = t[nxt] - t[c]
        frac = np.where((cursor >= self.first) & (span > 0), (tt - t[c]) / np.where(span > 0, span, 1.0), 0.0)
        frac = np.clip(frac, 0.0, 1.0)
        return np.asarray(xy[c] + frac[:, None] * (xy[nxt] - xy[c]))

    def _cursor_at(self, tt: float) -> IntArray:
        return self._advance(self._cursor, tt) if tt >= self._time else self._seek(tt)

    def at(self, t_s: float) -> FloatArray:
        """Every user's position at sim time ``t_s`` (times need not increase, but it is
        fastest when they do)."""
        tt = t_s + self.start_s
        self._cursor = self._cursor_at(tt)
        self._time = tt
        return self._positions(self._cursor, tt)

    def ahead(self, t_s: float) -> FloatArray:
        """Positions at sim time ``t_s`` without moving on."""
        tt = t_s + self.start_s
        return self._positions(self._cursor_at(tt), tt)

    def slot_radius(self, t_s: float, slot_s: float) -> FloatArray:
        """How far each user gets from where it is at ``t_s`` during ``[t_s, t_s + slot_s]``:
        exact, since on a path of straight pieces the farthest point is a knot or the end."""
        here = self.ahead(t_s)
        out = np.hypot(*(self.ahead(t_s + slot_s) - here).T)
        first = np.maximum(self._cursor_at(t_s + self.start_s) + 1, self.first)  # knots after t_s
        last = self._cursor_at(t_s + slot_s + self.start_s)  # ... up to t_s + slot_s
        count = last - first + 1
        for j in range(int(np.max(count, initial=0))):
            on = np.flatnonzero(count > j)
            out[on] = np.maximum(out[on], np.hypot(*(self.xy[first[on] + j] - here[on]).T))
        return out

    def top_speed_mps(self, duration_s: float) -> FloatArray:
        """Each user's fastest speed during a run of ``duration_s`` from sim time 0."""
        return self.trace.top_speed_mps(self.start_s, self.start_s + duration_s)

    def start(self, pos: FloatArray, slot_s: float, draws: Any) -> FloatArray:
        return self.at(0.0)

    def step(self, pos: FloatArray, slot_s: float, draws: Any, k: int) -> FloatArray:
        """The slot's mean velocity (the engine takes positions from :meth:`at`)."""
        return np.asarray((self.ahead(k * slot_s + slot_s) - pos) / slot_s)


def check_region(tm: TraceMobility, duration_s: float, size: tuple[float, float]) -> None:
    """Refuse a trace that leaves the region during the run: every knot inside the run's
    window and the positions at its two ends must lie in [0, W] x [0, H]; the first such
    point in time is the one reported."""
    tr = tm.trace
    w, h = size
    lo, hi = tm.start_s, tm.start_s + duration_s
    inside = np.flatnonzero((tr.t > lo) & (tr.t < hi))
    xys, lines, times = [tm.xy[inside]], [tr.line[inside]], [tr.t[inside]]
    for when in (lo, hi):
        cur = tm._seek(when)
        xys.append(tm._positions(cur, when))
        lines.append(tr.line[np.maximum(cur, tm.first)])
        times.append(np.full(tr.count, when))
    node = np.concatenate(
        [np.repeat(np.arange(tr.count), np.diff(tr.start))[inside], np.arange(tr.count), np.arange(tr.count)]
    )
    xy, line, t = np.concatenate(xys), np.concatenate(lines), np.concatenate(times)
    out = np.flatnonzero((xy[:, 0] < 0) | (xy[:, 0] > w) | (xy[:, 1] < 0) | (xy[:, 1] > h))
    if len(out):
        k = out[np.argmin(t[out])]
        raise TraceError(
            tr.path,
            f"at trace time {t[k]:g} s node {printable(tr.ids[node[k]], 40)} is at "
            f"({xy[k, 0]:.10g}, {xy[k, 1]:.10g}) m, outside the "
            f"{w:g} x {h:g} m region (shift it with users.trace.offset_m or users.trace.start_s)",
            int(line[k]),
        )


_CACHE: dict[tuple[str, str, str, int, int], Trace] = {}


def load_trace(path: str, fmt: str, dims: int | str = "auto") -> Trace:
    """:func:`read_trace`, remembered while the file is unchanged (a run reads its trace when
    the scenario is loaded and again when the world is built)."""
    try:
        st = Path(path).stat()
        key = (path, fmt, str(dims), st.st_size, st.st_mtime_ns)
    except OSError:
        return read_trace(path, fmt, dims)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = read_trace(path, fmt, dims)
    return _CACHE[key]


def trace_summary(tm: TraceMobility, duration_s: float, tick_s: float) -> str:
    """One line for ``netsim validate``: nodes, waypoints, time span, top speed, and how many
    nodes the trace leaves parked for part of the run (its ticks are [0, duration − tick])."""
    tr = tm.trace
    lo, hi = tr.t[tr.start[:-1]], tr.t[tr.start[1:] - 1]
    a, b = tm.start_s, tm.start_s + duration_s - tick_s
    parked = int(np.sum((lo > a) | (hi < b)))
    top = float(np.max(tm.top_speed_mps(duration_s), initial=0.0))
    text = (
        f"trace: {tr.count} node{'s' * (tr.count != 1)}, {len(tr.t):,} waypoints over "
        f"{float(lo.min()):g}–{float(hi.max()):g} s, "
        f"top speed {top:.3g} m/s during the run"
    )
    if parked:
        text += (
            f"; {parked} start after or end before the run's ticks [{a:g}, {b:g}] s (parked at their ends)"
        )
    return text


# -- writing ----------------------------------------------------------------------------------

SUFFIXES = {"ns2": ".ns_movements", "bonnmotion": ".movements", "sumo_fcd": ".fcd.xml", "csv": ".trace.csv"}


@dataclass(frozen=True)
class Paths:
    """Users' positions at every tick of a run: ``x[k, i]`` at ``t[k]``."""

    t: FloatArray  # (T,)
    x: FloatArray  # (T, N)
    y: FloatArray  # (T, N)
    urllc: BoolArray  # (N,)
    size_m: tuple[float, float]


def _f(v: float) -> str:
    """A float written so that it reads back as the same double."""
    return repr(float(v))


def write_csv(p: Paths) -> bytes:
    rows = ["id,t,x,y,class"]
    cls = ["urllc" if u else "embb" for u in p.urllc]
    for k, t in enumerate(p.t.tolist()):
        tk = _f(t)
        rows += [
            f"{i},{tk},{_f(x)},{_f(y)},{cls[i]}"
            for i, (x, y) in enumerate(zip(p.x[k].tolist(), p.y[k].tolist(), strict=True))
        ]
    return ("\n".join(rows) + "\n").encode()


def write_bonnmotion(p: Paths) -> bytes:
    """One line per node: ``t x y`` for every tick (2-D)."""
    ts = [_f(t) for t in p.t.tolist()]
    lines = []
    for i in range(p.x.shape[1]):
        xs, ys = p.x[:, i].tolist(), p.y[:, i].tolist()
        lines.append(" ".join(f"{t} {_f(x)} {_f(y)}" for t, x, y in zip(ts, xs, ys, strict=True)))
    return ("\n".join(lines) + "\n").encode()


def bonnmotion_params(p: Paths) -> bytes:
    """The ``.params`` file BonnMotion writes beside its movements (what the trace is)."""
    w, h = p.size_m
    dur = float(p.t[-1]) if len(p.t) else 0.0
    return f"model=netsim\nignore=0.0\nx={w!r}\ny={h!r}\nduration={dur!r}\nnn={p.x.shape[1]}\nJ=2D\n".encode()


def write_sumo_fcd(p: Paths) -> bytes:
    """SUMO FCD: a ``<timestep>`` per tick, each user a ``<person>`` with its speed over the tick
    and its heading (SUMO's angle: degrees clockwise from north)."""
    out = ['<?xml version="1.0" encoding="UTF-8"?>', "<fcd-export>"]
    n = p.x.shape[1]
    for k, t in enumerate(p.t.tolist()):
        if k + 1 < len(p.t):
            dt = float(p.t[k + 1] - p.t[k])
            dx, dy = p.x[k + 1] - p.x[k], p.y[k + 1] - p.y[k]
        else:
            dt, dx, dy = 1.0, np.zeros(n), np.zeros(n)
        speed = (np.hypot(dx, dy) / dt).tolist()
        angle = (np.degrees(np.arctan2(dx, dy)) % 360.0).tolist()
        out.append(f'    <timestep time="{_f(t)}">')
        for i, (x, y) in enumerate(zip(p.x[k].tolist(), p.y[k].tolist(), strict=True)):
            how = f'angle="{angle[i]:.2f}" speed="{speed[i]:.6g}"'
            out.append(f'        <person id="{i}" x="{_f(x)}" y="{_f(y)}" {how}/>')
        out.append("    </timestep>")
    out.append("</fcd-export>")
    return ("\n".join(out) + "\n").encode()


def write_ns2(p: Paths) -> bytes:
    """ns-2 setdest: each node's start, then at every tick it moves a setdest toward its next
    position at the speed that arrives at the next tick, and a setdest at speed 0 where it
    stops (so that every knot falls on a tick when read back)."""
    n = p.x.shape[1]
    lines = [f"# netsim export-trace: {n} nodes, one waypoint per tick"]
    for i in range(n):
        lines += [
            f"$node_({i}) set X_ {_f(p.x[0, i])}",
            f"$node_({i}) set Y_ {_f(p.y[0, i])}",
            f"$node_({i}) set Z_ 0.0",
        ]
    moving = np.zeros(n, dtype=bool)
    for k in range(len(p.t) - 1):
        t, dt = float(p.t[k]), float(p.t[k + 1] - p.t[k])
        x1, y1 = p.x[k + 1].tolist(), p.y[k + 1].tolist()
        dist = np.hypot(p.x[k + 1] - p.x[k], p.y[k + 1] - p.y[k])
        now = dist > 0
        for i in np.flatnonzero(now | moving).tolist():
            speed = float(dist[i]) / dt if now[i] else 0.0
            lines.append(f'$ns_ at {_f(t)} "$node_({i}) setdest {_f(x1[i])} {_f(y1[i])} {_f(speed)}"')
        moving = now
    if len(p.t) and moving.any():
        last = _f(p.t[-1])
        for i in np.flatnonzero(moving).tolist():
            lines.append(f'$ns_ at {last} "$node_({i}) setdest {_f(p.x[-1, i])} {_f(p.y[-1, i])} 0.0"')
    return ("\n".join(lines) + "\n").encode()


WRITERS = {"ns2": write_ns2, "bonnmotion": write_bonnmotion, "sumo_fcd": write_sumo_fcd, "csv": write_csv}
