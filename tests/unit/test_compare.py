"""netsim.analysis.compare and stats.paired_stats: hand-computed statistics, pairing by seed,
key normalisation, the default baseline, and the refusals."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import pytest

from netsim.analysis.compare import (
    METRICS,
    CompareError,
    canonical,
    companions,
    compare_rows,
    default_x_key,
    load_rows,
    typed,
)
from netsim.analysis.stats import mean_ci, paired_stats
from netsim.errors import NetsimError

T_975_3 = 3.182446305  # Student t quantile, 0.975, 3 degrees of freedom (tables)
T_975_2 = 4.302652730  # ... 2 degrees of freedom


# --- paired_stats ------------------------------------------------------------------------


def test_paired_stats_of_1_2_3_4_by_hand():
    st = paired_stats([1.0, 2.0, 3.0, 4.0])
    sd = math.sqrt(5 / 3)  # deviations -1.5, -0.5, 0.5, 1.5: squares sum to 5, over n - 1 = 3
    half = T_975_3 * sd / 2  # / sqrt(4)
    assert st["n"] == 4
    assert st["mean_diff"] == pytest.approx(2.5, abs=1e-12)
    assert st["sd_diff"] == pytest.approx(sd, rel=1e-12)
    assert st["ci_low"] == pytest.approx(2.5 - half, rel=1e-8)
    assert st["ci_high"] == pytest.approx(2.5 + half, rel=1e-8)
    assert st["ci_low"] == pytest.approx(0.445739743, abs=1e-8)
    # t = 2.5 / (sd / 2) = sqrt(15); with 3 d.o.f. the t CDF has a closed form:
    # F(t) = 1/2 + (t / (sqrt(3) (1 + t^2/3)) + atan(t / sqrt(3))) / pi, t/sqrt(3) = sqrt(5)
    p = 1 - 2 / math.pi * (math.sqrt(5) / 6 + math.atan(math.sqrt(5)))
    assert st["p_value"] == pytest.approx(p, rel=1e-8)
    assert st["p_value"] == pytest.approx(0.030466292, abs=1e-8)
    assert st["effect_size"] == pytest.approx(2.5 / sd, rel=1e-12)  # Cohen's d_z, 1.936...
    assert st["p_wilcoxon"] == pytest.approx(2 / 16)  # exact: all 4 positive, 2 of 2^4 sign sets
    # 4 pairs: too few for a bootstrap interval to cover its level, so none is given
    assert st["boot_method"] == "none (n < 10)"
    assert math.isnan(st["boot_low"]) and math.isnan(st["boot_high"])


def test_wilcoxon_exact_p_by_hand():
    assert paired_stats([1, 2, 3, 4, 5, 6])["p_wilcoxon"] == pytest.approx(2 / 64)  # 0.03125
    # |d| ranks 1..5, the negative one has rank 2: W = min(13, 2) = 2; sign sets of {1..5}
    # with a rank sum <= 2: {}, {1}, {2}: p = 2 * 3 / 32
    assert paired_stats([1, -2, 3, 4, 5])["p_wilcoxon"] == pytest.approx(0.1875)


def test_all_zero_differences_give_p_1():
    st = paired_stats([0.0, 0.0, 0.0])
    assert st["p_wilcoxon"] == 1.0
    assert st["p_value"] == 1.0
    assert st["mean_diff"] == 0.0
    assert (st["ci_low"], st["ci_high"]) == (0.0, 0.0)
    assert st["effect_size"] == 0.0


def test_constant_nonzero_differences():
    st = paired_stats([3.0, 3.0, 3.0])
    assert (st["ci_low"], st["ci_high"], st["boot_low"], st["boot_high"]) == (3.0, 3.0, 3.0, 3.0)
    assert st["boot_method"] == "none"
    assert st["p_value"] == 0.0
    assert math.isnan(st["effect_size"])
    assert st["p_wilcoxon"] == pytest.approx(2 / 8)


def test_bootstrap_is_deterministic():
    d = [0.3, -0.1, 0.7, 0.2, 0.9, 0.4, 0.5, 0.1, 0.6, 0.0, 0.8, 0.35]
    a, b = paired_stats(d), paired_stats(d)
    assert a["boot_method"] == "BCa"
    assert (a["boot_low"], a["boot_high"]) == (b["boot_low"], b["boot_high"])
    # within the sample's range, around the mean
    assert -0.1 <= a["boot_low"] < a["mean_diff"] < a["boot_high"] <= 0.9


def test_fewer_than_two_differences():
    st = paired_stats([1.0])
    assert st["n"] == 1 and st["mean_diff"] == 1.0
    assert math.isnan(st["ci_low"]) and math.isnan(st["p_value"])


def test_mean_ci_unchanged():
    m, _, high = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert m == 2.5
    assert high - m == pytest.approx(T_975_3 * math.sqrt(5 / 3) / 2, rel=1e-8)


# --- values ------------------------------------------------------------------------------


def test_canonical_numbers_and_strings():
    assert canonical(46) == canonical(46.0) == canonical("46.0") == canonical(" 46 ") == "46"
    assert canonical("46") == canonical("4.6e1") == "46"
    assert canonical("0.50") == canonical(0.5) == "0.5"
    assert canonical("46") != canonical("46.5")
    assert canonical(True) == canonical("True") == canonical("true") == "true"
    assert canonical("hover") == "hover"
    assert canonical("[10.0, 30]") == canonical([10, 30.0]) == "[10, 30]"
    assert canonical(None) == ""
    assert typed("46") == 46 and typed("0.5") == 0.5 and typed("true") is True and typed("a") == "a"


# --- compare_rows ------------------------------------------------------------------------


def row(kind: str, seed: int, value: float, point: int | None = None, **extra: Any) -> dict[str, Any]:
    r: dict[str, Any] = {"planner.kind": kind, "seed": str(seed), "status": "ok"}
    if point is not None:
        r["point"] = str(point)
    r.update({m: "0.5" for m in METRICS})
    r["mean_sum_mbps"] = str(value)
    r.update(extra)
    return r


def test_pairs_by_seed_not_by_position():
    # baseline 10 * seed, value 10 * seed + seed: d = seed = 1, 2, 3, 4; rows shuffled, so
    # pairing by position would pair different seeds
    rows = [
        row("paper", 3, 33.0),
        row("centroid", 1, 10.0),
        row("paper", 1, 11.0),
        row("centroid", 4, 40.0),
        row("paper", 4, 44.0),
        row("centroid", 2, 20.0),
        row("paper", 2, 22.0),
        row("centroid", 3, 30.0),
    ]
    (c,) = compare_rows(rows, ["planner.kind"], "planner.kind", "centroid", ["mean_sum_mbps"])
    assert (c.value, c.baseline, c.metric, c.n) == ("paper", "centroid", "mean_sum_mbps", 4)
    assert c.seeds == ("1", "2", "3", "4")
    assert c.mean_diff == pytest.approx(2.5)
    assert c.ci_low == pytest.approx(2.5 - T_975_3 * math.sqrt(5 / 3) / 2, rel=1e-8)
    assert c.mean_baseline == pytest.approx(25.0)
    assert c.mean_value == pytest.approx(27.5)
    assert c.group == {"planner.kind": "paper"}


def test_other_keys_are_held_fixed():
    rows = []
    for speed, gap in (("1", 5.0), ("2", -1.0)):
        for s in (1, 2, 3):
            rows.append(row("centroid", s, 100.0 + s, **{"users.speed_mps": speed}))
            rows.append(row("paper", s, 100.0 + s + gap + 0.1 * s, **{"users.speed_mps": speed}))
    keys = ["planner.kind", "users.speed_mps"]
    out = compare_rows(rows, keys, "planner.kind", None, ["mean_sum_mbps"])
    assert [(c.fixed, round(c.mean_diff, 9)) for c in out] == [
        ((("users.speed_mps", "1"),), 5.2),
        ((("users.speed_mps", "2"),), -0.8),
    ]
    # d = 5.1, 5.2, 5.3: sd 0.1, t CI 5.2 +- t(0.975, 2) 0.1 / sqrt 3
    assert out[0].ci_high - out[0].mean_diff == pytest.approx(T_975_2 * 0.1 / math.sqrt(3), rel=1e-6)
    # and by speed: 2 vs 1 with the planner fixed
    by_speed = compare_rows(rows, keys, "users.speed_mps", "1", ["mean_sum_mbps"])
    assert [(c.value, dict(c.fixed)["planner.kind"], round(c.mean_diff, 9)) for c in by_speed] == [
        ("2", "centroid", 0.0),
        ("2", "paper", -6.0),
    ]
    assert by_speed[0].p_wilcoxon == 1.0


def test_46_and_46_point_0_are_one_group():
    key = "uavs.coverage_radius_m"
    rows = [row("centroid", s, 10.0 * s, **{key: 46}) for s in (1, 2, 3)]
    rows += [row("paper", s, 10.0 * s + s, **{key: "46.0"}) for s in (1, 2, 3)]
    (c,) = compare_rows(rows, ["planner.kind", key], "planner.kind", None, ["mean_sum_mbps"])
    assert c.fixed == ((key, "46"),) and c.n == 3 and c.mean_diff == pytest.approx(2.0)
    # and as the compared key: --baseline 46.0 finds 46
    rows2 = [row("centroid", s, 1.0 * s, **{key: "46"}) for s in (1, 2)]
    rows2 += [row("centroid", s, 2.0 * s, **{key: 38.0}) for s in (1, 2)]
    (c2,) = compare_rows(rows2, ["planner.kind", key], key, "46.0", ["mean_sum_mbps"])
    assert (c2.baseline, c2.value, c2.mean_diff) == ("46", "38", pytest.approx(1.5))


def test_default_baseline_is_first_in_sweep_order():
    rows = [row("paper", s, 1.0 + s, point=0) for s in (1, 2)]
    rows += [row("centroid", s, 2.0 * s, point=1) for s in (1, 2)]
    rows += [row("exact", s, 3.0 * s, point=2) for s in (1, 2)]
    out = compare_rows(reversed(rows), ["planner.kind"], "planner.kind", None, ["mean_sum_mbps"])
    assert [(c.baseline, c.value) for c in out] == [("paper", "centroid"), ("paper", "exact")]
    # without a point column (logs): the smallest value
    for r in rows:
        del r["point"]
    out = compare_rows(rows, ["planner.kind"], "planner.kind", None, ["mean_sum_mbps"])
    assert [(c.baseline, c.value) for c in out] == [("centroid", "exact"), ("centroid", "paper")]


def test_only_ok_rows_and_the_last_row_of_a_run():
    rows = [row("centroid", s, 1.0 * s, run_id=f"c{s}") for s in (1, 2, 3)]
    rows += [row("paper", s, 2.0 * s, run_id=f"p{s}") for s in (1, 2, 3)]
    rows.append(row("paper", 4, 9.0, run_id="p4", status="failed"))  # unpaired, but failed
    rows.insert(0, row("paper", 1, 99.0, run_id="p1"))  # replaced by the later row of p1
    (c,) = compare_rows(rows, ["planner.kind"], "planner.kind", None, ["mean_sum_mbps"])
    assert c.n == 3 and c.mean_diff == pytest.approx(2.0)


def one_line_error(excinfo: pytest.ExceptionInfo[CompareError]) -> str:
    msg = str(excinfo.value)
    assert "\n" not in msg
    assert isinstance(excinfo.value, NetsimError)
    return msg


def test_unpaired_seeds_are_refused():
    rows = [row("centroid", s, 1.0, **{"users.count": "20"}) for s in (1, 2, 3)]
    rows += [row("paper", s, 2.0, **{"users.count": "20"}) for s in (1, 2, 4)]
    with pytest.raises(CompareError) as exc:
        compare_rows(rows, ["planner.kind", "users.count"], "planner.kind", source="r.csv")
    msg = one_line_error(exc)
    assert msg.startswith("r.csv: ")
    assert "users.count=20" in msg and "planner.kind=paper" in msg
    assert "only for planner.kind=paper: 4" in msg and "only for planner.kind=centroid: 3" in msg


def test_duplicated_seed_is_refused():
    rows = [row("centroid", s, 1.0) for s in (1, 2, 2)] + [row("paper", s, 2.0) for s in (1, 2)]
    with pytest.raises(CompareError) as exc:
        compare_rows(rows, ["planner.kind"], "planner.kind", source="r.csv")
    msg = one_line_error(exc)
    assert "seed 2" in msg and "planner.kind=centroid" in msg and "more than once" in msg


def test_fewer_than_two_pairs_is_refused():
    rows = [row("centroid", 1, 1.0), row("paper", 1, 2.0)]
    with pytest.raises(CompareError) as exc:
        compare_rows(rows, ["planner.kind"], "planner.kind", source="r.csv")
    assert "at least 2" in one_line_error(exc)


def test_missing_baseline_group_is_refused():
    rows = [row("centroid", s, 1.0, **{"users.count": "20"}) for s in (1, 2)]
    rows += [row("paper", s, 1.0, **{"users.count": n}) for s in (1, 2) for n in ("20", "30")]
    with pytest.raises(CompareError) as exc:
        compare_rows(rows, ["planner.kind", "users.count"], "planner.kind", source="r.csv")
    msg = one_line_error(exc)
    assert "users.count=30" in msg and "no baseline runs" in msg


def test_unknown_key_value_metric():
    rows = [row(k, s, 1.0) for k in ("centroid", "paper") for s in (1, 2)]
    with pytest.raises(CompareError, match=r"unknown key 'nope'.*keys: planner\.kind"):
        compare_rows(rows, ["planner.kind"], "nope")
    with pytest.raises(CompareError, match=r"unknown baseline 'exact'.*values: centroid, paper"):
        compare_rows(rows, ["planner.kind"], "planner.kind", "exact")
    with pytest.raises(CompareError, match=r"unknown metric 'speed'; metrics: simulated_s, "):
        compare_rows(rows, ["planner.kind"], "planner.kind", metrics=["speed"])
    with pytest.raises(CompareError, match="one value only"):
        compare_rows(rows[:2], ["planner.kind"], "planner.kind")


def test_as_dict_is_json_with_null_for_nan():
    rows = [row("centroid", s, 1.0 * s) for s in (1, 2)] + [row("paper", s, 1.0 * s + 3) for s in (1, 2)]
    (c,) = compare_rows(rows, ["planner.kind"], "planner.kind", None, ["mean_sum_mbps"])
    d = c.as_dict()
    assert d["effect_size"] is None  # d = 3, 3: sd 0, d_z undefined
    assert d["mean_diff"] == 3.0 and d["group"] == {"planner.kind": "paper"} and d["seeds"] == [1, 2]
    json.dumps(d, allow_nan=False)


def test_default_x_key():
    rows = [row("a", 1, 1.0, **{"users.count": n, "buildings.kind": "random"}) for n in ("10", "20")]
    keys = ["planner.kind", "buildings.kind", "users.count"]
    assert default_x_key(rows, keys, "planner.kind") == "users.count"
    assert default_x_key(rows, ["planner.kind", "buildings.kind"], "planner.kind") is None


# --- load_rows ---------------------------------------------------------------------------


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    cols = ["run_id", "sweep_id", "point", "planner.kind", "seed", "status", "error", *METRICS]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, cols, restval="")
        w.writeheader()
        w.writerows(rows)


def sweep_rows() -> list[dict[str, Any]]:
    rows = []
    for p, kind in enumerate(("hover", "centroid")):
        for s in (1, 2):
            r = row(kind, s, 10.0 * s + p, point=p, run_id=f"{p}-{s}", error="")
            rows.append(r)
    rows.append(row("centroid", 3, 0.0, point=1, run_id="1-3", status="failed", error="boom"))
    return rows


def test_load_rows_from_a_folder_csv_and_parquet(tmp_path: Path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    write_csv(tmp_path / "results.csv", sweep_rows())
    got = load_rows([tmp_path])
    assert got.source == str(tmp_path / "results.csv")
    assert got.keys == ["planner.kind"]
    assert len(got.rows) == 4  # the failed run is left out
    # the CSV, appended run by run, wins over a Parquet file that lags behind (a killed sweep)
    typed_rows = [{**r, "seed": int(r["seed"]), "point": int(r["point"])} for r in sweep_rows()[:3]]
    pq.write_table(pa.Table.from_pylist(typed_rows), tmp_path / "results.parquet")
    got = load_rows([tmp_path])
    assert got.source == str(tmp_path / "results.csv") and len(got.rows) == 4
    # a folder with only the Parquet file is read from it
    (tmp_path / "results.csv").rename(tmp_path / "elsewhere.csv")
    got = load_rows([tmp_path])
    assert got.source == str(tmp_path / "results.parquet") and len(got.rows) == 3
    (tmp_path / "elsewhere.csv").rename(tmp_path / "results.csv")
    got = load_rows([tmp_path])
    (c,) = compare_rows(got.rows, got.keys, "planner.kind", metrics=["mean_sum_mbps"], source=got.source)
    assert (c.baseline, c.value, c.mean_diff) == ("hover", "centroid", pytest.approx(1.0))


def test_load_rows_errors(tmp_path: Path):
    with pytest.raises(CompareError, match="no such file or folder"):
        load_rows([tmp_path / "nope.csv"])
    with pytest.raises(CompareError, match=r"no results\.csv or results\.parquet"):
        load_rows([tmp_path])
    (tmp_path / "x.txt").write_text("a")
    with pytest.raises(CompareError, match="not a results folder"):
        load_rows([tmp_path / "x.txt"])
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(CompareError, match="no 'seed' column"):
        load_rows([tmp_path / "bad.csv"])


def test_a_failed_run_is_named_when_it_breaks_a_pair(tmp_path: Path):
    rows = [*sweep_rows(), row("hover", 3, 30.0, point=0, run_id="0-3", error="")]
    write_csv(tmp_path / "results.csv", rows)
    got = load_rows([tmp_path])
    with pytest.raises(CompareError) as exc:
        compare_rows(got.rows, got.keys, "planner.kind", metrics=["mean_sum_mbps"], failed=got.failed)
    assert "seeds only for planner.kind=hover: 3" in one_line_error(exc)
    assert "the other run of seed 3 failed" in str(exc.value)


def test_runs_of_different_lengths_do_not_pair():
    rows = [row(k, s, 1.0 + s, point=p, simulated_s=30.0) for p, k in enumerate(("a", "b")) for s in (1, 2)]
    rows[-1]["simulated_s"] = 12.0  # b's seed 2 was cut short
    with pytest.raises(CompareError) as exc:
        compare_rows(rows, ["planner.kind"], "planner.kind", metrics=["mean_sum_mbps"])
    assert "seed 2: the two runs measured different times (30.0 s and 12.0 s)" in one_line_error(exc)


def test_a_folder_compares_its_own_definition_and_a_file_may_not_mix_two(tmp_path: Path):
    rows = sweep_rows()
    for r in rows:
        r["sweep_id"] = "aaa"
    stale = [{**r, "sweep_id": "bbb", "run_id": "x" + str(r["run_id"]), "mean_sum_mbps": 999.0} for r in rows]
    write_csv(tmp_path / "results.csv", rows + stale)
    (tmp_path / "sweep.json").write_text('{"sweep_id": "aaa"}')
    got = load_rows([tmp_path])
    assert {r["sweep_id"] for r in got.rows} == {"aaa"} and len(got.rows) == 4
    with pytest.raises(CompareError) as exc:
        load_rows([tmp_path / "results.csv"])
    assert "mixes the rows of 2 sweep definitions (aaa, bbb)" in one_line_error(exc)


T_975_1 = 12.706204736174698  # Student t, 1 degree of freedom, 97.5 % quantile (tables)


def test_the_t_interval_of_two_values_by_hand():
    # [1, 3]: mean 2, sd √2, se 1: 2 ± t(0.975, 1)
    assert mean_ci([1.0, 3.0]) == pytest.approx((2.0, 2.0 - T_975_1, 2.0 + T_975_1), rel=1e-9)
    st = paired_stats([1.0, 3.0])
    assert (st["ci_low"], st["ci_high"]) == pytest.approx((2.0 - T_975_1, 2.0 + T_975_1), rel=1e-9)
    assert st["sd_diff"] == pytest.approx(math.sqrt(2.0)) and st["boot_method"] == "none (n < 10)"
    m, low, high = mean_ci([5.0])
    assert m == 5.0 and math.isnan(low) and math.isnan(high)
    assert all(math.isnan(x) for x in mean_ci([]))


def test_equal_differences_have_no_spread():
    st = paired_stats([1.0, 1.0, 1.0])
    assert st["sd_diff"] == 0.0 and st["p_wilcoxon"] == pytest.approx(2 / 8)  # all 3 positive


def test_the_bootstrap_level_and_its_fallback():
    d = [0.3, -0.1, 0.7, 0.2, 0.9, 0.4, 0.5, 0.1, 0.6, 0.0]  # n = 10: the bootstrap's first size
    wide, narrow = paired_stats(d, 0.95), paired_stats(d, 0.80)
    assert wide["boot_method"] == narrow["boot_method"] == "BCa"
    assert (
        wide["boot_low"] < narrow["boot_low"] < narrow["mean_diff"] < narrow["boot_high"] < wide["boot_high"]
    )


# --- load_rows on MCAP logs, in process -------------------------------------------------

URBAN = Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml"


class Until:
    """A sink that forwards the records before ``stop_s`` only (a run cut short, closed cleanly)."""

    def __init__(self, sink: Any, stop_s: float) -> None:
        self.sink, self.stop_ns = sink, round(stop_s * 1e9)

    def emit(self, record: Any) -> None:
        if record.time_ns < self.stop_ns:
            self.sink.emit(record)

    def epoch_done(self, time_ns: int) -> None:
        self.sink.epoch_done(time_ns)

    def close(self) -> None:
        self.sink.close()


def simulate(path: Path, *overrides: str, stop_s: float | None = None) -> Any:
    from netsim.config import load_scenario
    from netsim.engine import Simulation, build_world
    from netsim.record.mcap_sink import McapSink

    loaded = load_scenario(URBAN, ["scenario.duration_s=24.0", "users.count=10", *overrides])
    sink: Any = McapSink.open(path, loaded)
    if stop_s is not None:
        sink = Until(sink, stop_s)
    return Simulation(build_world(loaded.config), sink).run()


def test_logs_give_one_row_each_with_the_keys_that_differ(tmp_path: Path):
    results, paths = {}, []
    for kind in ("hover", "paper"):
        for seed in (1, 2):
            p = tmp_path / f"{kind}-{seed}.mcap"
            results[kind, seed] = simulate(p, f"planner.kind={kind}", f"scenario.seed={seed}")
            paths.append(p)
    got = load_rows(paths)
    # the seed and the name differ between every log, yet are never keys; the planner always is
    assert got.keys == ["planner.kind"]
    assert got.source == f"{paths[0]} and 3 other logs"
    assert got.failed == ()
    assert [(r["planner.kind"], r["seed"], r["log"]) for r in got.rows] == [
        (k, s, str(tmp_path / f"{k}-{s}.mcap")) for k in ("hover", "paper") for s in (1, 2)
    ]
    for r in got.rows:
        summary = results[r["planner.kind"], r["seed"]].summary.as_dict()
        assert {m: r[m] for m in METRICS} == summary
    (c,) = compare_rows(got.rows, got.keys, "planner.kind", metrics=["mean_sum_mbps"], source=got.source)
    want = [
        results["paper", s].summary.mean_sum_mbps - results["hover", s].summary.mean_sum_mbps for s in (1, 2)
    ]
    assert (c.baseline, c.value, c.n) == ("hover", "paper", 2)
    assert c.mean_diff == pytest.approx(sum(want) / 2, rel=1e-12)

    # one log: its own source name; a key that differs (users.count) is found, in scenario order
    assert load_rows(paths[:1]).source == str(paths[0])
    extra = tmp_path / "paper-2-users.mcap"
    simulate(extra, "planner.kind=paper", "scenario.seed=2", "users.count=12")
    got = load_rows([*paths, extra])
    assert got.keys == ["users.count", "planner.kind"]  # the scenario's own order: users before planner
    assert [r["users.count"] for r in got.rows] == [10, 10, 10, 10, 12]


def test_an_incomplete_or_interrupted_log_is_refused(tmp_path: Path):
    import logging

    whole = tmp_path / "whole.mcap"
    simulate(whole)
    cut = tmp_path / "cut.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    reader_log = logging.getLogger("netsim.log.reader")
    level = reader_log.level
    with pytest.raises(CompareError) as exc:
        load_rows([whole, cut])
    assert one_line_error(exc) == f"{cut}: an incomplete log (cut short): refused; rerun that run"
    assert reader_log.level == level  # the reader's warnings are muted only while loading

    short = tmp_path / "short.mcap"
    simulate(short, stop_s=18.0)  # closed cleanly, but only 6 of its 12 measured seconds
    with pytest.raises(CompareError) as exc:
        load_rows([whole, short])
    assert one_line_error(exc) == (
        f"{short}: the run measured 12 of its 24 ticks (interrupted?): refused; rerun that run"
    )


# --- the texts a user reads, and the orders they see ----------------------------------------


def test_canonical_of_every_kind_of_value():
    import numpy as np

    assert canonical(False) == canonical("False") == canonical("FALSE") == "false"
    assert canonical({"a": 1.0, "b": [2, "x"]}) == "{a: 1, b: [2, x]}"
    assert canonical('{"a": 1.0}') == "{a: 1}"
    assert canonical("[oops") == "[oops"  # not JSON: the text itself
    assert canonical(np.float64(46.0)) == "46" and canonical(np.int64(3)) == "3"
    assert canonical(np.bool_(True)) == "true" and canonical(np.float64(0.25)) == "0.25"
    assert canonical(np.float32(0.1)) == "0.1" and canonical(np.int32(-7)) == "-7"
    assert [canonical(s) for s in ("INF", "-INF", "+Inf", "NAN")] == ["inf", "-inf", "inf", "nan"]
    assert [canonical(s) for s in ("nan", "NaN", "inf", "+inf", "-inf", "Infinity", "-infinity")] == [
        "nan",
        "nan",
        "inf",
        "inf",
        "-inf",
        "inf",
        "-inf",
    ]
    assert canonical("+5") == "5" and canonical("-0012") == "-12"
    # integers are exact beyond 2^53, where a float would round them
    assert canonical("9007199254740993") == "9007199254740993"
    assert canonical(2.0**53) == "9007199254740992.0" and canonical(2.0**53 - 1) == "9007199254740991"
    assert canonical(200.0) == "200" and canonical(1e20) == "1e+20"
    assert typed("false") is False and typed("true") is True
    assert type(typed("46")) is int and type(typed("46.5")) is float and typed("-3") == -3


def test_values_sort_numbers_by_value_before_text():
    rows = [row(k, s, 1.0 * s, **{"users.count": k}) for k in ("b", "10", "a", "9") for s in (1, 2)]
    for r in rows:
        r["planner.kind"] = "x"
    out = compare_rows(rows, ["users.count"], "users.count", None, ["mean_sum_mbps"])
    assert out[0].baseline == "9"
    assert [c.value for c in out] == ["10", "a", "b"]


def test_groups_and_seeds_come_in_numeric_order():
    key = "users.count"
    rows = [
        row(k, s, 1.0 * s + (k == "paper"), **{key: n})
        for n in ("10", "9")
        for k in ("c", "paper")
        for s in (10, 9)
    ]
    out = compare_rows(rows, ["planner.kind", key], "planner.kind", "c", ["mean_sum_mbps"])
    assert [c.fixed for c in out] == [((key, "9"),), ((key, "10"),)]
    assert out[0].seeds == ("9", "10")


def test_a_group_without_the_value_is_skipped_not_the_rest():
    key = "users.count"
    rows = [row("c", s, 1.0, **{key: "10"}) for s in (1, 2)]  # the baseline only
    rows += [row(k, s, 1.0 + (k == "p") * s, **{key: "20"}) for k in ("c", "p") for s in (1, 2)]
    (c,) = compare_rows(rows, ["planner.kind", key], "planner.kind", "c", ["mean_sum_mbps"])
    assert c.fixed == ((key, "20"),) and c.mean_diff == pytest.approx(1.5)


def test_metrics_default_level_and_method_reach_every_comparison():
    from netsim.analysis.compare import DEFAULT_METRICS

    rows = [row(k, s, 10.0 * s + (k == "p") * s * s) for k in ("c", "p") for s in (1, 2, 3)]
    out = compare_rows(rows, ["planner.kind"], "planner.kind", "c", [], level=0.8)
    assert [c.metric for c in out] == list(DEFAULT_METRICS)
    c = out[0]
    st = paired_stats([1.0, 4.0, 9.0], 0.8)
    assert (c.ci_low, c.ci_high) == (st["ci_low"], st["ci_high"])
    assert (
        c.ci_high - c.ci_low
        < paired_stats([1.0, 4.0, 9.0])["ci_high"] - paired_stats([1.0, 4.0, 9.0])["ci_low"]
    )
    assert c.level == 0.8 and c.boot_method == "none (n < 10)"
    assert c.as_dict() == {
        "group": {"planner.kind": "p"},
        "by": "planner.kind",
        "value": "p",
        "baseline": "c",
        "metric": "mean_sum_mbps",
        "n": 3,
        "seeds": [1, 2, 3],
        "mean_baseline": 20.0,
        "mean_value": pytest.approx(20.0 + 14 / 3),
        "mean_diff": pytest.approx(14 / 3),
        "sd_diff": pytest.approx(st["sd_diff"]),
        "ci_low": pytest.approx(st["ci_low"]),
        "ci_high": pytest.approx(st["ci_high"]),
        "boot_low": None,
        "boot_high": None,
        "boot_method": "none (n < 10)",
        "p_value": pytest.approx(st["p_value"]),
        "p_wilcoxon": pytest.approx(st["p_wilcoxon"]),
        "effect_size": pytest.approx(st["effect_size"]),
        "level": 0.8,
    }


def test_the_refusals_word_for_word():
    def refused(*args, **kw) -> str:
        with pytest.raises(CompareError) as exc:
            compare_rows(*args, **kw)
        return one_line_error(exc)

    two = [row(k, s, 1.0) for k in ("c", "p") for s in (1, 2)]
    assert refused(two, [], "planner.kind") == (
        "the runs: unknown key 'planner.kind' for --by; keys: none: no key varies between these runs"
    )
    assert refused(two, ["a.b", "c.d"], "x") == "the runs: unknown key 'x' for --by; keys: a.b, c.d"
    bad = [{k: v for k, v in r.items() if k != "served_fraction"} for r in two[:1]]
    assert refused(bad, ["planner.kind"], "planner.kind", metrics=["served_fraction"], source="r.csv") == (
        "r.csv: no column 'served_fraction' (results of an older netsim?)"
    )
    failed = [{**r, "status": "failed"} for r in two]
    assert refused(failed, ["planner.kind"], "planner.kind", source="r.csv") == (
        "r.csv: no successful runs (status ok)"
    )
    # duplicates and unpaired runs name the logs; the group is described, or "no other keys"
    dup = [row("c", 1, 1.0, log="c1.mcap"), row("c", 1, 1.0, log="c1b.mcap"), *two[2:]]
    assert refused(dup, ["planner.kind"], "planner.kind", "c", source="logs") == (
        "logs: planner.kind=p vs baseline planner.kind=c (no other keys): seed 1 appears more than "
        "once for planner.kind=c (logs c1.mcap, c1b.mcap); each seed must be one run"
    )
    key = "users.count"
    unpaired = [row("c", s, 1.0, log=f"c{s}", **{key: "4", "x": "y"}) for s in (9, 10, 11, 100)]
    unpaired += [row("p", s, 1.0, log=f"p{s}", **{key: "4", "x": "y"}) for s in (10, 12, 1000, 9)]
    assert refused(unpaired, ["planner.kind", key, "x"], "planner.kind", "c", source="logs") == (
        "logs: planner.kind=p vs baseline planner.kind=c (users.count=4, x=y): unpaired runs, "
        "seeds only for planner.kind=p: 12, 1000; seeds only for planner.kind=c: 11, 100 "
        "(logs p12, p1000, c11, c100)"
    )
    lengths = [
        row(k, s, 1.0, simulated_s=30.0 if (k, s) != ("p", 2) else 12.0) for k in ("c", "p") for s in (1, 2)
    ]
    assert refused(lengths, ["planner.kind"], "planner.kind", source="r.csv") == (
        "r.csv: planner.kind=p vs baseline planner.kind=c (no other keys): seed 2: the two runs "
        "measured different times (30.0 s and 12.0 s): compare runs of one length"
    )


def test_a_failed_run_is_named_only_in_its_own_group():
    key = "users.count"
    rows = [row(k, s, 1.0, **{key: n}) for n in ("20", "30") for k in ("c", "p") for s in (1, 2)]
    rows.append(row("c", 3, 1.0, **{key: "30"}))  # seed 3 of p at 30: missing, not failed
    failed = [row("p", 3, 0.0, status="failed", **{key: "20"})]  # seed 3 of p at 20 failed
    with pytest.raises(CompareError) as exc:
        compare_rows(rows, ["planner.kind", key], "planner.kind", "c", failed=failed)
    msg = one_line_error(exc)
    assert "users.count=30" in msg and "failed" not in msg
    rows[-1][key] = "20"
    with pytest.raises(CompareError) as exc:
        compare_rows(rows, ["planner.kind", key], "planner.kind", "c", failed=failed)
    assert one_line_error(exc).endswith(
        "seeds only for planner.kind=c: 3 (the other run of seed 3 failed: see its error in the results)"
    )


@pytest.mark.parametrize(
    ("extra", "who"),
    [({"run_id": "r7", "log": "a.mcap"}, "run r7"), ({"log": "a.mcap"}, "run a.mcap"), ({}, "run seed 1")],
)
@pytest.mark.parametrize("side", ["c", "p"])
def test_a_metric_that_is_not_a_number_names_its_run(extra, who, side):
    rows = [row(k, s, 1.0) for k in ("c", "p") for s in (1, 2)]
    bad = next(r for r in rows if r["planner.kind"] == side and r["seed"] == "1")
    bad.update(extra, mean_sum_mbps="n/a")
    with pytest.raises(CompareError) as exc:
        compare_rows(rows, ["planner.kind"], "planner.kind", "c", ["mean_sum_mbps"], source="r.csv")
    assert one_line_error(exc) == f"r.csv: {who}: mean_sum_mbps is not a number ('n/a')"


def test_the_last_row_of_a_run_goes_last():
    from netsim.analysis.compare import usable_rows

    rows = [{"run_id": "a", "v": 1}, {"run_id": "b", "v": 2}, {"run_id": "a", "v": 3}, {"v": 4}, {"v": 5}]
    assert [r["v"] for r in usable_rows(rows)] == [2, 3, 4, 5]


def test_default_x_key_needs_two_numeric_values():
    rows = [row("a", 1, 1.0, **{"one": "5", "text": t, "num": n}) for t, n in (("x", "1"), ("y", "2"))]
    assert default_x_key(rows, ["planner.kind", "one", "text", "num"], "planner.kind") == "num"
    assert default_x_key(rows, ["num"], "num") is None


def test_cell_means_by_hand():
    from netsim.analysis.compare import Cell, cell_means

    key = "users.count"
    rows = [row("c", s, v, **{key: "10"}) for s, v in ((1, 1.0), (2, 2.0), (3, 3.0), (4, 4.0))]
    rows += [row("p", 1, 7.0, **{key: "10"}), row("p", 2, 99.0, status="failed", **{key: "10"})]
    rows += [row("c", s, v, **{key: "20"}) for s, v in ((1, 1.0), (2, 3.0))]
    cells = cell_means(rows, ["planner.kind", key], "planner.kind", "mean_sum_mbps")
    half4 = T_975_3 * math.sqrt(5 / 3) / 2
    assert cells[0] == Cell(
        "c", ((key, "10"),), 4, 2.5, pytest.approx(2.5 - half4), pytest.approx(2.5 + half4)
    )
    assert cells[1].value == "p" and cells[1].n == 1 and cells[1].mean == 7.0  # the failed run left out
    assert math.isnan(cells[1].low) and math.isnan(cells[1].high)
    assert cells[2] == Cell(
        "c", ((key, "20"),), 2, 2.0, pytest.approx(2.0 - T_975_1), pytest.approx(2.0 + T_975_1)
    )
    narrow = cell_means(rows, ["planner.kind", key], "planner.kind", "mean_sum_mbps", level=0.5)
    assert narrow[0].high - narrow[0].low < cells[0].high - cells[0].low
    rows[0]["mean_sum_mbps"] = "x"
    with pytest.raises(CompareError, match=r"^the runs: run seed 1: mean_sum_mbps is not a number \('x'\)$"):
        cell_means(rows, ["planner.kind", key], "planner.kind", "mean_sum_mbps")


# --- load_rows: the files and their faults, word for word -------------------------------


def test_load_rows_refusals_word_for_word(tmp_path: Path):
    import pyarrow.parquet as pq

    with pytest.raises(CompareError) as exc:
        load_rows([])
    assert one_line_error(exc) == "no results given"
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    with pytest.raises(CompareError) as exc:
        load_rows([a, b])
    assert one_line_error(exc) == f"{a}: give one results folder or file, or only MCAP logs (got 2 paths)"
    write_csv(a, [{**r, "status": "failed"} for r in sweep_rows()])
    with pytest.raises(CompareError) as exc:
        load_rows([a])
    assert one_line_error(exc) == f"{a}: no successful runs (status ok)"
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"not parquet at all")
    try:
        pq.read_table(junk)
    except Exception as e:  # the reader's own first line is what the user reads
        first = str(e).splitlines()[0]
    with pytest.raises(CompareError) as exc:
        load_rows([junk])
    assert one_line_error(exc) == f"{junk}: cannot read: {first}"


def test_a_csv_that_cannot_be_read_says_why(tmp_path: Path):
    from netsim.analysis.compare import _read_csv

    with pytest.raises(CompareError) as exc:
        _read_csv(tmp_path)  # an OSError: its strerror
    assert one_line_error(exc) == f"{tmp_path}: cannot read: Is a directory"
    big = tmp_path / "big.csv"
    big.write_text("seed,x\n1," + "y" * 200_000 + "\n")  # beyond csv's field limit: a csv.Error
    with pytest.raises(CompareError) as exc:
        load_rows([big])
    assert one_line_error(exc) == f"{big}: cannot read: field larger than field limit (131072)"


def test_files_read_directly_and_their_failed_runs(tmp_path: Path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sweep_rows()
    rows[0]["error"] = "first line\r\nsecond line"  # a quoted field with a CRLF inside survives
    rows[-1]["error"] = "boom\r\nand more"
    path = tmp_path / "results.csv"
    write_csv(path, rows)
    got = load_rows([path])
    assert got.source == str(path) and [r["run_id"] for r in got.rows] == ["0-1", "0-2", "1-1", "1-2"]
    assert got.rows[0]["error"] == "first line\r\nsecond line"
    assert [(r["run_id"], r["error"]) for r in got.failed] == [("1-3", "boom\r\nand more")]
    typed_rows = [{**r, "seed": int(r["seed"]), "point": int(r["point"])} for r in rows]
    pq.write_table(pa.Table.from_pylist(typed_rows), tmp_path / "r.parquet")
    got = load_rows([tmp_path / "r.parquet"])
    assert got.source == str(tmp_path / "r.parquet") and len(got.rows) == 4 and len(got.failed) == 1
    # no status column: every run counts, none failed
    plain = tmp_path / "plain.csv"
    with open(plain, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["planner.kind", "seed", "mean_sum_mbps"])
        w.writerows([["a", 1, 1.0], ["b", 1, 2.0]])
    got = load_rows([plain])
    assert got.failed == () and len(got.rows) == 2 and got.keys == ["planner.kind"]


def test_sweep_ids_in_folders_and_files(tmp_path: Path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = sweep_rows()
    for r in rows:
        r["sweep_id"] = "aaa"
    rows[0]["sweep_id"] = ""  # a row without an id (an older netsim) mixes with nothing
    write_csv(tmp_path / "r.csv", rows)
    assert len(load_rows([tmp_path / "r.csv"]).rows) == 4
    # a folder whose sweep.json has no id keeps every row
    folder = tmp_path / "f"
    folder.mkdir()
    write_csv(folder / "results.csv", sweep_rows())
    (folder / "sweep.json").write_text('{"name": "x"}')
    assert len(load_rows([folder]).rows) == 4
    # a Parquet-only folder filters by its definition's id too
    pq_folder = tmp_path / "pq"
    pq_folder.mkdir()
    stale = [{**r, "sweep_id": "old", "run_id": "x" + r["run_id"]} for r in sweep_rows()]
    mixed = [{**r, "sweep_id": "new"} for r in sweep_rows()] + stale
    pq.write_table(pa.Table.from_pylist(mixed), pq_folder / "results.parquet")
    (pq_folder / "sweep.json").write_text('{"sweep_id": "new"}')
    got = load_rows([pq_folder])
    assert {r["sweep_id"] for r in got.rows} == {"new"} and len(got.rows) == 4


def test_loading_logs_keeps_the_readers_warnings_to_itself(tmp_path: Path, caplog):
    import logging

    whole = tmp_path / "whole.mcap"
    simulate(whole)
    cut = tmp_path / "cut.mcap"
    data = whole.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    with caplog.at_level(logging.WARNING), pytest.raises(CompareError):
        load_rows([whole, cut])
    assert [r for r in caplog.records if r.name.startswith("netsim")] == []


# --- the bootstrap against a BCa computed by hand -----------------------------------------


def bca_by_hand(a: list[float], level: float, resamples: int = 200_000) -> tuple[float, float]:
    """Efron's BCa interval of the mean, from its definition, with resamples of our own."""
    import numpy as np
    from scipy.stats import norm

    x = np.asarray(a)
    n, mean = len(x), x.mean()
    gen = np.random.default_rng(99)
    boot = x[gen.integers(0, n, (resamples, n))].mean(axis=1)
    z0 = norm.ppf(np.mean(boot < mean))
    jack = (x.sum() - x) / (n - 1)
    dev = jack.mean() - jack
    acc = (dev**3).sum() / (6 * ((dev**2).sum()) ** 1.5)
    alpha = [(1 - level) / 2, (1 + level) / 2]
    z = norm.ppf(alpha)
    adjusted = norm.cdf(z0 + (z0 + z) / (1 - acc * (z0 + z)))
    low, high = np.quantile(boot, adjusted)
    return float(low), float(high)


