"""Running a sweep: one task per (grid point, seed), serially or on a Dask cluster.

Results are one row per run (the grid values, the seed, the status and every
summary metric), appended to ``results.csv`` as runs finish and collected in
``results.parquet`` (rewritten as the sweep goes and at its end, sorted by
point and seed). Re-running resumes: runs already ``ok`` in ``results.csv`` are
skipped, failed ones run again. Rows depend only on the task, never on the
executor or the order of completion.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import math
import sys
import threading
import time
import traceback
import urllib.parse
from collections.abc import Callable, Generator, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from netsim.analysis.summary import RunSummary
from netsim.errors import NetsimError, OutputError, printable
from netsim.signals import critical, interruption, settle, shielded
from netsim.sweep import warm
from netsim.sweep.spec import Sweep, Task, point_identity
from netsim.warmup import BLAS_THREADS

METRICS = tuple(RunSummary.__dataclass_fields__)

log = logging.getLogger(__name__)


def run_task(task: Task, log_dir: str | None = None) -> dict[str, Any]:
    """Run one task and return its row; a failure is a row with its error. An interruption
    (SIGINT / SIGTERM in a serial sweep) is raised, and the run's partial log removed: the
    run has no row, and is run again when the sweep resumes."""
    from netsim.config import load_scenario
    from netsim.engine import Simulation, build_world
    from netsim.record import NullSink, Sink
    from netsim.record.mcap_sink import McapSink

    row = _row_head(task)
    sink: Sink = NullSink()
    try:
        loaded = load_scenario(task.base, task.overrides, set_paths_from=Path(task.base).parent)
        if task.identity and point_identity(loaded.config) != task.identity:
            raise OutputError(
                "the base scenario or a file it reads changed while the sweep ran: run the sweep "
                "again (it is now another definition)"
            )
        world = build_world(loaded.config)
        if log_dir is not None:
            # the sweep owns its folder: a task run again replaces its own earlier attempt, and
            # the partial logs of attempts that were interrupted or whose worker was killed
            with critical():
                sink = McapSink.open(Path(log_dir) / f"{task.run_id}.mcap", loaded, force=True)
            for stale in sink.atomic.stale if sink.atomic else ():
                stale.unlink(missing_ok=True)
        result = Simulation(world, sink).run()  # planner wall time is always recorded
        row.update(status="ok", error="", **result.summary.as_dict())
    except BaseException as exc:  # a failed run is recorded, and the sweep goes on
        stop = interruption(exc)
        if stop is not None or not isinstance(exc, Exception):  # not a failure: the sweep stops
            with shielded():  # the run will be run again: its partial log goes
                if isinstance(sink, McapSink) and sink.partial is not None:
                    sink.abandon()
                    sink.partial.unlink(missing_ok=True)
            if stop is not None and stop is not exc:  # wrapped (a compiled kernel, a class body)
                raise stop from None
            raise
        if hasattr(sink, "abandon"):  # its log stays partial; its writing thread ends
            sink.abandon()
        msg = str(exc) if isinstance(exc, NetsimError) else f"{type(exc).__name__}: {exc}"
        where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        if where is not None and not isinstance(exc, NetsimError):
            msg += f" ({Path(where.filename).name}:{where.lineno})"
        row.update(status="failed", error=msg.replace("\n", " ")[:500], **{m: math.nan for m in METRICS})
    return row


def _row_head(task: Task) -> dict[str, Any]:
    return {
        "run_id": task.run_id,
        "sweep_id": task.sweep_id,
        "point": task.point_index,
        **task.point_dict,
        "seed": task.seed,
    }


def columns(sweep: Sweep) -> list[str]:
    """results.csv's columns: ids, every [set] and [grid] key, seed, status, the metrics."""
    return ["run_id", "sweep_id", "point", *sweep.key_columns, "seed", "status", "error", *METRICS]


