"""Paired comparison of runs by seed: the logic behind ``netsim compare``.

A *row* is one run: a mapping of column to value, as a sweep's ``results.csv`` (strings),
its ``results.parquet`` (typed values) or :func:`load_rows` on MCAP logs give it. Its
*key columns* are the settings that vary between runs (``planner.kind``,
``users.speed_mps``...); the other columns are the run's identity (``run_id``, ``point``,
``seed``, ``status``...) and its metrics (the fields of
:class:`~netsim.analysis.summary.RunSummary`).

:func:`compare_rows` takes one key, ``by``, and a baseline value of it. For every other
value ``v`` of ``by`` and every combination of the other keys held fixed, it pairs the
runs of ``v`` with the baseline's by seed, and gives, for each metric, the statistics of the
differences ``metric(v) - metric(baseline)`` (:func:`~netsim.analysis.stats.paired_stats`).
Runs that do not pair (a seed on one side only, a seed twice in a cell) are refused, never
dropped: a paired comparison over a silently chosen subset would be a different one.

Key values are compared by :func:`canonical` text, so that ``46``, ``46.0`` and ``"46.0"``
(from a CSV) are one value, as are ``True`` and ``"true"``.

This module imports no scipy, pyarrow or matplotlib until they are needed.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from netsim.analysis.stats import PairedStats, mean_ci, paired_stats
from netsim.analysis.summary import NOT_MEASURED, RunSummary
from netsim.errors import NetsimError

__all__ = [
    "DEFAULT_METRICS",
    "ID_COLUMNS",
    "METRICS",
    "Cell",
    "CompareError",
    "Comparison",
    "Loaded",
    "canonical",
    "cell_means",
    "companions",
    "compare_rows",
    "default_x_key",
    "load_rows",
    "paired_stats",
    "typed",
    "usable_rows",
]

Row = Mapping[str, Any]
Scalar = str | int | float | bool

METRICS: tuple[str, ...] = tuple(RunSummary.__dataclass_fields__)
DEFAULT_METRICS: tuple[str, ...] = (
    "mean_sum_mbps",
    "mean_urllc_mbps",
    "mean_embb_mbps",
    "urllc_satisfaction",
    "served_fraction",
)
ID_COLUMNS: tuple[str, ...] = ("run_id", "sweep_id", "point", "seed", "status", "error")
LOG_EXCLUDED = ("scenario.seed", "scenario.name")  # differ between logs, never a setting
LOG_ALWAYS = ("planner.kind",)

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")


class CompareError(NetsimError):
    """The runs cannot be compared as asked (unknown key or value, unpaired seeds...)."""


# --- values ------------------------------------------------------------------------------


def canonical(v: Any) -> str:
    """The text a key value is compared by: numbers in one form (``46.0`` -> ``"46"``,
    ``"0.50"`` -> ``"0.5"``), booleans as ``true``/``false``, lists element by element;
    other strings as they are (stripped), ``None`` as ``""``. A numpy scalar is taken by its
    text (``np.int64(3)`` is ``"3"``, ``np.float32(0.1)`` is ``"0.1"``)."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return _float_text(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(canonical(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {canonical(x)}" for k, x in v.items()) + "}"
    s = str(v).strip()
    if s.lower() in ("true", "false"):
        return s.lower()
    if _NUMBER.fullmatch(s):
        if re.fullmatch(r"[+-]?\d+", s):
            return str(int(s))
        return _float_text(float(s))
    if s.lower() in ("nan", "inf", "+inf", "-inf", "infinity", "-infinity"):
        return _float_text(float(s))
    if s[:1] in "[{":
        try:
            return canonical(json.loads(s))
        except ValueError:
            pass
    return s


def _float_text(x: float) -> str:
    if math.isfinite(x) and x == int(x) and abs(x) < 2**53:
        return str(int(x))
    return repr(float(x))  # a numpy float64 is a float whose repr is "np.float64(...)"