def test_the_bootstrap_interval_is_bca():
    # a skewed sample, where BCa and the percentile interval differ by more than the
    # resampling noise: the hand-made BCa agrees, the percentile interval does not
    d = [0.1, 0.2, 0.15, 0.3, 0.05, 0.25, 2.5, 0.2, 0.1, 3.1, 0.12, 0.18]
    st = paired_stats(d)
    low, high = bca_by_hand(d, 0.95)
    assert st["boot_method"] == "BCa"
    assert st["boot_low"] == pytest.approx(low, abs=0.02) and st["boot_high"] == pytest.approx(high, abs=0.04)
    import numpy as np

    gen = np.random.default_rng(5)
    x = np.asarray(d)
    pct = np.quantile(x[gen.integers(0, len(d), (200_000, len(d)))].mean(axis=1), [0.025, 0.975])
    assert abs(st["boot_high"] - pct[1]) > 0.15  # so the check above tells BCa from percentile


def test_no_differences_no_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        st = paired_stats([])
    assert st["n"] == 0 and math.isnan(st["mean_diff"]) and st["boot_method"] == "none"


@pytest.mark.parametrize(("text", "said"), [("line one\nline two", "line one"), ("", "ArrowInvalid")])
def test_a_parquet_error_is_its_first_line_or_its_kind(tmp_path: Path, monkeypatch, text, said):
    import pyarrow as pa
    import pyarrow.parquet as pq

    def broken(path):
        raise pa.ArrowInvalid(text)

    monkeypatch.setattr(pq, "read_table", broken)
    path = tmp_path / "r.parquet"
    path.write_bytes(b"x")
    with pytest.raises(CompareError) as exc:
        load_rows([path])
    assert one_line_error(exc) == f"{path}: cannot read: {said}"


