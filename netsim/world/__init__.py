"""The physical world: buildings and line of sight, ground-user mobility."""

from netsim.world.buildings import Buildings, GridIndex, generate_buildings
from netsim.world.los import blocked, inside_footprint, line_of_sight

__all__ = [
    "Buildings",
    "GridIndex",
    "blocked",
    "generate_buildings",
    "inside_footprint",
    "line_of_sight",
]
