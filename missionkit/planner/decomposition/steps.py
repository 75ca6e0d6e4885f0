"""Cutting a field at its steps: reflex corners where a long stretch of boundary runs along the passes.

A pass beside such a stretch ends far from its neighbour's end; the U-turn between them is placed level
with the shorter pass and cuts the longer one short, leaving a band no pass or round works. Continuing the
stretch into the field, parallel to the passes, splits it into cells whose pass ends line up.
"""
from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString, Polygon
from shapely.ops import split

from missionkit.planner.scanlines import rotate, unrotate

STEEP_DEG = 20.0  # boundary this close to the pass direction counts as running along it


def _runs(ring: np.ndarray, steep: float) -> list[tuple[int, int]]:
    """Vertex index ranges (i, j) of the closed ring (k + 1, 2) joined by steep edges all going the same
    way along y, as maximal runs (j may wrap past k)."""
    d = np.diff(ring, axis=0)
    k = len(d)
    way = np.where(np.abs(d[:, 0]) <= np.abs(d[:, 1]) * math.tan(steep), np.sign(d[:, 1]), 0.0)
    if np.all(way == way[0]):
        return [] if way[0] == 0 else [(0, k)]
    start = int(np.flatnonzero(way != np.roll(way, 1))[0])
    runs, i = [], start
    while i < start + k:
        j = i
        while j + 1 < start + k and way[(j + 1) % k] == way[i % k]:
            j += 1
        if way[i % k] != 0:
            runs.append((i, j + 1))
        i = j + 1
    return runs


def _cut_from(poly_r: Polygon, point: np.ndarray, up: bool, reach: float) -> LineString | None:
    """The segment of the pass-parallel line from `point` (on the boundary) onward into the field,
    if the field continues there."""
    end = point + np.array([0.0, reach if up else -reach])
    inside = shapely.intersection(LineString([point, end]), poly_r)
    lines = [g for g in getattr(inside, "geoms", [inside]) if isinstance(g, LineString) and not g.is_empty]
    tol = 1e-7 * max(1.0, reach)
    for g in lines:
        if shapely.distance(shapely.points(point), g) <= tol:
            (x, y0), (_, y1) = g.coords[0], g.coords[-1]
            lo, hi = min(y0, y1), max(y0, y1)
            return LineString([(x, lo - 10 * tol), (x, hi + 10 * tol)])
    return None


def _pieces_wide(poly_r: Polygon, cut: LineString, width: float) -> bool:
    """True when every piece the cut alone makes is at least `width` across the passes."""
    pieces = split(poly_r, cut).geoms
    return len(pieces) > 1 and all(g.bounds[2] - g.bounds[0] >= width for g in pieces)


def step_cuts(polygon: Polygon, rotation_deg: float, origin: tuple[float, float], min_step_m: float,
              min_cut_m: float) -> tuple[Polygon, ...]:
    """`polygon` (no holes) cut along the passes (rotated onto +y by `rotation_deg` about `origin`) at each
    end of a boundary stretch within STEEP_DEG of them and longer than `min_step_m` along them, where
    the polygon goes on beyond it for more than `min_cut_m` and is at least that wide on either side of
    the cut; the cells ordered along x. The polygon itself when there is no such step (a convex one
    never has one)."""
    theta = math.radians(rotation_deg)
    o = np.asarray(origin, dtype=float)
    ring = rotate(np.asarray(polygon.exterior.coords) - o, np.array([theta]))[0]
    poly_r = Polygon(ring)
    reach = 2.0 * (poly_r.bounds[3] - poly_r.bounds[1]) + 1.0
    k = len(ring) - 1
    cuts = []
    for i, j in _runs(ring, math.radians(STEEP_DEG)):
        a, b = ring[i % k], ring[j % k]
        if abs(b[1] - a[1]) < min_step_m:
            continue
        up = b[1] > a[1]
        for point, onward in ((b, up), (a, not up)):
            cut = _cut_from(poly_r, point, onward, reach)
            if cut is not None and cut.length > min_cut_m and _pieces_wide(poly_r, cut, min_cut_m):
                cuts.append(cut)
    if not cuts:
        return (polygon,)
    parts = [g for g in split(poly_r, MultiLineString(cuts)).geoms if isinstance(g, Polygon) and g.area > 0]
    if abs(sum(g.area for g in parts) - poly_r.area) > 1e-9 * poly_r.area:
        return (polygon,)
    parts.sort(key=lambda g: (g.bounds[0], g.bounds[1]))
    back = lambda xy: unrotate(xy, theta) + o  # noqa: E731
    return tuple(shapely.transform(g, back) for g in parts)
