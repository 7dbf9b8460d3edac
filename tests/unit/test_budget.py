"""The cost estimate of a run: by hand from the scenario, and against a real run's memory."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from netsim import budget
from netsim.config import load_scenario
from netsim.errors import ConfigError

URBAN = Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml"


def scenario(*overrides: str):
    return load_scenario(URBAN, list(overrides)).config


def test_the_estimate_by_hand():
    sc = scenario(
        "users.count=50",
        "uavs.count=4",
        "uavs.antennas=8",
        "uavs.max_speed_mps=10.0",
        "users.speed_mps=2.0",
        "planner.cell_m=0.5",
        "scenario.duration_s=60.0",
        "buildings.count=20",
    )
    est = budget.estimate(sc)
    assert (est.ticks, est.epochs, est.users, est.uavs, est.buildings, est.slots) == (120, 20, 50, 4, 20, 8)
    assert est.association_bytes == 16 * 50 * 4 * 8 + 64 * 50 * 4  # 16 B per (user, slot), 64 B per link
    cells = math.pi * (10.0 * 3 / 0.5 + 1) ** 2  # reach V_max·Δt = 30 m in cells of 0.5 m
    points = math.pi * (2.0 * 3 / 0.5 + 1) ** 2  # a user's disk, v_max·Δt = 6 m
    assert est.cells == pytest.approx(cells)
    assert est.planning_bytes == int(cells * 8 * 48 + 8 * points * 48)
    assert est.memory_bytes == (300 << 20) + 512 * (50 + 4 + 20) + est.planning_bytes
    assert est.links == 120 * 50 * 4
    assert est.segment_tests == pytest.approx(20 * 4 * cells * 8 * points)
    assert est.describe() == (
        f"estimated peak memory {est.memory_bytes / 2**20:.3g} MiB; 120 ticks x 50 users x 4 UAVs, "
        f"~{est.segment_tests:.2g} planner segment tests"
    )
    # the slots are min(l, N); planners that search nothing have no planning part
    few = budget.estimate(scenario("users.count=3", "uavs.antennas=8", "planner.kind=hover"))
    assert few.slots == 3 and few.planning_bytes == 0 and few.segment_tests == 0.0
    assert "segment tests" not in few.describe()


def test_the_candidate_cells_are_bounded_by_the_region():
    sc = scenario(
        "region.size_m=[100.0, 50.0]",
        "users.placement='uniform'",
        "uavs.placement='grid'",
        "uavs.max_speed_mps=500.0",
        "planner.cell_m=1.0",
    )
    assert budget.estimate(sc).cells == pytest.approx(102 * 52)  # not π (1500 + 1)² cells


def test_a_run_over_the_limit_is_refused_in_one_line():
    est = budget.estimate(scenario("users.count=10000", "uavs.count=100", "uavs.antennas=4096"))
    with pytest.raises(ConfigError) as exc:
        budget.check(est, budget.limit_bytes(16.0))
    msg = str(exc.value)
    assert "\n" not in msg and exc.value.key == "estimated memory"
    assert msg == (
        "estimated memory: the run would need about 61.4 GiB (the largest part, association: "
        "10000 users x 100 UAVs x 4096 antenna slots each), over the limit of 16 GiB; "
        "--max-memory GIB raises it"
    )
    budget.check(est, budget.limit_bytes(62.0))  # raised: passes
    small = budget.estimate(scenario("planner.cell_m=0.1", "uavs.max_speed_mps=30.0"))
    # reach 30 m/s x 3 s = 90 m in cells of 0.1 m: π (901)² = 2.55·10⁶ candidate cells
    with pytest.raises(ConfigError, match=r"planning: 2.55e\+06 candidate cells per UAV x 8 users"):
        budget.check(small, budget.limit_bytes(0.5))
    assert budget.limit_bytes(None) == budget.default_limit() > 0
    assert budget.limit_bytes(1.5) == 3 << 29


def test_a_real_run_stays_within_its_estimate():
    # the association's dense assignment is the largest part here (2,000 users x 2,000 slots)
    sets = [
        "users.count=2000",
        "uavs.count=4",
        "uavs.antennas=500",
        "uavs.coverage_radius_m=600.0",
        "planner.kind=centroid",
        "scenario.duration_s=3.0",
        "scenario.warmup_s=0.0",
    ]
    est = budget.estimate(scenario(*sets))
    args = [a for s in sets for a in ("--set", s)]
    cmd = [sys.executable, "-m", "netsim", "run", str(URBAN), *args, "--no-log", "-q"]
    code = (  # the peak of the run's own process, measured by its parent
        "import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True); "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
    )
    out = subprocess.run([sys.executable, "-c", code, *cmd], capture_output=True, text=True, check=True)
    peak = int(out.stdout.split()[-1]) * 1024  # ru_maxrss is in KiB on Linux
    assert peak <= est.memory_bytes
    assert est.memory_bytes < 2 * peak  # an upper bound, not a wild one