def test_an_undefined_bca_interval_is_said_and_not_given(monkeypatch):
    from netsim.analysis import stats

    for bounds in ((math.nan, 1.0), (0.0, math.inf), (math.nan, math.nan)):
        monkeypatch.setattr(stats, "_bootstrap", lambda a, level, b=bounds: b)
        st = paired_stats([0.3, -0.1, 0.7, 0.2, 0.9, 0.4, 0.5, 0.1, 0.6, 0.0])
        assert st["boot_method"] == "none (BCa undefined)"
        assert math.isnan(st["boot_low"]) and math.isnan(st["boot_high"])


def test_zip_partners_travel_with_the_compared_key():
    """A sweep's [zip] keys (altitude with building heights) vary one to one: comparing along
    one carries the other along, while a crossed key (the planner) stays held fixed."""
    rows = []
    for kind in ("hover", "paper"):
        for alt, heights in (("22", "[5, 18]"), ("60", "[10, 35]")):
            for seed in (1, 2, 3):
                v = seed + (10 if alt == "60" else 0) + (1 if kind == "paper" else 0)
                rows.append(row(kind, seed, v, **{"uavs.altitude_m": alt, "buildings.height_m": heights}))
    keys = ["planner.kind", "uavs.altitude_m", "buildings.height_m"]
    assert companions(rows, keys, "uavs.altitude_m") == {"buildings.height_m"}
    assert companions(rows, keys, "planner.kind") == set()
    got = compare_rows(rows, keys, "uavs.altitude_m", "22", ["mean_sum_mbps"])
    assert [(c.value, dict(c.fixed)) for c in got] == [
        ("60", {"planner.kind": "hover"}),
        ("60", {"planner.kind": "paper"}),
    ]
    assert all(c.n == 3 and c.mean_diff == pytest.approx(10.0) for c in got)
    # a key constant over the runs is not a partner, and one that is not one to one is not
    for r in rows:
        r["users.count"] = "35"
        r["users.speed_mps"] = "1" if r["seed"] == "1" else "2"
    assert companions(rows, [*keys, "users.count", "users.speed_mps"], "uavs.altitude_m") == {
        "buildings.height_m"
    }