def typed(text: str) -> Scalar:
    """A canonical text back as a JSON-friendly value: a number, a boolean or a string."""
    if text in ("true", "false"):
        return text == "true"
    if _NUMBER.fullmatch(text):
        return int(text) if re.fullmatch(r"[+-]?\d+", text) else float(text)
    return text


def _is_number(text: str) -> bool:
    return bool(_NUMBER.fullmatch(text))


def _order(text: str) -> tuple[int, float, str]:
    """Sort key: numbers by value, before any other text."""
    return (0, float(text), "") if _is_number(text) else (1, 0.0, text)


def _point(row: Row) -> float:
    try:
        return float(row.get("point", math.inf))
    except (TypeError, ValueError):
        return math.inf


# --- loading -----------------------------------------------------------------------------


class Loaded(NamedTuple):
    """Rows ready to compare: the usable runs, their key columns, and where they came from."""

    rows: list[dict[str, Any]]
    keys: list[str]
    source: str
    failed: tuple[dict[str, Any], ...] = ()  # runs not ok (named when they break a pair)


def load_rows(paths: Sequence[str | Path]) -> Loaded:
    """Read one sweep results folder (``results.csv``, else ``results.parquet``),
    one ``.parquet`` or ``.csv`` file, or one or more netsim MCAP logs (``*.mcap``).

    Results give their ``ok`` runs (the last row of a run id wins, as when a sweep resumes),
    in sweep order; their key columns are every column that is neither an identity column
    (:data:`ID_COLUMNS`) nor a metric. Logs give one row each (``seed``, ``log`` and the
    summary recomputed from the log); their key columns are the scenario keys whose values
    differ between the logs, except the seed and the name; ``planner.kind`` always is one.
    """
    ps = [Path(p) for p in paths]
    if not ps:
        raise CompareError("no results given")
    if all(p.suffix.lower() == ".mcap" for p in ps):
        return _load_logs(ps)
    if len(ps) > 1:
        raise CompareError(
            f"{ps[0]}: give one results folder or file, or only MCAP logs (got {len(ps)} paths)"
        )
    p = ps[0]
    if p.is_dir():
        # results.csv is appended run by run and is always current; results.parquet is
        # rewritten from it and can lag behind after a killed sweep: the CSV is the truth
        parquet, csv_path = p / "results.parquet", p / "results.csv"
        sweep_id = _definition_id(p)
        if csv_path.is_file():
            return _results(_read_csv(csv_path), str(csv_path), sweep_id)
        if parquet.is_file():
            return _results(_read_parquet(parquet), str(parquet), sweep_id)
        raise CompareError(f"{p}: no results.csv or results.parquet in this folder")
    if not p.exists():
        raise CompareError(f"{p}: no such file or folder")
    suffix = p.suffix.lower()
    if suffix == ".parquet":
        return _results(_read_parquet(p), str(p))
    if suffix == ".csv":
        return _results(_read_csv(p), str(p))
    raise CompareError(f"{p}: not a results folder, a .parquet or .csv file, or an .mcap log")


def _definition_id(folder: Path) -> str | None:
    """The sweep id of a results folder's ``sweep.json``, if it has a readable one."""
    import json

    try:
        found = json.loads((folder / "sweep.json").read_text()).get("sweep_id")
    except (OSError, ValueError, AttributeError):
        return None
    return str(found) if found else None


def _read_csv(path: Path) -> tuple[list[dict[str, Any]], list[str]]:
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            rows = [dict(r) for r in reader]
            return rows, list(reader.fieldnames or [])
    except (OSError, csv.Error, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
        raise CompareError(f"{path}: cannot read: {reason}") from None


def _read_parquet(path: Path) -> tuple[list[dict[str, Any]], list[str]]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError, pa.ArrowException) as exc:
        first = str(exc).strip().splitlines()[:1]  # the reader's first line, or what the error is
        raise CompareError(f"{path}: cannot read: {first[0] if first else type(exc).__name__}") from None
    return table.to_pylist(), list(table.column_names)


