"""Degenerate worlds run to completion with sensible metrics, under every paper planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from netsim.config import apply_overrides, validate_mapping
from netsim.engine import Simulation, build_world
from netsim.record import MemorySink

BASE = ["scenario.duration_s=12.0", "users.count=20"]
WORLDS = {
    "no users": ["users.count=0"],
    "no URLLC users": ["users.urllc_fraction=0.0"],
    "no eMBB users": ["users.urllc_fraction=1.0"],
    "one user": ["users.count=1"],
    "all users coincident": [
        "users.placement='hotspots'",
        "users.hotspots=1",
        "users.hotspot_radius_m=0.001",
        "users.min_separation_m=0.0",
        "users.speed_mps=0.0",
        "buildings.count=0",
    ],
    "zero-speed users": ["users.speed_mps=0.0"],
    "users at the corners": [
        "region.size_m=[100.0, 100.0]",
        "users.placement='hotspots'",
        "users.hotspots=4",
        "users.hotspot_radius_m=2.0",
        "users.min_separation_m=0.0",
        "buildings.count=0",
        "users.mobility='constant_velocity'",
    ],
    "every user shadowed": ["buildings.two_d=true", "buildings.count=60", "uavs.altitude_m=30.0"],
    "no buildings": ["buildings.count=0"],
    "buildings covering most of the region": [
        "buildings.kind='manhattan'",
        "buildings.count=25",
        "buildings.manhattan.block_m=70.0",
        "buildings.manhattan.street_m=6.0",
        "users.min_separation_m=0.0",
    ],
    "one UAV, l = 1, 50 users": ["uavs.count=1", "uavs.antennas=1", "users.count=50"],
    "more UAVs than users": ["uavs.count=8", "users.count=3"],
    "R smaller than every uncertainty radius": [
        "uavs.coverage_radius_m=2.0",
        "users.random_waypoint.min_speed_mps=1.5",
    ],
}


@pytest.mark.parametrize("planner", ["paper", "benchmark", "exact"])
@pytest.mark.parametrize("world", list(WORLDS))
def test_degenerate_world_runs(world, planner):
    sc = validate_mapping(apply_overrides({}, [*BASE, *WORLDS[world], f"planner.kind='{planner}'"]), "<test>")
    sink = MemorySink()
    result = Simulation(build_world(sc), sink).run()
    s = result.summary
    # 12 s of 0.5 s ticks less the default warm-up (the first half, 6 s, for a 12 s run)
    assert s.warmup_s == 6.0 and s.ticks == 12
    # NaN only where the metric is undefined: no URLLC user, no user, no served link, no outage
    n_urllc = sum(1 for k in build_world(sc).is_urllc if k)
    undefined = set()
    if n_urllc == 0:
        undefined |= {k for k in s.as_dict() if k.startswith("urllc_") and k != "urllc_outage_s"}
    if sc.users.count == 0:
        undefined |= {"served_fraction", "jain_fairness", "rate_std_mbps", "rate_p5_mbps"}
        undefined |= {"rate_p50_mbps", "rate_p95_mbps"}
    for name, value in s.as_dict().items():
        if isinstance(value, float) and math.isnan(value):
            assert name in undefined or name in (
                "los_share",
                "jain_fairness",
                "urllc_outage_mean_episode_s",
            ), name
    if sc.users.count:
        assert 0.0 <= s.served_fraction <= 1.0
    if n_urllc:
        assert 0.0 <= s.urllc_satisfaction <= 1.0
    assert math.isnan(s.jain_fairness) or 0.0 < s.jain_fairness <= 1.0 + 1e-12
    assert s.mean_sum_mbps == pytest.approx(s.mean_urllc_mbps + s.mean_embb_mbps)
    if sc.users.count == 0:
        assert s.mean_sum_mbps == 0.0 and math.isnan(s.served_fraction) and math.isnan(s.jain_fairness)
    if world == "R smaller than every uncertainty radius":
        assert s.urllc_satisfaction <= 1.0  # nobody is coverable; the planners still plan
    for rec in sink.topic("/association"):
        uav = np.asarray(rec.uav)
        assert np.bincount(uav[uav >= 0], minlength=sc.uavs.count).max(initial=0) <= sc.uavs.antennas


@pytest.mark.parametrize("users", [0, 1])
def test_analyze_and_replay_a_near_empty_run(tmp_path, users):
    import subprocess
    import sys
    from pathlib import Path

    urban = Path(__file__).resolve().parents[2] / "scenarios" / "urban.toml"
    log = tmp_path / "run.mcap"

    def netsim(*args):
        return subprocess.run(
            [sys.executable, "-m", "netsim", *args],
            capture_output=True,
            text=True,
            stdin=subprocess.DEVNULL,
            timeout=300,
        )

    assert (
        netsim(
            "run", str(urban), "--duration", "6", "--set", f"users.count={users}", "--out", str(log)
        ).returncode
        == 0
    )
    r = netsim("analyze", str(log), "--csv", str(tmp_path / "csv"), "--plots", str(tmp_path / "png"))
    assert r.returncode == 0, r.stderr
    from netsim.analysis.report import plot_names
    from netsim.log import open_log

    for name in plot_names([open_log(log)]):  # every plot, even of nobody
        assert (tmp_path / "png" / name).read_bytes()[:4] == b"\x89PNG", name
    if users == 0:  # undefined metrics are a dash, not 1
        table = r.stdout.split("└")[0]
        for label in ("URLLC satisfaction", "Jain fairness", "users served"):
            (row,) = [ln for ln in table.splitlines() if label in ln]
            assert row.rstrip("│ ").endswith("—"), row
    r = netsim("replay", str(log), "--save", str(tmp_path / "run.rrd"))
    assert r.returncode == 0, r.stderr