def read_rows(path: Path) -> dict[str, dict[str, Any]]:
    """Rows of an existing results.csv by run id (the last row of a run wins)."""
    if not path.exists():
        return {}
    rows: dict[str, dict[str, Any]] = {}
    try:
        with open(path, newline="") as f:
            lines = f.read().splitlines(keepends=True)
        reader = csv.DictReader(lines)
        for r in reader:
            if _row_ok(r):
                rows[r["run_id"]] = dict(r)
            elif reader.line_num == len(lines):
                # the last line cut by a kill: its run simply runs again
                log.warning("%s: line %d is incomplete; that run will run again", path, reader.line_num)
            else:
                raise OutputError(
                    f"{path}: line {reader.line_num} is damaged (missing or extra fields, an unknown "
                    "status or a metric that is not a number); repair or remove it, or use --force-new"
                )
    except (OSError, csv.Error, UnicodeDecodeError) as exc:
        raise OutputError(f"{path}: cannot read the results to resume: {printable(str(exc), 200)}") from None
    return rows


def _row_ok(r: dict[Any, Any]) -> bool:
    """A whole row: every column present, nothing extra, a known status, numbers where 'ok'."""
    if None in r or any(v is None for v in r.values()) or not r.get("run_id"):
        return False
    if r.get("status") not in ("ok", "failed"):
        return False
    if r["status"] == "ok":
        try:
            [float(r[m]) for m in METRICS if m in r]
            int(r["point"]), int(r["seed"])
        except ValueError:
            return False
    return True


