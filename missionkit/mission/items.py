"""Per-robot MAVLink missions: waypoints, DO_CHANGE_SPEED where that robot's speed changes,
DO_SET_REVERSE at the cusps of a fishtail, and parts that fit the vehicle's mission storage
(ArduPilot Rover semantics, see the notes)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from missionkit.errors import InputError
from missionkit.mission.densify import Waypoints, densify
from missionkit.mission.item import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_SET_REVERSE,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
    Mission,
    MissionItem,
)
from missionkit.planner.plan import FleetPlan
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory

SPEED_STEP_M_S = 0.05
SPEED_PERIOD_S = 0.5
MIN_SPEED_M_S = 0.05
_TRANSIT = SEGMENT_KINDS.index("transit")


@dataclass(frozen=True)
class SpeedChange:
    """A DO_CHANGE_SPEED run when waypoint `host` is reached, so that the robot has `speed` by
    waypoint `target` (ramping at its acceleration limit)."""

    host: int
    target: int
    speed: float


def speed_breaks(traj: Trajectory) -> np.ndarray:
    """Samples on straights where the planned speed starts or stops changing: waypoints must be
    there for the speed items of a turn to be placed a ramp's length ahead of it."""
    dv = np.abs(np.diff(traj.speed)) > 1e-9
    edges = np.flatnonzero(np.diff(dv.astype(np.int8)) != 0) + 1
    return edges[np.abs(traj.curvature[edges]) < 1e-12]


def _waypoint_speeds(traj: Trajectory, idx: np.ndarray) -> np.ndarray:
    """The planned speed at each waypoint, except at a cusp, where the robot is at rest: there the
    fastest speed of the leg that follows, for Rover stops at a reversal by itself (its S-curve
    corner) and a speed of ~0 commanded there would have it crawl the whole reverse leg."""
    want = traj.speed[idx].astype(float)
    cusp = np.flatnonzero(np.isin(idx, traj.cusps))
    cusp = cusp[cusp < len(idx) - 1]
    if len(cusp):
        want[cusp] = [float(traj.speed[idx[j]:idx[j + 1] + 1].max()) for j in cusp]
    return want


