"""``netsim compare`` as a user runs it: hand-written results files, real MCAP logs, the plot,
and every refusal as one line with exit code 2."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from cli_helpers import ROOT, netsim

from netsim.sweep.runner import METRICS

URBAN = ROOT / "scenarios" / "urban.toml"
T_975_3 = 3.182446305  # Student t quantile, 0.975, 3 degrees of freedom (tables)
PNG = b"\x89PNG\r\n\x1a\n"


def strict_json(text: str) -> Any:
    """Parse JSON, refusing NaN and Infinity (which json.loads would let through)."""

    def bad(name: str) -> None:
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=bad)


def write_results(folder: Path, rows: list[dict[str, Any]], keys: tuple[str, ...]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    cols = ["run_id", "sweep_id", "point", *keys, "seed", "status", "error", *METRICS]
    with open(folder / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, cols, restval="")
        w.writeheader()
        w.writerows(rows)
    return folder


# per seed 1..4: centroid's sum throughput and paper's difference from it, d = 1, 2, 3, 4;
# served_fraction differs by exactly 0.125 on every seed (sd 0: d_z undefined -> null)
BASE_SUM = {1: 100.0, 2: 130.0, 3: 90.0, 4: 120.0}
D_SUM = {1: 1.0, 2: 2.0, 3: 3.0, 4: 4.0}
BASE_SERVED = {1: 0.5, 2: 0.25, 3: 0.75, 4: 0.5}


def results_rows(speeds: tuple[str, ...] = ("2.0",)) -> list[dict[str, Any]]:
    rows = []
    point = 0
    for speed in speeds:
        for kind in ("centroid", "paper"):
            for seed in (3, 1, 4, 2):  # not in seed order
                paper = kind == "paper"
                r: dict[str, Any] = {m: 1.0 for m in METRICS}
                r.update(
                    {
                        "run_id": f"{point:04d}-{seed}",
                        "sweep_id": "s1",
                        "point": point,
                        "planner.kind": kind,
                        "users.speed_mps": speed,
                        "seed": seed,
                        "status": "ok",
                        "error": "",
                        "mean_sum_mbps": BASE_SUM[seed] + (D_SUM[seed] if paper else 0.0) + float(speed),
                        "served_fraction": BASE_SERVED[seed] + (0.125 if paper else 0.0),
                    }
                )
                rows.append(r)
            point += 1
    return rows


@pytest.fixture
def results(tmp_path: Path) -> Path:
    return write_results(tmp_path / "sweep", results_rows(), ("planner.kind", "users.speed_mps"))


def netsim_all(*commands: list[str]) -> list[subprocess.CompletedProcess]:
    """``python -m netsim ARGS`` for every command at once (they are independent): the results."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "netsim", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            text=True,
        )
        for args in commands
    ]
    done = []
    for proc, args in zip(procs, commands, strict=True):
        out, err = proc.communicate(timeout=300)
        done.append(subprocess.CompletedProcess(args, proc.returncode, out, err))
    return done


def assert_user_error(proc: subprocess.CompletedProcess, *fragments: str) -> str:
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("netsim: ")
    assert "Traceback" not in proc.stderr
    for frag in fragments:
        assert frag in err, err
    return err


def test_table(results: Path):
    proc = netsim("compare", str(results), "--metric", "mean_sum_mbps")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for header in ("value", "fixed keys", "metric", "mean diff", "t CI", "boot CI", "p (t)", "p (W)", "d_z"):
        assert header in out
    (line,) = [ln for ln in out.splitlines() if "mean_sum_mbps" in ln]
    assert "paper" in line and "users.speed_mps=2" in line
    assert " 2.5 " in line  # mean diff
    assert "0.4457" in line and "4.554" in line  # 2.5 -+ t(0.975, 3) sqrt(5/3) / 2
    assert "0.125" in line  # exact Wilcoxon, 4 positive differences: 2 / 2^4
    assert "1.936" in line  # d_z = 2.5 / sqrt(5/3)
    assert "Wilcoxon" in out.splitlines()[-1] and "Cohen" in out.splitlines()[-1]
    assert proc.stderr == ""