@dataclass
class Results:
    """The results folder: CSV appended row by row, Parquet rewritten."""

    out: Path
    cols: list[str]

    @property
    def csv_path(self) -> Path:
        return self.out / "results.csv"

    @property
    def parquet_path(self) -> Path:
        return self.out / "results.parquet"

    def open(self) -> None:
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            if not self.csv_path.exists():  # whole or not at all: an empty file would be damaged
                tmp = self.csv_path.with_name(self.csv_path.name + ".tmp")
                with critical():
                    with open(tmp, "w", newline="") as f:
                        csv.writer(f).writerow(self.cols)
                    tmp.replace(self.csv_path)
        except OSError as exc:
            raise OutputError(f"{self.out}: cannot write results: {exc.strerror or exc}") from None

    def append(self, row: dict[str, Any]) -> None:
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow([_cell(row.get(c, "")) for c in self.cols])

    def write_parquet(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = sorted(read_rows(self.csv_path).values(), key=lambda r: (int(r["point"]), int(r["seed"])))
        table = {c: [_typed(r.get(c, "")) for r in rows] for c in self.cols}
        tmp = self.parquet_path.with_suffix(".parquet.tmp")
        with critical():  # no stray .tmp: a signal meanwhile is raised once it is in place
            pq.write_table(pa.table({c: _column(v) for c, v in table.items()}), tmp)
            tmp.replace(self.parquet_path)


def _cell(v: Any) -> Any:
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return json.dumps(v) if isinstance(v, list | dict) else v


def _typed(v: str) -> Any:
    for conv in (int, float):
        try:
            return conv(v)
        except (TypeError, ValueError):
            pass
    if v in ("True", "False"):
        return v == "True"
    return v


def _column(values: list[Any]) -> Any:
    import pyarrow as pa

    if values and all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return pa.array(values, type=pa.int64())
    if values and all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return pa.array([float(v) for v in values], type=pa.float64())
    return pa.array([str(v) for v in values], type=pa.string())


def serial_results(tasks: Iterable[Task], log_dir: str | None) -> Generator[dict[str, Any], None, None]:
    for task in tasks:
        yield run_task(task, log_dir)


def dask_results(
    tasks: list[Task], log_dir: str | None, workers: int, scheduler: str | None
) -> Generator[dict[str, Any], None, None]:
    """Run on a LocalCluster bound to 127.0.0.1 (or an existing scheduler); rows as they finish."""
    if scheduler is None:
        with _ONE_LOCAL_CLUSTER:
            yield from _dask_results(tasks, log_dir, workers, scheduler)
    else:
        yield from _dask_results(tasks, log_dir, workers, scheduler)


# sweeps on a local cluster in two threads of one process hung about one time in five, or one
# ended with no row and no error (Dask's clusters side by side, spawned or forked workers
# alike): they run one after the other (re-entrant: a sweep started from an on_row callback)
_ONE_LOCAL_CLUSTER = threading.RLock()


def _dask_results(
    tasks: list[Task], log_dir: str | None, workers: int, scheduler: str | None
) -> Generator[dict[str, Any], None, None]:
    # first, before Dask is imported: the workers' warm server starts meanwhile (sweep/warm.py)
    warmed = scheduler is None and warm.acquire()
    forked = False
    try:
        from distributed import Client, as_completed

        with contextlib.ExitStack() as stack:
            cluster = None
            if scheduler is None:
                cluster, client, forked = local_cluster(stack, workers, warmed)
            else:
                try:
                    client = Client(scheduler_address(scheduler), timeout="10s")
                except (OSError, TimeoutError) as exc:
                    raise OutputError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
            try:
                futures = {
                    client.submit(run_task, t, log_dir, key=f"netsim-{t.run_id}", pure=False): t
                    for t in tasks
                }
                for fut in as_completed(futures):
                    task = futures[fut]
                    try:
                        yield fut.result()
                    except Exception as exc:  # e.g. KilledWorker: the run is recorded as failed
                        row = {
                            **_row_head(task),
                            "status": "failed",
                            "error": f"{type(exc).__name__}: {exc}"[:500],
                            **{m: math.nan for m in METRICS},
                        }
                        yield row
            finally:  # also when closed after an interruption outside it: the close may take seconds
                if sys.exc_info()[1] is not None:  # stopped early: a worker killed amid its run
                    logging.getLogger("distributed.nanny").addFilter(_killed_amid_a_run)  # is its doing
                settle()
                client.close()
                if cluster is not None:
                    cluster.close()
    except BaseException:  # stopped (or failed): the server, maybe amid its warm-up, is killed
        if warmed:
            warm.release(kill=True)
        raise
    if warmed:
        warm.release(kill=not forked)  # not forked: the server failed them


class _ServerDied(logging.Filter):
    """Drops, until ``until`` (time.monotonic), the error a nanny logs when the warm server it
    forks from dies: while the warm cluster starts (it is then started again with spawned
    workers, which report their own failures), and for a while after a stopped sweep killed it
    (the nanny, in Dask's thread, logs it after the command has moved on)."""

    until = 0.0

    def filter(self, record: logging.LogRecord) -> bool:
        return time.monotonic() >= self.until or not str(record.msg).startswith("Failed to start process")


_SERVER_DIED = _ServerDied()


def local_cluster(stack: contextlib.ExitStack, workers: int, warmed: bool) -> tuple[Any, Any, bool]:
    """A LocalCluster and its client, its workers forked from the warm server where ``warmed``
    (the setting held on ``stack``, for a worker Dask restarts too), and whether they are. If
    that cluster fails to start (its server killed), or its workers run another netsim than
    this process (a path the server did not take), the workers are spawned instead (the caller
    releases the server, once, whatever happens here)."""
    from distributed import Client

    if warmed:
        import dask
        from distributed.utils import get_mp_context

        inner = contextlib.ExitStack()
        inner.enter_context(dask.config.set({"distributed.worker.multiprocessing-method": "forkserver"}))
        logging.getLogger("distributed.nanny").addFilter(_SERVER_DIED)
        cluster = client = None
        try:
            get_mp_context()  # Dask's first call sets a preload list of its own
            warm.after_dask()
            _SERVER_DIED.until = math.inf
            cluster = start_cluster(workers)
            _SERVER_DIED.until = 0.0
            client = Client(cluster)
            if set(client.run(warm.netsim_origin).values()) == {warm.netsim_origin()}:
                stack.push(inner)
                return cluster, client, True
        except Exception:  # e.g. the server killed amid its warm-up: spawned workers instead
            _SERVER_DIED.until = 0.0
        except BaseException:  # stopped: the caller kills the server
            _SERVER_DIED.until = time.monotonic() + 10.0
            _close(client, cluster)
            inner.close()
            raise
        _close(client, cluster)
        inner.close()
    cluster = start_cluster(workers)
    return cluster, Client(cluster), False


def _close(*parts: Any) -> None:
    for part in parts:
        if part is not None:
            with contextlib.suppress(Exception):
                part.close()


def start_cluster(workers: int) -> Any:
    """A LocalCluster on 127.0.0.1: ``workers`` processes of one thread each."""
    from distributed import LocalCluster

    # one run per worker process, one thread each: numpy/scipy must not oversubscribe the cores
    single = dict.fromkeys(BLAS_THREADS, "1")
    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        # dashboard_address=None still serves the dashboard, on the fixed port 8787 (two
        # sweeps at once collide): a free port on the loopback instead
        dashboard_address="127.0.0.1:0",
        worker_dashboard_address=None,
        protocol="tcp",
        env=single,
        preload=["netsim.sweep.quiet"],  # the workers leave a terminal's Ctrl-C to the command
    )


