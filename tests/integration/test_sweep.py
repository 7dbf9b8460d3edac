"""Sweeps: parsing and its errors, a real 2-worker LocalCluster equal to serial, resume, failures."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from netsim.errors import ConfigError
from netsim.sweep import load_sweep, run_sweep

ROOT = Path(__file__).resolve().parents[2]
URBAN = ROOT / "scenarios" / "urban.toml"


def write(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(body.replace("BASE", str(URBAN)))
    return p


TINY = """
[sweep]
name = "t"
base = "BASE"
seeds = 2
seed_start = 3
duration_s = 6.0

[set]
"users.count" = 12

[grid]
"planner.kind" = ["centroid", "exact"]
"""


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return sorted(csv.DictReader(f), key=lambda r: (int(r["point"]), int(r["seed"])))


ZIP = """
[zip]
"uavs.altitude_m" = [22.0, 60.0]
"buildings.height_m" = [[5.0, 18.0], [10.0, 35.0]]
"""


def test_zip_keys_vary_together_across_the_grid(tmp_path):
    sw = load_sweep(write(tmp_path, TINY + ZIP))
    got = [dict(p) for p in sw.points]
    assert got == [
        {"planner.kind": kind, "uavs.altitude_m": alt, "buildings.height_m": h}
        for kind in ("centroid", "exact")
        for alt, h in ((22.0, [5.0, 18.0]), (60.0, [10.0, 35.0]))
    ]
    assert sw.key_columns == ("users.count", "planner.kind", "uavs.altitude_m", "buildings.height_m")
    assert sw.definition()["zip"] == {
        "uavs.altitude_m": [22.0, 60.0],
        "buildings.height_m": [[5.0, 18.0], [10.0, 35.0]],
    }
    assert sw.definition()["grid"] == {"planner.kind": ["centroid", "exact"]}
    assert "buildings.height_m=[5.0, 18.0]" in sw.tasks()[0].overrides


def test_an_infinite_value_is_a_grid_value_like_any_other(tmp_path):
    """TOML's inf (uavs.max_accel_mps2 = inf: the paper's motion) reaches the run as inf, not
    as JSON's "Infinity", and the two points are different scenarios."""
    import math

    from netsim.config import apply_overrides, validate_mapping
    from netsim.sweep.spec import toml_value

    assert toml_value(math.inf) == "inf" and toml_value(-math.inf) == "-inf"
    assert toml_value([1.0, math.inf]) == "[1.0, inf]" and toml_value(True) == "true"
    sw = load_sweep(
        write(tmp_path, TINY.replace('"planner.kind"', '"uavs.max_accel_mps2" = [inf, 5.0]\n"planner.kind"'))
    )
    first = sw.tasks()[0]
    assert "uavs.max_accel_mps2=inf" in first.overrides
    sc = validate_mapping(apply_overrides({}, list(first.overrides)), "<t>")
    assert sc.uavs.max_accel_mps2 == math.inf
    assert len({t.identity for t in sw.tasks()}) == 4


def test_parse_tasks_and_overrides(tmp_path):
    sw = load_sweep(write(tmp_path, TINY))
    tasks = sw.tasks()
    assert len(tasks) == 4 and {t.seed for t in tasks} == {3, 4}
    assert tasks[0].overrides[-1] == "scenario.seed=3"
    assert 'planner.kind="centroid"' in tasks[0].overrides and "users.count=12" in tasks[0].overrides
    assert len({t.run_id for t in tasks}) == 4


