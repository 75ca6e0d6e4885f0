"""The headland: the band along the field boundary kept free for turning, and the area inside it."""
from __future__ import annotations

from shapely.geometry.base import BaseGeometry

from missionkit.constraints import VirtualRobot
from missionkit.errors import InputError


def headland_estimate(vr: VirtualRobot) -> float:
    """Depth that fits a square-ended turn of the fleet: the virtual robot's turn radius, plus half
    the fleet span (the outer robot), plus half a working width of margin to the boundary.

    A first bound from eq. 16 alone; exact turn envelopes refine it once turns are planned.
    """
    return vr.min_turn_radius_m + vr.delta_m / 2 + vr.working_width_m / 2


def working_area(field: BaseGeometry, headland_m: float, name: str = "field") -> BaseGeometry:
    """The field eroded by the headland depth (holes grow by it too): where the passes lie."""
    work = field.buffer(-headland_m, quad_segs=4) if headland_m > 0 else field
    if work.is_empty:
        raise InputError(f"{name}: a headland of {headland_m:.2f} m leaves no working area in this field")
    return work


def direction_area(field: BaseGeometry, headland_m: float) -> BaseGeometry:
    """The area the driving-direction search tests for continuity: the field inside the headland,
    or inside a shallower one (down to the field itself) when that would leave nothing."""
    depth = headland_m
    while depth > 0.05:
        work = field.buffer(-depth, quad_segs=4)
        if not work.is_empty:
            return work
        depth /= 2
    return field
