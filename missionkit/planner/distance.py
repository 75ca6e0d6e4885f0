"""Distance from many points to a polygon's boundary, vectorised over points and edges: the
checks sample tens of thousands of robot positions, too many to make into shapely points."""
from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

CHUNK = 65_536  # points x edges per block: its temporaries stay in cache (3.5x faster than 2e6 on F3)
STRIDE = 8  # least_signed_distance measures every 8th point first
FEW = 512  # points that least_signed_distance measures at once
BOUND_SLACK_M = 1e-9  # rounding allowed for in the bound a measured point puts on the next ones


def _edges(geom: BaseGeometry) -> tuple[np.ndarray, np.ndarray]:
    rings = shapely.get_rings(shapely.get_parts(geom))
    starts, ends = [], []
    for ring in rings:
        xy = shapely.get_coordinates(ring)
        starts.append(xy[:-1])
        ends.append(xy[1:])
    return np.vstack(starts), np.vstack(ends)


def boundary_distance(geom: BaseGeometry, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance of each point (x, y) to the nearest edge of every ring of `geom` (a Polygon or
    MultiPolygon), as shapely.distance(geom.boundary, points) gives it; in place on one
    (points, edges) block at a time, since temporaries dominate the cost."""
    a, b = _edges(geom)
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    ax, ay, dx, dy = a[:, 0], a[:, 1], d[:, 0], d[:, 1]
    out = np.empty(len(x))
    step = max(1, CHUNK // max(len(a), 1))
    for i in range(0, len(x), step):
        qx = x[i:i + step, None] - ax
        qy = y[i:i + step, None] - ay
        t = qx * dx
        t += qy * dy
        t /= dd
        np.clip(t, 0.0, 1.0, out=t)
        qx -= t * dx
        qy -= t * dy
        qx *= qx
        qy *= qy
        qx += qy
        out[i:i + step] = np.sqrt(qx.min(axis=1))
    return out


def signed_distance(geom: BaseGeometry, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance of each point to the boundary of `geom`, positive inside it and negative outside."""
    dist = boundary_distance(geom, x, y)
    return np.where(shapely.contains_xy(geom, x, y), dist, -dist)


def least_signed_distance(geom: BaseGeometry, x: np.ndarray, y: np.ndarray, group: np.ndarray, count: int,
                          stride: int = STRIDE) -> np.ndarray:
    """Per group (0..count-1; +inf where a group has no point) the smallest `signed_distance` of its
    points, exactly. Every stride-th point is measured first; any other only where it could come
    nearer than its group's least so far, as the signed distance changes by at most how far a point
    moves (the one measured before it in the arrays bounds it)."""
    least = np.full(count, np.inf)
    if len(x) < FEW:
        if len(x):
            np.minimum.at(least, group, signed_distance(geom, x, y))
        return least
    rep = np.arange(0, len(x), stride)
    measured = signed_distance(geom, x[rep], y[rep])
    np.minimum.at(least, group[rep], measured)
    near = np.arange(len(x)) // stride
    bound = measured[near] - np.hypot(x - x[rep][near], y - y[rep][near])
    maybe = bound <= least[group] + BOUND_SLACK_M
    maybe[rep] = False
    if maybe.any():
        np.minimum.at(least, group[maybe], signed_distance(geom, x[maybe], y[maybe]))
    return least
