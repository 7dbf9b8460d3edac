"""Pure computational geometry on numpy arrays (no simulation knowledge)."""

from netsim.geometry.segments import points_in_boxes, segments_hit_boxes

__all__ = ["points_in_boxes", "segments_hit_boxes"]
