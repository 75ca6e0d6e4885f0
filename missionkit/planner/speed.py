"""The virtual robot's speed along its path: cruise on straights, the turn speed on curves, and
ramps within the acceleration limit so that slowing for a turn starts before it."""
from __future__ import annotations

import numpy as np


def ramp_length(cruise: float, low: float, accel: float) -> float:
    """Distance to change speed from `low` to `cruise` at `accel` (constant acceleration)."""
    return max(cruise**2 - low**2, 0.0) / (2 * accel)


def _rank(a: np.ndarray, s: np.ndarray, side: str) -> np.ndarray:
    """np.searchsorted(a, s, side) for ascending `s` (arc lengths along a path): each of `a` placed
    among the samples instead (len(a) binary searches, not len(s)) and counted up; plain
    searchsorted where `s` does not ascend."""
    if len(a) == 0 or len(s) == 0 or (np.diff(s) < 0).any():
        return np.searchsorted(a, s, side=side)
    at = np.searchsorted(s, a, side="right" if side == "left" else "left")
    return np.cumsum(np.bincount(at, minlength=len(s) + 1))[: len(s)]


def speed_profile(s: np.ndarray, curve_starts: np.ndarray, curve_ends: np.ndarray,
                  cruise: float, turn_speed: float, accel: float, stops: np.ndarray | None = None) -> np.ndarray:
    """Speed at arc lengths s: turn_speed inside the curved intervals, cruise far from them, and
    sqrt(turn_speed² + 2·a·distance) in between (decelerate before, accelerate after); at rest at
    every `stops` arc length (a cusp), within sqrt(2·a·distance) of it."""
    v = np.full(s.shape, cruise)
    if stops is not None and len(stops):
        stops = np.sort(np.asarray(stops, float))
        j = np.clip(_rank(stops, s, "left"), 1, len(stops)) if len(stops) > 1 else np.ones(len(s), dtype=int)
        near = np.minimum(np.abs(s - stops[j - 1]), np.abs(s - stops[np.minimum(j, len(stops) - 1)]))
        v = np.minimum(v, np.sqrt(2 * accel * np.where(near < 1e-9, 0.0, near)))
    if len(curve_starts) == 0:
        return v
    nxt = _rank(curve_starts, s, "left")
    prv = _rank(curve_ends, s, "right") - 1
    to_next = np.where(nxt < len(curve_starts), curve_starts[np.minimum(nxt, len(curve_starts) - 1)] - s, np.inf)
    from_prev = np.where(prv >= 0, s - curve_ends[np.maximum(prv, 0)], np.inf)
    inside = (_rank(curve_starts, s, "right") - 1) == _rank(curve_ends, s, "left")
    gap = np.maximum(np.minimum(to_next, from_prev), 0.0)
    v = np.minimum(v, np.sqrt(turn_speed**2 + 2 * accel * gap))
    return np.where(inside, np.minimum(v, turn_speed), v)


def time_stamps(s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """t(s) with dt = 2·ds / (v_i + v_{i+1}), exact under constant acceleration between samples."""
    dt = 2 * np.diff(s) / (v[:-1] + v[1:])
    return np.concatenate([[0.0], np.cumsum(dt)])
