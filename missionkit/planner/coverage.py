"""How much the fleet covers, and how close its robots come to each other."""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
import shapely

from missionkit.planner.layout import Layout, strips


@dataclass(frozen=True)
class Coverage:
    """Fractions of the working area and of the field swept by the robots' working widths on the
    passes, and the smallest distance between two robots' centres at the same time stamp."""

    working_area: float
    field: float
    swept_m2: float
    min_separation_m: float


def swept_area(layout: Layout, offsets: np.ndarray, width_m: float):
    """Union of every robot's working width along its driven passes."""
    return shapely.union_all(np.concatenate([strips(layout.endpoints(float(o)), width_m) for o in offsets]))


def min_separation(xs: list[np.ndarray], ys: list[np.ndarray]) -> float:
    """Smallest distance between any two robots sampled at the same time stamps."""
    best = np.inf
    for i, j in combinations(range(len(xs)), 2):
        best = min(best, float(np.min(np.hypot(xs[i] - xs[j], ys[i] - ys[j]))))
    return best


def coverage(layout: Layout, field, offsets: np.ndarray, width_m: float, xs: list[np.ndarray], ys: list[np.ndarray]) -> Coverage:
    """Coverage of the working area and of the field, and the fleet's minimum separation."""
    swept = swept_area(layout, offsets, width_m)
    work = layout.working_area
    return Coverage(
        working_area=float(swept.intersection(work).area / work.area),
        field=float(swept.intersection(field).area / field.area),
        swept_m2=float(swept.area),
        min_separation_m=min_separation(xs, ys) if len(xs) > 1 else float("inf"),
    )