def test_json_numbers_by_hand(results: Path):
    proc = netsim(
        "compare", str(results), "--json", "--metric", "mean_sum_mbps", "--metric", "served_fraction"
    )
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(proc.stdout)
    assert [c["metric"] for c in doc] == ["mean_sum_mbps", "served_fraction"]
    c = doc[0]
    assert c["group"] == {"planner.kind": "paper", "users.speed_mps": 2}
    assert (c["by"], c["value"], c["baseline"], c["n"]) == ("planner.kind", "paper", "centroid", 4)
    sd = math.sqrt(5 / 3)
    half = T_975_3 * sd / 2
    assert c["mean_diff"] == pytest.approx(2.5)
    assert c["ci_low"] == pytest.approx(2.5 - half, rel=1e-8)
    assert c["ci_high"] == pytest.approx(2.5 + half, rel=1e-8)
    assert c["p_value"] == pytest.approx(
        1 - 2 / math.pi * (math.sqrt(5) / 6 + math.atan(math.sqrt(5))), rel=1e-7
    )
    assert c["p_wilcoxon"] == pytest.approx(0.125)
    assert c["effect_size"] == pytest.approx(2.5 / sd)
    assert c["mean_baseline"] == pytest.approx((100 + 130 + 90 + 120) / 4 + 2.0)
    assert c["mean_value"] == pytest.approx((100 + 130 + 90 + 120) / 4 + 2.0 + 2.5)
    assert c["boot_low"] is None and c["boot_method"] == "none (n < 10)"  # too few pairs
    s = doc[1]
    assert s["mean_diff"] == pytest.approx(0.125)
    assert s["effect_size"] is None  # every difference the same: d_z undefined
    assert (s["ci_low"], s["ci_high"]) == (pytest.approx(0.125), pytest.approx(0.125))


