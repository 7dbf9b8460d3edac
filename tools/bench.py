"""netsim benchmarks: prints medians of repeated runs (and ratios where a comparison is asked).

    python tools/bench.py los          # LoS segment queries per second, 500-building city; ratio to the loop
    python tools/bench.py geometry     # time per call of each primitive; MEB for n = 10, 100, 1000
    python tools/bench.py plan         # planning time per epoch at l = 8, 16, 32, 64; ratio to the loop
    python tools/bench.py log          # share of the urban run's wall time spent writing the log
    python tools/bench.py replay       # time to turn the urban run's log into a Rerun recording
    python tools/bench.py sweep        # sweep runs per minute on 1 and 2 Dask workers
    python tools/bench.py run          # real-time factor of `netsim run` on the shipped scenarios
    python tools/bench.py all

Machines are shared and noisy: figures are medians of several repetitions, and
no test asserts a wall-clock time.
"""

from __future__ import annotations

import argparse
import statistics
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


def bench_run() -> None:
    from netsim.config import load_scenario
    from netsim.engine import Simulation, build_world
    from netsim.record import NullSink

    print("netsim run, no log (median of 3; real-time factor = simulated s / wall s)")
    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        sc = load_scenario(path).config
        walls = []
        for _ in range(3):
            world = build_world(sc)
            t0 = time.perf_counter()
            Simulation(world, NullSink()).run()
            walls.append(time.perf_counter() - t0)
        wall = statistics.median(walls)
        sim_s = sc.scenario.duration_s
        name, kind = path.name, sc.planner.kind
        print(f"  {name:15s} {kind:10s} {sim_s:6.0f} s in {wall:6.2f} s: x{sim_s / wall:,.0f}")


def plan_snapshot(served: int, reach: float | None = None, seed: int = 0):
    """A snapshot of the urban scenario: one UAV serving ``served`` users (40 % URLLC) in reach."""
    from netsim.config import load_scenario
    from netsim.engine import build_world
    from netsim.planning import Snapshot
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
        reach_m=reach if reach is not None else sc.uavs.max_speed_mps * sc.scenario.epoch_s,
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
    for served in (8, 16, 32, 64):
        snap = plan_snapshot(served)
        row = []
        for kind in kinds:
            planner = make_planner(PlannerSection(kind=kind))  # type: ignore[arg-type]
            row.append(fmt(median_time(lambda p=planner, s=snap: p.plan(s), repeat=5, number=1)))
        print(f"  {served:8d} " + " ".join(f"{t:>12s}" for t in row))
    print("ratio to the per-cell Python reference loop (tools/reference_planner.py) on the same")
    print("snapshot with A shrunk to 6 m (113 cells) so that the loop finishes; median of 3")
    print(f"  {'served l':>8s} " + " ".join(f"{k:>12s}" for k in kinds))
    for served in (8, 16):
        snap = plan_snapshot(served, reach=6.0)
        row = []
        for kind in kinds:
            cfg = PlannerSection(kind=kind)  # type: ignore[arg-type]
            planner = make_planner(cfg)
            fast = median_time(lambda p=planner, s=snap: p.plan(s), repeat=3, number=1)
            slow = median_time(lambda c=cfg, s=snap: reference_plan(s, c), repeat=3, number=1)
            row.append(f"x{slow / fast:,.0f}")
        print(f"  {served:8d} " + " ".join(f"{t:>12s}" for t in row))


def bench_log() -> None:
    import tempfile

    from netsim.config import load_scenario
    from netsim.engine import Simulation, build_world
    from netsim.record import NullSink
    from netsim.record.mcap_sink import McapSink

    loaded = load_scenario(ROOT / "scenarios" / "urban.toml")
    print("share of the urban run's wall time spent writing the MCAP log (median of 5)")
    for kind in ("paper", "exact", "centroid"):
        sc = loaded.config.model_copy(
            update={"planner": loaded.config.planner.model_copy(update={"kind": kind})}
        )
        with_log, without = [], []
        for _ in range(5):
            t0 = time.perf_counter()
            Simulation(build_world(sc), NullSink()).run()
            without.append(time.perf_counter() - t0)
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                Simulation(build_world(sc), McapSink.open(Path(d) / "run.mcap", loaded)).run()
                with_log.append(time.perf_counter() - t0)
        a, b = statistics.median(with_log), statistics.median(without)
        print(f"  {kind:10s} with log {a:6.2f} s, without {b:6.2f} s: log share {max(a - b, 0) / a:5.1%}")


def bench_replay() -> None:
    import subprocess
    import tempfile

    from netsim.log import open_log
    from replay import save_rrd

    print("netsim replay of the full urban run (300 s, 600 ticks) to an .rrd (median of 5)")
    with tempfile.TemporaryDirectory() as d:
        log = Path(d) / "urban.mcap"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "netsim",
                "run",
                str(ROOT / "scenarios" / "urban.toml"),
                "--out",
                str(log),
                "-q",
                "--set",
                "planner.kind=exact",
            ],
            check=True,
        )
        t_read = median_time(lambda: open_log(log), repeat=5, number=1)
        run = open_log(log)
        t_conv = median_time(lambda: save_rrd(run, Path(d) / "urban.rrd"), repeat=5, number=1)
        size = (Path(d) / "urban.rrd").stat().st_size / 1e6
    print(f"  read the log {fmt(t_read)}, convert and write {fmt(t_conv)} ({size:.1f} MB .rrd)")


def bench_sweep() -> None:
    import tempfile

    from netsim.sweep import load_sweep, run_sweep

    body = """
[sweep]
name = "bench"
base = "BASE"
seeds = 8
duration_s = 30.0
[grid]
"planner.kind" = ["paper", "exact"]
""".replace("BASE", str(ROOT / "scenarios" / "paper" / "base.toml"))
    print("netsim sweep throughput: 16 runs of 30 simulated s of scenarios/paper/base.toml (median of 3)")
    rates = {}
    for workers in (1, 2):
        walls = []
        for _ in range(3):
            with tempfile.TemporaryDirectory() as d:
                path = Path(d) / "bench.toml"
                path.write_text(body)
                sw = load_sweep(path)
                t0 = time.perf_counter()
                run_sweep(sw, Path(d) / "out", workers=workers)
                walls.append(time.perf_counter() - t0)
        rates[workers] = 16 / statistics.median(walls) * 60
        print(f"  {workers} worker(s): {rates[workers]:6.1f} runs per minute")
    print(f"  speed-up 2 workers / 1 worker: x{rates[2] / rates[1]:.2f}")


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
    print(f"  netsim.world.line_of_sight, batches of {n:,}: {fast / 1e6:6.2f} M queries/s")
    print(f"  reference (tools/reference_los.py, one Python test per pair): {slow / 1e3:6.2f} k queries/s")
    print(f"  ratio x{fast / slow:,.0f}; same answers on {m} segments: {same}")


BENCHES: dict[str, Callable[[], None]] = {
    "los": bench_los,
    "log": bench_log,
    "sweep": bench_sweep,
    "replay": bench_replay,
    "geometry": bench_geometry,
    "plan": bench_plan,
    "run": bench_run,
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
