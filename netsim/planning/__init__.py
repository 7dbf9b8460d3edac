"""Trajectory planners behind the :class:`Planner` protocol.

``hover`` and ``centroid`` are baselines; ``paper`` is the paper's Algorithms 1
and 2, ``benchmark`` its comparison scheme, ``exact`` the same objective solved
exhaustively over the UAV's reach.
"""

from netsim.config.schema import PlannerSection
from netsim.planning.base import Plan, Planner, Snapshot
from netsim.planning.baselines import Centroid, Hover
from netsim.planning.exact import Exact
from netsim.planning.paper import Benchmark, Paper


def make_planner(cfg: PlannerSection) -> Planner:
    """The planner a scenario's ``[planner]`` section names, with its options."""
    if cfg.kind == "hover":
        return Hover()
    if cfg.kind == "centroid":
        return Centroid()
    if cfg.kind == "paper":
        return Paper(cfg)
    if cfg.kind == "benchmark":
        return Benchmark(cfg)
    return Exact(cfg)


__all__ = [
    "Benchmark",
    "Centroid",
    "Exact",
    "Hover",
    "Paper",
    "Plan",
    "Planner",
    "Snapshot",
    "make_planner",
]