def _results(
    read: tuple[list[dict[str, Any]], list[str]], source: str, sweep_id: str | None = None
) -> Loaded:
    raw, columns = read
    if "seed" not in columns:
        raise CompareError(f"{source}: not a sweep's results (no 'seed' column)")
    keys = [c for c in columns if c not in ID_COLUMNS and c not in METRICS]
    if sweep_id is not None and "sweep_id" in columns:  # the folder's own definition only
        raw = [r for r in raw if str(r.get("sweep_id")) == sweep_id]
    ids = sorted({str(r.get("sweep_id")) for r in raw if r.get("sweep_id") not in (None, "")})
    if len(ids) > 1:
        raise CompareError(f"{source}: mixes the rows of {len(ids)} sweep definitions ({', '.join(ids)})")
    rows = usable_rows(raw)
    if not rows:
        raise CompareError(f"{source}: no successful runs (status ok)")
    failed = tuple(dict(r) for r in raw if str(r.get("status", "ok")).strip() != "ok")
    return Loaded(rows, keys, source, failed)


def usable_rows(rows: Iterable[Row]) -> list[dict[str, Any]]:
    """The runs to compare: the last row of each run id, if its status is ``ok`` (rows
    without a status all count), in the order of their ``point`` column when they have one."""
    by_id: dict[Any, dict[str, Any]] = {}
    for k, r in enumerate(rows):
        rid = r.get("run_id")
        by_id.pop(rid or k, None)  # the last row of a run goes last
        by_id[rid or k] = dict(r)
    ok = [r for r in by_id.values() if str(r.get("status", "ok")).strip() == "ok"]
    return sorted(ok, key=_point)


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _load_logs(paths: list[Path]) -> Loaded:
    import logging

    from netsim.analysis.report import summarize_log
    from netsim.log import open_log

    reader_log = logging.getLogger("netsim.log.reader")
    level = reader_log.level
    reader_log.setLevel(logging.ERROR)  # an incomplete log is refused below: no warning first
    try:
        runs = [open_log(p) for p in paths]
    finally:
        reader_log.setLevel(level)
    summaries = []
    for run in runs:
        sc = run.scenario.scenario
        expected = round((sc.duration_s - sc.warmup_s) / sc.tick_s)
        if run.truncated:
            raise CompareError(f"{run.path}: an incomplete log (cut short): refused; rerun that run")
        summaries.append(summarize_log(run))
        got = summaries[-1].ticks
        if got != expected:
            raise CompareError(
                f"{run.path}: the run measured {got} of its {expected} ticks (interrupted?): refused; "
                "rerun that run"
            )
    flats = [_flatten(r.scenario.model_dump()) for r in runs]
    names: list[str] = []
    for f in flats:
        names += [k for k in f if k not in names]
    keys = [
        k
        for k in names
        if k in LOG_ALWAYS or (k not in LOG_EXCLUDED and len({canonical(f.get(k)) for f in flats}) > 1)
    ]
    rows: list[dict[str, Any]] = []
    for run, flat, summary in zip(runs, flats, summaries, strict=True):
        row: dict[str, Any] = {"log": str(run.path), "seed": run.seed}
        row.update({k: flat.get(k) for k in keys})
        row.update(summary.as_dict())
        rows.append(row)
    source = str(paths[0]) if len(paths) == 1 else f"{paths[0]} and {len(paths) - 1} other logs"
    return Loaded(rows, keys, source)


