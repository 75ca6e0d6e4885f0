"""The fleet's driving direction by brute force over rotations (paper §II-E, Fig. 7)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from shapely.geometry.base import BaseGeometry

from missionkit.planner.scanlines import intervals, longest_interval, pass_positions, ring_edges, rotate

_CHUNK_CELLS = 2_000_000


@dataclass(frozen=True)
class Direction:
    """A rotation that puts the driving direction along +y, and how well the field suits it.

    rotation_deg: turning the metric field counter-clockwise by this about `origin` aligns the passes
    with y; the passes then run along grid azimuth `grid_azimuth_deg` (clockwise from grid north).
    """

    rotation_deg: float
    grid_azimuth_deg: float
    origin: tuple[float, float]
    rect_area_m2: float
    continuous: bool
    discontinuous_passes: int
    lost_length_m: float
    qualifying_rotations: int


@dataclass(frozen=True)
class RotationScores:
    """Per-rotation figures of the brute-force search, one entry per candidate angle."""

    angles_deg: np.ndarray
    rect_area_m2: np.ndarray
    long_side_y: np.ndarray
    discontinuous_passes: np.ndarray
    lost_length_m: np.ndarray


def score_rotations(
    field: BaseGeometry,
    work: BaseGeometry,
    spacing: float,
    tolerance: float,
    angles_deg: np.ndarray,
    origin: tuple[float, float],
    long_only: bool = False,
) -> RotationScores:
    """Bounding rectangle of the field and continuity of the working area along y, per rotation.

    A pass line counts as discontinuous when, besides the interval kept, it meets the working area
    in another interval longer than `tolerance`: slivers cut off by kinks of the outline do not count.
    Holes (obstacles) are left out of the continuity test. `long_only`: continuity only of the
    rotations with the long side along y (the only ones the search takes); the others get -1
    discontinuous passes and no lost length (NaN).
    """
    o = np.asarray(origin)
    theta = np.radians(angles_deg)
    outline = rotate(np.asarray(field.exterior.coords) - o, theta)
    width = np.ptp(outline[..., 0], axis=1)
    height = np.ptp(outline[..., 1], axis=1)
    long_y = height >= width
    edges = ring_edges(work, holes=False) - o
    disc = np.where(long_y | (not long_only), 0, -1)
    lost = np.where(long_y | (not long_only), 0.0, np.nan)
    idx = np.arange(len(theta))
    if len(idx) and len(edges):
        verts = edges[:, 0, :]
        lines_max = int(np.ceil(np.hypot(*np.ptp(verts, axis=0)) / spacing)) + 1
        chunk = max(1, _CHUNK_CELLS // max(1, lines_max * len(edges)))
        for i in range(0, len(idx), chunk):
            sel = idx[i : i + chunk]
            rot_edges = rotate(edges, theta[sel])
            xv = rot_edges[:, :, 0, 0]
            xs = pass_positions(xv.min(axis=1), xv.max(axis=1), spacing)
            scored = long_y[sel] if long_only else np.ones(len(sel), bool)
            if not scored.any():
                continue
            starts, ends = intervals(rot_edges[scored], xs[scored])
            _, _, second, lost_len = longest_interval(starts, ends)
            disc[sel[scored]] = (second > tolerance).sum(axis=1)
            lost[sel[scored]] = lost_len.sum(axis=1)
    return RotationScores(np.asarray(angles_deg, float), width * height, long_y, disc, lost)


def search_direction(
    field: BaseGeometry,
    work: BaseGeometry,
    spacing: float,
    tolerance: float | None = None,
    step_deg: float = 1.0,
) -> Direction:
    """Pick the rotation (1°..360° by step_deg) with the long side along y, no discontinuity along y
    and the smallest bounding rectangle; with none continuous, the one that loses least pass length.

    `field` gives the bounding rectangle (as the paper), `work` (the area inside the headland, what the
    robots drive) the continuity test; `tolerance` defaults to the pass spacing. Rotations half a
    turn apart cross the field on the same lines: each pair is scored once, and of equals the first
    is taken.
    """
    tol = spacing if tolerance is None else tolerance
    angles = np.arange(step_deg, 360.0 + step_deg / 2, step_deg)
    c = field.centroid
    origin = (float(c.x), float(c.y))
    half = angles[: len(angles) // 2]
    if len(angles) % 2 == 0 and np.allclose(angles[len(half):], half + 180.0):
        h = score_rotations(field, work, spacing, tol, half, origin, long_only=True)
        sc = RotationScores(angles, *(np.tile(v, 2) for v in (h.rect_area_m2, h.long_side_y, h.discontinuous_passes,
                                                             h.lost_length_m)))
    else:
        sc = score_rotations(field, work, spacing, tol, angles, origin, long_only=True)
    ok = sc.long_side_y & (sc.discontinuous_passes == 0)
    area = np.round(sc.rect_area_m2 / sc.rect_area_m2.max(), 9)
    if ok.any():
        cand = np.flatnonzero(ok)
        best = cand[np.lexsort((sc.lost_length_m[cand], area[cand]))[0]]
    else:
        cand = np.flatnonzero(sc.long_side_y)
        best = cand[np.lexsort((area[cand], np.round(sc.lost_length_m[cand], 6)))[0]]
    angle = float(sc.angles_deg[best])
    return Direction(
        rotation_deg=angle,
        grid_azimuth_deg=angle % 180.0,
        origin=origin,
        rect_area_m2=float(sc.rect_area_m2[best]),
        continuous=bool(ok[best]),
        discontinuous_passes=int(sc.discontinuous_passes[best]),
        lost_length_m=float(sc.lost_length_m[best]),
        qualifying_rotations=int(ok.sum()),
    )
