"""plan(field, fleet) -> FleetPlan: the whole planning pipeline as one pure function."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from pyproj import Geod
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from missionkit.constraints import VirtualRobot, virtual_robot
from missionkit.errors import InputError
from missionkit.field import Field
from missionkit.fleet import Fleet
from missionkit.planner.clothoid import Piece, chain, line, sample_pieces
from missionkit.planner.direction import Direction, search_direction
from missionkit.planner.formation import RobotCheck, TurnDynamics, check_robot, offset_trajectory, turn_dynamics
from missionkit.planner.headland import direction_area, headland_estimate
from missionkit.planner.layout import Layout, clearance_violation, plan_layout
from missionkit.planner.passes import Passes
from missionkit.planner.speed import ramp_length, speed_profile, time_stamps
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory

_GEOD = Geod(ellps="WGS84")
_PASS = SEGMENT_KINDS.index("pass")
_TURN = SEGMENT_KINDS.index("turn")
TURN_DS_M = 0.1
RAMP_DS_M = 0.25


@dataclass(frozen=True, eq=False)
class FleetPlan:
    """Everything planned for one field and one fleet: the virtual robot's trajectory and each robot's."""

    field: Field
    fleet: Fleet
    robot: VirtualRobot
    dynamics: TurnDynamics
    headland_m: float
    headland_auto: bool
    direction: Direction
    azimuth_deg: float
    layout: Layout
    virtual: Trajectory
    robots: tuple[Trajectory, ...]
    checks: tuple[RobotCheck, ...]
    warnings: tuple[str, ...]

    @property
    def working_area(self) -> BaseGeometry:
        """The area inside the headland that the fleet works: its strips along the driven passes."""
        return self.layout.working_area

    @property
    def passes(self) -> Passes:
        return self.layout.passes

    @property
    def turn_counts(self) -> dict[str, int]:
        counts = Counter(t.kind for t in self.layout.turns)
        return {k: counts.get(k, 0) for k in ("loop", "flat", "shifted")}


def true_azimuth(field: Field, direction: Direction) -> float:
    """The driving direction as a geodesic azimuth clockwise from true north, in [0, 180)."""
    a = np.radians(direction.rotation_deg)
    ox, oy = direction.origin
    lon, lat = field.to_wgs84(np.array([ox, ox + 100 * np.sin(a)]), np.array([oy, oy + 100 * np.cos(a)]))
    az, _, _ = _GEOD.inv(lon[0], lat[0], lon[1], lat[1])
    return float(az % 180.0)


def _split_for_ramps(pieces: list[Piece], poses: np.ndarray, kinds: list[int], ramp: float):
    """Cut straights so that their ends, where the speed ramps, can be sampled densely."""
    out_p, out_pose, out_k, dense = [], [], [], []
    for p, pose, k in zip(pieces, poses[:-1], kinds):
        curved = p.k0 != 0 or p.sigma != 0
        if curved or ramp <= 0:
            out_p.append(p), out_pose.append(pose), out_k.append(k), dense.append(curved)
            continue
        r = min(ramp, p.length / 2)
        lengths = [r, p.length - 2 * r, r]
        offset = 0.0
        for i, ln in enumerate(lengths):
            if ln <= 1e-12:
                offset += ln
                continue
            out_p.append(line(ln)[0])
            out_pose.append((pose[0] + offset * np.cos(pose[2]), pose[1] + offset * np.sin(pose[2]), pose[2]))
            out_k.append(k)
            dense.append(i != 1)
            offset += ln
    return out_p, np.vstack([np.asarray(out_pose), poses[-1:]]), np.asarray(out_k), np.asarray(dense)


def virtual_trajectory(layout: Layout, dyn: TurnDynamics, cruise: float, accel: float) -> Trajectory:
    """Sample the passes and turns, exactly (Fresnel), and give every sample its speed and time."""
    ends = layout.endpoints()
    pieces: list[Piece] = []
    poses: list[np.ndarray] = []
    kinds: list[int] = []
    for j, (a, b) in enumerate(ends):
        heading = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
        pieces.append(Piece(0.0, 0.0, float(np.hypot(*(b - a)))))
        poses.append(np.array([a[0], a[1], heading]))
        kinds.append(_PASS)
        if j < len(layout.turns):
            turn = layout.turns[j]
            tp = list(turn.pieces)
            if tp:
                pieces += tp
                poses += list(chain(tp, *turn.start)[:-1])
                kinds += [_TURN] * len(tp)
    last = ends[-1]
    poses.append(np.array([last[1, 0], last[1, 1], np.arctan2(*(last[1] - last[0])[::-1])]))
    ramp = ramp_length(cruise, dyn.turn_speed_m_s, accel)
    pieces, pose_arr, kind_arr, dense = _split_for_ramps(pieces, np.asarray(poses), kinds, ramp)
    curved = np.array([p.k0 != 0 or p.sigma != 0 for p in pieces])
    ds = np.where(curved, TURN_DS_M, np.where(dense, RAMP_DS_M, np.inf))
    smp = sample_pieces(pieces, pose_arr, ds)
    lengths = np.array([p.length for p in pieces])
    starts = np.concatenate([[0.0], np.cumsum(lengths)])
    v = speed_profile(smp["s"], starts[:-1][curved], starts[1:][curved], cruise, dyn.turn_speed_m_s, accel)
    return Trajectory(
        name="virtual",
        x=smp["x"],
        y=smp["y"],
        heading=smp["heading"],
        curvature=smp["curvature"],
        speed=v,
        t=time_stamps(smp["s"], v),
        segment=kind_arr[smp["piece"]].astype(np.uint8),
    )


def plan(field: Field, fleet: Fleet, headland_m: float | None = None) -> FleetPlan:
    """Plan the fleet's coverage of a field in formation: direction (§II-E), passes spaced n·d,
    continuous-curvature U-turns (§II-D), the smallest headland keeping every robot inside the
    field (when auto), and each robot's parallel trajectory at its own speed."""
    if fleet.plan.maneuver != "formation":
        raise InputError(
            f"{fleet.source}: plan.maneuver: {fleet.plan.maneuver!r} is not planned yet; only 'formation' is"
        )
    vr = virtual_robot(fleet)
    dyn = turn_dynamics(vr, fleet)
    d = fleet.vehicle.working_width_m
    requested = headland_m if headland_m is not None else fleet.plan.headland_m
    spacing = fleet.n * d
    cruise = vr.cruise_speed_m_s
    mode = fleet.plan.turn
    first = headland_estimate(vr) if requested is None else requested
    direction = search_direction(field.polygon, direction_area(Polygon(field.polygon.exterior), first), spacing)
    offsets = np.asarray(fleet.offsets_m)
    inner = field.polygon.buffer(-d / 2 + 1e-6)
    safety = 0.02
    for _ in range(4):
        try:
            layout = plan_layout(field.polygon, field.name, direction, spacing, dyn, mode, cruise, offsets, d / 2,
                                 requested, first, safety)
        except InputError as e:
            if field.holes:
                raise InputError(f"{e} ({field.holes} obstacle(s) in the field: passes stop at them, but turning "
                                 "around obstacles is not planned yet)") from None
            if direction.continuous:
                raise
            raise InputError(f"{e} (no driving direction crosses this field without a discontinuity: "
                             "split it into simpler parts)") from None
        virtual = virtual_trajectory(layout, dyn, cruise, fleet.vehicle.max_accel_m_s2)
        robots = tuple(offset_trajectory(virtual, r.name, o) for r, o in zip(fleet.robots, fleet.offsets_m))
        worst = max(clearance_violation(inner, r.x, r.y) for r in robots)
        if worst == 0 or requested is not None:
            break
        safety += worst + 0.01
    if worst > 0:
        raise InputError(
            f"{field.name}: a robot would come {worst:.3f} m closer to the field boundary than half a working width"
            + ("; use headland_m: auto" if requested is not None else "")
        )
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
    return FleetPlan(
        field=field,
        fleet=fleet,
        robot=vr,
        dynamics=dyn,
        headland_m=float(layout.headland_m),
        headland_auto=requested is None,
        direction=direction,
        azimuth_deg=true_azimuth(field, direction),
        layout=layout,
        virtual=virtual,
        robots=robots,
        checks=tuple(check_robot(r, fleet.vehicle.wheelbase_m) for r in robots),
        warnings=tuple(warnings),
    )
