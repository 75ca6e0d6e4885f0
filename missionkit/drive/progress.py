"""Where a robot is along its own planned path: arc length, plan time and cross-track error.

A robot's position is matched only inside a window that starts just behind the furthest progress
matched so far and reaches `window_m` ahead, so a loop turn crossing itself, or the neighbouring
pass a few metres away, is never taken for the robot's place on the plan. A fishtail drives the
same line forward and back: the window ends at the next cusp until the robot is within
`CUSP_REACH_M` of it, and starts at the cusp from then on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory

BACK_TOLERANCE_M = 1.0
CUSP_REACH_M = 0.3
CUSP_TURN_M = 2.0


@dataclass(frozen=True, eq=False)
class PathIndex:
    """One robot's planned polyline prepared for matching: leg k runs from vertex k to vertex k+1."""

    name: str
    x: np.ndarray
    y: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    length: np.ndarray
    s: np.ndarray
    t: np.ndarray
    speed: np.ndarray
    segment: np.ndarray
    reverse: np.ndarray
    cusps: np.ndarray

    @property
    def length_m(self) -> float:
        return float(self.s[-1])

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    def run(self, leg: int) -> tuple[float, float]:
        """Arc lengths (start, end) of the stretch between cusps that holds leg `leg`."""
        s0 = float(self.s[leg])
        k = int(np.searchsorted(self.cusps, s0, side="right"))
        lo = float(self.cusps[k - 1]) if k > 0 else 0.0
        hi = float(self.cusps[k]) if k < len(self.cusps) else self.length_m
        return lo, hi

    def backwards(self, leg: int) -> bool:
        """Whether the robot drives leg `leg` in reverse."""
        return bool(self.reverse[min(max(leg, 0), len(self.reverse) - 1)])


@dataclass(frozen=True)
class Progress:
    """A robot's match on its plan: arc length `s` (m) of the closest point in the window, plan time
    `t` (s) there, signed cross-track error (m, left of the path positive), the kind of segment and
    the leg matched, and `reached_s`, the furthest s matched so far, where the next window starts."""

    s: float
    t: float
    cross_track_m: float
    segment: str
    leg: int
    reached_s: float


def path_index(trajectory: Trajectory) -> PathIndex:
    """Index a planned trajectory once, so that every position fix is matched with a few array ops."""
    x = np.asarray(trajectory.x, dtype=float)
    y = np.asarray(trajectory.y, dtype=float)
    if len(x) < 2:
        raise ValueError(f"trajectory {trajectory.name}: needs at least 2 samples to have a path, has {len(x)}")
    t = np.asarray(trajectory.t, dtype=float)
    if np.any(np.diff(t) < 0):
        raise ValueError(f"trajectory {trajectory.name}: plan time goes backwards")
    dx, dy = np.diff(x), np.diff(y)
    length = np.hypot(dx, dy)
    s = np.concatenate([[0.0], np.cumsum(length)])
    return PathIndex(
        name=trajectory.name,
        x=x, y=y, dx=dx, dy=dy, length=length, s=s,
        t=t,
        speed=np.asarray(trajectory.speed, dtype=float),
        segment=np.asarray(trajectory.segment),
        reverse=np.asarray(trajectory.backwards[:-1], dtype=bool),
        cusps=s[trajectory.cusps],
    )


def plan_time_at(index: PathIndex, s: float | np.ndarray) -> float | np.ndarray:
    """Plan time (s) at arc length s, linear between samples and held at the path's ends."""
    out = np.interp(s, index.s, index.t)
    return float(out) if np.ndim(out) == 0 else out


def s_at_time(index: PathIndex, t: float | np.ndarray) -> float | np.ndarray:
    """Arc length (m) the plan has reached at plan time t: the inverse of `plan_time_at`."""
    out = np.interp(t, index.t, index.s)
    return float(out) if np.ndim(out) == 0 else out


def speed_at_time(index: PathIndex, t: float | np.ndarray) -> float | np.ndarray:
    """Planned speed (m/s) at plan time t."""
    out = np.interp(t, index.t, index.speed)
    return float(out) if np.ndim(out) == 0 else out


def _closest(index: PathIndex, x: float, y: float, s_lo: float, s_hi: float) -> tuple[int, float, float]:
    """(leg, s, signed cross-track) of the point of the path with s in [s_lo, s_hi] closest to (x, y)."""
    legs = index.length.size
    first = min(max(int(np.searchsorted(index.s, s_lo, side="right")) - 1, 0), legs - 1)
    last = min(max(int(np.searchsorted(index.s, s_hi, side="left")), first + 1), legs)
    k = slice(first, last)
    ax, ay = index.x[k], index.y[k]
    dx, dy, ln, s0 = index.dx[k], index.dy[k], index.length[k], index.s[k]
    px, py = x - ax, y - ay
    safe = np.where(ln > 0, ln, 1.0)
    along = np.where(ln > 0, (px * dx + py * dy) / safe, 0.0)
    along = np.clip(along, np.maximum(s_lo - s0, 0.0), np.minimum(s_hi - s0, ln))
    u = along / safe
    ex, ey = px - u * dx, py - u * dy
    j = int(np.argmin(ex * ex + ey * ey))
    distance = float(np.hypot(ex[j], ey[j]))
    side = dx[j] * ey[j] - dy[j] * ex[j]
    return first + j, float(s0[j] + along[j]), (distance if side >= 0 else -distance)


def locate(index: PathIndex, x: float, y: float, previous: Progress | None, window_m: float,
           back_m: float = BACK_TOLERANCE_M) -> Progress:
    """Match position (x, y) to the closest point of the path with s in
    [reached − back_m, reached + window_m], reached being `previous.reached_s` (0 without one).

    `window_m` must exceed the distance a robot drives between two fixes (plus the fix noise) and stay
    below the arc length between two branches of the path that come close to each other (a loop's
    self-crossing, two neighbouring passes); a robot beyond the window is matched at its far end.
    The window never reaches past a cusp the robot is not yet within `CUSP_REACH_M` of, nor back
    before one it has reached; a robot that stopped short of a cusp (within `CUSP_TURN_M`) and is
    matched more than `CUSP_REACH_M` behind its progress has turned back: it is matched beyond it.
    """
    if not window_m > 0:
        raise ValueError(f"window_m must be positive, got {window_m}")
    if not back_m >= 0:
        raise ValueError(f"back_m must be zero or positive, got {back_m}")
    reached = previous.reached_s if previous is not None else 0.0
    s_lo = max(reached - back_m, 0.0)
    s_hi = min(reached + window_m, index.length_m)
    k = int(np.searchsorted(index.cusps, reached + CUSP_REACH_M, side="right"))
    if k > 0:
        s_lo = max(s_lo, float(index.cusps[k - 1]))
    cusp = float(index.cusps[k]) if k < len(index.cusps) else math.inf
    s_lo = min(s_lo, min(s_hi, cusp))
    leg, s, e = _closest(index, x, y, s_lo, min(s_hi, cusp))
    if s < reached - CUSP_REACH_M and reached >= cusp - CUSP_TURN_M:
        leg, s, e = _closest(index, x, y, cusp, min(cusp + window_m, index.length_m))
    return Progress(
        s=s,
        t=plan_time_at(index, s),
        cross_track_m=e,
        segment=SEGMENT_KINDS[int(index.segment[leg])],
        leg=leg,
        reached_s=max(reached, s),
    )