# --- comparing ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Comparison:
    """One metric of ``by = value`` against ``by = baseline``, the other keys held at ``fixed``,
    over ``n`` runs paired by seed. Differences are value minus baseline; see
    :func:`~netsim.analysis.stats.paired_stats` for the statistics."""

    by: str
    value: str
    baseline: str
    fixed: tuple[tuple[str, str], ...]
    metric: str
    n: int
    seeds: tuple[str, ...]
    mean_baseline: float
    mean_value: float
    mean_diff: float
    sd_diff: float
    ci_low: float
    ci_high: float
    boot_low: float
    boot_high: float
    boot_method: str
    p_value: float
    p_wilcoxon: float
    effect_size: float  # Cohen's d_z = mean_diff / sd_diff
    level: float = 0.95

    @property
    def group(self) -> dict[str, str]:
        """The compared value and the fixed keys, as one mapping."""
        return {self.by: self.value, **dict(self.fixed)}

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: key values typed back (numbers, booleans), NaN as ``None``."""
        out: dict[str, Any] = {
            "group": {k: typed(v) for k, v in self.group.items()},
            "by": self.by,
            "value": typed(self.value),
            "baseline": typed(self.baseline),
            "metric": self.metric,
            "n": self.n,
            "seeds": [typed(s) for s in self.seeds],
        }
        for name in (
            "mean_baseline",
            "mean_value",
            "mean_diff",
            "sd_diff",
            "ci_low",
            "ci_high",
            "boot_low",
            "boot_high",
        ):
            out[name] = _finite(getattr(self, name))
        out["boot_method"] = self.boot_method
        for name in ("p_value", "p_wilcoxon", "effect_size", "level"):
            out[name] = _finite(getattr(self, name))
        return out


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _describe(fixed: Sequence[tuple[str, str]]) -> str:
    return ", ".join(f"{k}={v}" for k, v in fixed) or "no other keys"


def _seed_list(seeds: Iterable[str]) -> str:
    return ", ".join(sorted(seeds, key=_order))


def compare_rows(
    rows: Iterable[Row],
    keys: Sequence[str],
    by: str,
    baseline: Any = None,
    metrics: Sequence[str] = DEFAULT_METRICS,
    *,
    source: str = "the runs",
    level: float = 0.95,
    failed: Iterable[Row] = (),
) -> list[Comparison]:
    """Every value of ``by`` against ``baseline``, the other ``keys`` held fixed, paired by seed.

    ``rows`` may come straight from ``csv.DictReader`` on a ``results.csv``: only usable runs
    are taken (:func:`usable_rows`). The default baseline is the first value of ``by`` in
    sweep order (the ``point`` column), or the smallest value when the rows have no
    ``point`` (logs). Comparisons come value by value (in that same order), then group by
    group, then metric by metric. ``source`` names the input in error messages.

    Raises :class:`CompareError` (one line) on an unknown key, value or metric, when ``by``
    has a single value, when the runs of a group do not pair one to one by seed or give
    fewer than two pairs (naming the ``failed`` runs that broke a pair), and when the two
    runs of a pair measured different lengths of time (``simulated_s``).
    """
    runs = usable_rows(rows)
    keys = list(keys)
    if by not in keys:
        known = ", ".join(keys) if keys else "none: no key varies between these runs"
        raise CompareError(f"{source}: unknown key {by!r} for --by; keys: {known}")
    metrics = list(metrics) or list(DEFAULT_METRICS)
    for m in metrics:
        if m not in METRICS:
            raise CompareError(f"unknown metric {m!r}; metrics: {', '.join(METRICS)}")
        if runs and m not in runs[0]:
            raise CompareError(f"{source}: no column {m!r} (results of an older netsim?)")
    if not runs:
        raise CompareError(f"{source}: no successful runs (status ok)")
    together = companions(runs, keys, by)
    others = [k for k in keys if k != by and k not in together]
    in_sweep_order = any("point" in r for r in runs)

    # cells[fixed][value][seed] -> the rows of that run (more than one is an error)
    cells: dict[tuple[tuple[str, str], ...], dict[str, dict[str, list[dict[str, Any]]]]] = {}
    values: list[str] = []
    for r in runs:
        v = canonical(r.get(by))
        fixed = tuple((k, canonical(r.get(k))) for k in others)
        cells.setdefault(fixed, {}).setdefault(v, {}).setdefault(canonical(r.get("seed")), []).append(r)
        if v not in values:
            values.append(v)
    if not in_sweep_order:
        values.sort(key=_order)
        cells = dict(sorted(cells.items(), key=lambda kv: [_order(v) for _, v in kv[0]]))
    if baseline is None:
        base = values[0]
    else:
        base = canonical(baseline)
        if base not in values:
            raise CompareError(
                f"{source}: unknown baseline {baseline!r} for {by}; values: {', '.join(values)}"
            )
    if len(values) < 2:
        raise CompareError(f"{source}: {by} has one value only ({values[0]}): nothing to compare")

    broken = {
        (canonical(r.get(by)), tuple((k, canonical(r.get(k))) for k in others), canonical(r.get("seed")))
        for r in failed
    }
    out: list[Comparison] = []
    for v in values:
        if v == base:
            continue
        for fixed, by_value in cells.items():
            if v not in by_value:
                continue
            lost = {s for (val, fx, s) in broken if fx == fixed and val in (v, base)}
            pairs = _pairs(by_value.get(base, {}), by_value[v], by, v, base, fixed, source, lost)
            seeds = tuple(sorted(pairs, key=_order))
            for m in metrics:
                b = [_metric(pairs[s][0], m, source) for s in seeds]
                x = [_metric(pairs[s][1], m, source) for s in seeds]
                st: PairedStats = paired_stats([xi - bi for xi, bi in zip(x, b, strict=True)], level)
                out.append(
                    Comparison(
                        by=by,
                        value=v,
                        baseline=base,
                        fixed=fixed,
                        metric=m,
                        n=st["n"],
                        seeds=seeds,
                        mean_baseline=math.fsum(b) / len(b),
                        mean_value=math.fsum(x) / len(x),
                        mean_diff=st["mean_diff"],
                        sd_diff=st["sd_diff"],
                        ci_low=st["ci_low"],
                        ci_high=st["ci_high"],
                        boot_low=st["boot_low"],
                        boot_high=st["boot_high"],
                        boot_method=st["boot_method"],
                        p_value=st["p_value"],
                        p_wilcoxon=st["p_wilcoxon"],
                        effect_size=st["effect_size"],
                        level=level,
                    )
                )
    return out


def _pairs(
    base_cell: Mapping[str, list[dict[str, Any]]],
    cell: Mapping[str, list[dict[str, Any]]],
    by: str,
    v: str,
    base: str,
    fixed: tuple[tuple[str, str], ...],
    source: str,
    lost: set[str] = frozenset(),  # type: ignore[assignment]
) -> dict[str, tuple[dict[str, Any], dict[str, Any]]]:
    """seed -> (baseline run, value run); refuses whatever does not pair one to one."""
    where = f"{source}: {by}={v} vs baseline {by}={base} ({_describe(fixed)})"
    for name, c in ((base, base_cell), (v, cell)):
        dup = [s for s, rs in c.items() if len(rs) > 1]
        if dup:
            logs = _logs(r for s in dup for r in c[s])
            raise CompareError(
                f"{where}: seed {_seed_list(dup)} appears more than once for {by}={name}{logs}; "
                "each seed must be one run"
            )
    if not base_cell:
        raise CompareError(f"{where}: no baseline runs in this group (seeds {_seed_list(cell)})")
    only_v = set(cell) - set(base_cell)
    only_b = set(base_cell) - set(cell)
    if only_v or only_b:
        parts = [
            f"seeds only for {by}={name}: {_seed_list(s)}" for name, s in ((v, only_v), (base, only_b)) if s
        ]
        logs = _logs(
            [r for s in sorted(only_v, key=_order) for r in cell[s]]
            + [r for s in sorted(only_b, key=_order) for r in base_cell[s]]
        )
        why = lost & (only_v | only_b)
        note = (
            f" (the other run of seed {_seed_list(why)} failed: see its error in the results)" if why else ""
        )
        raise CompareError(f"{where}: unpaired runs, {'; '.join(parts)}{note}{logs}")
    if len(cell) < 2:
        raise CompareError(
            f"{where}: {len(cell)} paired seed ({_seed_list(cell)}); a paired comparison needs at least 2"
        )
    pairs = {s: (base_cell[s][0], cell[s][0]) for s in cell}
    for s, (b, x) in pairs.items():
        tb, tx = b.get("simulated_s"), x.get("simulated_s")
        if tb is not None and tx is not None and canonical(tb) != canonical(tx):
            raise CompareError(
                f"{where}: seed {s}: the two runs measured different times ({tb} s and {tx} s): "
                "compare runs of one length"
            )
    return pairs


def _logs(rows: Iterable[Mapping[str, Any]]) -> str:
    names = [str(r["log"]) for r in rows if r.get("log")]
    return f" (logs {', '.join(names)})" if names else ""


def _metric(row: Mapping[str, Any], m: str, source: str) -> float:
    v = row.get(m)
    who = row.get("run_id") or row.get("log") or f"seed {row.get('seed')}"
    try:
        x = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise CompareError(f"{source}: run {who}: {m} is not a number ({v!r})") from None
    if m in NOT_MEASURED and x < 0:  # -1 marks "not measured", never a value to average
        raise CompareError(f"{source}: run {who}: {m} was not measured in this run (-1)")
    if math.isnan(x):  # undefined for that run (no URLLC user, nobody served): nothing to pair
        raise CompareError(
            f"{source}: run {who}: {m} is undefined in this run (NaN: no user it applies to); "
            "compare another metric"
        )
    return x


# --- for plots ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Cell:
    """The runs of one (value of ``by``, fixed keys): a metric's mean and its t interval."""

    value: str
    fixed: tuple[tuple[str, str], ...]
    n: int
    mean: float
    low: float
    high: float


