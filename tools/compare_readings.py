"""Paired comparison of two reproductions of Fig. 3: the lattice readings against the default.

    python tools/reproduce_paper.py                                        # runs/paper
    python tools/reproduce_paper.py --reading lattice --out runs/paper-lattice
    python tools/compare_readings.py runs/paper-lattice runs/paper

Both ran the same sweeps on the same seeds, so each (grid point, planner, seed) pair saw the same
users, shadowing and fading. For every figure and metric: the range of the paired mean
differences (default − lattice) over the grid points and planners, and every one whose 95 %
interval excludes 0. With ``--out DIR`` the merged results are kept as ``DIR/readings-<fig>.csv``
(never over an existing file without ``--force``), where `netsim compare FILE --by reading
--baseline lattice` prints the full table.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
from pathlib import Path

METRICS = ("mean_sum_mbps", "mean_urllc_mbps", "mean_embb_mbps", "urllc_satisfaction")
# the lattice run's [set] columns: what differs between the two runs, carried by `reading`
READING_KEYS = ("planner.coverage", "planner.embb_quadrature", "planner.candidates")


def merge(lattice: Path, exact: Path, fig: str, out: Path) -> Path:
    rows: list[dict[str, str]] = []
    for reading, root in (("lattice", lattice), ("exact", exact)):
        with open(root / fig / "results.csv", newline="") as f:
            for r in csv.DictReader(f):
                r = {k: v for k, v in r.items() if k not in READING_KEYS}
                # two sweeps on purpose: one id, so that compare pairs them by seed
                rows.append({"reading": reading, **r, "run_id": f"{reading}-{r['run_id']}", "sweep_id": fig})
    path = out / f"readings-{fig}.csv"
    tmp = path.with_suffix(".csv.partial")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lattice", type=Path)
    ap.add_argument("exact", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="keep the merged results here")
    ap.add_argument("--force", action="store_true", help="replace merged results already in --out")
    args = ap.parse_args()
    for root in (args.lattice, args.exact):
        for fig in ("fig3a", "fig3b", "fig3c"):
            if not (root / fig / "results.csv").is_file():
                print(f"compare_readings: {root / fig / 'results.csv'}: no such results", file=sys.stderr)
                return 2
    for root, lattice in ((args.lattice, True), (args.exact, False)):
        with open(root / "fig3a" / "results.csv", newline="") as f:
            first = next(csv.DictReader(f), {})
        if (first.get("planner.coverage") == "lattice") != lattice:
            what = "the lattice readings (--reading lattice)" if lattice else "the default readings"
            print(
                f"compare_readings: {root}: not a run of {what}; the order is LATTICE EXACT", file=sys.stderr
            )
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        if args.out:
            taken = [out / f"readings-{f}.csv" for f in ("fig3a", "fig3b", "fig3c")]
            if not args.force and any(p.exists() for p in taken):
                print(f"compare_readings: {out} holds merged results; --force replaces them", file=sys.stderr)
                return 2
            out.mkdir(parents=True, exist_ok=True)
        return report(args.lattice, args.exact, out)


def report(lattice: Path, exact: Path, out: Path) -> int:
    total = significant = 0
    for fig in ("fig3a", "fig3b", "fig3c"):
        path = merge(lattice, exact, fig, out)
        cmd = ["netsim", "compare", str(path), "--by", "reading", "--baseline", "lattice", "--json"]
        for m in METRICS:
            cmd += ["--metric", m]
        res = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if res.returncode:
            print(res.stderr.strip(), file=sys.stderr)
            return res.returncode
        comps = json.loads(res.stdout)
        print(f"{fig}: default − lattice, paired over {comps[0]['n']} seeds")
        for m in METRICS:
            rows = [c for c in comps if c["metric"] == m]
            scale = 100.0 if m == "urllc_satisfaction" else 1.0
            lo = min(c["mean_diff"] for c in rows) * scale
            hi = max(c["mean_diff"] for c in rows) * scale
            sig = [c for c in rows if c["ci_low"] > 0 or c["ci_high"] < 0]
            total += len(rows)
            significant += len(sig)
            print(
                f"  {m:20s} {len(rows):3d} points, mean differences {lo:+.2f} … {hi:+.2f}, "
                f"{len(sig)} significant"
            )
            for c in sig:
                where = ", ".join(f"{k}={v}" for k, v in c["group"].items() if k != "reading")
                print(
                    f"    {where}: {c['mean_diff'] * scale:+.2f} "
                    f"[{c['ci_low'] * scale:+.2f}, {c['ci_high'] * scale:+.2f}]"
                )
    print(
        f"{significant} of {total} paired differences significant at 95 % "
        f"(about {0.05 * total:.0f} expected by chance)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
