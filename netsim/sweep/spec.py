"""Sweep files: a base scenario, a grid of overrides and a number of seeds.

```toml
[sweep]
name = "fig3a"
base = "../urban.toml"        # relative to this file
seeds = 20                    # seeds seed_start, seed_start + 1, ...
seed_start = 1
duration_s = 90.0             # optional: every run's scenario.duration_s

[set]                         # optional: overrides applied to every run
"users.count" = 35

[grid]                        # the cartesian product of these lists
"uavs.coverage_radius_m" = [30.0, 38.0, 46.0]
"planner.kind" = ["paper", "exact"]

[zip]                         # optional: lists of one length that vary together, one axis
"uavs.altitude_m" = [22.0, 40.0, 80.0]
"buildings.height_m" = [[5.5, 19.25], [10.0, 35.0], [10.0, 35.0]]
```

Every (grid point, seed) is one task. Every point is validated against the
base scenario before anything runs, so a bad key or value fails at once with
one line naming the sweep file and the key.

Identity. A run's id hashes everything that decides its result: the resolved
scenario (the base file's content with every override applied and validated),
the content of every file it reads (a GeoJSON city), the seed, netsim's
version and a hash of its source code; so an edited base file, city or netsim
never reuses an old row (and a run checks, when it starts, that its scenario
still has the identity the sweep was loaded with). The
sweep's id hashes the same for every grid point, without the seeds: more seeds
extend a sweep, any other change makes it a different sweep.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from netsim import __version__, budget
from netsim.config.loader import apply_overrides, read_toml, resolve_paths, resolve_trace, validate_mapping
from netsim.config.schema import NAME_PATTERN, Scenario
from netsim.errors import ConfigError
from netsim.inputs import CITY_LIMIT, InputError, read_capped
from netsim.world.traces import TRACE_LIMIT

Scalar = int | float | str | bool
KEY_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)+")  # section.key, dotted


class _SweepSection(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)
    name: Annotated[str, Field(min_length=1, max_length=64, pattern=NAME_PATTERN)]
    base: Annotated[str, Field(min_length=1)]
    seeds: Annotated[int, Field(ge=1, le=100_000)] = 1
    seed_start: Annotated[int, Field(ge=0, lt=2**62)] = 0
    duration_s: Annotated[float, Field(gt=0, le=864000, allow_inf_nan=False)] | None = None


class _SweepFile(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)
    sweep: _SweepSection
    set: dict[str, Scalar | list[Scalar]] = {}
    grid: dict[str, Annotated[list[Scalar | list[Scalar]], Field(min_length=1)]] = {}
    zip: dict[str, Annotated[list[Scalar | list[Scalar]], Field(min_length=1)]] = {}


def toml_value(v: Any) -> str:
    """A Python value as a TOML literal, for a ``key=value`` override (``inf`` as TOML spells
    it, where JSON has no word for it)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return json.dumps(v)


@dataclass(frozen=True)
class Task:
    """One run of a sweep: a grid point and a seed."""

    run_id: str
    point_index: int
    point: tuple[tuple[str, Scalar], ...]
    seed: int
    base: str
    overrides: tuple[str, ...]
    sweep_id: str = ""
    identity: str = ""  # point_identity of the scenario when the sweep was loaded

    @property
    def point_dict(self) -> dict[str, Any]:
        return dict(self.point)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def point_identity(sc: Scenario) -> str:
    """What decides a grid point's results, seed aside: the resolved scenario, the content of
    the files it reads and netsim's version, as canonical JSON."""
    doc = sc.model_dump(mode="json")
    doc["scenario"].pop("seed")
    files: dict[str, str] = {}
    inputs = []
    if sc.buildings.kind == "file" and sc.buildings.file:
        inputs.append(("buildings.file", sc.buildings.file, CITY_LIMIT, doc["buildings"]))
    if sc.users.mobility == "trace" and sc.users.trace.file:
        inputs.append(("users.trace.file", sc.users.trace.file, TRACE_LIMIT, doc["users"]["trace"]))
    for key, path, limit, section in inputs:
        try:
            files[key] = _sha256(read_capped(path, limit))
        except InputError as exc:
            raise ConfigError(key, f"{path}: {exc}") from None
        except OSError as exc:
            raise ConfigError(key, f"cannot read: {exc.strerror or exc}") from None
        section.pop("file")  # where the file lives does not matter, what it holds does
    doc_all = {"netsim": __version__, "code": code_fingerprint(), "scenario": doc, "files": files}
    return json.dumps(doc_all, sort_keys=True)


