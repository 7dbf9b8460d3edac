"""Trajectory planners behind the :class:`Planner` protocol.

``hover`` and ``centroid`` are baselines; ``paper`` is the paper's Algorithms 1
and 2, ``benchmark`` its comparison scheme, ``exact`` the same objective solved
exhaustively over the UAV's reach; each plans one UAV (:class:`Planner`). ``joint``
plans the whole fleet and its association (:class:`FleetPlanner`).
"""

from typing import assert_never

from netsim.config.schema import PlannerSection
from netsim.planning.base import Plan, Planner, Snapshot
from netsim.planning.baselines import Centroid, Hover
from netsim.planning.exact import Exact
from netsim.planning.fleet import FleetPlan, FleetPlanner, FleetSnapshot, PerUav
from netsim.planning.joint import Joint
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
        case "joint":
            raise ValueError("the joint planner plans the whole fleet: use make_fleet_planner")
        case _:  # mypy proves this unreachable; a new kind that is not handled fails loudly
            assert_never(cfg.kind)


def make_fleet_planner(cfg: PlannerSection) -> FleetPlanner:
    """The fleet planner of a ``[planner]`` section: ``joint``, or a per-UAV planner behind
    :class:`PerUav` (each UAV planning alone, as the paper's planners do)."""
    if cfg.kind == "joint":
        return Joint(cfg)
    return PerUav(make_planner(cfg), cfg.include_unserved)


__all__ = [
    "Benchmark",
    "Centroid",
    "Exact",
    "FleetPlan",
    "FleetPlanner",
    "FleetSnapshot",
    "Hover",
    "Joint",
    "Paper",
    "PerUav",
    "Plan",
    "Planner",
    "Snapshot",
    "make_fleet_planner",
    "make_planner",
]
