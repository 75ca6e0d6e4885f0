"""Where each robot is told to drive in GUIDED: a velocity along its own planned path, ahead of Rover's lag.

Rover 4.7 takes a SET_POSITION_TARGET velocity (position, acceleration and yaw ignored) as a heading and a
speed, capped at WP_SPEED, and stops 3 s after the last one. It turns toward that heading at a rate
ATC_STR_ANG_P × (heading error), so holding a turn of curvature κ at ground speed v takes a heading error
v·κ/P. The speed comes from the fleet clock (`missionkit.drive.clock`); the heading is the path's tangent
`lead_s` seconds ahead (the loop's delay), plus that curvature feed-forward v·κ/P, minus a cross-track
correction atan(e / max(lookahead_m, lookahead_s · v)). With `heading_p` 0 it is plain pure pursuit:
toward the path's point that far beyond the robot's matched progress (it cuts into turns at entry and
drifts outside in them: ~2x the turn cross-track on SITL).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from missionkit.drive.progress import PathIndex, Progress

MAX_OFFSET_RAD = math.radians(80.0)


@dataclass(frozen=True)
class Guidance:
    """Correction distance (at least `lookahead_m` metres, `lookahead_s` seconds at the commanded speed);
    `heading_p` Rover's ATC_STR_ANG_P (1/s; 0 for pure pursuit), `lead_s` the delay aimed ahead of and
    `curve_m` the half-width of the window the tangent and curvature are measured over (m)."""

    lookahead_m: float = 1.0
    lookahead_s: float = 0.7
    heading_p: float = 2.0
    lead_s: float = 0.2
    curve_m: float = 0.3

    def __post_init__(self) -> None:
        if not (self.lookahead_m > 0 and self.lookahead_s >= 0):
            raise ValueError(f"guidance: lookahead_m ({self.lookahead_m}) must be > 0 and lookahead_s "
                             f"({self.lookahead_s}) >= 0")
        if not (self.heading_p >= 0 and self.lead_s >= 0 and self.curve_m > 0):
            raise ValueError(f"guidance: heading_p ({self.heading_p}) and lead_s ({self.lead_s}) must be >= 0, "
                             f"curve_m ({self.curve_m}) > 0")


def point_at(index: PathIndex, s: float) -> tuple[float, float, float, float]:
    """(x, y, unit tangent x, unit tangent y) of a path at arc length s, clamped to the path."""
    s = min(max(s, 0.0), index.length_m)
    legs = index.length.size
    k = min(max(int(np.searchsorted(index.s, s, side="right")) - 1, 0), legs - 1)
    while index.length[k] == 0 and k + 1 < legs:
        k += 1
    ln = float(index.length[k]) or 1.0
    u = (s - index.s[k]) / ln
    return (float(index.x[k] + u * index.dx[k]), float(index.y[k] + u * index.dy[k]),
            float(index.dx[k] / ln), float(index.dy[k] / ln))


def tangent_curvature(index: PathIndex, s: float, half_m: float,
                      run: tuple[float, float] | None = None) -> tuple[float, float]:
    """The path's direction of travel at arc length s (rad, counter-clockwise from +x) and its curvature
    (1/m, left turns positive), from chords `half_m` long on either side so that a densified polyline
    reads smooth; within 2·half_m of an end of the path (or of `run`, the stretch between two cusps that
    s lies on), those of its first or last 4·half_m, so that no chord spans a change of direction."""
    lo, hi = run if run is not None else (0.0, index.length_m)
    half = min(half_m, (hi - lo) / 4)
    if half <= 0:
        _, _, ux, uy = point_at(index, min(max(s, lo), hi))
        return math.atan2(uy, ux), 0.0
    s = min(max(s, lo + 2 * half), hi - 2 * half)
    pts = [point_at(index, s + k * half)[:2] for k in (-2, -1, 0, 1, 2)]
    (x0, y0), (x1, y1), (x2, y2), (x3, y3), (x4, y4) = pts
    a_in = math.atan2(y2 - y0, x2 - x0)
    a_out = math.atan2(y4 - y2, x4 - x2)
    span = math.hypot(x2 - x0, y2 - y0) + math.hypot(x4 - x2, y4 - y2)
    turn = math.remainder(a_out - a_in, math.tau)
    return math.atan2(y3 - y1, x3 - x1), (2.0 * turn / span if span > 0 else 0.0)


def velocity_target(index: PathIndex, progress: Progress, x: float, y: float, speed_m_s: float,
                    guidance: Guidance = Guidance(), ground_speed_m_s: float | None = None) -> tuple[float, float]:
    """The velocity (vx, vy; m/s, in the plan's metric frame) for a robot at (x, y) matched at
    `progress` on `index`, driving at `speed_m_s`: zero when it is to stop, else at that speed along the
    heading of the module's law. The curvature feed-forward uses `ground_speed_m_s` when given (Rover
    turns at a rate, so a robot still speeding up would otherwise turn too tight). The caller turns the
    result into north and east (grid north is not true north)."""
    if speed_m_s <= 0:
        return 0.0, 0.0
    ahead = max(guidance.lookahead_m, guidance.lookahead_s * speed_m_s)
    if guidance.heading_p == 0:
        tx, ty, ux, uy = point_at(index, progress.s + ahead)
        ex, ey = tx - x, ty - y
        d = math.hypot(ex, ey)
        if d < 1e-6:
            ex, ey, d = ux, uy, 1.0
        return speed_m_s * ex / d, speed_m_s * ey / d
    px, py, ux, uy = point_at(index, progress.s)
    lateral = (y - py) * ux - (x - px) * uy
    heading, curvature = tangent_curvature(index, progress.s + speed_m_s * guidance.lead_s, guidance.curve_m,
                                           index.run(progress.leg))
    turning_speed = speed_m_s if ground_speed_m_s is None else max(ground_speed_m_s, 0.0)
    offset = turning_speed * curvature / guidance.heading_p - math.atan(lateral / ahead)
    heading += min(max(offset, -MAX_OFFSET_RAD), MAX_OFFSET_RAD)
    return speed_m_s * math.cos(heading), speed_m_s * math.sin(heading)
