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
```

Every (grid point, seed) is one task. Every point is validated against the
base scenario before anything runs, so a bad key or value fails at once with
one line naming the sweep file and the key.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from netsim.config.loader import apply_overrides, read_toml, validate_mapping
from netsim.errors import ConfigError

Scalar = int | float | str | bool


class _SweepSection(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)
    name: Annotated[str, Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
    base: Annotated[str, Field(min_length=1)]
    seeds: Annotated[int, Field(ge=1, le=100_000)] = 1
    seed_start: Annotated[int, Field(ge=0, lt=2**62)] = 0
    duration_s: Annotated[float, Field(gt=0, le=864000, allow_inf_nan=False)] | None = None


class _SweepFile(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)
    sweep: _SweepSection
    set: dict[str, Scalar | list[Scalar]] = {}
    grid: dict[str, Annotated[list[Scalar | list[Scalar]], Field(min_length=1)]] = {}


def toml_value(v: Any) -> str:
    """A Python value as a TOML literal, for a ``key=value`` override."""
    return json.dumps(v) if not isinstance(v, bool) else ("true" if v else "false")


@dataclass(frozen=True)
class Task:
    """One run of a sweep: a grid point and a seed."""

    run_id: str
    point_index: int
    point: tuple[tuple[str, Scalar], ...]
    seed: int
    base: str
    overrides: tuple[str, ...]

    @property
    def point_dict(self) -> dict[str, Any]:
        return dict(self.point)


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

    def tasks(self) -> list[Task]:
        out = []
        for k, point in enumerate(self.points):
            for seed in self.seeds:
                items = [*self.fixed, *point]
                overrides = tuple(f"{key}={toml_value(v)}" for key, v in items)
                if self.duration_s is not None:
                    overrides += (f"scenario.duration_s={self.duration_s!r}",)
                overrides += (f"scenario.seed={seed}",)
                digest = hashlib.sha1(json.dumps([self.base, overrides]).encode()).hexdigest()[:12]
                out.append(Task(f"{k:04d}-{seed}-{digest}", k, point, seed, self.base, overrides))
        return out


def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep file; every grid point is checked against the base scenario."""
    src = str(path)
    data, _ = read_toml(path)
    try:
        spec = _SweepFile.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in err["loc"] if not isinstance(p, int))
        msg = (
            "unknown key"
            if err["type"] == "extra_forbidden"
            else str(err["msg"]).replace("Input should be", "must be")
        )
        raise ConfigError(key or None, msg, src) from None
    base = (Path(path).parent / spec.sweep.base).resolve()
    try:
        base_data, _ = read_toml(base)
    except ConfigError as exc:
        raise ConfigError("sweep.base", f"{base}: {exc.message}", src) from None
    keys = tuple(spec.grid)
    points = tuple(tuple(zip(keys, combo, strict=True)) for combo in itertools.product(*spec.grid.values()))
    fixed = tuple(spec.set.items())
    for point in points or ((),):
        items = [f"{k}={toml_value(v)}" for k, v in (*fixed, *point)]
        if spec.sweep.duration_s is not None:
            items.append(f"scenario.duration_s={spec.sweep.duration_s!r}")
        try:
            validate_mapping(apply_overrides(base_data, items), src)
        except ConfigError as exc:
            where = ", ".join(f"{k}={v}" for k, v in point)
            raise ConfigError(
                exc.key, exc.message + (f" (grid point {where})" if where else ""), src
            ) from None
    seeds = tuple(range(spec.sweep.seed_start, spec.sweep.seed_start + spec.sweep.seeds))
    return Sweep(spec.sweep.name, src, str(base), fixed, keys, points or ((),), seeds, spec.sweep.duration_s)
