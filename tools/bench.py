"""netsim benchmarks: prints medians of repeated runs (and ratios where a comparison is asked).

    python tools/bench.py los          # LoS segment queries per second, 500-building city; ratio to the loop
    python tools/bench.py geometry     # time per call of each primitive; MEB for n = 10, 100, 1000
    python tools/bench.py plan         # planning time per epoch at l = 8, 16, 32, 64; ratio to the loop;
                                       # lattice against exact coverage, lattice against
                                       # polar eMBB areas
    python tools/bench.py association  # one epoch's association: wall time and peak memory
    python tools/bench.py log          # share of the urban run's wall time spent writing the log
    python tools/bench.py replay       # time to turn the urban run's log into a Rerun recording
    python tools/bench.py sweep        # sweep runs per minute on 1 and 2 Dask workers
    python tools/bench.py run          # urban per planner: real-time factor (log written) and profile
    python tools/bench.py scale        # metro: RTF, peak memory, growth (docs/performance/scaling.png)
    python tools/bench.py all

Machines are shared and noisy: figures are medians of several repetitions, and
no test asserts a wall-clock time.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn: Callable[[], object], repeat: int = 7, number: int | None = None) -> float:
    """Median seconds per call over ``repeat`` batches of ``number`` calls (auto: ~0.1 s each)."""
    if number is None:
        number = 1
        while True:
            t0 = time.perf_counter()
            for _ in range(number):
                fn()
            if time.perf_counter() - t0 > 0.1 or number >= 1 << 16:
                break
            number *= 4
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number)
    return statistics.median(samples)


def fmt(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:9.1f} µs"
    if seconds < 1:
        return f"{seconds * 1e3:9.2f} ms"
    return f"{seconds:9.2f} s "


def bench_geometry() -> None:
    from netsim.geometry import (
        Disk,
        apollonius_circle,
        lattice_in_disk,
        lattice_in_zone,
        lens_area,
        min_enclosing_ball,
        paper_zone,
    )

    rng = np.random.default_rng(0)
    c3 = rng.uniform(0, 46, (3, 2))
    r3 = rng.uniform(0, 15, 3)
    du = paper_zone(c3, r3, 46.0, "meb") or Disk((20, 20), 10)
    reach = Disk(du.center + 5, 30.0)
    print("geometry primitives (median time per call)")
    rows = [
        ("lens_area", lambda: lens_area((0, 0), 1.0, (1.5, 0), 2.0)),
        ("apollonius_circle (3 disks)", lambda: apollonius_circle(c3, r3)),
        ("min_enclosing_ball (3 disks)", lambda: min_enclosing_ball(c3, r3)),
        ("paper_zone (D_u, meb)", lambda: paper_zone(c3, r3, 46.0, "meb")),
        ("lattice_in_disk (r = 30 m, 1 m cells)", lambda: lattice_in_disk((200.3, 100.7), 30.0)),
        ("lattice_in_zone (D_u ∩ A)", lambda: lattice_in_zone(du, reach)),
    ]
    for name, fn in rows:
        print(f"  {name:40s} {fmt(median_time(fn))}")
    print("min_enclosing_ball of n random disks (centres in a 46 m square, radii U[0, 15] m)")
    for n in (10, 100, 1000):
        sets = [(rng.uniform(0, 46, (n, 2)), rng.uniform(0, 15, n)) for _ in range(20)]
        times = []
        for c, r in sets:
            times.append(median_time(lambda c=c, r=r: min_enclosing_ball(c, r), repeat=3))
        print(f"  n = {n:5d}: {fmt(statistics.median(times))} (median over 20 random sets)")


RUN_KINDS = ("paper", "benchmark", "exact", "centroid", "hover")


def netsim_run(out: Path, *overrides: str) -> None:
    """`netsim run scenarios/urban.toml -q --out OUT --set ...` in a fresh process."""
    cmd = [
        sys.executable,
        "-m",
        "netsim",
        "run",
        str(ROOT / "scenarios" / "urban.toml"),
        "-q",
        "--out",
        str(out),
    ]
    for o in overrides:
        cmd += ["--set", o]
    subprocess.run(cmd, check=True)


def _timed_run(sc, loaded, log_path: Path | None):  # type: ignore[no-untyped-def]
    """One run with the wall time split by phase (the log's own time apart); returns
    (wall seconds, {part: seconds})."""
    from netsim.engine import Simulation, build_world
    from netsim.record import NullSink
    from netsim.record.mcap_sink import McapSink

    parts: dict[str, float] = {}

    class TimedSink:
        def __init__(self, inner) -> None:  # type: ignore[no-untyped-def]
            self.inner = inner

        def _timed(self, fn, *args):  # type: ignore[no-untyped-def]
            t0 = time.perf_counter()
            fn(*args)
            parts["log writing"] = parts.get("log writing", 0.0) + time.perf_counter() - t0

        def emit(self, record) -> None:  # type: ignore[no-untyped-def]
            self._timed(self.inner.emit, record)

        def epoch_done(self, time_ns: int) -> None:
            self._timed(self.inner.epoch_done, time_ns)

        def close(self) -> None:
            self._timed(self.inner.close)

    class PhaseClock(Simulation):
        # The time from one phase's start to the next is that phase's (SimPy's own
        # scheduling between them included); the log's share is taken out of it.
        def _mark(self, phase: str, uav: int = -1) -> None:
            now = time.perf_counter()
            logged = parts.get("log writing", 0.0)
            if self._phase is not None:
                parts[self._phase] = parts.get(self._phase, 0.0) + (now - self._t) - (logged - self._logged)
            self._phase, self._t, self._logged = phase, now, logged

    inner = McapSink.open(log_path, loaded, force=True) if log_path is not None else NullSink()
    world = build_world(sc)
    sim = PhaseClock(world, TimedSink(inner))
    sim._phase, sim._t, sim._logged = None, 0.0, 0.0  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    sim.run()
    wall = time.perf_counter() - t0
    if sim._phase is not None:  # type: ignore[attr-defined]
        accounted = sum(parts.values())
        parts[sim._phase] = parts.get(sim._phase, 0.0) + max(wall - accounted, 0.0)  # type: ignore[attr-defined]
    return wall, parts


def bench_run() -> None:
    import tempfile

    from netsim.config import load_scenario

    loaded = load_scenario(ROOT / "scenarios" / "urban.toml")
    sim_s = loaded.config.scenario.duration_s
    print("netsim run scenarios/urban.toml per planner, MCAP log written (median of 5;")
    print("real-time factor = simulated s / wall s), and where the wall time goes")
    names = ("plan", "associate", "move", "measure", "collect", "log writing")
    print(f"  {'planner':10s} {'wall':>8s} {'RTF':>7s}  " + " ".join(f"{n:>11s}" for n in names))
    for kind in RUN_KINDS:
        sc = loaded.config.model_copy(
            update={"planner": loaded.config.planner.model_copy(update={"kind": kind})}
        )
        walls, shares = [], []
        with tempfile.TemporaryDirectory() as d:
            for k in range(5):
                wall, parts = _timed_run(sc, loaded, Path(d) / f"run{k}.mcap")
                walls.append(wall)
                shares.append({n: parts.get(n, 0.0) / wall for n in names})
        wall = statistics.median(walls)
        share = {n: statistics.median(s[n] for s in shares) for n in names}
        cols = " ".join(f"{share[n]:>11.1%}" for n in names)
        print(f"  {kind:10s} {wall:7.2f}s {sim_s / wall:6.0f}x  {cols}")
    print("  (plan: snapshot + planner; measure: links, LoS, SINR, records; each phase's share")
    print("   includes SimPy's scheduling after it; log writing: encoding + MCAP + zstd)")
    print("  end to end, `netsim run scenarios/urban.toml --set planner.kind=exact` (process")
    print("  start, imports and cached kernels included; median of 3):")
    for kind in ("paper", "exact"):
        walls = []
        with tempfile.TemporaryDirectory() as d:
            for k in range(3):
                t0 = time.perf_counter()
                netsim_run(Path(d) / f"u{k}.mcap", f"planner.kind={kind}")
                walls.append(time.perf_counter() - t0)
        wall = statistics.median(walls)
        print(f"  {kind:10s} {wall:7.2f}s {sim_s / wall:6.0f}x")


def bench_megacity(sim_s: float = 30.0) -> None:
    """Where the megacity's wall time goes, log and Foxglove scene written (one run)."""
    import tempfile

    from netsim.config import load_scenario

    loaded = load_scenario(ROOT / "scenarios" / "megacity.toml", [f"scenario.duration_s={sim_s}"])
    names = ("plan", "associate", "move", "measure", "collect", "log writing")
    print(f"netsim run scenarios/megacity.toml, {sim_s:.0f} simulated s, log and scene written (one run)")
    print(f"  {'wall':>8s} {'RTF':>6s}  " + " ".join(f"{n:>11s}" for n in names))
    with tempfile.TemporaryDirectory() as d:
        wall, parts = _timed_run(loaded.config, loaded, Path(d) / "megacity.mcap")
        size = (Path(d) / "megacity.mcap").stat().st_size / 1e6
    cols = " ".join(f"{parts.get(n, 0.0) / wall:>11.1%}" for n in names)
    print(f"  {wall:7.2f}s {sim_s / wall:5.2f}x  {cols}   ({size:.0f} MB log)")


def plan_snapshot(served: int, reach: float | None = None, seed: int = 0):
    """A snapshot of the urban scenario: one UAV serving ``served`` users (40 % URLLC) in reach."""
    from netsim.config import load_scenario
    from netsim.engine import build_world
    from netsim.planning import Snapshot
    from netsim.vehicle import slot_reach
    from netsim.world import inside_footprint

    sc = load_scenario(ROOT / "scenarios" / "urban.toml").config
    world = build_world(sc)
    rng = np.random.default_rng(seed)
    uav = np.array([200.0, 200.0])
    pts = np.zeros((0, 2))
    while len(pts) < served:
        cand = uav + rng.uniform(-40, 40, (4 * served, 2))
        cand = cand[(np.hypot(*(cand - uav).T) <= 40) & ~inside_footprint(world.buildings, cand)]
        pts = np.vstack([pts, cand])[:served]
    radius = rng.uniform(0.5, sc.users.speed_mps, served) * sc.scenario.epoch_s
    n_u = round(0.4 * served)
    return Snapshot(
        time_s=0.0,
        uav=0,
        position=uav,
        altitude_m=sc.uavs.altitude_m,
        reach_m=reach
        if reach is not None
        else slot_reach(sc.uavs.max_speed_mps, sc.uavs.max_accel_mps2, sc.scenario.epoch_s),
        coverage_radius_m=sc.uavs.coverage_radius_m,
        epoch_s=sc.scenario.epoch_s,
        user_height_m=sc.users.height_m,
        region_m=sc.region.size_m,
        urllc_rate_bps=sc.traffic.urllc_rate_bps,
        buildings=world.buildings,
        channel=world.channel,
        urllc_pos=pts[:n_u],
        urllc_radius=radius[:n_u],
        urllc_ids=np.arange(n_u),
        embb_pos=pts[n_u:],
        embb_radius=radius[n_u:],
        embb_ids=np.arange(n_u, served),
    )


def bench_plan() -> None:
    sys.path.insert(0, str(ROOT / "tools"))
    from reference_planner import reference_plan

    from netsim.config.schema import PlannerSection
    from netsim.planning import make_planner

    kinds = ("paper", "benchmark", "exact")
    print("planning time per epoch, one UAV of the urban scenario (A: V_max·Δt = 30 m, 1 m cells;")
    print("40 % of the served users URLLC; median of 5)")
    print(f"  {'served l':>8s} " + " ".join(f"{k:>12s}" for k in kinds))
    sizes = (8, 16, 32, 64)
    times: dict[str, list[float]] = {k: [] for k in kinds}
    for served in sizes:
        snap = plan_snapshot(served)
        for kind in kinds:
            planner = make_planner(PlannerSection(kind=kind))  # type: ignore[arg-type]
            times[kind].append(median_time(lambda p=planner, s=snap: p.plan(s), repeat=5, number=1))
        print(f"  {served:8d} " + " ".join(f"{fmt(times[k][-1]):>12s}" for k in kinds))
    slopes = [float(np.polyfit(np.log(sizes), np.log(times[k]), 1)[0]) for k in kinds]
    print(f"  {'exponent':>8s} " + " ".join(f"{e:12.2f}" for e in slopes))
    print("  (fitted slope of log(time) on log(l); the paper's triple loop alone is l^3)")
    from netsim.planning.common import coverage

    print("covered(z, i) over A for the URLLC users, lattice points against exact shadow polygons")
    print("(planner.coverage; the same snapshots; median of 5)")
    print(f"  {'served l':>8s} {'lattice':>12s} {'exact':>12s} {'ratio':>8s}")
    for served in sizes:
        snap = plan_snapshot(served)
        t = {}
        for how in ("lattice", "exact"):
            cfg = PlannerSection(coverage=how)  # type: ignore[arg-type]
            t[how] = median_time(
                lambda c=cfg, s=snap: coverage(s, c, s.urllc_pos, s.urllc_radius), repeat=5, number=1
            )
        print(
            f"  {served:8d} {fmt(t['lattice']):>12s} {fmt(t['exact']):>12s} {t['lattice'] / t['exact']:7.2f}x"
        )
    print("Algorithm 2's T(z) over all of A for the eMBB users, lattice mean against exact LoS")
    print("areas (planner.embb_quadrature; the same snapshots; median of 5)")
    print(f"  {'served l':>8s} {'lattice':>12s} {'polar':>12s} {'ratio':>8s}")
    from netsim.planning.coverage import candidate_cells, embb_throughput, embb_throughput_polar, point_sets

    for served in sizes:
        snap = plan_snapshot(served)
        cells = candidate_cells(snap, 1.0)

        def lattice(s=snap, c=cells):
            return embb_throughput(
                s, c, point_sets(s.embb_pos, s.embb_radius, 1.0, s.buildings), "overlap", 1.0
            )

        t_l = median_time(lattice, repeat=5, number=1)
        t_p = median_time(
            lambda s=snap, c=cells: embb_throughput_polar(s, c, s.embb_pos, s.embb_radius, "overlap"),
            repeat=5,
            number=1,
        )
        print(f"  {served:8d} {fmt(t_l):>12s} {fmt(t_p):>12s} {t_l / t_p:7.2f}x")
    print("ratio to the per-cell Python reference loop (tools/reference_planner.py) on the same")
    print("snapshot with A shrunk to 6 m (113 cells) so that the loop finishes; lattice readings;")
    print("median of 3")
    print(f"  {'served l':>8s} " + " ".join(f"{k:>12s}" for k in kinds))
    for served in (8, 16):
        snap = plan_snapshot(served, reach=6.0)
        row = []
        for kind in kinds:
            cfg = PlannerSection(
                kind=kind, coverage="lattice", embb_quadrature="lattice", candidates="lattice"
            )  # type: ignore[arg-type]
            planner = make_planner(cfg)
            fast = median_time(lambda p=planner, s=snap: p.plan(s), repeat=3, number=1)
            slow = median_time(lambda c=cfg, s=snap: reference_plan(s, c), repeat=3, number=1)
            row.append(f"x{slow / fast:,.0f}")
        print(f"  {served:8d} " + " ".join(f"{t:>12s}" for t in row))
    bench_joint()


def fleet_problem(  # type: ignore[no-untyped-def]
    users,
    uavs,
    *,
    urllc=None,
    radius=None,
    reach=10.0,
    antennas=2,
    sep=10.0,
    boxes=(),
    serving=None,
    region=(200.0, 200.0),
    coverage=30.0,
):
    """A FleetSnapshot of a small made-up problem: users and UAVs (x, y), UAVs at 40 m, no
    shadowing in the channel, every user unserved unless ``serving`` says otherwise."""
    from netsim.config.schema import RadioSection
    from netsim.planning import FleetSnapshot
    from netsim.radio import Channel
    from netsim.world import Buildings

    users = np.asarray(users, float).reshape(-1, 2)
    uavs = np.asarray(uavs, float).reshape(-1, 2)
    n = len(users)
    return FleetSnapshot(
        time_s=0.0,
        epoch_s=3.0,
        region_m=region,
        altitude_m=40.0,
        user_height_m=1.5,
        coverage_radius_m=coverage,
        antennas=antennas,
        min_separation_m=sep,
        urllc_rate_bps=10e6,
        buildings=Buildings.from_boxes(np.asarray(boxes, float).reshape(-1, 6), region),
        channel=Channel.from_config(RadioSection(shadowing=False)),
        user_pos=users,
        user_radius=np.zeros(n) if radius is None else np.asarray(radius, float),
        is_urllc=np.zeros(n, bool) if urllc is None else np.asarray(urllc, bool),
        serving=np.full(n, -1) if serving is None else np.asarray(serving),
        uav_pos=uavs,
        uav_reach=np.full(len(uavs), reach),
    )


def random_fleet(rng: np.random.Generator):  # type: ignore[no-untyped-def]
    """A small random fleet problem: 1–3 UAVs, 1–12 users of both classes, 0–3 buildings; half
    of them a tight crowd between close UAVs, where the separation binds (tests/unit/test_joint.py
    checks the exact solver against brute force on these)."""
    k, n = int(rng.integers(1, 4)), int(rng.integers(1, 13))
    users = rng.uniform(40, 120, (n, 2))
    uavs = rng.uniform(50, 110, (k, 2))
    if rng.random() < 0.5:  # a tight crowd between close UAVs: the separation binds
        users = rng.normal(80, 6, (n, 2))
        uavs = 80 + rng.uniform(-15, 15, (k, 2))
    boxes = []
    for _ in range(int(rng.integers(0, 4))):
        x, y = rng.uniform(40, 120, 2)
        boxes.append([x, y, 0.0, x + 8, y + 8, rng.uniform(5, 30)])
    is_urllc = rng.random(n) < 0.5
    radius = rng.uniform(0, 4, n)
    reach = float(rng.uniform(5, 15))
    antennas = int(rng.integers(1, 4))
    sep = float(rng.uniform(0, 25))
    coverage = float(rng.uniform(6, 30))
    return fleet_problem(
        users,
        uavs,
        urllc=is_urllc,
        radius=radius,
        reach=reach,
        antennas=antennas,
        sep=sep,
        boxes=boxes,
        coverage=coverage,
    )


def random_medium_fleet(rng: np.random.Generator):  # type: ignore[no-untyped-def]
    """A larger random fleet problem, where the fast solver cannot take a whole group at once:
    5–8 UAVs among 20–48 users in three crowds (σ 15 m) over 200 m × 200 m, the UAVs near the
    crowds, 0–6 buildings, one or two antennas and a separation that binds."""
    k, n = int(rng.integers(5, 9)), int(rng.integers(20, 49))
    crowds = rng.uniform(50, 150, (3, 2))
    users = np.clip(crowds[rng.integers(0, 3, n)] + rng.normal(0, 15, (n, 2)), 0, 200)
    uavs = np.clip(crowds[rng.integers(0, 3, k)] + rng.normal(0, 20, (k, 2)), 0, 200)
    boxes = []
    for _ in range(int(rng.integers(0, 7))):
        x, y = rng.uniform(20, 180, 2)
        boxes.append([x, y, 0.0, x + 10, y + 10, rng.uniform(5, 30)])
    return fleet_problem(
        users,
        uavs,
        urllc=rng.random(n) < 0.4,
        radius=rng.uniform(0, 4, n),
        reach=float(rng.uniform(8, 20)),
        antennas=int(rng.integers(1, 3)),
        sep=float(rng.uniform(5, 25)),
        boxes=boxes,
        coverage=float(rng.uniform(15, 35)),
    )


def _run_snapshots(scenario: str, *overrides: str) -> list:  # type: ignore[type-arg]
    """The fleet snapshots of every epoch of a joint run of ``scenario``."""
    from netsim.config import load_scenario
    from netsim.engine import Simulation, build_world
    from netsim.planning import Joint
    from netsim.record import NullSink

    loaded = load_scenario(ROOT / "scenarios" / scenario, ["planner.kind=joint", *overrides])
    seen = []

    class Recording(Joint):
        def plan_fleet(self, fs):  # type: ignore[no-untyped-def]
            seen.append(fs)
            return super().plan_fleet(fs)

    Simulation(build_world(loaded.config), NullSink(), planner=Recording(loaded.config.planner)).run()
    return seen


def bench_joint() -> None:
    """The joint planner's solvers: the fast one's gap to the exact one, and their times."""
    from netsim.config.schema import PlannerSection
    from netsim.planning import Joint
    from netsim.planning.joint import associate_at, gap, solve_exact

    print("joint planner: fast solver against exact (gap: shortfall of URLLC covered + served, or of")
    print("the eMBB throughput where those agree; netsim.planning.joint.gap)")
    cases: list[tuple[str, list, PlannerSection]] = []  # type: ignore[type-arg]
    rng = np.random.default_rng(2026)
    small = PlannerSection(kind="joint", joint={"cell_m": 6.0, "horizon_slots": 0})  # type: ignore[arg-type]
    cases.append(
        ("200 random small fleets (K <= 3, <= 12 users)", [random_fleet(rng) for _ in range(200)], small)
    )
    rng = np.random.default_rng(7)
    cases.append(
        ("20 random fleets of 5-8 UAVs, 20-48 users", [random_medium_fleet(rng) for _ in range(20)], small)
    )
    for name, scen, over in (
        ("suburb.toml, every epoch", "suburb.toml", ()),
        ("Fig. 3 base l = 16, every epoch", "paper/base.toml", ("uavs.antennas=16",)),
    ):
        snaps = _run_snapshots(scen, *over)
        cases.append((name, snaps, PlannerSection(kind="joint")))  # type: ignore[arg-type]
    print(
        f"  {'problems':46s} {'n':>4s} {'median gap':>10s} {'p90':>7s} {'> 10 %':>7s} {'worst':>7s}"
        f" {'exact':>9s} {'fast':>9s} {'epoch':>9s}"
    )
    for name, snaps, cfg in cases:
        joint = Joint(cfg)
        gaps, t_e, t_f, t_p = [], [], [], []
        for fs in snaps:
            t0 = time.perf_counter()
            tabs, conf = joint.tables(fs, vertices=True)
            ce = solve_exact(fs, tabs, conf)
            t_e.append(time.perf_counter() - t0)
            _, ve, _ = associate_at(fs, tabs, ce)
            t0 = time.perf_counter()
            tabs_f, conf_f = joint.tables(fs, vertices=False)
            cf = joint.solve_fast(fs, tabs_f, conf_f)
            t_f.append(time.perf_counter() - t0)
            _, vf, _ = associate_at(fs, tabs_f, cf)
            gaps.append(gap(ve, vf))
            t0 = time.perf_counter()
            joint.plan_fleet(fs)
            t_p.append(time.perf_counter() - t0)
        g = np.array(gaps)
        print(
            f"  {name:46s} {len(snaps):4d} {100 * np.median(g):9.2f}% {100 * np.percentile(g, 90):6.2f}%"
            f" {100 * np.mean(g > 0.1):6.1f}% {100 * g.max():6.1f}%"
            f" {fmt(statistics.median(t_e)):>9s} {fmt(statistics.median(t_f)):>9s}"
            f" {fmt(statistics.median(t_p)):>9s}"
        )
    print("  (exact: tables with the arrangement's vertices + MILP; fast: lattice and nearest points +")
    print("  greedy, local search, pairs and groups of three; epoch: the planner's whole epoch as it")
    print("  runs, its own solver, the look-ahead solved again where a UAV is held; medians per epoch)")


def bench_log() -> None:
    import tempfile

    from netsim.config import load_scenario
    from netsim.engine import Simulation, build_world
    from netsim.record import NullSink
    from netsim.record.mcap_sink import McapSink

    loaded = load_scenario(ROOT / "scenarios" / "urban.toml")
    print("share of the urban run's wall time spent writing the MCAP log, with and without its")
    print("Foxglove scene (log.foxglove), median of 5, side by side")
    for kind in ("paper", "exact", "centroid"):
        base = loaded.config.model_copy(
            update={"planner": loaded.config.planner.model_copy(update={"kind": kind})}
        )
        times: dict[str, list[float]] = {"none": [], "log": [], "scene": []}
        sizes: dict[str, int] = {}
        for _ in range(5):
            t0 = time.perf_counter()
            Simulation(build_world(base), NullSink()).run()
            times["none"].append(time.perf_counter() - t0)
            for name, fox in (("log", False), ("scene", True)):
                sc = base.model_copy(update={"log": base.log.model_copy(update={"foxglove": fox})})
                lo = dataclasses.replace(loaded, config=sc)
                with tempfile.TemporaryDirectory() as d:
                    t0 = time.perf_counter()
                    Simulation(build_world(sc), McapSink.open(Path(d) / "run.mcap", lo, force=True)).run()
                    times[name].append(time.perf_counter() - t0)
                    sizes[name] = (Path(d) / "run.mcap").stat().st_size
        none, log, scene = (statistics.median(times[k]) for k in ("none", "log", "scene"))
        print(
            f"  {kind:10s} no log {none:5.2f} s; log {log:5.2f} s ({max(log - none, 0) / log:5.1%}, "
            f"{sizes['log'] / 1e6:.1f} MB); log + scene {scene:5.2f} s ({max(scene - none, 0) / scene:5.1%}, "
            f"{sizes['scene'] / 1e6:.1f} MB)"
        )


def bench_replay() -> None:
    import tempfile

    from netsim.log import open_log
    from replay import save_rrd

    print("netsim replay of the full urban run (300 s, 600 ticks) to an .rrd (median of 5)")
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "urban.mcap"
        netsim_run(log, "planner.kind=exact")
        t_read = median_time(lambda: open_log(log), repeat=5, number=1)
        run = open_log(log, stream=True)  # as netsim replay reads it: streamed, so the conversion reads too
        t_conv = median_time(lambda: save_rrd(run, Path(d) / "urban.rrd"), repeat=5, number=1)
        size = (Path(d) / "urban.rrd").stat().st_size / 1e6
    print(f"  read the whole log {fmt(t_read)}; stream, convert and write {fmt(t_conv)} ({size:.1f} MB .rrd)")


def _child(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd`` (quietly); its wall time (s) and its own peak RSS (MiB, from wait4)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}")
    return wall, usage.ru_maxrss / 1024


def bench_logs() -> None:
    """``netsim analyze`` and ``netsim replay --save`` of a big log, each in a fresh process.
    $NETSIM_BENCH_LOG names the log (docs/performance.md: the megacity's 600 s); without it,
    30 simulated s of scenarios/megacity.toml are run first."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        given = os.environ.get("NETSIM_BENCH_LOG")
        log = Path(given) if given else Path(d) / "megacity.mcap"
        if not given:
            print(
                "running 30 simulated s of scenarios/megacity.toml for its log"
                " ($NETSIM_BENCH_LOG names another)"
            )
            megacity = str(ROOT / "scenarios" / "megacity.toml")
            cmd = [
                sys.executable,
                "-m",
                "netsim",
                "run",
                megacity,
                "-q",
                "--duration",
                "30",
                "--out",
                str(log),
            ]
            subprocess.run(cmd, check=True)
        size = log.stat().st_size / 1e9
        print(f"reading a {size:.2f} GB log ({log.name}), each command in a fresh process, once")
        net = [sys.executable, "-m", "netsim"]
        for name, cmd in (
            ("netsim analyze", [*net, "analyze", str(log)]),
            ("netsim replay --save", [*net, "replay", str(log), "--save", str(Path(d) / "out.rrd")]),
        ):
            wall, peak = _child(cmd)
            print(f"  {name:22s} {wall:7.1f} s, peak RSS {peak:6.0f} MiB")


def bench_sweep() -> None:
    import tempfile

    from netsim.sweep import load_sweep, run_sweep
    from netsim.sweep.warm import warm_server

    body = """
[sweep]
name = "bench"
base = "BASE"
seeds = 8
duration_s = 30.0
[set]
"scenario.warmup_s" = 9.0
[grid]
"planner.kind" = ["paper", "exact"]
""".replace("BASE", str(ROOT / "scenarios" / "paper" / "base.toml"))
    print(
        "netsim sweep throughput: 16 runs of 30 simulated s of scenarios/paper/base.toml, 9 s of warm-up"
        " (1 and 2 workers alternating; medians)"
    )

    def one(workers: int) -> float:
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "bench.toml"
            path.write_text(body)
            sw = load_sweep(path)
            t0 = time.perf_counter()
            run_sweep(sw, Path(d) / "out", workers=workers)
            return time.perf_counter() - t0

    def rounds(n: int, label: str) -> None:
        walls: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(n):
            for workers in (1, 2):
                walls[workers].append(one(workers))
        rates = {w: 16 / statistics.median(v) * 60 for w, v in walls.items()}
        print(f"  {label}:")
        for w in (1, 2):
            each = ", ".join(f"{t:.2f}" for t in walls[w])
            print(f"    {w} worker(s): {rates[w]:6.1f} runs per minute (walls {each} s)")
        pairs = sorted(a / b for a, b in zip(walls[1], walls[2], strict=True))
        print(
            f"    speed-up 2 workers / 1 worker: x{rates[2] / rates[1]:.2f} (of the medians; "
            f"each pair of neighbouring sweeps x{pairs[0]:.2f} to x{pairs[-1]:.2f}, "
            f"median x{statistics.median(pairs):.2f})"
        )

    # sweeps of one process, as a study script runs them: one warm server (netsim/sweep/warm.py)
    # serves them all. The first also starts it and imports Dask: shown apart, not counted.
    with warm_server():
        print(f"  first sweep of the process (2 workers; starts the server, imports Dask): {one(2):.2f} s")
        rounds(5, "sweeps within warm_server(), 5 of each (issue 22's figure)")
    # as a `netsim sweep` command does: each sweep starts its own server, which warms up while
    # the sweep starts its cluster (Dask already imported here)
    rounds(3, "each sweep with a server of its own, 3 of each (a `netsim sweep` command's case)")


def bench_los() -> None:
    sys.path.insert(0, str(ROOT / "tools"))
    import reference_los

    from netsim.config.schema import BuildingsSection
    from netsim.world import generate_buildings, line_of_sight

    rng = np.random.default_rng(0)
    size = (1000.0, 1000.0)
    city = generate_buildings(
        BuildingsSection(count=500, size_m=(10.0, 30.0), height_m=(10.0, 40.0)), size, rng
    )
    n = 200_000
    ue = np.column_stack([rng.uniform(0, 1000, (n, 2)), np.full(n, 1.5)])
    uav = np.column_stack([np.clip(ue[:, :2] + rng.uniform(-46, 46, (n, 2)), 0, 1000), np.full(n, 60.0)])
    t = median_time(lambda: line_of_sight(city, uav, ue), repeat=5, number=1)
    m = 2000
    boxes = city.boxes.tolist()
    a, b = uav[:m].tolist(), ue[:m].tolist()
    t_ref = median_time(lambda: reference_los.line_of_sight(a, b, boxes), repeat=3, number=1)
    same = reference_los.line_of_sight(a, b, boxes) == line_of_sight(city, uav[:m], ue[:m]).tolist()
    fast, slow = n / t, m / t_ref
    print("LoS segment queries against a 500-building city (1 km², UAV at 60 m to users within 46 m; median)")
    from netsim import kernels

    print(
        f"  netsim.world.line_of_sight, batches of {n:,} ({kernels.threads()} threads):"
        f" {fast / 1e6:6.2f} M queries/s"
    )
    print(f"  reference (tools/reference_los.py, one Python test per pair): {slow / 1e3:6.2f} k queries/s")
    print(f"  ratio x{fast / slow:,.0f}; same answers on {m} segments: {same}")
    bench_los_embree()


def box_triangles(boxes: np.ndarray) -> np.ndarray:
    """The 12 triangles of each axis-aligned box [x0, y0, z0, x1, y1, z1]: (12·B, 3, 3)."""
    x0, y0, z0, x1, y1, z1 = (boxes[:, i] for i in range(6))
    corner = np.stack(
        [
            np.stack([np.where(c & 1, x1, x0), np.where(c & 2, y1, y0), np.where(c & 4, z1, z0)], axis=1)
            for c in range(8)
        ],
        axis=1,
    )  # (B, 8, 3): corner c has x1 if bit 0, y1 if bit 1, z1 if bit 2
    faces = [
        (0, 1, 3),
        (0, 3, 2),
        (4, 6, 7),
        (4, 7, 5),
        (0, 4, 5),
        (0, 5, 1),
        (2, 3, 7),
        (2, 7, 6),
        (0, 2, 6),
        (0, 6, 4),
        (1, 5, 7),
        (1, 7, 3),
    ]
    return corner[:, faces].reshape(-1, 3, 3)


def bench_los_embree() -> None:
    """netsim's LoS against Embree's occlusion queries (embreex: `pip install '.[bench]'`), one
    thread each, scene build excluded, on the cities of issue 22: 2 km × 2 km with 500 and with
    2,000 box buildings, UAVs at 100 m, users within 60 m of them."""
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError:
        print("  (Embree: not installed; pip install '.[bench]' adds embreex for the side-by-side figure)")
        return
    from netsim.config.schema import BuildingsSection
    from netsim.world import generate_buildings, line_of_sight

    print("LoS against Embree (embreex occlusion rays against the boxes as triangles; one thread each;")
    print("scene build excluded; 2 km x 2 km, UAVs at 100 m, users within 60 m; 7 interleaved runs, medians)")
    print(f"  {'city':14s} {'netsim':>12s} {'Embree':>12s} {'netsim/Embree':>14s} {'agree':>16s}")
    for count in (500, 2000):
        _embree_city(count, generate_buildings, line_of_sight, BuildingsSection, rtcore_scene, TriangleMesh)


def _embree_city(count, generate_buildings, line_of_sight, BuildingsSection, rtcore_scene, TriangleMesh):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(count)
    city = generate_buildings(
        BuildingsSection(count=count, size_m=(10.0, 30.0), height_m=(10.0, 40.0)), (2000.0, 2000.0), rng
    )
    n = 200_000
    ue = np.column_stack([rng.uniform(0, 2000, (n, 2)), np.full(n, 1.5)])
    uav = np.column_stack([np.clip(ue[:, :2] + rng.uniform(-60, 60, (n, 2)), 0, 2000), np.full(n, 100.0)])
    from netsim import kernels

    cores = kernels.threads()
    kernels.set_threads(1)  # one thread each, as Embree's binding runs
    scene = rtcore_scene.EmbreeScene()
    TriangleMesh(scene, box_triangles(np.asarray(city.boxes)).astype(np.float32))
    origin = uav.astype(np.float32)
    direction = (ue - uav).astype(np.float32)  # t in [0, 1] is the segment
    far = np.ones(n, dtype=np.float32)
    ours = line_of_sight(city, uav, ue)
    theirs = scene.run(origin, direction, query="OCCLUDED", dists=far) < 0
    t_ours, t_embree = [], []
    for _ in range(7):  # interleaved, so that both see the same machine
        t0 = time.perf_counter()
        line_of_sight(city, uav, ue)
        t1 = time.perf_counter()
        scene.run(origin, direction, query="OCCLUDED", dists=far)
        t2 = time.perf_counter()
        t_ours.append(t1 - t0)
        t_embree.append(t2 - t1)
    mo, me = statistics.median(t_ours), statistics.median(t_embree)
    ratio = statistics.median(e / o for o, e in zip(t_ours, t_embree, strict=True))
    agree = int(np.count_nonzero(ours == theirs))
    rates = f"{n / mo / 1e6:8.2f} M/s {n / me / 1e6:8.2f} M/s"
    print(f"  {count:5d} boxes    {rates} {ratio:13.2f}x {agree:,} of {n:,}")
    kernels.set_threads(cores)
    if cores > 1:  # every core against one: the same batch split over the threads
        p, q, obs = kernels.ro(uav), kernels.ro(ue), kernels.obstacles(city)
        kernels.blocked_segments(p, q, obs)
        one, many = [], []
        for _ in range(7):
            kernels.set_threads(1)
            t0 = time.perf_counter()
            kernels.blocked_segments(p, q, obs)
            t1 = time.perf_counter()
            kernels.set_threads(cores)
            kernels.blocked_segments(p, q, obs)
            t2 = time.perf_counter()
            one.append(t1 - t0)
            many.append(t2 - t1)
        speedup = statistics.median(a / b for a, b in zip(one, many, strict=True))
        fast = n / statistics.median(many) / 1e6
        print(f"  {'':14s} {kernels.threads()} threads {fast:6.2f} M/s: x{speedup:.2f} its one-thread figure")


SCALE_CHILD = """
import resource, sys, time
from pathlib import Path
from netsim.config import load_scenario
from netsim.engine import Simulation, build_world
from netsim.record.mcap_sink import McapSink
loaded = load_scenario(sys.argv[1], sys.argv[3:])
t0 = time.perf_counter()
world = build_world(loaded.config)
built = time.perf_counter() - t0
Simulation(world, McapSink.open(Path(sys.argv[2]), loaded, force=True)).run()
wall = time.perf_counter() - t0
print(wall, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, built)
"""


def _scale_run(overrides: list[str], scenario: str = "metro.toml") -> tuple[float, float, float]:
    """One run of ``scenario`` in a fresh process (log written): (wall s of the world's build and
    the run, peak RSS MiB, wall s of the build alone)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run(
            [
                sys.executable,
                "-c",
                SCALE_CHILD,
                str(ROOT / "scenarios" / scenario),
                str(Path(d) / "m.mcap"),
                *overrides,
            ],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.split()
    return float(out[0]), float(out[1]), float(out[2])


def plot_scaling(
    results: dict[str, tuple[list[int], list[float]]],
    growth_s: float,
    base: str = "metro.toml (1,000 users, 20 UAVs) and 1,000 buildings",
    name: str = "scaling.png",
    ref: int = 2,
) -> Path:
    """The log-log plot of docs/performance/<name>: wall time against each factor, sizes
    relative to each axis's ``ref``-th (``base``'s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for label, (sizes, walls) in results.items():
        slope = float(np.polyfit(np.log(sizes), np.log(walls), 1)[0])
        ax.loglog(np.array(sizes) / sizes[ref], walls, "o-", label=f"{label} (exponent {slope:.2f})")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    first = next(iter(results.values()))[0]
    ax.set_xticks([n / first[ref] for n in first])
    lo, hi = min(min(w) for _, w in results.values()), max(max(w) for _, w in results.values())
    ticks = (0.5, 1, 1.5, 2, 3, 4, 5, 7, 10, 15, 20, 30, 50, 70, 100, 150, 200, 300)
    ax.set_yticks([t for t in ticks if lo / 1.2 <= t <= hi * 1.2])
    ax.set_xlabel(f"size relative to {base}")
    ax.set_ylabel(f"wall time of {growth_s:.0f} simulated s, the build left out (s)")
    ax.set_title("netsim run time against problem size (planner exact)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    out = ROOT / "docs" / "performance" / name
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    return out


def _axes(*sizes: list[int]) -> dict[str, tuple[str, list[int]]]:
    """The growth axes: the sizes of users, UAVs and buildings, in that order."""
    keys = (("users", "users.count"), ("UAVs", "uavs.count"), ("buildings", "buildings.count"))
    return {label: (key, s) for (label, key), s in zip(keys, sizes, strict=True)}


def _growth(
    axes: dict[str, tuple[str, list[int]]], growth_s: float, repeat: int, scenario: str
) -> dict[str, tuple[list[int], list[float]]]:
    """Each axis's sizes run with the other factors as in ``scenario``: the wall time of the
    simulation loop (the world's build, a fixed cost per run, left out; printed beside it).
    Prints each fitted exponent (the slope of log(wall) on log(size)) and the slope of the
    last doubling (where the growth is steepest)."""
    results: dict[str, tuple[list[int], list[float]]] = {}
    for label, (key, sizes) in axes.items():
        walls, builds = [], []
        for n in sizes:
            over = [f"{key}={n}", f"scenario.duration_s={growth_s}", "scenario.warmup_s=0"]
            runs = [_scale_run(over, scenario) for _ in range(repeat)]
            walls.append(statistics.median(r[0] - r[2] for r in runs))
            builds.append(statistics.median(r[2] for r in runs))
        slope = float(np.polyfit(np.log(sizes), np.log(walls), 1)[0])
        last = float(np.log(walls[-1] / walls[-2]) / np.log(sizes[-1] / sizes[-2]))
        row = ", ".join(f"{n}: {w:.2f} s (+{b:.1f})" for n, w, b in zip(sizes, walls, builds, strict=True))
        print(f"  {label:10s} exponent {slope:4.2f}, last doubling {last:4.2f}   ({row})")
        results[label] = (sizes, walls)
    return results


def bench_scale(repeat: int = 3, growth_s: float = 30.0, mega_s: float = 9.0) -> None:
    print("metro (scenarios/metro.toml: 2 km x 2 km, 1,000 users, 20 UAVs x 16, 2,000 buildings,")
    print(f"planner exact), MCAP log written, each run in a fresh process; median of {repeat}")
    _scale_run(["scenario.duration_s=3"])  # compiles the kernels into the cache if an edit invalidated it
    for dur in (150.0, 300.0, 600.0):
        runs = [_scale_run([f"scenario.duration_s={dur}"]) for _ in range(repeat if dur == 600.0 else 1)]
        wall = statistics.median(r[0] for r in runs)
        mem = max(r[1] for r in runs)
        print(
            f"  {dur:5.0f} simulated s in {wall:6.1f} s: real-time factor x{dur / wall:5.1f},"
            f" peak RSS {mem:6.0f} MiB"
        )
    runs = [_scale_run(["planner.kind=joint", "scenario.duration_s=600"]) for _ in range(repeat)]
    wall = statistics.median(r[0] for r in runs)
    print(
        f"  600 simulated s, planner joint (fast solver), in {wall:6.1f} s: real-time factor"
        f" x{600 / wall:5.1f}, peak RSS {max(r[1] for r in runs):6.0f} MiB"
    )
    print(f"growth of the run loop's time ({growth_s:.0f} simulated s per run, one factor varied, the others")
    print("as in metro.toml; the world's build left out, its time in brackets; fitted exponent = slope of")
    print("log(wall) on log(size))")
    axes = _axes([250, 500, 1000, 2000], [5, 10, 20, 40], [250, 500, 1000, 2000])
    out = plot_scaling(_growth(axes, growth_s, repeat, "metro.toml"), growth_s)
    print(f"  plot: {out.relative_to(ROOT)}")
    print(f"growth up to the megacity's sizes ({mega_s:.0f} simulated s per run, log written, one factor")
    print("varied from 1/8 of scenarios/megacity.toml's to all of it, the others as there; one run each)")
    axes = _axes([2500, 5000, 10000, 20000], [25, 50, 100, 200], [2500, 5000, 10000, 20000])
    base = "megacity.toml (20,000 users, 200 UAVs, 20,000 buildings)"
    res = _growth(axes, mega_s, 1, "megacity.toml")
    out = plot_scaling(res, mega_s, base, "scaling-megacity.png", ref=3)
    print(f"  plot: {out.relative_to(ROOT)}")


_ASSOC_PEAK = """
import resource, sys, time
import numpy as np
from netsim.association import LinkTable, associate
n, k, ant = map(int, sys.argv[1:4])
rng = np.random.default_rng(1)
links = LinkTable(np.ones((n, k), bool), rng.random((n, k)) < 0.3, rng.uniform(1e6, 3e8, (n, k)))
urllc, previous = rng.random(n) < 0.3, rng.integers(-1, k, n)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
associate(links, urllc, ant, previous, 0.1)
wall = time.perf_counter() - t0
print(wall, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base)
"""


def bench_association() -> None:
    """One epoch's association, every user eligible to every UAV: wall time and the growth of
    the process's peak memory over the link table itself (each case in a fresh process)."""
    print("association of one epoch, every user within R of every UAV (each in a fresh process;")
    print("the first call includes loading the compiled b-matching)")
    head = f"  {'users':>7s} {'UAVs':>5s} {'antennas':>8s} {'wall':>9s} {'peak growth':>12s}"
    print(head + f" {'dense users x slots':>20s}")
    for n, k, ant in ((1000, 20, 8), (10_000, 100, 100), (10_000, 100, 4096)):
        out = subprocess.run(
            [sys.executable, "-c", _ASSOC_PEAK, str(n), str(k), str(ant)],
            capture_output=True,
            text=True,
            check=True,
        )
        wall, grew_kib = out.stdout.split()
        dense = n * k * min(ant, n) * 8 / 2**30
        grew = int(grew_kib) / 1024
        print(f"  {n:7d} {k:5d} {ant:8d} {fmt(float(wall)):>9s} {grew:9.0f} MiB {dense:15.1f} GiB")


BENCHES: dict[str, Callable[[], None]] = {
    "association": bench_association,
    "los": bench_los,
    "log": bench_log,
    "sweep": bench_sweep,
    "replay": bench_replay,
    "logs": bench_logs,
    "megacity": bench_megacity,
    "geometry": bench_geometry,
    "plan": bench_plan,
    "run": bench_run,
    "scale": bench_scale,
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="netsim benchmarks (medians of repeated runs)")
    ap.add_argument("which", choices=[*BENCHES, "all"])
    args = ap.parse_args(argv)
    for name, fn in BENCHES.items():
        if args.which in (name, "all"):
            fn()
    return 0


if __name__ == "__main__":
    sys.exit(main())