def speed_changes(traj: Trajectory, wps: Waypoints, accel: float, vmax: float) -> list[SpeedChange]:
    """Where this robot's planned speed moves more than 0.05 m/s from the speed last commanded,
    a change hosted at the last waypoint a ramp at `accel` ahead of it, never two within 0.5 s
    (Rover applies speed changes at most every 500 ms)."""
    idx = wps.sample
    seg = np.hypot(*np.diff(wps.xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = traj.t[idx]
    want = np.clip(np.round(_waypoint_speeds(traj, idx), 2), MIN_SPEED_M_S, vmax)
    changes = [SpeedChange(-1, 0, float(want[0]))]
    commanded, last_host, last_time = want[0], -1, -np.inf
    for j in np.flatnonzero(np.abs(np.diff(want)) > 0) + 1:
        if abs(want[j] - commanded) <= SPEED_STEP_M_S:
            continue
        ramp = abs(want[j] ** 2 - commanded**2) / (2 * accel)
        k = int(np.searchsorted(s, s[j] - ramp, side="right") - 1)
        k = max(min(k, j - 1), last_host, 0)
        if t[k] - last_time < SPEED_PERIOD_S:
            later = int(np.searchsorted(t, last_time + SPEED_PERIOD_S, side="left"))
            if later > j:
                continue
            k = max(k, later)
        if k == last_host and changes[-1].host == k:
            changes[-1] = SpeedChange(k, int(j), float(want[j]))
        else:
            changes.append(SpeedChange(k, int(j), float(want[j])))
        commanded, last_host, last_time = want[j], k, t[k]
    return changes


def _nav(seq: int, lat: int, lon: int) -> MissionItem:
    return MissionItem(seq, MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, x=lat, y=lon)


def _speed(seq: int, v: float) -> MissionItem:
    return MissionItem(seq, MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, param1=1.0, param2=float(v), param3=-1.0)


def _reverse(seq: int, backwards: bool) -> MissionItem:
    return MissionItem(seq, MAV_CMD_DO_SET_REVERSE, MAV_FRAME_MISSION, param1=1.0 if backwards else 0.0)


def _pass_cuts(traj: Trajectory, idx: np.ndarray) -> np.ndarray:
    """Waypoints where a mission may be cut: next to a straight leg (of a pass, a turn or a headland
    round), so no curve and no transit is split and each part starts on a straight, driving forward
    (never at a cusp)."""
    straight = (traj.segment != _TRANSIT) & (np.abs(traj.curvature) < 1e-12) & ~traj.backwards
    pass_leg = np.minimum.reduceat(straight.astype(np.int8), idx[:-1]).astype(bool)
    ok = np.zeros(len(idx), dtype=bool)
    ok[1:] |= pass_leg
    ok[:-1] |= pass_leg
    ok[np.isin(idx, traj.cusps)] = False
    return ok


def reversals(traj: Trajectory, idx: np.ndarray) -> dict[int, bool]:
    """Waypoint -> the direction Rover must take from it on (True: backwards), at every cusp."""
    b = traj.backwards
    return {int(j): bool(b[idx[j]]) for j in np.flatnonzero(np.isin(idx, traj.cusps))}


def robot_missions(traj: Trajectory, wps: Waypoints, changes: list[SpeedChange], lat: np.ndarray,
                   lon: np.ndarray, robot: str, sysid: int, max_items: int) -> list[Mission]:
    """Split one robot's waypoints, speed changes and reversals into missions of at most `max_items`
    items (home and the part's opening speed included), cut only where `_pass_cuts` allows."""
    n = wps.count
    turns = reversals(traj, wps.sample)
    hosted = np.zeros(n, dtype=int)
    for c in changes[1:]:
        hosted[c.host] += 1
    hosted[list(turns)] += 1
    cost = 1 + hosted
    cuttable = _pass_cuts(traj, wps.sample)
    bounds = [0]
    while True:
        start = bounds[-1]
        used = 2 + np.cumsum(cost[start:])
        fits = np.flatnonzero(used <= max_items)
        if len(fits) == 0:
            raise InputError(f"{robot}: max_mission_items {max_items} is too small for even one waypoint and its speed items")
        last = start + int(fits[-1])
        if last >= n - 1:
            bounds.append(n - 1)
            break
        options = np.flatnonzero(cuttable[start + 1 : last + 1]) + start + 1
        if not len(options):
            raise InputError(f"{robot}: max_mission_items {max_items} cannot hold a whole turn; raise it")
        bounds.append(int(options[-1]))
    by_host: dict[int, list[SpeedChange]] = {}
    for c in changes[1:]:
        by_host.setdefault(c.host, []).append(c)
    hosts = np.array([c.host for c in changes])
    speeds = np.array([c.speed for c in changes])
    parts = []
    for p, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]), start=1):
        opening = speeds[np.flatnonzero(hosts < a)[-1]] if a > 0 else changes[0].speed
        home = MissionItem(0, MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, x=int(lat[a]), y=int(lon[a]), current=1)
        items = [home, _speed(1, opening)]
        for w in range(a, b + 1):
            items.append(_nav(len(items), int(lat[w]), int(lon[w])))
            if w < b:
                if w in turns:
                    items.append(_reverse(len(items), turns[w]))
                items += [_speed(len(items) + i, c.speed) for i, c in enumerate(by_host.get(w, []))]
        parts.append((a, b, tuple(items)))
    total = len(parts)
    return [
        Mission(robot, sysid, k, total, items, cruise_speed_m_s=float(changes[0].speed),
                meta={"first_waypoint": a, "last_waypoint": b})
        for k, (a, b, items) in enumerate(parts, start=1)
    ]


@dataclass(frozen=True, eq=False)
class RobotMissions:
    """One robot's waypoints, speed changes and mission parts."""

    robot: str
    sysid: int
    waypoints: Waypoints
    changes: tuple[SpeedChange, ...]
    missions: tuple[Mission, ...]


def build_missions(plan: FleetPlan, max_items: int | None = None, tolerance: float | None = None) -> list[RobotMissions]:
    """Every robot's missions: densified within the tolerance, back to WGS84 (degrees·1e7,
    rounded), speed items for that robot's own speeds, split to fit max_items."""
    fleet = plan.fleet
    tol = fleet.plan.waypoint_tolerance_m if tolerance is None else tolerance
    cap = fleet.plan.max_mission_items if max_items is None else max_items
    if cap < 3:
        raise InputError(f"--max-items: must be at least 3 (home, speed, one waypoint), got {cap}")
    out = []
    for robot, traj in zip(fleet.robots, plan.robots):
        wps = densify(traj, tol, keep=np.union1d(speed_breaks(traj), traj.cusps))
        lon, lat = plan.field.to_wgs84(wps.xy[:, 0], wps.xy[:, 1])
        lat_i = np.round(np.asarray(lat) * 1e7).astype(np.int64)
        lon_i = np.round(np.asarray(lon) * 1e7).astype(np.int64)
        changes = speed_changes(traj, wps, fleet.vehicle.max_accel_m_s2, fleet.vehicle.max_speed_m_s)
        missions = robot_missions(traj, wps, changes, lat_i, lon_i, robot.name, robot.sysid, cap)
        out.append(RobotMissions(robot.name, robot.sysid, wps, tuple(changes), tuple(missions)))
    return out
