"""The Trajectory type: a struct of numpy arrays sampled along one robot's path."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SEGMENT_KINDS = ("pass", "turn", "connection", "headland", "transit")
WORKED_KINDS = ("pass", "headland")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples of one path: position (m, metric CRS), heading (rad, from +x: where the robot faces),
    curvature (1/m, positive to the left), speed (m/s), time (s), segment kind (index into
    SEGMENT_KINDS) and, where given, whether the robot drives backwards from each sample on."""

    name: str
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray
    speed: np.ndarray
    t: np.ndarray
    segment: np.ndarray
    reverse: np.ndarray | None = None

    @property
    def backwards(self) -> np.ndarray:
        """Per sample: the robot reverses from it to the next (all False for forward-only paths)."""
        return np.zeros(len(self.x), dtype=bool) if self.reverse is None else self.reverse

    @property
    def cusps(self) -> np.ndarray:
        """Samples where the direction of travel changes (the robot is at rest there)."""
        b = self.backwards
        return np.flatnonzero(b[1:] != b[:-1]) + 1 if len(b) > 1 else np.zeros(0, dtype=int)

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