def cell_means(
    rows: Iterable[Row], keys: Sequence[str], by: str, metric: str, level: float = 0.95
) -> list[Cell]:
    """Mean of ``metric`` over the seeds of every (value of ``by``, other keys) cell, with its
    Student-t interval (NaN bounds for a single run)."""
    groups: dict[tuple[str, tuple[tuple[str, str], ...]], list[float]] = {}
    runs = usable_rows(rows)
    together = companions(runs, keys, by)
    others = [k for k in keys if k != by and k not in together]
    for r in runs:
        fixed = tuple((k, canonical(r.get(k))) for k in others)
        groups.setdefault((canonical(r.get(by)), fixed), []).append(_metric(r, metric, "the runs"))
    out = []
    for (v, fixed), xs in groups.items():
        m, low, high = mean_ci(xs, level)
        out.append(Cell(v, fixed, len(xs), m, low, high))
    return out


def companions(rows: Iterable[Row], keys: Sequence[str], key: str) -> set[str]:
    """The keys that vary with ``key`` one to one (a sweep's ``[zip]`` partners): each value of
    ``key`` comes with a single value of the other and back, over at least two values. Held
    fixed, such a key would split every group of ``key`` into cells of one value each, so
    comparisons and plots along ``key`` carry them along instead."""
    runs = usable_rows(rows)
    mine = [canonical(r.get(key)) for r in runs]
    out: set[str] = set()
    if len(set(mine)) < 2:
        return out
    for k in keys:
        if k == key:
            continue
        forward: dict[str, str] = {}
        back: dict[str, str] = {}
        pairs = zip(mine, (canonical(r.get(k)) for r in runs), strict=True)
        if all(forward.setdefault(a, b) == b and back.setdefault(b, a) == a for a, b in pairs):
            out.add(k)
    return out


def default_x_key(rows: Iterable[Row], keys: Sequence[str], by: str) -> str | None:
    """The first key other than ``by`` whose values are all numbers, at least two distinct."""
    runs = usable_rows(rows)
    for k in keys:
        if k == by:
            continue
        vals = {canonical(r.get(k)) for r in runs}
        if len(vals) > 1 and all(_is_number(v) for v in vals):
            return k
    return None
