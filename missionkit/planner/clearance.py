"""Clearance checks for the fleet centre: how far the worst robot of the fleet, at its lateral
offset, lies outside the region it must stay in, for samples and for whole straights."""
from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from missionkit.planner.path_planning.ring import FINE_DS_M, FIT_DS_M, segment_points

FIRST_BATCH = 8  # samples measured at a time when looking for the first one outside


def fleet_clearance(inner: BaseGeometry, offsets: np.ndarray):
    """Clearance check for the fleet centre at (x, y, heading): how far the worst robot (at one of
    `offsets`, left of the heading) lies outside `inner` (0 when every robot is inside)."""
    shapely.prepare(inner)
    offsets = np.asarray(offsets, float)

    def violation(x: np.ndarray, y: np.ndarray, heading: np.ndarray) -> np.ndarray:
        px = x[None, :] - offsets[:, None] * np.sin(heading)[None, :]
        py = y[None, :] + offsets[:, None] * np.cos(heading)[None, :]
        out = np.zeros(px.shape)
        todo = ~covered_polylines(inner, px, py)
        if todo.any():
            qx, qy = px[todo], py[todo]
            inside = shapely.contains_xy(inner, qx, qy)
            if not inside.all():
                part = np.zeros(qx.shape)
                part[~inside] = shapely.distance(inner, shapely.points(qx[~inside], qy[~inside]))
                out[todo] = part
        return out.max(axis=0)

    def first_over(x: np.ndarray, y: np.ndarray, heading: np.ndarray, tolerance: float) -> int | None:
        """The first sample at which `violation` exceeds `tolerance` (None: at none), measuring the
        distance only where a robot is not inside, from the first such sample on until one is over."""
        px = x[None, :] - offsets[:, None] * np.sin(heading)[None, :]
        py = y[None, :] + offsets[:, None] * np.cos(heading)[None, :]
        inside = np.ones(px.shape, bool)
        todo = ~covered_polylines(inner, px, py)
        if todo.any():
            inside[todo] = shapely.contains_xy(inner, px[todo], py[todo])
        out = np.flatnonzero(~inside.all(axis=0))
        for k in range(0, len(out), FIRST_BATCH):
            cand = out[k:k + FIRST_BATCH]
            over = np.flatnonzero(violation(x[cand], y[cand], heading[cand]) > tolerance)
            if len(over):
                return int(cand[over[0]])
        return None

    def first_overs(x: np.ndarray, y: np.ndarray, heading: np.ndarray, sizes: np.ndarray,
                    tolerance: float) -> np.ndarray:
        """`first_over` of each run of the samples (runs of consecutive `sizes`), all runs at once:
        the index within its run of the first sample over `tolerance`, -1 where none is."""
        sizes = np.asarray(sizes, int)
        px = x[None, :] - offsets[:, None] * np.sin(heading)[None, :]
        py = y[None, :] + offsets[:, None] * np.cos(heading)[None, :]
        run = np.repeat(np.arange(len(sizes)), sizes)
        inside = np.ones(px.shape, bool)
        todo = np.ones(px.shape, bool)
        long = sizes >= 2
        if long.any():
            mine = long[run]
            rank = (np.cumsum(long) - 1)[run[mine]]
            ids = (np.arange(len(offsets))[:, None] * int(long.sum()) + rank[None, :]).ravel()
            lines = shapely.linestrings(px[:, mine].ravel(), py[:, mine].ravel(), indices=ids)
            held = shapely.covers(inner, lines).reshape(len(offsets), -1)
            todo[:, mine] = ~held[:, rank]
        if todo.any():
            inside[todo] = shapely.contains_xy(inner, px[todo], py[todo])
        bad = np.flatnonzero(~inside.all(axis=0))
        first = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        cut = np.searchsorted(bad, np.append(first, len(x)))
        found = np.full(len(sizes), -1)
        pending = [r for r in range(len(sizes)) if cut[r + 1] > cut[r]]
        k = 0
        while pending:
            cand = [bad[cut[r] + k:min(cut[r] + k + FIRST_BATCH, cut[r + 1])] for r in pending]
            every = np.concatenate(cand)
            over = violation(x[every], y[every], heading[every]) > tolerance
            at, left = 0, []
            for r, c in zip(pending, cand):
                hit = np.flatnonzero(over[at:at + len(c)])
                at += len(c)
                if len(hit):
                    found[r] = int(c[hit[0]]) - first[r]
                elif cut[r] + k + FIRST_BATCH < cut[r + 1]:
                    left.append(r)
            pending, k = left, k + FIRST_BATCH
        return found

    def segments(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The same for whole straights of the fleet centre a -> b (rows): exact where every robot's
        straight lies inside, sampled where one does not."""
        return sampled_where(violation, a, b, ~_all_cover(inner, a, b, offsets))

    violation.segments = segments
    violation.first_over = first_over
    violation.first_overs = first_overs
    x0, y0, x1, y1 = inner.bounds if not inner.is_empty else (0.0, 0.0, 0.0, 0.0)
    violation.extent = math.hypot(x1 - x0, y1 - y0)
    return violation


def covered_polylines(region: BaseGeometry, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Per row of points (x, y: (rows, k)), whether `region` covers the polyline through them, so
    every point of it: one line test per row costs less than a point test per point. Rows of fewer
    than two points are reported as not covered, to be tested point by point."""
    rows, k = x.shape
    if k < 2 or rows == 0:
        return np.zeros(rows, bool)
    lines = shapely.linestrings(np.stack([x, y], axis=2))
    return shapely.covers(region, lines)


def _all_cover(region: BaseGeometry, a: np.ndarray, b: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Whether every robot's straight (the centre's a -> b moved `offsets` to the left) lies in `region`."""
    d = b - a
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    shift = offsets[:, None, None] * normal[None, :, :]
    lines = shapely.linestrings(np.stack([a[None] + shift, b[None] + shift], axis=2).reshape(-1, 2, 2))
    return shapely.covers(region, lines).reshape(len(offsets), -1).all(axis=0)


def sampled_where(violation, a: np.ndarray, b: np.ndarray, todo: np.ndarray) -> np.ndarray:
    """`violation` over the straights a -> b picked by `todo`, sampled FIT_DS_M apart and, where
    that finds nothing, FINE_DS_M apart (a straight can clip a reflex point between samples); 0 elsewhere.
    A straight longer than the region is across (`extent`) leaves it: only its ends are measured."""
    out = np.zeros(len(a))
    extent = getattr(violation, "extent", math.inf)
    for k in np.nonzero(todo)[0]:
        length = math.hypot(*(b[k] - a[k]))
        if length > extent:
            out[k] = violation(*segment_points(a[k:k + 1], b[k:k + 1], length)).max()
            continue
        out[k] = violation(*segment_points(a[k:k + 1], b[k:k + 1], FIT_DS_M)).max()
        if out[k] <= 1e-6:
            out[k] = violation(*segment_points(a[k:k + 1], b[k:k + 1], FINE_DS_M)).max()
    return out
