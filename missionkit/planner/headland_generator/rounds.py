"""Headland rounds: K bands of the fleet's working width along the field boundary (and around
every obstacle), the mainland they leave, and the ring the fleet centre follows in each band."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

MAX_ROUNDS = 12
RING_MARGIN_M = 0.01
EXTRA_ROUNDS = 3
TIE_SHARE = 1e-3


@dataclass(frozen=True, eq=False)
class Headland:
    """`rounds` bands `width_m` wide inside the field boundary; `mainland` is what lies inside them."""

    field: BaseGeometry
    width_m: float
    rounds: int
    mainland: BaseGeometry

    @property
    def depth_m(self) -> float:
        return self.rounds * self.width_m


def _mainland(field: BaseGeometry, depth: float) -> BaseGeometry:
    return field.buffer(-depth, join_style="mitre", mitre_limit=10.0) if depth > 0 else field


def headland_for(field: BaseGeometry, width_m: float, pass_ends: np.ndarray, swaths: BaseGeometry,
                 turn_radius_m: float = 0.0) -> Headland:
    """The number of rounds that works most of the field together with the passes: the rounds'
    strips (each ring swept a working width wide; rings in parts of the field narrower than the
    rounds vanish) and the passes' swaths (`swaths`) inside the mainland they leave. Too few rounds
    leave the field between the deepest pass ends (`pass_ends`, (P, 2) points of every robot) and
    the mainland unworked; too many take work from the passes and leave thin rings. Of rounds that
    work about as much (within TIE_SHARE of the field), the fewest. A ring is counted only where
    its region leaves room to turn (`turn_radius_m`): parts narrower than a turn are not driven."""
    boundary = field.boundary
    deepest = float(shapely.distance(boundary, shapely.points(pass_ends)).max(initial=0.0))
    reach = min(MAX_ROUNDS, max(1, math.ceil(deepest / width_m - 1e-9)) + EXTRA_ROUNDS)
    swept = shapely.Polygon()
    worked = []
    for k in range(1, reach + 1):
        ring = _mainland(field, (k - 0.5) * width_m + RING_MARGIN_M)
        if turn_radius_m > 0 and not ring.is_empty:
            ring = ring.buffer(-turn_radius_m).buffer(turn_radius_m)
        swept = shapely.union(swept, ring.boundary.buffer(width_m / 2, quad_segs=4))
        mainland = _mainland(field, k * width_m)
        worked.append(float(shapely.union(swept, mainland.intersection(swaths)).intersection(field).area))
    best = max(worked)
    k = 1 + next(i for i, a in enumerate(worked) if a >= best - TIE_SHARE * field.area)
    return Headland(field, width_m, k, _mainland(field, k * width_m))


def ring_regions(field: BaseGeometry, width_m: float, rounds: int) -> tuple[BaseGeometry, ...]:
    """Where the fleet centre drives round k (0 = along the boundary): the field shrunk by
    (k + 1/2) working widths of the fleet and RING_MARGIN_M, so that the outer robot of the
    outer round is not exactly on its half-width limit; its rings (outline and holes) are the
    round's lines."""
    return tuple(_mainland(field, (k + 0.5) * width_m + RING_MARGIN_M) for k in range(rounds))
