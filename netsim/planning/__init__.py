"""Trajectory planners behind the :class:`Planner` protocol."""

from netsim.config.schema import PlannerSection
from netsim.planning.base import Plan, Planner, Snapshot
from netsim.planning.baselines import Centroid, Hover


def make_planner(cfg: PlannerSection) -> Planner:
    """The planner a scenario's ``[planner]`` section names."""
    planners: dict[str, type[Planner]] = {"hover": Hover, "centroid": Centroid}
    return planners[cfg.kind]()


__all__ = ["Centroid", "Hover", "Plan", "Planner", "Snapshot", "make_planner"]