def _killed_amid_a_run(record: logging.LogRecord) -> bool:
    """False for the nanny's warning that a worker still running a task when the interrupted
    sweep closed its cluster had to be killed (its run has no row, and runs again on resume)."""
    return not str(record.msg).startswith("Worker process still alive after")


def drop_partial_logs(log_dir: Path) -> list[Path]:
    """Remove the partial logs in a sweep's ``logs/`` of runs that have no row (interrupted,
    or their worker killed) and that no process is writing; returns them."""
    from netsim.outputs import locked_by_another

    gone = []
    for partial in sorted(log_dir.glob("*.partial")) if log_dir.is_dir() else ():
        if not locked_by_another(partial):
            partial.unlink(missing_ok=True)
            gone.append(partial)
    return gone


DEFINITION = "sweep.json"
_OWNED = ("results.csv", "results.parquet", DEFINITION, "logs")


def claim_folder(sweep: Sweep, out: Path, force_new: bool) -> None:
    """Make ``out`` the results folder of this sweep definition, or refuse."""
    found = None
    spec = out / DEFINITION
    if spec.exists():
        try:
            found = str(json.loads(spec.read_text()).get("sweep_id", ""))
        except (OSError, ValueError, AttributeError):
            found = "unreadable"
    elif (out / "results.csv").exists() or (out / "results.parquet").exists():
        found = "unknown (no sweep.json)"
    if found is not None and found != sweep.sweep_id:
        if not force_new:
            raise OutputError(
                f"{out}: holds the results of another sweep definition (sweep id {found}, this one is "
                f"{sweep.sweep_id}); use a new --out, or --force-new to move them aside and start afresh"
            )
        _supersede(out, found)
    try:
        out.mkdir(parents=True, exist_ok=True)
        tmp = out / (DEFINITION + ".tmp")
        with critical():  # no stray .tmp: a signal meanwhile is raised once it is in place
            tmp.write_text(json.dumps(sweep.definition(), indent=2) + "\n")
            tmp.replace(spec)
    except OSError as exc:
        raise OutputError(f"{out}: cannot write results: {exc.strerror or exc}") from None


def _supersede(out: Path, old_id: str) -> Path:
    """Move a folder's results into ``superseded-<id>[-k]/`` beside them."""
    tag = "".join(c for c in old_id if c.isalnum())[:16] or "unknown"
    dest = out / f"superseded-{tag}"
    k = 1
    while dest.exists():
        k += 1
        dest = out / f"superseded-{tag}-{k}"
    dest.mkdir()
    for name in _OWNED:
        if (out / name).exists():
            (out / name).replace(dest / name)
    return dest


