"""Headland rounds: K bands of the fleet's working width along the field boundary (and around
every obstacle), the mainland they leave, and the ring the fleet centre follows in each band."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

MAX_ROUNDS = 12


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


def headland_for(field: BaseGeometry, width_m: float, pass_ends: np.ndarray, swaths: BaseGeometry) -> Headland:
    """The fewest rounds whose mainland lies inside what the passes work: every robot's pass end
    (`pass_ends`, (P, 2) points) outside it and no part of it left between the swaths (`swaths`)."""
    boundary = field.boundary
    deepest = float(shapely.distance(boundary, shapely.points(pass_ends)).max(initial=0.0))
    k = max(1, math.ceil(deepest / width_m - 1e-9))
    while k < MAX_ROUNDS:
        mainland = _mainland(field, k * width_m)
        if mainland.is_empty or mainland.difference(swaths).area <= 1e-4 * max(mainland.area, 1.0):
            break
        k += 1
    return Headland(field, width_m, k, _mainland(field, k * width_m))


def ring_regions(field: BaseGeometry, width_m: float, rounds: int) -> tuple[BaseGeometry, ...]:
    """Where the fleet centre drives round k (0 = along the boundary): the field shrunk by
    (k + 1/2) working widths of the fleet; its rings (outline and holes) are the round's lines."""
    return tuple(_mainland(field, (k + 0.5) * width_m) for k in range(rounds))
