"""Loading scenario files and ``--set`` overrides into a validated :class:`Scenario`.

TOML is read with :mod:`tomllib`; the raw mapping gets the overrides, then
pydantic validates it into frozen objects and :func:`check_scenario` applies
the cross-field rules. Every failure is a :class:`ConfigError` that names the
file and the dotted key, e.g. ``scenarios/x.toml: uavs.antennas: must be >= 1 (got 0)``.
"""

from __future__ import annotations

import difflib
import logging
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from netsim.config.schema import MIN_SPEED, Scenario, check_scenario
from netsim.errors import ConfigError
from netsim.inputs import SCENARIO_LIMIT, InputError, read_capped


@dataclass(frozen=True)
class LoadedScenario:
    """A validated scenario with where it came from (kept for the log's metadata)."""

    config: Scenario
    source: str
    text: str
    overrides: tuple[str, ...] = ()
    empty: bool = False  # the file sets nothing (empty or comments only): netsim's defaults


def _tuplify(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuplify(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuplify(v) for k, v in value.items()}
    return value


def _model_at(path: tuple[str | int, ...]) -> type[BaseModel] | None:
    model: type[BaseModel] = Scenario
    for part in path:
        field = model.model_fields.get(str(part))
        if field is None:
            return None
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            return None
    return model


def _suggest(path: tuple[str | int, ...]) -> str:
    parent = _model_at(path[:-1])
    if parent is None:
        return ""
    close = difflib.get_close_matches(str(path[-1]), list(parent.model_fields), n=1, cutoff=0.6)
    if close:
        return f" (did you mean '{close[0]}'?)"
    return f" (known keys: {', '.join(sorted(parent.model_fields))})"


def _describe(err: Mapping[str, Any]) -> tuple[str, str]:
    loc = tuple(err["loc"])
    # Drop tuple indices from the key path but keep them in the message.
    key_parts = [str(p) for p in loc if not isinstance(p, int)]
    index = [p for p in loc if isinstance(p, int)]
    key = ".".join(key_parts)
    kind = err["type"]
    if kind == "extra_forbidden":
        return key, "unknown key" + _suggest(tuple(key_parts))
    if kind == "missing":
        return key, "missing required key"
    msg = str(err["msg"])
    if msg.startswith("Input should be "):
        msg = "must be " + msg[len("Input should be ") :]
    msg = msg.removeprefix("Value error, ")  # a netsim validator's own words
    if index:
        msg = f"item {index[0]}: {msg}"
    if "input" in err and kind not in ("missing",):
        msg += f" (got {err['input']!r})"
    return key, msg


def validate_mapping(data: Mapping[str, Any], source: str) -> Scenario:
    """Validate a raw mapping (already parsed TOML) into a :class:`Scenario`."""
    try:
        sc = Scenario.model_validate(_tuplify(dict(data)))
    except ValidationError as exc:
        described = [_describe(e) for e in exc.errors()]
        (key, msg), more = described[0], tuple((k or None, m) for k, m in described[1:])
        raise ConfigError(key or None, msg, source, more) from None
    try:
        check_scenario(sc)
    except ConfigError as exc:
        raise exc.with_source(source) from None
    return sc


log = logging.getLogger(__name__)

MAX_DEPTH = 16  # nesting of tables and arrays in a scenario; netsim's schema needs 4
MAX_PARTS = 16  # parts of a dotted key


def _toml(text: str) -> dict[str, Any]:
    """``tomllib.loads`` with nesting refused before any recursion of ours (tomllib's own is
    bounded by Python's recursion limit, which it reports as RecursionError)."""
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise tomllib.TOMLDecodeError(f"nested more than {MAX_DEPTH} deep") from None
    stack: list[tuple[Any, int, str]] = [(data, 0, "")]
    while stack:  # iterative: no recursion on what the file holds
        node, depth, where = stack.pop()
        if depth > MAX_DEPTH:
            raise tomllib.TOMLDecodeError(f"{where or 'value'}: nested more than {MAX_DEPTH} deep")
        if isinstance(node, dict):
            stack.extend((v, depth + 1, f"{where}.{k}" if where else str(k)) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, depth + 1, f"{where}[{i}]") for i, v in enumerate(node))
    return data


