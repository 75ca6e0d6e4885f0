"""The Trajectory type: a struct of numpy arrays sampled along one robot's path."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SEGMENT_KINDS = ("pass", "turn", "connection", "headland", "transit")
WORKED_KINDS = ("pass", "headland")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples of one path: position (m, metric CRS), heading (rad, from +x), curvature (1/m,
    positive to the left), speed (m/s), time (s) and segment kind (index into SEGMENT_KINDS)."""

    name: str
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    t: np.ndarray
    segment: np.ndarray

    @property
    def s(self) -> np.ndarray:
        """Arc length from the first sample."""
        return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(self.x), np.diff(self.y)))])

    @property
    def length_m(self) -> float:
        return float(self.s[-1]) if len(self.x) else 0.0

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def xy(self) -> np.ndarray:
        return np.column_stack([self.x, self.y])


def polyline(name: str, points: np.ndarray, kinds: np.ndarray, speed: float) -> Trajectory:
    """A trajectory of straight legs through `points` driven at constant speed.

    kinds[i] is the segment kind of the leg from point i to point i+1 (the last repeats).
    """
    d = np.diff(points, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    heading = np.append(heading, heading[-1:]) if len(heading) else np.zeros(len(points))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))])
    return Trajectory(
        name=name,
        x=points[:, 0].copy(),
        y=points[:, 1].copy(),
        heading=heading,
        curvature=np.zeros(len(points)),
        speed=np.full(len(points), speed),
        t=s / speed,
        segment=np.asarray(kinds, dtype=np.uint8),
    )
