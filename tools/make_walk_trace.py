"""Writes scenarios/data/old-town-walk.fcd.xml.gz: 30 pedestrians walking the old town for
183 s (a little longer than the 180 s scenario), as SUMO floating-car data (``<person>``
elements, one ``<timestep>`` a second, centimetres).

The walks are netsim's own: a Gauss-Markov run of ``scenarios/oldtown.toml`` at a 1 s tick
(users keep off the buildings and inside the region), written out by ``netsim export-trace
--format sumo_fcd``. ``scenarios/oldtown-trace.toml`` replays them.

    python tools/make_walk_trace.py        # rewrites the file
"""

from __future__ import annotations

import gzip
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "scenarios" / "data" / "old-town-walk.fcd.xml.gz"


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "walk.mcap"
        netsim = [sys.executable, "-m", "netsim"]
        sets = [
            "scenario.tick_s=1.0",
            "users.mobility='gauss_markov'",
            "users.gauss_markov.mean_speed_mps=1.2",
        ]
        run = [
            *netsim,
            "run",
            str(ROOT / "scenarios/oldtown.toml"),
            "--duration",
            "183",
            "--out",
            str(log),
            "-q",
        ]
        subprocess.run(run + [a for s in sets for a in ("--set", s)], check=True)
        xml = Path(tmp) / "walk.fcd.xml"
        export = [
            *netsim,
            "export-trace",
            str(log),
            "--format",
            "sumo_fcd",
            "--digits",
            "2",
            "--out",
            str(xml),
        ]
        subprocess.run(export, check=True)
        OUT.write_bytes(gzip.compress(xml.read_bytes(), mtime=0))  # SUMO reads and writes .xml.gz too
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
