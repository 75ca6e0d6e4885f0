"""plan(field, fleet) -> FleetPlan: the whole planning pipeline as one pure function."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pyproj import Geod
from shapely.geometry.base import BaseGeometry

from missionkit.constraints import VirtualRobot, virtual_robot
from missionkit.errors import InputError
from missionkit.field import Field
from missionkit.fleet import Fleet
from missionkit.planner.direction import Direction, search_direction
from missionkit.planner.headland import headland_estimate, working_area
from missionkit.planner.passes import Passes, plan_passes
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory, polyline

_GEOD = Geod(ellps="WGS84")
_PASS = SEGMENT_KINDS.index("pass")
_CONNECTION = SEGMENT_KINDS.index("connection")


@dataclass(frozen=True, eq=False)
class FleetPlan:
    """Everything planned for one field and one fleet: the virtual robot's trajectory and each robot's."""

    field: Field
    fleet: Fleet
    robot: VirtualRobot
    headland_m: float
    headland_auto: bool
    working_area: BaseGeometry
    direction: Direction
    azimuth_deg: float
    passes: Passes
    virtual: Trajectory
    robots: tuple[Trajectory, ...]
    warnings: tuple[str, ...]


def true_azimuth(field: Field, direction: Direction) -> float:
    """The driving direction as a geodesic azimuth clockwise from true north, in [0, 180)."""
    a = np.radians(direction.rotation_deg)
    ox, oy = direction.origin
    lon, lat = field.to_wgs84(np.array([ox, ox + 100 * np.sin(a)]), np.array([oy, oy + 100 * np.cos(a)]))
    az, _, _ = _GEOD.inv(lon[0], lat[0], lon[1], lat[1])
    return float(az % 180.0)


def pass_polyline(name: str, passes: Passes, offset_m: float, speed: float) -> Trajectory:
    """Passes joined end to start by straight connections, at constant speed."""
    points = passes.endpoints(offset_m).reshape(-1, 2)
    kinds = np.tile([_PASS, _CONNECTION], passes.count)
    kinds[-1] = _PASS
    return polyline(name, points, kinds, speed)


def plan(field: Field, fleet: Fleet, headland_m: float | None = None) -> FleetPlan:
    """Plan the fleet's coverage of a field: direction (§II-E), passes spaced n·d, each robot offset."""
    vr = virtual_robot(fleet)
    requested = headland_m if headland_m is not None else fleet.plan.headland_m
    depth = headland_estimate(vr) if requested is None else requested
    work = working_area(field.polygon, depth, field.name)
    spacing = fleet.n * fleet.vehicle.working_width_m
    direction = search_direction(field.polygon, work, spacing)
    passes = plan_passes(work, direction, spacing)
    if passes.count == 0:
        raise InputError(f"{field.name}: no pass fits inside the headland of {depth:.2f} m")
    warnings = []
    if not direction.continuous:
        warnings.append(
            f"{field.name}: no driving direction crosses the working area without a discontinuity; "
            f"using {direction.grid_azimuth_deg:.0f}° (grid), where {direction.discontinuous_passes} "
            f"passes lose {direction.lost_length_m:.1f} m in all"
        )
    if field.holes:
        warnings.append(
            f"{field.name}: {field.holes} obstacle(s): passes are clipped around them, the fleet is not routed around them"
        )
    speed = vr.cruise_speed_m_s
    virtual = pass_polyline("virtual", passes, 0.0, speed)
    robots = tuple(
        pass_polyline(r.name, passes, o, speed) for r, o in zip(fleet.robots, fleet.offsets_m)
    )
    return FleetPlan(
        field=field,
        fleet=fleet,
        robot=vr,
        headland_m=float(depth),
        headland_auto=requested is None,
        working_area=work,
        direction=direction,
        azimuth_deg=true_azimuth(field, direction),
        passes=passes,
        virtual=virtual,
        robots=robots,
        warnings=tuple(warnings),
    )
