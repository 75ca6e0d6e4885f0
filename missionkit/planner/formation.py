"""Formation keeping: each robot on the parallel curve at its offset, at its own speed (eq. 10, 13
generalised), and the turn speed and clothoid sharpness that keep every robot within its limits."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from missionkit.constraints import VirtualRobot, clothoid_sharpness, virtual_robot_for
from missionkit.fleet import Fleet
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory


@dataclass(frozen=True)
class TurnDynamics:
    """How the virtual robot turns: curvature limit, sharpness used and why, and its turn speed."""

    curvature_1_m: float
    turn_speed_m_s: float
    sharpness_1_m2: float
    sharpness_paper_1_m2: float
    sharpness_eq20_at_turn_speed_1_m2: float
    sharpness_steer_rate_limit_1_m2: float
    sharpness_accel_limit_1_m2: float
    speed_limit_outer_robot_m_s: float
    speed_limit_lateral_accel_m_s: float | None


def turn_dynamics(vr: VirtualRobot, fleet: Fleet) -> TurnDynamics:
    """Turn speed: the largest that keeps the outer robot within VRmax (eq. 10) and the lateral
    acceleration limit. Sharpness: eq. 20 at that speed, lowered so that every robot's own steering
    rate |dδi/dt| = L·g·v / ((1 + L²ci²)(1 − oi·c)²) stays within ωFmax and every robot's speed
    vi = v·(1 − oi·c) changes within max_accel along the clothoid."""
    veh = fleet.vehicle
    L = veh.wheelbase_m
    kappa = vr.curvature_max_1_m
    reach = vr.delta_m / 2
    omega = math.radians(veh.max_steer_rate_deg_s)
    v_outer = veh.max_speed_m_s / (1 + reach * kappa)
    v_lat = None
    if veh.max_lateral_accel_m_s2 is not None:
        v_lat = math.sqrt(veh.max_lateral_accel_m_s2 / (kappa * (1 + reach * kappa)))
    v = min(vr.cruise_speed_m_s, v_outer, v_lat if v_lat is not None else math.inf)
    offsets = np.asarray(fleet.offsets_m + (0.0,))
    c = np.linspace(-kappa, kappa, 401)
    factor = 1 - offsets[:, None] * c[None, :]
    ci = c[None, :] / factor
    g_steer = float(np.min(omega * (1 + (L * ci) ** 2) * factor**2 / (L * v)))
    g_accel = veh.max_accel_m_s2 / (reach * v * v) if reach > 0 else math.inf
    g_eq20 = clothoid_sharpness(L, omega, v)
    g = min(g_eq20, g_steer, g_accel)
    return TurnDynamics(
        curvature_1_m=kappa,
        turn_speed_m_s=v,
        sharpness_1_m2=g,
        sharpness_paper_1_m2=vr.sharpness_1_m2,
        sharpness_eq20_at_turn_speed_1_m2=g_eq20,
        sharpness_steer_rate_limit_1_m2=g_steer,
        sharpness_accel_limit_1_m2=g_accel,
        speed_limit_outer_robot_m_s=v_outer,
        speed_limit_lateral_accel_m_s=v_lat,
    )


def own_turn_dynamics(fleet: Fleet, speed_m_s: float) -> TurnDynamics:
    """How one robot turns on its own path, driven at `speed_m_s` or slower: its own curvature limit
    (eq. 2 at the vehicle's steering angle, not the virtual robot's), the lateral acceleration limit,
    and eq. 20's sharpness lowered to its own steering-rate and acceleration limits (no offset)."""
    veh = fleet.vehicle
    one = virtual_robot_for(veh, 1, None, veh.max_speed_m_s)
    kappa = one.curvature_max_1_m
    L = veh.wheelbase_m
    omega = math.radians(veh.max_steer_rate_deg_s)
    v_lat = None
    if veh.max_lateral_accel_m_s2 is not None:
        v_lat = math.sqrt(veh.max_lateral_accel_m_s2 / kappa)
    v = min(speed_m_s, veh.max_speed_m_s, v_lat if v_lat is not None else math.inf)
    c = np.linspace(-kappa, kappa, 401)
    g_steer = float(np.min(omega * (1 + (L * c) ** 2) / (L * v)))
    g_eq20 = clothoid_sharpness(L, omega, v)
    return TurnDynamics(
        curvature_1_m=kappa,
        turn_speed_m_s=v,
        sharpness_1_m2=min(g_eq20, g_steer),
        sharpness_paper_1_m2=one.sharpness_1_m2,
        sharpness_eq20_at_turn_speed_1_m2=g_eq20,
        sharpness_steer_rate_limit_1_m2=g_steer,
        sharpness_accel_limit_1_m2=math.inf,
        speed_limit_outer_robot_m_s=veh.max_speed_m_s,
        speed_limit_lateral_accel_m_s=v_lat,
    )


