"""The mainland as legs: each pass with the points where a robot enters or leaves the mainland
marked on it, and the U-turns between passes."""
from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from missionkit.planner.layout import Layout
from missionkit.planner.sampling import Leg, straight_leg


def work_marks(layout: Layout, offsets: np.ndarray, mainland: BaseGeometry) -> list[tuple[float, ...]]:
    """Per driven pass, the distances from its start at which a robot (at one of `offsets`) crosses
    the mainland boundary: where that robot starts or stops working; (0, length) for a pass that
    lies wholly in the mainland (a cell's pass that ends at its neighbours)."""
    ends = layout.driven
    unit = (ends[:, 1] - ends[:, 0]) / np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)[:, None]
    left = np.column_stack([-unit[:, 1], unit[:, 0]])
    marks: list[list[float]] = [[] for _ in range(len(ends))]
    if mainland.is_empty:
        return [()] * len(ends)
    a = ends[None, :, 0] + offsets[:, None, None] * left[None]
    b = ends[None, :, 1] + offsets[:, None, None] * left[None]
    lines = shapely.linestrings(np.stack([a, b], axis=2).reshape(-1, 2, 2))
    hits = shapely.intersection(lines, mainland.boundary)
    pts, owner = shapely.get_coordinates(hits, return_index=True)
    passes = owner % len(ends)
    s = np.einsum("ij,ij->i", pts - a.reshape(-1, 2)[owner], unit[passes])
    for j, v in zip(passes, s):
        marks[int(j)].append(float(v))
    middle = (ends[:, 0] + ends[:, 1]) / 2
    inside = shapely.contains_xy(mainland, middle[:, 0], middle[:, 1])
    for j in np.flatnonzero(inside):
        if not marks[j]:
            marks[j] = [0.0, float(np.hypot(*(ends[j, 1] - ends[j, 0])))]
    return [tuple(sorted(m)) for m in marks]


def mainland_legs(layout: Layout, marks: list[tuple[float, ...]]) -> list[Leg]:
    """Passes and U-turns in visiting order; the first pass starts where the first robot enters the
    mainland and the last ends where the last robot leaves it (the headland is worked after);
    passes before the first and after the last that reach no mainland are left out."""
    legs: list[Leg] = []
    working = [j for j, m in enumerate(marks) if m]
    first, last = (working[0], working[-1]) if working else (0, len(marks) - 1)
    for j, (a, b) in enumerate(layout.driven):
        if j < first or j > last:
            continue
        m = marks[j]
        length = float(np.hypot(*(b - a)))
        unit = (b - a) / length
        lo = m[0] if (j == first and m) else 0.0
        hi = m[-1] if (j == last and m) else length
        a, b = a + lo * unit, a + hi * unit
        legs.append(straight_leg("pass", a, b, tuple(v - lo for v in m if lo < v < hi)))
        if j < last and layout.turns[j].pieces:
            turn = layout.turns[j]
            legs.append(Leg("turn", turn.start, turn.pieces))
    return legs