@pytest.mark.parametrize(
    ("body", "expected"),
    [
        (TINY.replace('name = "t"', 'name = "t"\nspeed = 3'), "sweep.speed: unknown key"),
        (TINY.replace('"planner.kind"', '"planner.knd"'), "planner.knd: unknown key (did you mean 'kind'?)"),
        (TINY.replace('["centroid", "exact"]', '["centroid", "magic"]'), "planner.kind:"),
        (
            TINY.replace('"users.count" = 12', '"users.count" = -1'),
            "users.count: must be greater than or equal to 0",
        ),
        (TINY.replace("seeds = 2", "seeds = 0"), "sweep.seeds:"),
        (TINY.replace("BASE", "/nonexistent.toml"), "no such file"),
        ("[sweep\n", "TOML syntax error"),
        (TINY + ZIP.replace("[5.0, 18.0], ", ""), "zip.buildings.height_m: has 1 values, uavs.altitude_m"),
        (TINY + ZIP.replace("uavs.altitude_m", "planner.kind"), "zip.planner.kind: is also in [set] or"),
        (TINY + ZIP.replace("[22.0, 60.0]", "[22.0, 30.0]"), "uavs.altitude_m:"),  # 35 m buildings
        (TINY + ZIP.replace("[5.0, 18.0]", "[[1.0]]"), "zip.buildings.height_m: must be a list of values:"),
        (TINY + ZIP.replace("[22.0, 60.0]", "[]"), "zip.uavs.altitude_m: must be a non-empty list"),
        (TINY + '\n[zip]\n"" = [1, 2]\n', "zip: '' is not a key path such as users.count"),
        (TINY.replace('"users.count" = 12', '"users.count" = {a = 1}'), "set.users.count: must be a number,"),
    ],
)
def test_sweep_errors_name_file_and_key(tmp_path, body, expected):
    path = write(tmp_path, body)
    with pytest.raises(ConfigError) as exc:
        load_sweep(path)
    assert expected in str(exc.value) and "\n" not in str(exc.value)