def code_fingerprint() -> str:
    """A hash of netsim's own source files: a changed netsim (not only a new version number)
    is a new definition, so its runs never mix with older ones."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        root = Path(__file__).resolve().parents[1]
        h = hashlib.sha256()
        for path in sorted(root.rglob("*.py")):
            h.update(str(path.relative_to(root)).encode())
            h.update(path.read_bytes())
        _FINGERPRINT = h.hexdigest()[:16]
    return _FINGERPRINT


_FINGERPRINT: str | None = None


@dataclass(frozen=True)
class Sweep:
    name: str
    source: str
    base: str
    fixed: tuple[tuple[str, Any], ...]
    grid_keys: tuple[str, ...]
    points: tuple[tuple[tuple[str, Any], ...], ...]
    seeds: tuple[int, ...]
    duration_s: float | None
    identities: tuple[str, ...]  # per point: point_identity of its resolved scenario
    zipped: tuple[tuple[str, tuple[Any, ...]], ...] = ()  # the [zip] lists (their keys end grid_keys)

    @property
    def set_keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.fixed)

    @property
    def key_columns(self) -> tuple[str, ...]:
        """Every [set] key, then every [grid] key: one results column each."""
        return (*self.set_keys, *(k for k in self.grid_keys if k not in self.set_keys))

    @property
    def sweep_id(self) -> str:
        """The hash of the definition: every point's identity, in order; seeds left out."""
        return _sha256(json.dumps(self.identities).encode())[:16]

    def overrides(self, point: tuple[tuple[str, Any], ...], seed: int | None = None) -> tuple[str, ...]:
        out = tuple(f"{key}={toml_value(v)}" for key, v in (*self.fixed, *point))
        if self.duration_s is not None:
            out += (f"scenario.duration_s={self.duration_s!r}",)
        if seed is not None:
            out += (f"scenario.seed={seed}",)
        return out

    def tasks(self) -> list[Task]:
        out = []
        for k, point in enumerate(self.points):
            for seed in self.seeds:
                digest = _sha256(json.dumps([self.identities[k], seed]).encode())[:12]
                row_point = (*self.fixed, *point)
                run_id = f"{k:04d}-{seed}-{digest}"
                overrides = self.overrides(point, seed)
                task = Task(
                    run_id, k, row_point, seed, self.base, overrides, self.sweep_id, self.identities[k]
                )
                out.append(task)
        return out

    def definition(self) -> dict[str, Any]:
        """What ``sweep.json`` records beside the results."""
        return {
            "sweep_id": self.sweep_id,
            "name": self.name,
            "source": self.source,
            "base": self.base,
            "netsim": __version__,
            "set": dict(self.fixed),
            "grid": {
                k: _distinct(dict(p)[k] for p in self.points)
                for k in self.grid_keys
                if k not in dict(self.zipped)
            },
            "zip": {k: list(v) for k, v in self.zipped},  # as given: the i-th values go together
            "seeds": list(self.seeds),
            "duration_s": self.duration_s,
        }


def _distinct(values: Iterable[Any]) -> list[Any]:
    """The distinct values in first-seen order (lists too: a swept ``[low, high]`` range)."""
    seen: dict[str, Any] = {}
    for v in values:
        seen.setdefault(json.dumps(v), v)
    return list(seen.values())


MAX_POINTS = 10_000  # grid points of one sweep (each is validated before anything runs)
MAX_TASKS = 1_000_000  # runs of one sweep (points x seeds)


