"""Each headland round's rings as closed continuous-curvature loops for the fleet centre."""
from __future__ import annotations

import numpy as np
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from missionkit.planner.clothoid import Piece
from missionkit.planner.path_planning.ring import RingInfeasible, ring_path

MIN_RING_M = 1.0
SHRINK_TRIES = 4

Loop = tuple[tuple[float, float, float], tuple[Piece, ...]]


def _rings(region: BaseGeometry):
    for part in getattr(region, "geoms", [region]):
        if part.is_empty:
            continue
        part = orient(part, sign=1.0)
        for ring in [part.exterior, *part.interiors]:
            if ring.length >= MIN_RING_M:
                yield np.asarray(ring.coords)[:-1]


def region_loops(region: BaseGeometry, clearance, kappa: float, sigma: float) -> tuple[list[Loop], int]:
    """The rings of one round's region (outline counter-clockwise, obstacles clockwise: the field on
    the left) as closed loops on which `clearance` finds every robot clear, the region shrunk where a
    corner cannot be driven inside it; and how many rings could not be driven at all."""
    extra = 0.0
    for _ in range(SHRINK_TRIES):
        shrunk = region.buffer(-extra, join_style="mitre", mitre_limit=10.0) if extra > 0 else region
        loops, skipped, worst = [], 0, 0.0
        for ring in _rings(shrunk):
            try:
                path = ring_path(ring, None, kappa, sigma, clearance)
            except RingInfeasible:
                skipped += 1
                continue
            worst = max(worst, path.max_violation_m)
            loops.append((path.start, path.pieces))
        if worst <= 0.0:
            return loops, skipped
        extra += worst + 0.05
    return [], len(list(_rings(region)))


def round_loops(regions: tuple[BaseGeometry, ...], clearance, kappa: float,
                sigma: float) -> tuple[list[list[Loop]], int]:
    """Per round, its rings as loops (see region_loops); and how many rings were left out."""
    rounds, skipped = [], 0
    for region in regions:
        loops, missing = region_loops(region, clearance, kappa, sigma)
        rounds.append(loops)
        skipped += missing
    return rounds, skipped