def test_a_not_measured_metric_is_refused_not_averaged():
    """-1 in energy_per_mbit_j (nothing delivered) is a marker, not a very low energy."""
    rows = [row(k, s, 1.0) for k in ("hover", "paper") for s in (1, 2, 3)]
    for r in rows:
        r["energy_per_mbit_j"] = "2.5"
    rows[4]["energy_per_mbit_j"] = "-1.0"
    with pytest.raises(CompareError, match="energy_per_mbit_j was not measured in this run"):
        compare_rows(rows, ["planner.kind"], "planner.kind", "hover", ["energy_per_mbit_j"])
    rows[4]["energy_per_mbit_j"] = "2.0"
    (c,) = compare_rows(rows, ["planner.kind"], "planner.kind", "hover", ["energy_per_mbit_j"])
    assert c.mean_diff == pytest.approx(-0.5 / 3)


def test_an_undefined_metric_is_refused_not_averaged():
    """NaN (a run with no URLLC user has no URLLC satisfaction) pairs with nothing."""
    rows = [row(k, s, 1.0) for k in ("hover", "paper") for s in (1, 2, 3)]
    for r in rows:
        r["urllc_satisfaction"] = "0.5"
    rows[1]["urllc_satisfaction"] = "nan"
    with pytest.raises(CompareError, match="urllc_satisfaction is undefined in this run"):
        compare_rows(rows, ["planner.kind"], "planner.kind", "hover", ["urllc_satisfaction"])