def point_summaries(sweep: Sweep, out: Path, metrics: tuple[str, ...]) -> list[dict[str, Any]]:
    """Per grid point: its values, n, and mean with 95 % CI of each metric over its ok runs."""
    from netsim.analysis.stats import mean_ci

    # every ok row of this definition, whichever seeds this invocation asked for
    # (the same rows `netsim compare` reads from the folder)
    rows = [
        r
        for r in read_rows(out / "results.csv").values()
        if r.get("status") == "ok" and r.get("sweep_id") == sweep.sweep_id
    ]
    out_rows = []
    for k, point in enumerate(sweep.points):
        mine = [r for r in rows if r.get("point") == str(k)]
        entry: dict[str, Any] = {"point": k, **dict(point), "n": len(mine)}
        for m in metrics:
            entry[m] = mean_ci([float(r[m]) for r in mine])
        out_rows.append(entry)
    return out_rows


LOOPBACK = ("127.0.0.1", "localhost", "::1")


def scheduler_address(text: str) -> str:
    """``--scheduler`` as ``tcp://HOST:PORT`` on this machine, or a one-line OutputError.
    netsim connects to nothing beyond the loopback interface: reach a remote scheduler through
    an SSH tunnel (``ssh -L 8786:localhost:8786 host``, then ``--scheduler 127.0.0.1:8786``)."""
    raw = text if "://" in text else f"tcp://{text}"
    bad = f"--scheduler {printable(text, 200)!r}: expected tcp://HOST:PORT on this machine"
    try:
        url = urllib.parse.urlsplit(raw)
        port = url.port
    except ValueError:
        raise OutputError(bad) from None
    if url.scheme != "tcp" or port is None or not url.hostname or url.path not in ("", "/"):
        raise OutputError(bad)
    if url.hostname not in LOOPBACK:
        raise OutputError(f"{bad}; {url.hostname} is not this machine (use an SSH tunnel to 127.0.0.1)")
    host = f"[{url.hostname}]" if ":" in url.hostname else url.hostname
    return f"tcp://{host}:{port}"


def run_sweep(
    sweep: Sweep,
    out: Path,
    workers: int = 2,
    scheduler: str | None = None,
    keep_logs: bool = False,
    serial: bool = False,
    on_row: Callable[[dict[str, Any], int, int], None] | None = None,
    force_new: bool = False,
) -> tuple[int, int, int]:
    """Run every task not yet done; returns (ran, skipped, failed).

    A results folder belongs to one sweep definition (``sweep.json``). Resuming into a
    folder of another definition raises :class:`OutputError` unless ``force_new``, which
    moves the old results aside (``superseded-<id>/``) and starts afresh; nothing is deleted.
    """
    claim_folder(sweep, out, force_new)
    results = Results(out, columns(sweep))
    results.open()
    done = {k for k, r in read_rows(results.csv_path).items() if r.get("status") == "ok"}
    every = sweep.tasks()
    tasks = [t for t in every if t.run_id not in done]
    skipped = len(every) - len(tasks)
    log_dir = None
    if keep_logs:
        (out / "logs").mkdir(parents=True, exist_ok=True)
        log_dir = str((out / "logs").resolve())
    source = serial_results(tasks, log_dir) if serial else dask_results(tasks, log_dir, workers, scheduler)
    failed = 0
    last_parquet = time.monotonic()
    try:
        for k, row in enumerate(source, start=1):
            results.append(row)
            failed += row["status"] != "ok"
            if on_row is not None:
                on_row(row, k, len(tasks))
            if time.monotonic() - last_parquet > 30:
                results.write_parquet()
                last_parquet = time.monotonic()
    finally:  # also on SIGINT / SIGTERM: stop the cluster, keep every finished row
        settle()  # a slow close is the command finishing, not a swallowed signal
        source.close()
        results.write_parquet()
    sys.stdout.flush()
    return len(tasks), skipped, failed