def parse_override(item: str) -> tuple[list[str], Any]:
    """Parse ``key.path=value``; the value is a TOML value, or a bare string."""
    if "=" not in item:
        raise ConfigError(None, f"--set {item!r}: expected key.path=value")
    key, raw = item.split("=", 1)
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts) or len(parts) > MAX_PARTS:
        raise ConfigError(None, f"--set {item[:80]!r}: bad key path")
    raw = raw.strip()
    try:
        value = _toml(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError as exc:
        if "nested more than" in str(exc):
            raise ConfigError(key, f"--set value {exc}") from None
        value = raw  # a bare word such as planner.kind=paper
    return parts, value


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Return a copy of ``data`` with every ``key.path=value`` override applied."""
    out: dict[str, Any] = _deepcopy(data)
    for item in overrides:
        parts, value = parse_override(item)
        node: dict[str, Any] = out
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = {}
                node[part] = nxt
            if not isinstance(nxt, dict):
                raise ConfigError(".".join(parts[: i + 1]), f"is a value, not a section (--set {item})")
            node = nxt
        last = parts[-1]
        if isinstance(value, dict) and isinstance(node.get(last), dict):
            # a table merges into the section: --set 'scenario={name="x"}' keeps its other keys
            node[last] = _merged(node[last], value)
        else:
            node[last] = value
    return out


def _merged(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _deepcopy(data: Mapping[str, Any]) -> dict[str, Any]:
    return {k: _deepcopy(v) if isinstance(v, Mapping) else v for k, v in data.items()}


def read_toml(path: str | Path) -> tuple[dict[str, Any], str]:
    """Read a TOML file; every failure is a one-line :class:`ConfigError`."""
    src = str(path)
    try:
        raw = read_capped(path, SCENARIO_LIMIT)
    except FileNotFoundError:
        raise ConfigError(None, "no such file", src) from None
    except InputError as exc:
        raise ConfigError(None, str(exc), src) from None
    except OSError as exc:
        raise ConfigError(None, f"cannot read: {exc.strerror}", src) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(None, f"not UTF-8 text (byte {exc.start})", src) from None
    try:
        data = _toml(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(None, f"TOML syntax error: {exc}", src) from None
    return data, text


def resolve_paths(data: dict[str, Any], scenario_path: str | Path) -> None:
    """Make the file paths of a raw scenario mapping absolute, in place: a relative path
    (the GeoJSON of ``buildings.file``) is relative to the scenario file."""
    city = data.get("buildings")
    if isinstance(city, dict) and isinstance(city.get("file"), str) and city["file"]:
        city["file"] = str((Path(scenario_path).parent / city["file"]).resolve())
    users = data.get("users")
    trace = users.get("trace") if isinstance(users, dict) else None
    if isinstance(trace, dict) and isinstance(trace.get("file"), str) and trace["file"]:
        trace["file"] = str((Path(scenario_path).parent / trace["file"]).resolve())


def resolve_trace(sc: Scenario) -> Scenario:
    """With ``users.mobility = "trace"``: the scenario with ``users.count`` (the trace's nodes)
    and ``users.speed_mps`` (its top speed during the run) filled in from the trace, which is
    read and checked here. A count the scenario sets to another number, or a speed below the
    trace's, is replaced by the trace's with a warning (a scenario switched to a trace by
    ``--set`` keeps its own keys); a speed above it is kept (a looser v_max·Δt bound)."""
    u = sc.users
    if u.mobility != "trace":
        return sc
    from netsim.world.traces import TraceMobility, check_region, load_trace

    tr = load_trace(u.trace.file, str(u.trace.format), u.trace.dims)
    follow = TraceMobility(tr, u.trace.start_s, u.trace.offset_m)
    check_region(follow, sc.scenario.duration_s, sc.region.size_m)
    name = Path(u.trace.file).name
    if "count" in u.model_fields_set and u.count != tr.count:
        log.warning("users.count = %d is replaced by the %d nodes of the trace %s", u.count, tr.count, name)
    top = float(np.max(follow.top_speed_mps(sc.scenario.duration_s), initial=0.0))
    if 0 < top < MIN_SPEED:  # slower than netsim tells apart from standing: v_max is the floor
        top = MIN_SPEED
    speed = u.speed_mps if "speed_mps" in u.model_fields_set and u.speed_mps >= top else top
    if "speed_mps" in u.model_fields_set and speed != u.speed_mps:
        log.warning(
            "users.speed_mps = %g is below the trace's top speed, %.6g m/s: v_max is that", u.speed_mps, top
        )
    if top > sc.uavs.max_speed_mps:
        raise ConfigError(
            "users.trace.file",
            f"{u.trace.file}: users move at up to {top:.6g} m/s during the run, faster than the UAVs "
            f"(uavs.max_speed_mps = {sc.uavs.max_speed_mps:g}; the paper requires v_max <= V_max)",
        )
    users = u.model_copy(update={"count": tr.count, "speed_mps": speed})
    users.model_fields_set.update({"count", "speed_mps"})
    out = sc.model_copy(update={"users": users})
    check_scenario(out)
    return out


def load_scenario(
    path: str | Path,
    overrides: Iterable[str] = (),
    *,
    seed: int | None = None,
    duration_s: float | None = None,
    set_paths_from: str | Path | None = None,
) -> LoadedScenario:
    """Load, override and validate a scenario file.

    ``seed`` and ``duration_s`` are shorthands for ``--set scenario.seed=...``
    and ``--set scenario.duration_s=...``. A file path in the scenario is relative to the
    scenario file; one given by an override is relative to ``set_paths_from`` (default: the
    working directory, where a user typing ``--set`` is).
    """
    data, text = read_toml(path)
    empty = not data
    extra = list(overrides)
    if seed is not None:
        extra.append(f"scenario.seed={seed}")
    if duration_s is not None:
        extra.append(f"scenario.duration_s={duration_s!r}")
    resolve_paths(data, path)
    try:
        data = apply_overrides(data, extra)
        given = apply_overrides({}, extra)
    except ConfigError as exc:
        raise exc.with_source(str(path)) from None
    resolve_paths(given, Path(set_paths_from if set_paths_from is not None else Path.cwd()) / "--set")
    for section, sub in (("buildings", None), ("users", "trace")):
        src = given.get(section)
        src = src.get(sub) if isinstance(src, dict) and sub else src
        if isinstance(src, dict) and isinstance(src.get("file"), str):
            dst = data[section][sub] if sub else data[section]
            dst["file"] = src["file"]
    config = validate_mapping(data, str(path))
    try:
        config = resolve_trace(config)
    except ConfigError as exc:
        raise exc.with_source(str(path)) from None
    return LoadedScenario(config=config, source=str(path), text=text, overrides=tuple(extra), empty=empty)