def test_cli_bad_sweep_is_one_line_exit_2(tmp_path):
    path = write(tmp_path, TINY.replace('"planner.kind"', '"planner.knd"'))
    r = subprocess.run(
        [sys.executable, "-m", "netsim", "sweep", str(path)],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=120,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and str(path) in r.stderr


def test_two_worker_cluster_equals_serial_and_resume_skips(tmp_path):
    sw = load_sweep(write(tmp_path, TINY))
    ran, skipped, failed = run_sweep(sw, tmp_path / "serial", serial=True)
    assert (ran, skipped, failed) == (4, 0, 0)
    ran, skipped, failed = run_sweep(sw, tmp_path / "dask", workers=2)
    assert (ran, skipped, failed) == (4, 0, 0)
    one = run_sweep(sw, tmp_path / "one", workers=1)
    assert one == (4, 0, 0)
    a, b, c = (rows(tmp_path / d / "results.csv") for d in ("serial", "dask", "one"))
    assert a == b == c
    assert all(r["status"] == "ok" for r in a)
    table = pq.read_table(tmp_path / "dask" / "results.parquet").to_pylist()
    assert [r["run_id"] for r in table] == [r["run_id"] for r in a]
    assert table[0]["mean_sum_mbps"] == float(a[0]["mean_sum_mbps"])
    # resume: nothing left to do
    assert run_sweep(sw, tmp_path / "serial", serial=True) == (0, 4, 0)
    # a partial results file: only the missing runs run
    lines = (tmp_path / "serial" / "results.csv").read_text().splitlines()
    (tmp_path / "serial" / "results.csv").write_text("\n".join(lines[:3]) + "\n")
    assert run_sweep(sw, tmp_path / "serial", serial=True) == (2, 2, 0)
    assert rows(tmp_path / "serial" / "results.csv") == a


def test_a_point_that_cannot_be_built_is_refused_before_anything_runs(tmp_path):
    body = TINY.replace('"planner.kind" = ["centroid", "exact"]', '"buildings.count" = [5, 5000]')
    path = write(tmp_path, body)
    r = subprocess.run(
        [sys.executable, "-m", "netsim", "sweep", str(path), "--serial", "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=300,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "5000 buildings cannot fit" in r.stderr
    assert "(grid point buildings.count=5000)" in r.stderr
    assert not (tmp_path / "out").exists()  # nothing ran, nothing was written


def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    # a real failure at run time: one run's log cannot be written (a folder holds its name)
    sw = load_sweep(write(tmp_path, TINY))
    blocked = sw.tasks()[2]
    (tmp_path / "out" / "logs" / f"{blocked.run_id}.mcap").mkdir(parents=True)
    assert run_sweep(sw, tmp_path / "out", serial=True, keep_logs=True) == (4, 0, 1)  # ran, skipped, failed
    got = rows(tmp_path / "out" / "results.csv")
    status = {g["run_id"]: g["status"] for g in got}
    assert status.pop(blocked.run_id) == "failed" and set(status.values()) == {"ok"}
    (failed,) = [g for g in got if g["status"] == "failed"]
    assert f"{blocked.run_id}.mcap" in failed["error"]


def test_keep_logs_writes_a_readable_log_per_run(tmp_path):
    from netsim.log import open_log

    sw = load_sweep(write(tmp_path, TINY.replace("seeds = 2", "seeds = 1")))
    assert run_sweep(sw, tmp_path / "out", serial=True, keep_logs=True) == (2, 0, 0)
    logs = sorted((tmp_path / "out" / "logs").glob("*.mcap"))
    assert [p.stem for p in logs] == sorted(t.run_id for t in sw.tasks())
    run = open_log(logs[0])
    assert not run.truncated and run.seed == 3 and run.scenario.users.count == 12


def test_an_existing_scheduler_gives_the_same_rows(tmp_path):
    from distributed import LocalCluster

    sw = load_sweep(write(tmp_path, TINY.replace("seeds = 2", "seeds = 1")))
    run_sweep(sw, tmp_path / "serial", serial=True)
    with LocalCluster(
        n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert run_sweep(sw, tmp_path / "remote", scheduler=cluster.scheduler_address) == (2, 0, 0)
    assert rows(tmp_path / "remote" / "results.csv") == rows(tmp_path / "serial" / "results.csv")


def _cli_sweep(path: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "netsim", "sweep", str(path), "--serial", "--out", str(out), *extra],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=300,
    )


def test_every_set_and_grid_key_is_a_column_and_the_end_prints_a_ci_table(tmp_path):
    path = write(tmp_path, TINY.replace("seeds = 2", "seeds = 3"))
    r = _cli_sweep(path, tmp_path / "out")
    assert r.returncode == 0, r.stderr
    header = (tmp_path / "out" / "results.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["run_id", "sweep_id", "point", "users.count", "planner.kind"]
    got = rows(tmp_path / "out" / "results.csv")
    assert {g["users.count"] for g in got} == {"12"} and len({g["sweep_id"] for g in got}) == 1
    # the summary: mean ± t-CI half-width of each point's 3 seeds, recomputed here by hand
    from scipy import stats

    for planner in ("centroid", "exact"):
        v = [float(g["mean_sum_mbps"]) for g in got if g["planner.kind"] == planner]
        m, sd = sum(v) / 3, (sum((x - sum(v) / 3) ** 2 for x in v) / 2) ** 0.5
        half = stats.t.ppf(0.975, 2) * sd / 3**0.5
        line = next(ln for ln in r.stdout.splitlines() if f" {planner} " in ln)
        assert f"{m:.1f}±{half:.1f}" in line, (line, m, half)


def test_a_changed_base_file_or_city_never_reuses_rows(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(URBAN.read_text().replace("count = 20\n", "count = 20\n", 1))
    sweep = TINY.replace("BASE", "base.toml").replace('"users.count" = 12', '"users.count" = 8')
    path = tmp_path / "s.toml"
    path.write_text(sweep)
    first = {t.run_id for t in load_sweep(path).tasks()}
    assert load_sweep(path).sweep_id == load_sweep(path).sweep_id
    base.write_text(URBAN.read_text().replace("altitude_m = 60.0", "altitude_m = 61.0"))
    second = load_sweep(path)
    assert not first & {t.run_id for t in second.tasks()}
    # the same content elsewhere is the same sweep; a city's content is part of the identity
    geo = ROOT / "scenarios" / "data" / "campus.geojson"
    city = tmp_path / "city.geojson"
    city.write_bytes(geo.read_bytes())
    base.write_text(URBAN.read_text() + "\n")
    city_keys = '[set]\n"buildings.kind" = "file"\n"buildings.file" = "city.geojson"\n'
    path.write_text(sweep.replace("[set]\n", city_keys))
    a = load_sweep(path).sweep_id
    city.write_bytes(geo.read_bytes().replace(b'"height": 2', b'"height": 3', 1))
    assert load_sweep(path).sweep_id != a


def test_more_seeds_extend_a_sweep(tmp_path):
    sw = load_sweep(write(tmp_path, TINY.replace("seeds = 2", "seeds = 1")))
    assert run_sweep(sw, tmp_path / "out", serial=True) == (2, 0, 0)
    more = load_sweep(write(tmp_path, TINY))
    assert more.sweep_id == sw.sweep_id
    assert run_sweep(more, tmp_path / "out", serial=True) == (2, 2, 0)


def test_resume_into_another_definition_stops_unless_force_new(tmp_path):
    out = tmp_path / "out"
    first = write(tmp_path, TINY.replace("seeds = 2", "seeds = 1"))
    assert _cli_sweep(first, out).returncode == 0
    before = (out / "results.csv").read_bytes()
    other = write(tmp_path, TINY.replace("seeds = 2", "seeds = 1").replace("= 12", "= 13"), "o.toml")
    r = _cli_sweep(other, out)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "another sweep definition" in r.stderr and "Traceback" not in r.stderr
    assert (out / "results.csv").read_bytes() == before  # untouched
    r = _cli_sweep(other, out, "--force-new")
    assert r.returncode == 0, r.stderr
    (old,) = out.glob("superseded-*")
    assert (old / "results.csv").read_bytes() == before  # moved aside, not lost
    assert {g["users.count"] for g in rows(out / "results.csv")} == {"13"}
    # a folder of results without a definition (an older netsim) is not resumed either
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "results.csv").write_bytes(before)
    assert _cli_sweep(first, bare).returncode == 2


@pytest.mark.parametrize(
    ("table", "key"), [("set", "scenario.seed"), ("grid", "scenario.seed"), ("set", "scenario.duration_s")]
)
def test_seed_and_duration_belong_to_the_sweep_section(tmp_path, table, key):
    value = "[11, 12]" if table == "grid" else "30.0"
    body = TINY.replace(f"[{table}]\n", f'[{table}]\n"{key}" = {value}\n')
    with pytest.raises(ConfigError) as exc:
        load_sweep(write(tmp_path, body))
    assert f"{table}.{key}: is set by the sweep itself" in str(exc.value)


def test_a_base_file_edited_while_the_sweep_runs_fails_its_runs(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text(URBAN.read_text())
    path = tmp_path / "s.toml"
    path.write_text(TINY.replace("BASE", "base.toml").replace("seeds = 2", "seeds = 1"))
    sw = load_sweep(path)
    edited = []

    def edit(row, k, n):  # after the first run, someone edits the base file
        if not edited:
            base.write_text(URBAN.read_text().replace("antennas = 8", "antennas = 2"))
            edited.append(True)

    ran, _, failed = run_sweep(sw, tmp_path / "out", serial=True, on_row=edit)
    got = rows(tmp_path / "out" / "results.csv")
    assert (ran, failed) == (2, 1) and [g["status"] for g in got] == ["ok", "failed"]
    assert "changed while the sweep ran" in got[1]["error"]


def test_a_point_over_the_memory_limit_is_refused_before_anything_runs(tmp_path):
    path = write(tmp_path, TINY)
    with pytest.raises(ConfigError) as exc:
        load_sweep(path, max_memory_gib=0.1)
    msg = str(exc.value)
    assert "estimated memory: the run would need about" in msg and "over the limit of 102 MiB" in msg
    assert "(grid point planner.kind=centroid)" in msg and "\n" not in msg
    assert len(load_sweep(path).points) == 2  # the default limit (80 % of this machine) lets it run
    r = subprocess.run(
        [sys.executable, "-m", "netsim", "sweep", str(path), "--serial", "--max-memory", "0.1"],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        cwd=tmp_path,
        timeout=300,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--max-memory GIB raises it" in r.stderr
    assert not (tmp_path / "runs").exists()


def test_a_run_that_fails_midway_leaves_no_log_thread_behind(tmp_path, monkeypatch):
    # a run whose association raises after its log was opened and written to: the row is
    # failed, the log is left partial, and the log's writing thread has ended (a worker that
    # runs thousands of tasks keeps no thread nor open file per failed one)
    import threading

    from netsim.engine import simulation
    from netsim.sweep.runner import run_task

    def broken(*args, **kwargs):
        raise RuntimeError("planted")

    monkeypatch.setattr(simulation, "associate", broken)
    task = load_sweep(write(tmp_path, TINY)).tasks()[0]
    before = {t.ident for t in threading.enumerate()}
    row = run_task(task, str(tmp_path / "logs"))
    assert row["status"] == "failed" and "planted" in row["error"]
    assert not [t for t in threading.enumerate() if t.name == "netsim-log" and t.ident not in before]
    assert list((tmp_path / "logs").glob("*.mcap.partial"))
