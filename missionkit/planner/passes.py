"""The passes across the working area along the driving direction, for the fleet and each robot."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry.base import BaseGeometry

from missionkit.planner.direction import Direction
from missionkit.planner.scanlines import intervals, longest_interval, pass_positions, ring_edges, rotate, unrotate


@dataclass(frozen=True, eq=False)
class Passes:
    """The virtual robot's passes in the rotated frame (driving along y): centre x, and the kept
    interval [y0, y1] of each, ordered by x. Lines that meet no working area are dropped."""

    direction: Direction
    spacing_m: float
    x: np.ndarray
    y0: np.ndarray
    y1: np.ndarray
    discarded_m: np.ndarray

    @property
    def count(self) -> int:
        return len(self.x)

    def endpoints(self, offset_m: float = 0.0) -> np.ndarray:
        """(P, 2, 2) start and end of every pass in world metres, in boustrophedon order.

        Pass k runs +y for even k and -y for odd k; `offset_m` shifts it to the left of its own
        driving direction, so a robot keeps its side of the fleet on every pass.
        """
        up = (np.arange(self.count) % 2) == 0
        x = np.where(up, self.x - offset_m, self.x + offset_m)
        start = np.where(up, self.y0, self.y1)
        end = np.where(up, self.y1, self.y0)
        pts = np.stack([np.column_stack([x, start]), np.column_stack([x, end])], axis=1)
        world = unrotate(pts.reshape(-1, 2), np.radians(self.direction.rotation_deg))
        return (world + np.asarray(self.direction.origin)).reshape(-1, 2, 2)


def plan_passes(work: BaseGeometry, direction: Direction, spacing_m: float) -> Passes:
    """Passes spaced `spacing_m` covering `work`, each clipped to its longest interval.

    Holes in `work` (obstacles grown by the headland) clip passes too.
    """
    theta = np.radians([direction.rotation_deg])
    edges = rotate(ring_edges(work, holes=True) - np.asarray(direction.origin), theta)
    ext = rotate(ring_edges(work, holes=False) - np.asarray(direction.origin), theta)[:, :, 0, 0]
    xs = pass_positions(ext.min(axis=1), ext.max(axis=1), spacing_m)
    starts, ends = intervals(edges, xs)
    y0, y1, _, lost = longest_interval(starts, ends)
    keep = np.isfinite(y0[0]) & (y1[0] > y0[0])
    return Passes(direction, spacing_m, xs[0][keep], y0[0][keep], y1[0][keep], lost[0][keep])
