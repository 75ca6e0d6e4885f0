"""The virtual robot: the steering and speed limits the fleet inherits (paper eq. 1-20, Table I)."""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from missionkit.fleet import Fleet, Vehicle


def fleet_span(n: int, d: float) -> float:
    """Δ, the distance between the outermost robots of n side-by-side robots of width d (eq. 1)."""
    return max(n - 1, 0) * d


def virtual_max_steer(delta: float, wheelbase: float, max_steer_rad: float) -> float:
    """δFζmax, the steering limit of the virtual robot at the fleet centre, in radians (eq. 3)."""
    return math.atan(1.0 / (1.0 / math.tan(max_steer_rad) + delta / (2.0 * wheelbase)))


def virtual_speed(delta: float, wheelbase: float, vmax_outer: float, steer_rad: float) -> float:
    """VRζ that keeps the outer robot at vmax_outer while the virtual robot steers steer_rad (eq. 10).

    At steer_rad = δFζmax this is VRζmax (eq. 11).
    """
    return vmax_outer / (1.0 + delta / (2.0 * wheelbase) * math.tan(steer_rad))


def inner_speed_ratio(delta: float, wheelbase: float, steer_rad: float) -> float:
    """VR1 / VRζ for the inner robot (eq. 13); non-negative exactly when eq. 14 holds."""
    return 1.0 - delta / (2.0 * wheelbase) * math.tan(steer_rad)


def eq14_holds(delta: float, wheelbase: float, steer_rad: float) -> bool:
    """tan δFζ <= 2L/Δ: the inner robot never has to reverse (eq. 14)."""
    return delta == 0 or math.tan(steer_rad) <= 2.0 * wheelbase / delta


def objective_curvature(wheelbase: float, steer_rad: float) -> float:
    """c_obj = tan δFζmax / L, the curvature of the turn circles (eq. 16)."""
    return math.tan(steer_rad) / wheelbase


def clothoid_sharpness(wheelbase: float, steer_rate_rad_s: float, speed: float) -> float:
    """g = dc/ds that turns the wheel at steer_rate_rad_s when driven at speed (eq. 17-20)."""
    return math.tan(0.01 * steer_rate_rad_s / speed) / (0.01 * wheelbase)


@dataclass(frozen=True)
class VirtualRobot:
    """The limits of the virtual robot at the fleet centre, with the paper's values beside those used."""

    n: int
    wheelbase_m: float
    working_width_m: float
    delta_m: float
    max_steer_eq3_deg: float
    max_steer_cap_deg: float | None
    max_steer_deg: float
    max_speed_eq11_m_s: float
    max_speed_m_s: float
    eq14_holds: bool
    inner_speed_ratio: float
    curvature_max_1_m: float
    min_turn_radius_m: float
    sharpness_1_m2: float
    cruise_speed_m_s: float
    cruise_speed_capped: bool
    sharpness_at_cruise_1_m2: float
    max_steer_rate_deg_s: float
    vehicle_max_speed_m_s: float

    def as_dict(self) -> dict:
        return asdict(self)


def virtual_robot(fleet: Fleet) -> VirtualRobot:
    """Evaluate eq. 1-20 for a fleet: the paper's limits, the fleet file's cap, and the cruise speed."""
    return virtual_robot_for(fleet.vehicle, fleet.n, fleet.plan.max_steer_deg, fleet.plan.speed_m_s)


def virtual_robot_for(
    vehicle: Vehicle, n: int, steer_cap_deg: float | None = None, speed_m_s: float | None = None
) -> VirtualRobot:
    """Evaluate eq. 1-20 for n robots of one vehicle, with an optional steering cap and cruise speed.

    The cap only ever tightens δFζmax; VRζmax is eq. 11 at the steering actually allowed, and the
    cruise speed is capped at it. g is given at VRζmax (as the paper does) and at the cruise speed.
    """
    L = vehicle.wheelbase_m
    delta = fleet_span(n, vehicle.working_width_m)
    steer3 = virtual_max_steer(delta, L, math.radians(vehicle.max_steer_deg))
    steer = steer3 if steer_cap_deg is None else min(steer3, math.radians(steer_cap_deg))
    vmax11 = virtual_speed(delta, L, vehicle.max_speed_m_s, steer3)
    vmax = virtual_speed(delta, L, vehicle.max_speed_m_s, steer)
    cruise = vmax if speed_m_s is None else min(speed_m_s, vmax)
    omega = math.radians(vehicle.max_steer_rate_deg_s)
    c_obj = objective_curvature(L, steer)
    return VirtualRobot(
        n=n,
        wheelbase_m=L,
        working_width_m=vehicle.working_width_m,
        delta_m=delta,
        max_steer_eq3_deg=math.degrees(steer3),
        max_steer_cap_deg=steer_cap_deg,
        max_steer_deg=math.degrees(steer),
        max_speed_eq11_m_s=vmax11,
        max_speed_m_s=vmax,
        eq14_holds=eq14_holds(delta, L, steer),
        inner_speed_ratio=inner_speed_ratio(delta, L, steer),
        curvature_max_1_m=c_obj,
        min_turn_radius_m=1.0 / c_obj,
        sharpness_1_m2=clothoid_sharpness(L, omega, vmax),
        cruise_speed_m_s=cruise,
        cruise_speed_capped=speed_m_s is not None and speed_m_s > vmax,
        sharpness_at_cruise_1_m2=clothoid_sharpness(L, omega, cruise),
        max_steer_rate_deg_s=vehicle.max_steer_rate_deg_s,
        vehicle_max_speed_m_s=vehicle.max_speed_m_s,
    )


@dataclass(frozen=True)
class TableRow:
    """One row of the paper's Table I."""

    n: int
    delta_m: float
    max_steer_deg: float
    max_speed_m_s: float


def table_one(vehicle: Vehicle, n_max: int) -> list[TableRow]:
    """The paper's Table I (eq. 1, 3, 11) for fleets of 1..n_max robots of this vehicle."""
    rows = []
    for n in range(1, n_max + 1):
        vr = virtual_robot_for(vehicle, n)
        rows.append(TableRow(n, vr.delta_m, vr.max_steer_eq3_deg, vr.max_speed_eq11_m_s))
    return rows
