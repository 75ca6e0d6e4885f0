"""What the fleet works: every robot's working width along its worked segments (passes and headland
rounds), the share of the field covered, the area worked more than once, and how close robots come."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from itertools import combinations

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from missionkit.planner.timing import separation
from missionkit.planner.trajectory import SEGMENT_KINDS, WORKED_KINDS, Trajectory

_WORKED = np.array([SEGMENT_KINDS.index(k) for k in WORKED_KINDS])
SPLIT_RUNS = 64  # worked runs from which their union is taken in two groups at once
OVERLAP_M = 1e-6  # swaths reach this much past half the working width: neighbours overlap, never nearly touch
STRAIGHT_M = 1e-9  # samples this close to the line through their neighbours add nothing to a swath


@dataclass(frozen=True)
class Coverage:
    """Shares of the field worked at least once and more than once (overlap: the worked areas'
    sum less their union, so ground worked three times counts twice), and the fleet's closest
    approach between two robots at the same time stamp."""

    field: float
    overlap: float
    worked_m2: float
    overlap_m2: float
    by_kind_m2: dict[str, float]
    min_separation_m: float | None


def worked_runs(traj: Trajectory) -> list[tuple[str, np.ndarray]]:
    """Maximal runs of samples whose intervals are of one worked kind, as (kind, (k, 2) points)."""
    points, run, kinds = _runs([traj])
    cut = np.searchsorted(run, np.arange(len(kinds) + 1))
    return [(SEGMENT_KINDS[int(k)], points[cut[i]:cut[i + 1]]) for i, k in enumerate(kinds)]


def _runs(trajs: list[Trajectory]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every robot's maximal runs of samples whose intervals are of one worked kind, all at once:
    their points (k, 2), each point's run (ascending; a run's last point is the next interval's
    first, so neighbouring runs repeat it), and each run's kind (SEGMENT_KINDS index)."""
    if not trajs:
        return np.zeros((0, 2)), np.zeros(0, int), np.zeros(0, int)
    seg = np.concatenate([np.append(t.segment[:-1], 255) for t in trajs]).astype(int)
    xy = np.column_stack([np.concatenate([t.x for t in trajs]), np.concatenate([t.y for t in trajs])])
    worked = np.isin(seg, _WORKED)
    code = np.where(worked, seg, 255)
    change = np.flatnonzero(np.diff(np.concatenate([[-1], code])) != 0)
    first = change[worked[change]]
    stop = np.append(change, len(seg))[np.searchsorted(change, first, side="right")]
    size = stop - first + 1
    run = np.repeat(np.arange(len(first)), size)
    at = np.arange(len(run)) - np.repeat(np.cumsum(size) - size, size) + np.repeat(first, size)
    return xy[at], run, seg[first]


def same_work(a: list[Trajectory] | tuple[Trajectory, ...], b: list[Trajectory] | tuple[Trajectory, ...]) -> bool:
    """Whether two sets of trajectories work the same: the same worked runs, point for point, so
    their `coverage` of any field is the same."""
    return all(np.array_equal(u, v) for u, v in zip(_runs(list(a)), _runs(list(b))))


def _buffered(points: np.ndarray, run: np.ndarray, width_m: float) -> np.ndarray:
    """Each worked run (its `points`, `run` ascending from 0) buffered by half the working width (and
    OVERLAP_M), square-ended. Side by side, neighbours' swath edges would otherwise lie within
    rounding of each other, which sends GEOS's union to its slow robust fallback (4-5x slower); the
    areas grow by 1e-6 m² per metre of edge. Samples in line with their neighbours (STRAIGHT_M) are
    dropped first: a straight pass's swath is then one rectangle, which GEOS buffers and unites
    faster than its sampled outline."""
    lines = shapely.simplify(shapely.linestrings(points, indices=run), STRAIGHT_M, preserve_topology=False)
    return shapely.buffer(lines, width_m / 2 + OVERLAP_M, cap_style="flat", quad_segs=2)


