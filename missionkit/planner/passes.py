"""The passes across the working area along the driving direction, for the fleet and each robot."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry.base import BaseGeometry

from missionkit.planner.direction import Direction
from missionkit.planner.scanlines import intervals, longest_interval, ring_edges, rotate, unrotate


@dataclass(frozen=True, eq=False)
class Passes:
    """The virtual robot's passes in the rotated frame (driving along y): centre x, and the kept
    interval [y0, y1] of each, ordered by x."""

    direction: Direction
    spacing_m: float
    x: np.ndarray
    y0: np.ndarray
    y1: np.ndarray
    margins: tuple[float, float] = (0.0, 0.0)

    @property
    def count(self) -> int:
        return len(self.x)

    def endpoints(self, offset_m: float = 0.0, order: np.ndarray | None = None) -> np.ndarray:
        """(V, 2, 2) start and end of the passes in world metres, in visiting order (default 0, 1, 2 …).

        The j-th pass visited runs +y for even j and -y for odd j (every turn is a U-turn);
        `offset_m` shifts it to the left of its own driving direction, so a robot keeps its side.
        """
        order = np.arange(self.count) if order is None else np.asarray(order)
        up = (np.arange(len(order)) % 2) == 0
        px, y0, y1 = self.x[order], self.y0[order], self.y1[order]
        x = np.where(up, px - offset_m, px + offset_m)
        start = np.where(up, y0, y1)
        end = np.where(up, y1, y0)
        pts = np.stack([np.column_stack([x, start]), np.column_stack([x, end])], axis=1)
        return self._world(pts.reshape(-1, 2)).reshape(-1, 2, 2)

    def without(self, xs: list[float]) -> Passes:
        """These passes less those whose centre lines lie at the given x (rotated frame)."""
        if not xs:
            return self
        keep = ~np.isclose(self.x[:, None], np.asarray(xs)[None, :], atol=1e-6).any(axis=1)
        return Passes(self.direction, self.spacing_m, self.x[keep], self.y0[keep], self.y1[keep], self.margins)

    def to_frame(self, pts: np.ndarray) -> np.ndarray:
        """World points into the rotated frame where the passes run along y."""
        return rotate(pts - np.asarray(self.direction.origin), np.radians([self.direction.rotation_deg]))[0]

    def _world(self, pts: np.ndarray) -> np.ndarray:
        return unrotate(pts, np.radians(self.direction.rotation_deg)) + np.asarray(self.direction.origin)


def swath_intervals(area: BaseGeometry, direction: Direction, spacing_m: float, half_width: float,
                    margins: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pass centre lines spaced `spacing_m` across `area`, and for each the y-range over which the
    whole band [x − half_width, x + half_width] lies inside it (holes excluded): NaN where none.

    With `area` the field less half a working width and half_width = Δ/2, the band holds every
    robot's centre. It is tested on lines at its edges, its centre and every vertex in between,
    which is exact for a polygon (between vertices the boundary is linear). `margins` keep extra
    room at the low-x and high-x sides (for turns that bulge beyond the outermost passes).
    """
    theta = np.radians([direction.rotation_deg])
    edges = rotate(ring_edges(area, holes=True) - np.asarray(direction.origin), theta)
    vx = edges[0, :, 0, 0]
    outline_x = rotate(ring_edges(area, holes=False)[:, 0] - np.asarray(direction.origin), theta)[0, :, 0]
    xmin, xmax = outline_x.min() + margins[0] + half_width, outline_x.max() - margins[1] - half_width
    if xmax < xmin - 1e-9:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    count = int(np.floor((xmax - xmin) / spacing_m + 1e-9)) + 1
    xs = xmin + (xmax - xmin - (count - 1) * spacing_m) / 2 + np.arange(count) * spacing_m
    half = max(half_width - 1e-7, 0.0)
    fixed = xs[:, None] + half * np.array([-1.0, -0.5, 0.0, 0.5, 1.0])[None, :]
    near = np.abs(vx[None, :] - xs[:, None]) < half
    probes = np.concatenate([fixed, np.where(near, vx[None, :], np.nan)], axis=1)
    starts, ends = intervals(edges, probes.reshape(1, -1))
    y0, y1, _, _ = longest_interval(starts, ends)
    y0 = y0.reshape(probes.shape)
    y1 = y1.reshape(probes.shape)
    used = np.isfinite(probes)
    missing = (used & ~np.isfinite(y0)).any(axis=1)
    lo = np.where(missing, np.nan, np.nanmax(np.where(used, y0, -np.inf), axis=1))
    hi = np.where(missing, np.nan, np.nanmin(np.where(used, y1, np.inf), axis=1))
    return xs, lo, hi


def plan_passes(area: BaseGeometry, direction: Direction, spacing_m: float, half_width: float,
                min_length: float = 0.0, margins: tuple[float, float] = (0.0, 0.0)) -> Passes:
    """Passes along which every robot's centre stays inside `area`, from one end to the other
    (turns take their headland off later); passes shorter than `min_length` are dropped."""
    xs, lo, hi = swath_intervals(area, direction, spacing_m, half_width, margins)
    keep = np.isfinite(lo) & np.isfinite(hi) & (hi - lo > max(min_length, 0.0))
    return Passes(direction, spacing_m, xs[keep], lo[keep], hi[keep], margins)
