"""Distance from many points to a polygon's boundary, vectorised over points and edges: the
checks sample tens of thousands of robot positions, too many to make into shapely points."""
from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

CHUNK = 2_000_000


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
    MultiPolygon), as shapely.distance(geom.boundary, points) gives it."""
    a, b = _edges(geom)
    d = b - a
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    out = np.empty(len(x))
    step = max(1, CHUNK // max(len(a), 1))
    for i in range(0, len(x), step):
        px, py = x[i:i + step, None], y[i:i + step, None]
        t = np.clip(((px - a[:, 0]) * d[:, 0] + (py - a[:, 1]) * d[:, 1]) / dd, 0.0, 1.0)
        out[i:i + step] = np.sqrt(((a[:, 0] + t * d[:, 0] - px) ** 2 + (a[:, 1] + t * d[:, 1] - py) ** 2).min(axis=1))
    return out
