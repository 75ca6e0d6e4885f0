"""Distance from many points to a polygon's boundary, vectorised over points and edges: the
checks sample tens of thousands of robot positions, too many to make into shapely points."""
from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

CHUNK = 65_536  # points x edges per block: its temporaries stay in cache (3.5x faster than 2e6 on F3)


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
