"""Turn-rate targets for Rover's GUIDED: the plan's own turn rate fed forward, corrected by the robot's
heading and cross-track errors, so that no heading controller's lag sits between the plan and the wheels.

Rover 4.7 takes a SET_POSITION_TARGET with velocity and yaw rate (position, acceleration and yaw
ignored) as a speed (backwards when vx < 0) and a turn rate for its steering-rate controller, and
stops 3 s after the last one. With heading error θ (robot heading − path heading) and cross-track error e (left of the path
positive), the kinematic path-following law ω = v·κ(s + v·lead) − k_θ·θ − k_e·v·(e + I/T_i) with
k_e = 1/D² and k_θ = 2·v/D settles both errors over about D metres without overshoot; the integral
I of e over time (held by the caller, `integrate`) takes out a steady offset (a steering trim) in T_i.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from missionkit.drive.progress import PathIndex, Progress
from missionkit.drive.guidance import point_at, tangent_curvature


@dataclass(frozen=True)
class Steering:
    """`settle_m`: the distance D over which errors decay; `lead_s`: how far ahead (s at speed) the plan's
    curvature is read, for the steering's delay; `curve_m`: half-width of the curvature window (m);
    `max_heading_rad`: the largest heading error corrected as such."""

    settle_m: float = 2.0
    lead_s: float = 0.3
    curve_m: float = 0.3
    max_heading_rad: float = math.radians(60.0)
    integral_s: float = 4.0
    max_integral_m_s: float = 0.4

    def __post_init__(self) -> None:
        if not (self.settle_m > 0 and self.lead_s >= 0 and self.curve_m > 0 and self.max_heading_rad > 0
                and self.integral_s > 0 and self.max_integral_m_s >= 0):
            raise ValueError(f"steering: settle_m ({self.settle_m}), curve_m ({self.curve_m}) and max_heading_rad "
                             f"must be > 0, lead_s ({self.lead_s}) >= 0")


def integrate(integral_m_s: float, progress: Progress, dt: float, speed_m_s: float,
              steering: Steering = Steering()) -> float:
    """The cross-track integral after dt seconds more at `progress`, bounded; held while nearly at rest."""
    if speed_m_s < 0.2:
        return integral_m_s
    bound = steering.max_integral_m_s
    return min(max(integral_m_s + progress.cross_track_m * dt, -bound), bound)


def turn_rate(index: PathIndex, progress: Progress, yaw_rad: float, speed_m_s: float,
              steering: Steering = Steering(), integral_m_s: float = 0.0,
              ground_speed_m_s: float | None = None) -> float:
    """Turn rate (rad/s, counter-clockwise in the plan's frame) for a robot matched at `progress`, heading
    `yaw_rad` (counter-clockwise from +x), commanded `speed_m_s`, with cross-track integral
    `integral_m_s` (the module's law). The feed-forward v·κ uses `ground_speed_m_s` when given: Rover
    turns at the rate asked whatever its speed, and its speed lags the command. On a leg driven in
    reverse the law steers the direction of travel, yaw + π, whose rate is the same turn rate."""
    v = max(speed_m_s if ground_speed_m_s is None else ground_speed_m_s, 0.0)
    run = index.run(progress.leg)
    path_heading, _ = tangent_curvature(index, progress.s, steering.curve_m, run)
    _, kappa = tangent_curvature(index, progress.s + v * steering.lead_s, steering.curve_m, run)
    motion = yaw_rad + (math.pi if index.backwards(progress.leg) else 0.0)
    theta = math.remainder(motion - path_heading, math.tau)
    theta = min(max(theta, -steering.max_heading_rad), steering.max_heading_rad)
    d = steering.settle_m
    e = progress.cross_track_m + integral_m_s / steering.integral_s
    return v * kappa - (2.0 * v / d) * theta - (v / d**2) * e


def heading_from_north(yaw_rad: float) -> float:
    """Plan-frame yaw (counter-clockwise from +x) to a heading clockwise from +y, and back (its own inverse)."""
    return math.pi / 2 - yaw_rad


__all__ = ["Steering", "integrate", "turn_rate", "heading_from_north", "point_at"]
