"""Trajectory planners behind the :class:`Planner` protocol.

``hover`` and ``centroid`` are baselines; ``paper`` is the paper's Algorithms 1
and 2, ``benchmark`` its comparison scheme, ``exact`` the same objective solved
exhaustively over the UAV's reach.
"""

from typing import assert_never

from netsim.config.schema import PlannerSection
from netsim.planning.base import Plan, Planner, Snapshot
from netsim.planning.baselines import Centroid, Hover
from netsim.planning.exact import Exact
from netsim.planning.paper import Benchmark, Paper


def make_planner(cfg: PlannerSection) -> Planner:
    """The planner a scenario's ``[planner]`` section names, with its options."""
    match cfg.kind:
        case "hover":
            return Hover()
        case "centroid":
            return Centroid()
        case "paper":
            return Paper(cfg)
        case "benchmark":
            return Benchmark(cfg)
        case "exact":
            return Exact(cfg)
        case _:  # mypy proves this unreachable; a new kind that is not handled fails loudly
            assert_never(cfg.kind)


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
