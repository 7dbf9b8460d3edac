"""How often netsim's cities give LoS, by elevation, beside the statistical models' P_LoS.

    python tools/los_vs_plos.py [--links 20000] [--seeds 5] [--docs docs/model]

For the random cities of ``scenarios/urban.toml``, ``downtown.toml`` and ``metro.toml`` (seeds
0..S-1), draws links from a UAV at the scenario's altitude, uniform over the region, to a user
on the free ground at an elevation uniform in (0.5°, 89.5°) and a uniform azimuth, and
reports the share of links with geometric LoS in 5° elevation bins. Beside it: Al-Hourani et
al.'s P_LoS(θ) for their four environments, and TR 36.777's UMa-AV / UMi-AV P_LoS at each
scenario's altitude (a function of ground distance, drawn against the elevation it has at
that altitude). A comparison, not a test: the cities were not built to match any of these
environments. Writes ``los_vs_plos.png`` and ``los_vs_plos.md`` into the docs folder (files
renamed into place when whole).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from netsim.config import load_scenario  # noqa: E402
from netsim.config.schema import RadioSection  # noqa: E402
from netsim.engine import build_world  # noqa: E402
from netsim.radio.channel import AL_HOURANI, Channel  # noqa: E402
from netsim.world import inside_footprint, line_of_sight  # noqa: E402

SCENARIOS = ("urban.toml", "downtown.toml", "metro.toml")
BINS = np.arange(0.0, 95.0, 5.0)


def geometric_share(scenario: str, seeds: int, links: int) -> tuple[np.ndarray, np.ndarray, float]:
    """LoS share and link count per elevation bin, over seeds; and the UAV altitude."""
    hits = np.zeros(len(BINS) - 1)
    count = np.zeros(len(BINS) - 1)
    altitude = 0.0
    for seed in range(seeds):
        sc = load_scenario(ROOT / "scenarios" / scenario, seed=seed).config
        city = build_world(sc).buildings
        rng = np.random.default_rng(1000 + seed)
        w, h = city.size_m
        altitude = sc.uavs.altitude_m
        dh = altitude - sc.users.height_m
        a = np.column_stack([rng.uniform(0, w, links), rng.uniform(0, h, links), np.full(links, altitude)])
        ground = dh / np.tan(np.radians(rng.uniform(0.5, 89.5, links)))  # elevations uniform
        turn = rng.uniform(0, 2 * np.pi, links)
        xy = a[:, :2] + ground[:, None] * np.column_stack([np.cos(turn), np.sin(turn)])
        b = np.column_stack([xy, np.full(links, sc.users.height_m)])
        free = (xy[:, 0] >= 0) & (xy[:, 0] <= w) & (xy[:, 1] >= 0) & (xy[:, 1] <= h)
        free &= ~inside_footprint(city, xy)
        a, b = a[free], b[free]
        theta = np.degrees(np.arctan2(altitude - sc.users.height_m, np.hypot(*(a[:, :2] - b[:, :2]).T)))
        los = line_of_sight(city, a, b)
        k = np.clip(np.digitize(theta, BINS) - 1, 0, len(BINS) - 2)
        np.add.at(hits, k, los)
        np.add.at(count, k, 1)
    with np.errstate(invalid="ignore"):
        return hits / count, count, altitude


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--links", type=int, default=20_000, help="links per city")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "model")
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mid = (BINS[:-1] + BINS[1:]) / 2
    theta = np.linspace(0.5, 89.5, 200)
    fig, ax = plt.subplots(figsize=(8, 5))
    rows = []
    for env, (a, b, _, _) in AL_HOURANI.items():
        ax.plot(
            theta,
            1 / (1 + a * np.exp(-b * (theta - a))),
            "--",
            lw=1,
            label=f"Al-Hourani {env.replace('_', ' ')}",
        )
    for scenario, marker in zip(SCENARIOS, "osD", strict=True):
        share, count, h = geometric_share(scenario, args.seeds, args.links)
        ok = count >= 50
        ax.plot(
            mid[ok],
            share[ok],
            marker + "-",
            lw=2,
            label=f"{scenario.removesuffix('.toml')} (geometry, h = {h:g} m)",
        )
        for model in ("tr36777_uma", "tr36777_umi"):
            plos = Channel.from_config(RadioSection(model=model), h).los_probability
            assert plos is not None
            d2d = (h - 1.5) / np.tan(np.radians(theta))
            ax.plot(theta, plos(d2d, h - 1.5), ":", lw=1, color="grey" if model.endswith("uma") else "black")
        rows.append((scenario, h, share, count))
    ax.plot([], [], ":", color="grey", label="TR 36.777 UMa-AV at each h")
    ax.plot([], [], ":", color="black", label="TR 36.777 UMi-AV at each h")
    ax.set_xlabel("elevation of the UAV seen from the user θ [°]")
    ax.set_ylabel("P(LoS)")
    ax.set_xlim(0, 90)
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("LoS share of netsim's random cities by elevation, against statistical P_LoS")
    args.docs.mkdir(parents=True, exist_ok=True)
    png = args.docs / "los_vs_plos.png"
    tmp = png.with_name(f".{png.name}.{os.getpid()}.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    os.replace(tmp, png)
    lines = [
        "| θ bin | "
        + " | ".join(f"{s.removesuffix('.toml')} (h = {h:g} m)" for s, h, _, _ in rows)
        + " | Al-Hourani urban |",
        "| --- |" + " --- |" * (len(rows) + 1),
    ]
    for i, m in enumerate(mid):
        a, b, _, _ = AL_HOURANI["urban"]
        cells = [f"{share[i]:.2f}" if count[i] >= 50 else "—" for _, _, share, count in rows]
        lines.append(
            f"| {BINS[i]:.0f}–{BINS[i + 1]:.0f}° | "
            + " | ".join(cells)
            + f" | {1 / (1 + a * np.exp(-b * (m - a))):.2f} |"
        )
    md = args.docs / "los_vs_plos.md"
    tmp_md = md.with_name(f".{md.name}.{os.getpid()}")
    tmp_md.write_text("\n".join(lines) + "\n")
    os.replace(tmp_md, md)
    print("\n".join(lines))
    print(f"wrote {png} and {md}")


if __name__ == "__main__":
    main()