def load_sweep(path: str | Path, max_memory_gib: float | None = None) -> Sweep:
    """Read and validate a sweep file; every grid point is checked against the base scenario,
    built with the first seed, and its run's memory estimated against ``max_memory_gib``
    (default: 80 % of this machine's memory)."""
    src = str(path)
    data, _ = read_toml(path)
    if "sweep" not in data and set(data) & set(Scenario.model_fields):
        raise ConfigError(
            None, "a scenario file, not a sweep file (no [sweep] section): run it with netsim run", src
        )
    try:
        spec = _SweepFile.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = err["loc"]
        if len(loc) >= 2 and loc[0] in ("set", "grid", "zip"):
            # the table and the scenario key; the rest of pydantic's path (a list index, the
            # branch of a union it tried) names no key
            key = f"{loc[0]}.{loc[1]}"
            if err["type"] == "too_short":
                msg = "must be a non-empty list of values"
            elif loc[0] == "set":
                msg = "must be a number, a string, a boolean or a list of them"
            else:
                msg = "must be a list of values: numbers, strings, booleans or lists of them"
        else:
            key = ".".join(str(p) for p in loc if not isinstance(p, int))
            msg = (
                "unknown key"
                if err["type"] == "extra_forbidden"
                else str(err["msg"]).replace("Input should be", "must be")
            )
        raise ConfigError(key or None, msg, src) from None
    for table, keys_in in (("set", spec.set), ("grid", spec.grid), ("zip", spec.zip)):
        for k in keys_in:
            if not KEY_PATH.fullmatch(k):
                raise ConfigError(table, f"{k!r} is not a key path such as users.count", src)
    base = (Path(path).parent / spec.sweep.base).resolve()
    try:
        base_data, _ = read_toml(base)
    except ConfigError as exc:
        raise ConfigError("sweep.base", f"{base}: {exc.message}", src) from None
    lengths = {len(v) for v in spec.zip.values()}
    if len(lengths) > 1:
        lead = next(iter(spec.zip))
        odd = next(k for k, v in spec.zip.items() if len(v) != len(spec.zip[lead]))
        raise ConfigError(
            f"zip.{odd}",
            f"has {len(spec.zip[odd])} values, {lead} has {len(spec.zip[lead])}: "
            "the lists of [zip] vary together and need one length",
            src,
        )
    clash_zip = sorted(set(spec.zip) & (set(spec.grid) | set(spec.set)))
    if clash_zip:
        raise ConfigError(f"zip.{clash_zip[0]}", "is also in [set] or [grid]: a key is swept once", src)
    keys = (*spec.grid, *spec.zip)
    zipped: list[tuple[Any, ...]] = list(zip(*spec.zip.values(), strict=True)) or [()]
    n_points = math.prod(len(v) for v in spec.grid.values()) * len(zipped)
    if n_points > MAX_POINTS:  # counted before a single point is built
        raise ConfigError("grid", f"{n_points:,} grid points, over the cap of {MAX_POINTS:,}", src)
    if n_points * spec.sweep.seeds > MAX_TASKS:
        raise ConfigError(
            "sweep.seeds",
            f"{n_points:,} points x {spec.sweep.seeds:,} seeds = {n_points * spec.sweep.seeds:,} runs, "
            f"over the cap of {MAX_TASKS:,}",
            src,
        )
    points = tuple(  # one value per [grid] key, then the [zip] keys' values of one index
        tuple(zip(keys, (*combo, *together), strict=True))
        for combo in itertools.product(*spec.grid.values())
        for together in zipped
    )
    fixed = tuple(spec.set.items())
    clash = sorted(set(spec.set) & set(spec.grid))
    if clash:
        raise ConfigError(f"grid.{clash[0]}", "is also in [set]: a key is either fixed or swept", src)
    for table, keys_in in (("set", spec.set), ("grid", spec.grid), ("zip", spec.zip)):
        for key, where in (("scenario.seed", "seeds and seed_start"), ("scenario.duration_s", "duration_s")):
            if key in keys_in:
                raise ConfigError(f"{table}.{key}", f"is set by the sweep itself: use [sweep] {where}", src)
    seeds = tuple(range(spec.sweep.seed_start, spec.sweep.seed_start + spec.sweep.seeds))
    draft = Sweep(
        spec.sweep.name, src, str(base), fixed, keys, points or ((),), seeds, spec.sweep.duration_s, ()
    )
    from netsim.engine import build_world  # the engine (and its kernels) only once a sweep is read

    identities = []
    for point in draft.points:
        try:
            data = apply_overrides(base_data, draft.overrides(point))
            resolve_paths(data, base)
            identities.append(point_identity(resolve_trace(validate_mapping(data, src))))
            # built, not only validated: the first seed's world, and the run's memory estimate
            first = apply_overrides(base_data, draft.overrides(point, seeds[0]))
            resolve_paths(first, base)
            sc = resolve_trace(validate_mapping(first, src))
            budget.check(budget.estimate(sc), budget.limit_bytes(max_memory_gib))
            build_world(sc)
        except ConfigError as exc:
            where = ", ".join(f"{k}={v}" for k, v in point)
            raise ConfigError(
                exc.key, exc.message + (f" (grid point {where})" if where else ""), src
            ) from None
    return Sweep(
        spec.sweep.name,
        src,
        str(base),
        fixed,
        keys,
        draft.points,
        seeds,
        spec.sweep.duration_s,
        tuple(identities),
        tuple((k, tuple(v)) for k, v in spec.zip.items()),
    )
