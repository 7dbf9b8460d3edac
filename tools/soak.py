"""Soak run: a simulated day of the urban scenario at a coarse tick, with memory sampled over time.

    python tools/soak.py [--hours 24] [--planner centroid] [--out /tmp/soak.mcap]

Prints the resident set size (psutil) every simulated hour and the growth from the
first hour to the last; the log is written as in `netsim run`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import psutil

from netsim.config import load_scenario
from netsim.engine import Simulation, build_world
from netsim.record import NullSink
from netsim.record.mcap_sink import McapSink

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--planner", default="centroid")
    ap.add_argument("--out", type=Path, default=Path("/tmp/netsim-soak.mcap"))
    ap.add_argument(
        "--no-log", action="store_true", help="Discard the records (isolates the engine's memory)."
    )
    args = ap.parse_args()
    duration = args.hours * 3600
    loaded = load_scenario(
        ROOT / "scenarios" / "urban.toml",
        [f"planner.kind={args.planner}", "scenario.tick_s=3.0", "scenario.epoch_s=3.0"],
        duration_s=duration,
    )
    proc = psutil.Process()
    samples: list[tuple[float, float]] = []

    def on_tick(t: float) -> None:
        if t % 3600 < 3.0:
            samples.append((t / 3600, proc.memory_info().rss / 2**20))

    t0 = time.perf_counter()
    sink = NullSink() if args.no_log else McapSink.open(args.out, loaded)
    Simulation(build_world(loaded.config), sink, on_tick=on_tick).run()
    wall = time.perf_counter() - t0
    size = "no log" if args.no_log else f"log {args.out.stat().st_size / 2**20:.1f} MiB"
    print(f"soak: {args.hours:g} simulated h of urban ({args.planner}, tick 3 s) in {wall:.0f} s; {size}")
    print("  hour   RSS [MiB]")
    for h, rss in samples:
        print(f"  {h:4.0f}   {rss:8.1f}")
    first, last = samples[1][1] if len(samples) > 1 else samples[0][1], samples[-1][1]
    print(f"growth from hour 1 to hour {samples[-1][0]:.0f}: {last - first:+.1f} MiB")


if __name__ == "__main__":
    main()
