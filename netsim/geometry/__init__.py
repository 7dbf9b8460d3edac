"""Pure computational geometry on numpy arrays (no simulation knowledge).

Disks and lens areas, the paper's Apollonius circle, the exact minimum
enclosing ball of balls, candidate zones and the global lattice, segment tests
against boxes and extruded polygons.
"""

from netsim.geometry.apollonius import apollonius_circle, apollonius_solutions
from netsim.geometry.disks import Disk, lens_area
from netsim.geometry.meb import min_enclosing_ball, min_enclosing_ball_support
from netsim.geometry.polygons import points_in_triangles, segments_hit_prisms, triangulate
from netsim.geometry.segments import points_in_boxes, segments_hit_boxes
from netsim.geometry.zones import (
    feasible_contains,
    feasible_disks,
    feasible_nonempty,
    in_disks,
    lattice_in_disk,
    lattice_in_disks,
    lattice_in_zone,
    paper_zone,
)

__all__ = [
    "Disk",
    "apollonius_circle",
    "apollonius_solutions",
    "feasible_contains",
    "feasible_disks",
    "feasible_nonempty",
    "in_disks",
    "lattice_in_disk",
    "lattice_in_disks",
    "lattice_in_zone",
    "lens_area",
    "min_enclosing_ball",
    "min_enclosing_ball_support",
    "paper_zone",
    "points_in_boxes",
    "points_in_triangles",
    "segments_hit_boxes",
    "segments_hit_prisms",
    "triangulate",
]
