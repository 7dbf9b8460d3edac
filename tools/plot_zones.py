"""Draw one triple where C_a, C_MB, D_u and F differ: ``docs/model/zones.png``.

    python tools/plot_zones.py [--out docs/model/zones.png]

The triple is docs/model.md §5's (0,0,10), (40,0,10), (20,10,2) with R = 46 m and
the UAV's reach disk A centred at (20, 27) with V·Δt = 10 m: the MEB is fixed
by two disks, the Apollonius circle is huge, D_u misses A, and yet many cells
of A cover all three users.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from netsim.geometry import (
    Disk,
    apollonius_circle,
    feasible_contains,
    lattice_in_disk,
    min_enclosing_ball,
    paper_zone,
)

CENTERS = np.array([(0.0, 0.0), (40.0, 0.0), (20.0, 10.0)])
RADII = np.array([10.0, 10.0, 2.0])
R = 46.0
REACH = Disk((20.0, 27.0), 10.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/model/zones.png"))
    args = ap.parse_args()
    meb = min_enclosing_ball(CENTERS, RADII)
    ca = apollonius_circle(CENTERS, RADII)
    du = paper_zone(CENTERS, RADII, R, "meb")
    assert du is not None
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    # F on a fine lattice
    g = np.linspace(-30, 70, 500)
    gx, gy = np.meshgrid(g, g)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    inside = feasible_contains(pts, CENTERS, RADII, R).reshape(gx.shape)
    ax.contourf(gx, gy, inside, levels=[0.5, 1.5], colors=["#c6e2ff"])
    ax.plot(
        [],
        [],
        color="#c6e2ff",
        lw=8,
        label=f"F = ∩ disk(c_w, R − r_w)  ({inside.mean() * 100**2:.0f} m²)",
    )
    for k, (c, r) in enumerate(zip(CENTERS, RADII, strict=True)):
        ax.add_patch(
            Circle(c, r, fill=False, color="black", lw=1.5, label="user disks D_i" if k == 0 else None)
        )
    ax.add_patch(
        Circle(
            meb.center,
            meb.radius,
            fill=False,
            color="tab:red",
            lw=2,
            label=f"C_MB (r = {meb.radius:.1f} m, two supports)",
        )
    )
    du_label = f"D_u = disk(C_MB, R − r_MB)  ({np.pi * du.radius**2:.0f} m²)"
    ax.add_patch(Circle(du.center, du.radius, fill=True, alpha=0.35, color="tab:orange", label=du_label))
    ax.add_patch(
        Circle(
            REACH.center,
            REACH.radius,
            fill=False,
            color="tab:green",
            lw=2,
            ls="--",
            label="A: UAV reach in Δt",
        )
    )
    cells = lattice_in_disk(REACH.center, REACH.radius)
    ok = feasible_contains(cells, CENTERS, RADII, R)
    ax.scatter(*cells[ok].T, s=6, color="tab:green", label=f"cells of A covering all three ({ok.sum()})")
    ax.scatter(*cells[~ok].T, s=6, color="lightgray")
    title = "C_a: none (no circle tangent to all three)" if ca is None else f"C_a: r = {ca.radius:.1f} m"
    ax.set_title(f"Where C_a, C_MB, D_u and F differ (R = {R:g} m)\n{title}; A ∩ D_u = ∅")
    ax.set_xlim(-30, 70)
    ax.set_ylim(-30, 70)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", fontsize=8)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110, bbox_inches="tight")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
