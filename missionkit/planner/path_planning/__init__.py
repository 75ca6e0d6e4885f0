"""Continuous-curvature paths: closed loops along a ring, turn-straight-turn links between two poses,
sideways lane changes."""
from missionkit.planner.path_planning.connect import (
    FAMILIES,
    cc_turn_displacement,
    cc_turn_length,
    connect,
    connect_all,
    connect_all_to,
    connect_inside,
    lane_change,
    lane_change_forward,
    path_violation,
)
from missionkit.planner.path_planning.ring import (
    RingInfeasible,
    RingPath,
    Straight,
    allowed_violation,
    ring_path,
    ring_path_longest_straight,
    simplified_ring,
)

__all__ = [
    "FAMILIES",
    "RingInfeasible",
    "RingPath",
    "Straight",
    "allowed_violation",
    "cc_turn_displacement",
    "cc_turn_length",
    "connect",
    "connect_all",
    "connect_all_to",
    "connect_inside",
    "lane_change",
    "lane_change_forward",
    "path_violation",
    "ring_path",
    "ring_path_longest_straight",
    "simplified_ring",
]