def realigned_trajectories(virtual: Trajectory, names: tuple[str, ...], offsets: np.ndarray) -> tuple[Trajectory, ...]:
    """Every robot (at `offsets`) when the fleet realigns during its U-turns (Fig. 6a): on every turn
    it drives the virtual robot's own turn shifted by where it was at the turn's start (a
    translation, not a parallel curve), so every robot drives the same turn at the same speed and
    the line, one behind another in the headland, re-forms on the next pass with the robots' sides
    swapped. What the robots share is worked out once."""
    turn = virtual.segment == SEGMENT_KINDS.index("turn")
    run_start = np.flatnonzero(turn & ~np.concatenate([[False], turn[:-1]]))
    runs_begun = np.cumsum(turn & ~np.concatenate([[False], turn[:-1]]))
    ended = np.concatenate([[0], np.cumsum(turn[:-1] & ~turn[1:])])
    sign = np.where(ended % 2, -1.0, 1.0)
    ref = virtual.heading.copy()
    inside = turn & (runs_begun > ended)
    ref[inside] = virtual.heading[run_start[runs_begun[inside] - 1]]
    sign[inside] = np.where((runs_begun[inside] - 1) % 2, -1.0, 1.0)
    towards = np.sin(ref), np.cos(ref)
    return tuple(_moved(virtual, name, sign * float(o), towards,
                        np.where(inside, 1.0, 1 - sign * float(o) * virtual.curvature))
                 for name, o in zip(names, offsets))


def _moved(virtual: Trajectory, name: str, offset_m: np.ndarray | float, towards: tuple[np.ndarray, np.ndarray],
           factor: np.ndarray) -> Trajectory:
    """The virtual trajectory moved `offset_m` to the left of the heading whose sine and cosine are
    `towards`, curvature divided and speed multiplied by `factor`, on the virtual robot's time stamps."""
    sin, cos = towards
    return Trajectory(
        name=name,
        x=virtual.x - offset_m * sin,
        y=virtual.y + offset_m * cos,
        heading=virtual.heading,
        curvature=virtual.curvature / factor,
        speed=virtual.speed * factor,
        t=virtual.t,
        segment=virtual.segment,
        reverse=virtual.reverse,
    )


def offset_trajectories(virtual: Trajectory, names: tuple[str, ...], offsets: np.ndarray) -> tuple[Trajectory, ...]:
    """Every robot's parallel curve at its offset (left positive, eq. 10, 13): curvature c/(1 − o·c),
    speed v·(1 − o·c), the virtual robot's time stamps, so the fleet stays on one rotation centre;
    the heading's sine and cosine worked out once for all."""
    towards = np.sin(virtual.heading), np.cos(virtual.heading)
    return tuple(_moved(virtual, name, float(o), towards, 1 - float(o) * virtual.curvature)
                 for name, o in zip(names, offsets))


@dataclass(frozen=True)
class RobotCheck:
    """Peak values along one robot's trajectory, checked on every sample."""

    name: str
    max_curvature_1_m: float
    max_speed_m_s: float
    min_speed_m_s: float
    max_steer_rate_deg_s: float
    max_accel_m_s2: float
    max_curvature_jump_1_m: float


def check_robot(traj: Trajectory, wheelbase_m: float) -> RobotCheck:
    """Curvature, speed, steering rate (δ = atan(L·c)) and acceleration peaks of one trajectory."""
    dt = np.diff(traj.t)
    moving = dt > 1e-12
    steer = np.arctan(wheelbase_m * traj.curvature)
    rate = np.abs(np.diff(steer))[moving] / dt[moving]
    accel = np.abs(np.diff(traj.speed))[moving] / dt[moving]
    return RobotCheck(
        name=traj.name,
        max_curvature_1_m=float(np.max(np.abs(traj.curvature))),
        max_speed_m_s=float(np.max(traj.speed)),
        min_speed_m_s=float(np.min(traj.speed)),
        max_steer_rate_deg_s=float(np.degrees(rate.max(initial=0.0))),
        max_accel_m_s2=float(accel.max(initial=0.0)),
        max_curvature_jump_1_m=float(np.abs(np.diff(traj.curvature)).max(initial=0.0)),
    )


def label_work(traj: Trajectory, mainland) -> Trajectory:
    """The robot's own pass samples that lie outside the mainland relabelled `turn`: there it drives
    over the headland (worked later, by the rounds) with its implement up."""
    seg = traj.segment.copy()
    on_pass = np.flatnonzero(seg[:-1] == SEGMENT_KINDS.index("pass"))
    if len(on_pass) and not mainland.is_empty:
        mx = 0.5 * (traj.x[on_pass] + traj.x[on_pass + 1])
        my = 0.5 * (traj.y[on_pass] + traj.y[on_pass + 1])
        out = on_pass[~shapely.contains_xy(mainland, mx, my)]
        seg[out] = SEGMENT_KINDS.index("turn")
        seg[-1] = seg[-2]
    return Trajectory(traj.name, traj.x, traj.y, traj.heading, traj.curvature, traj.speed, traj.t, seg, traj.reverse)
