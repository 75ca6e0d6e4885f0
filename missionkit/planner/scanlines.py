"""Where lines parallel to y meet a polygon, for many rotations at once (vectorised with numpy)."""
from __future__ import annotations

import numpy as np
from shapely.geometry.base import BaseGeometry


def ring_vertices(geom: BaseGeometry, holes: bool = True) -> list[np.ndarray]:
    """The closed rings of a (multi)polygon as (k, 2) arrays, exterior rings first."""
    polys = list(getattr(geom, "geoms", [geom]))
    rings = [np.asarray(p.exterior.coords) for p in polys if not p.is_empty]
    if holes:
        rings += [np.asarray(r.coords) for p in polys for r in p.interiors]
    return rings


def ring_edges(geom: BaseGeometry, holes: bool = True) -> np.ndarray:
    """All edges of the polygon's rings as an (E, 2, 2) array of [start, end] points."""
    parts = [np.stack([r[:-1], r[1:]], axis=1) for r in ring_vertices(geom, holes)]
    return np.concatenate(parts) if parts else np.zeros((0, 2, 2))


def rotate(points: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """Rotate (..., 2) points counter-clockwise by each angle: result shape (A, ..., 2)."""
    c = np.cos(angles_rad).reshape((-1,) + (1,) * (points.ndim - 1))
    s = np.sin(angles_rad).reshape(c.shape)
    x, y = points[..., 0], points[..., 1]
    return np.stack([x * c - y * s, x * s + y * c], axis=-1)


def unrotate(points: np.ndarray, angle_rad: float) -> np.ndarray:
    """Undo `rotate` for one angle."""
    return rotate(points, np.array([-angle_rad]))[0]


def pass_positions(xmin: np.ndarray, xmax: np.ndarray, spacing: float) -> np.ndarray:
    """x of the pass centre lines covering [xmin, xmax] with strips of `spacing`, centred.

    Returns an (A, P) array padded with NaN, P the most passes any rotation needs.
    """
    width = xmax - xmin
    count = np.maximum(np.ceil(width / spacing - 1e-9), 1).astype(int)
    k = np.arange(count.max())
    first = xmin + (width - (count - 1) * spacing) / 2
    xs = first[:, None] + k[None, :] * spacing
    return np.where(k[None, :] < count[:, None], xs, np.nan)


def intervals(edges: np.ndarray, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Intervals [start, end] along y where each line x = xs[a, p] lies inside the rotated polygon.

    edges: (A, E, 2, 2) rotated edges; xs: (A, P). Returns starts, ends of shape (A, P, K),
    NaN-padded, in increasing y. A point is inside between the 2j-th and (2j+1)-th crossing.
    """
    x1, y1 = edges[:, :, 0, 0], edges[:, :, 0, 1]
    x2, y2 = edges[:, :, 1, 0], edges[:, :, 1, 1]
    c = xs[:, :, None]
    crosses = (x1[:, None, :] <= c) != (x2[:, None, :] <= c)
    count = crosses.sum(axis=-1)
    k = int(count.max(initial=0)) // 2 * 2
    a, p, e = np.nonzero(crosses)
    yv = y1[a, e] + (xs[a, p] - x1[a, e]) * (y2[a, e] - y1[a, e]) / (x2[a, e] - x1[a, e])
    line = a * xs.shape[1] + p
    order = np.lexsort((yv, line))
    first = np.concatenate([[0], np.cumsum(count.ravel())[:-1]])
    rank = np.arange(len(order)) - first[line[order]]
    keep = rank < k
    out = np.full((count.size, k), np.nan)
    out[line[order][keep], rank[keep]] = yv[order][keep]
    out = out.reshape(count.shape + (k,))
    return out[..., 0:k:2], out[..., 1:k:2]


def longest_interval(starts: np.ndarray, ends: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per line: the longest interval (start, end), the second-longest length and the length lost.

    Lines meeting nothing get NaN start/end and zero for the other two.
    """
    lengths = np.nan_to_num(ends - starts, nan=0.0)
    if lengths.shape[-1] == 0:
        nan = np.full(lengths.shape[:-1], np.nan)
        zero = np.zeros(lengths.shape[:-1])
        return nan, nan, zero, zero
    order = np.argsort(-lengths, axis=-1)
    best = order[..., :1]
    start = np.take_along_axis(starts, best, axis=-1)[..., 0]
    end = np.take_along_axis(ends, best, axis=-1)[..., 0]
    ranked = np.take_along_axis(lengths, order, axis=-1)
    second = ranked[..., 1] if ranked.shape[-1] > 1 else np.zeros(ranked.shape[:-1])
    lost = ranked[..., 1:].sum(axis=-1)
    return start, end, second, lost