def test_plot(tmp_path: Path):
    folder = write_results(
        tmp_path / "sweep", results_rows(("1.0", "2.0", "4.0")), ("planner.kind", "users.speed_mps")
    )
    out = tmp_path / "plots" / "cmp.png"
    missing = netsim("compare", str(folder), "--plot", str(out))  # no folder is made anywhere
    assert_user_error(missing, "create it first")
    assert not out.parent.exists()
    out.parent.mkdir()
    assert_user_error(netsim("compare", str(folder), "--plot", str(out.with_suffix(".pdf"))), ".png")
    proc = netsim("compare", str(folder), "--plot", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    assert len(strict_json(proc.stdout)) == 3 * 5  # 3 speeds x 5 default metrics
    data = out.read_bytes()
    assert data.startswith(PNG) and len(data) > 10_000
    assert sorted(p.name for p in out.parent.iterdir()) == ["cmp.png"]  # no temp file left
    # an existing plot is refused, and kept, unless --force
    again = netsim("compare", str(folder), "--plot", str(out))
    assert_user_error(again, str(out), "--force")
    assert out.read_bytes() == data
    forced = netsim("compare", str(folder), "--plot", str(out), "--force", "--x", "users.speed_mps")
    assert forced.returncode == 0, forced.stderr
    assert out.read_bytes().startswith(PNG)
    # an input is never written over, --force or not
    csv_before = (folder / "results.csv").read_bytes()
    assert_user_error(
        netsim("compare", str(folder), "--plot", str(folder / "results.csv"), "--force"), "input"
    )
    assert (folder / "results.csv").read_bytes() == csv_before
    # nor any other file of a results folder read here (sweep.json, results.parquet...)
    (folder / "sweep.json").write_text("{}")
    via_file = netsim("compare", str(folder / "results.csv"), "--plot", str(folder / "sweep.json"), "--force")
    assert_user_error(via_file, "results folder")
    assert (folder / "sweep.json").read_text() == "{}"


def test_user_errors(tmp_path: Path, results: Path):
    unpaired = results_rows()
    unpaired[-1]["seed"] = 7  # paper's seed 2 becomes seed 7
    bad = write_results(tmp_path / "unpaired", unpaired, ("planner.kind", "users.speed_mps"))
    cases = [
        (("compare", str(tmp_path / "nope")), ("no such file",)),
        (("compare", str(results), "--by", "users.count"), ("unknown key", "planner.kind, users.speed_mps")),
        (("compare", str(results), "--baseline", "exact"), ("unknown baseline", "centroid, paper")),
        (("compare", str(results), "--metric", "speed"), ("unknown metric", "mean_sum_mbps")),
        (("compare", str(results), "--plot", str(tmp_path / "p.png"), "--x", "nope"), ("--x",)),
        (("compare", str(bad)), (str(bad / "results.csv"), "users.speed_mps=2", "paper: 7", "centroid: 2")),
    ]
    for proc, (_, frags) in zip(netsim_all(*(list(a) for a, _ in cases)), cases, strict=True):
        assert_user_error(proc, *frags)
    assert not (tmp_path / "p.png").exists()


def test_logs_pair_by_seed(tmp_path: Path):
    runs = [(kind, seed) for kind in ("hover", "centroid") for seed in (1, 2)]
    logs = [tmp_path / f"{kind}-{seed}.mcap" for kind, seed in runs]
    args = [
        [
            *("run", str(URBAN), "--duration", "6", "--seed", str(seed), "--set", f"planner.kind={kind}"),
            *("--out", str(log), "--quiet", "--reproducible"),
        ]
        for (kind, seed), log in zip(runs, logs, strict=True)
    ]
    for p in netsim_all(*args):
        assert p.returncode == 0, p.stderr
    names = list(map(str, logs))
    analyzed, proc, short = netsim_all(
        ["analyze", "--json", *names], ["compare", *names, "--json"], ["compare", *names[:3]]
    )
    assert analyzed.returncode == 0, analyzed.stderr
    by_run = {(v["planner"], v["seed"]): v for v in strict_json(analyzed.stdout).values()}
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(proc.stdout)
    assert [c["metric"] for c in doc] == [
        "mean_sum_mbps",
        "mean_urllc_mbps",
        "mean_embb_mbps",
        "urllc_satisfaction",
        "served_fraction",
    ]
    for c in doc:
        # only the planner differs (the seed and the name are never keys); the smallest
        # planner name is the default baseline
        assert c["group"] == {"planner.kind": "hover"} and c["baseline"] == "centroid"
        assert c["n"] == 2 and c["seeds"] == [1, 2]
        m = c["metric"]
        d1 = by_run["hover", 1][m] - by_run["centroid", 1][m]
        d2 = by_run["hover", 2][m] - by_run["centroid", 2][m]
        assert c["mean_diff"] == pytest.approx((d1 + d2) / 2, rel=1e-9, abs=1e-12)
        base = (by_run["centroid", 1][m] + by_run["centroid", 2][m]) / 2
        assert c["mean_baseline"] == pytest.approx(base, rel=1e-9, abs=1e-12)
    # three of the four logs do not pair
    assert_user_error(short, "seeds only for planner.kind=hover: 2", str(logs[1]))
    # a log cut short (a killed run) is refused, not compared as if it were whole
    cut = tmp_path / "cut"
    cut.mkdir()
    copies = [cut / p.name for p in logs]
    for src, dst in zip(logs, copies, strict=True):
        dst.write_bytes(src.read_bytes())
    copies[0].write_bytes(logs[0].read_bytes()[: logs[0].stat().st_size // 2])
    assert_user_error(netsim("compare", *map(str, copies)), str(copies[0]), "refused")