def _groups(points: np.ndarray, run: np.ndarray, kinds: np.ndarray) -> list[np.ndarray]:
    """The runs (indices) in two groups to unite apart: by kind where there are two (a headland
    round's swath spans the field, and a cascaded union that mixes it with the passes' short strips
    merges it again at every level: 1.1-1.8x slower on F1-F6), else by x (west and east halves)
    where there are enough runs to share out."""
    present = np.unique(kinds)
    if len(present) == 2:
        return [np.flatnonzero(kinds == k) for k in present]
    if len(kinds) < SPLIT_RUNS:
        return [np.arange(len(kinds))]
    mean_x = np.bincount(run, points[:, 0]) / np.bincount(run)
    order = np.argsort(mean_x, kind="stable")
    return [order[: len(order) // 2], order[len(order) // 2:]]


def _worked(points: np.ndarray, run: np.ndarray, kinds: np.ndarray, width_m: float,
            split: bool = True) -> tuple[np.ndarray, BaseGeometry]:
    """The runs' swaths and their union, taken in two `_groups` (at once where there are SPLIT_RUNS
    or more runs and `split`: GEOS lets go of Python's lock, so a second core shortens the wait)."""
    groups = [g for g in _groups(points, run, kinds) if len(g)]

    def work(group: np.ndarray) -> tuple[np.ndarray, BaseGeometry]:
        keep = np.zeros(len(kinds), bool)
        keep[group] = True
        mine = keep[run]
        renumber = np.cumsum(keep) - 1
        geoms = _buffered(points[mine], renumber[run[mine]], width_m)
        return geoms, shapely.union_all(geoms)

    if len(groups) == 1:
        return work(groups[0])
    if len(kinds) < SPLIT_RUNS or not split:
        done = [work(g) for g in groups]
    else:
        with ThreadPoolExecutor(max_workers=1) as pool:
            first = pool.submit(work, groups[0])
            second = work(groups[1])
            done = [first.result(), second]
    geoms = np.empty(len(kinds), dtype=object)
    for g, (part, _) in zip(groups, done):
        geoms[np.sort(g)] = part
    return geoms, shapely.union_all([u for _, u in done])


def min_separation(trajs: list[Trajectory]) -> float:
    """Smallest distance between any two robots at the same instant: on their common time stamps, or
    (robots that wait on their own in the U-turns) on every sample time of either robot of a pair."""
    t = trajs[0].t
    if not all(np.array_equal(r.t, t) for r in trajs[1:]):
        found = separation(trajs)
        return found.min_m if found is not None else float("inf")
    best = np.inf
    for i, j in combinations(range(len(trajs)), 2):
        best = min(best, float(np.min(np.hypot(trajs[i].x - trajs[j].x, trajs[i].y - trajs[j].y))))
    return best


def coverage(field: BaseGeometry, trajs: list[Trajectory], width_m: float, apart: bool = True,
             split: bool = True) -> Coverage:
    """Coverage of the field by the worked segments of every robot, and the overlap; and how close
    the robots come (`apart`; None when not asked for). `split`: the swaths' union may take a second
    thread (the caller's own thread being free to wait)."""
    points, run, kinds = _runs(trajs)
    geoms, union = _worked(points, run, kinds, width_m, split) if len(kinds) else (np.zeros(0, object), shapely.Polygon())
    areas = shapely.area(geoms) if len(geoms) else np.zeros(0)
    out = np.zeros(len(geoms), bool)
    if len(geoms):
        shapely.prepare(field)
        out = ~shapely.contains(field, geoms)
        areas[out] = shapely.area(shapely.intersection(geoms[out], field))
    if out.any():
        union = shapely.intersection(union, field)
    total = float(areas.sum())
    by_kind: dict[str, float] = {}
    for kind, a in zip(kinds.tolist(), areas.tolist()):
        by_kind[SEGMENT_KINDS[kind]] = by_kind.get(SEGMENT_KINDS[kind], 0.0) + a
    area = float(field.area)
    return Coverage(
        field=float(union.area / area),
        overlap=float((total - union.area) / area),
        worked_m2=float(union.area),
        overlap_m2=float(total - union.area),
        by_kind_m2=by_kind,
        min_separation_m=(min_separation(trajs) if len(trajs) > 1 else float("inf")) if apart else None,
    )
