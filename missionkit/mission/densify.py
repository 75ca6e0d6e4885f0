"""Planned curve -> waypoints: as few as a chord tolerance allows, turn vertices pushed outward by
their local sagitta so that chord midpoints touch the curve (how Rover tracks a curve best)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from missionkit.planner.trajectory import Trajectory

SHORT_STRAIGHT_TOLERANCES = 10.0


@dataclass(frozen=True, eq=False)
class Waypoints:
    """Waypoints of one robot: positions (metric CRS), the trajectory sample each stands for, how
    far each was pushed off the curve, and the economy figures."""

    xy: np.ndarray
    sample: np.ndarray
    push_m: np.ndarray
    lower_bound: int
    tolerance_m: float

    @property
    def count(self) -> int:
        return len(self.sample)


def chord_budget(curvature: np.ndarray, tol: float) -> np.ndarray:
    """Longest arc whose chord, its ends pushed out by the sagitta, stays within tol of an arc of
    this curvature: 2R·acos(1 − tol/R), about sqrt(8·R·tol) (inf on straights)."""
    k = np.abs(curvature)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 1.0 / k
        arc = 2 * r * np.arccos(np.clip(1 - tol / r, -1.0, 1.0))
    return np.where(k > 1e-12, arc, np.inf)


def sagitta(chord: np.ndarray, curvature: np.ndarray) -> np.ndarray:
    """Height of an arc of this curvature over a chord of this length."""
    k = np.abs(curvature)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 1.0 / k
        s = r - np.sqrt(np.maximum(r * r - chord * chord / 4, 0.0))
    return np.where(k > 1e-12, s, 0.0)


def _arc_length(traj: Trajectory) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(traj.x), np.diff(traj.y)))])


def densify(traj: Trajectory, tol: float, keep: np.ndarray | None = None, safety: float = 0.92) -> Waypoints:
    """Waypoints at samples of `traj` such that the polyline stays within `tol` of the curve.

    Straight runs keep their two ends (and the samples in `keep`, e.g. where a speed change must
    be commanded); curved runs are cut into chords no longer than `safety` times the chord budget
    of the sharpest curvature they span, then each chord that still strays is halved.
    """
    s = _arc_length(traj)
    curved = _with_short_straights(np.abs(traj.curvature) > 1e-12, s, SHORT_STRAIGHT_TOLERANCES * tol)
    density = 1.0 / chord_budget(traj.curvature, tol)
    u = np.concatenate([[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(s))])
    edges = np.flatnonzero(np.diff(curved.astype(np.int8)) != 0)
    boundary = np.where(curved[edges], edges + 1, edges)
    marks = np.zeros(len(s), dtype=bool)
    marks[[0, -1]] = True
    marks[boundary] = True
    lower = _lower_bound(u, boundary, len(s))
    if keep is not None:
        marks[keep] = True
    marks[_run_divisions(u, np.flatnonzero(marks), curved, safety)] = True
    idx = _without_short_legs(s, np.flatnonzero(marks), tol)
    for _ in range(30):
        bad = _straying_chords(traj, s, idx, tol)
        if not len(bad):
            break
        mid = (idx[bad] + idx[bad + 1]) // 2
        mid = mid[(mid > idx[bad]) & (mid < idx[bad + 1])]
        if not len(mid):
            break
        idx = np.union1d(idx, mid)
    xy, push = _pushed(traj, s, idx)
    return Waypoints(xy, idx, push, lower, tol)


def _without_short_legs(s: np.ndarray, idx: np.ndarray, shortest: float) -> np.ndarray:
    """Waypoint samples less those that end a leg shorter than `shortest` (both ends of the path
    stay): a tiny corner between two straights is then one vertex, not two a few centimetres apart."""
    keep = np.ones(len(idx), dtype=bool)
    last = s[idx[0]]
    for j in range(1, len(idx) - 1):
        if s[idx[j]] - last < shortest:
            keep[j] = False
        else:
            last = s[idx[j]]
    if len(idx) > 2 and s[idx[-1]] - last < shortest:
        prev = np.flatnonzero(keep[:-1])[-1]
        keep[prev] = prev == 0
    return idx[keep]


def _with_short_straights(curved: np.ndarray, s: np.ndarray, shortest: float) -> np.ndarray:
    """Curved samples, and those of straights between two curves shorter than `shortest`: such a
    straight (between two corners of a headland round, say) is drawn as part of the curve around it,
    with no waypoint of its own at either end."""
    edges = np.flatnonzero(np.diff(curved.astype(np.int8)) != 0) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(curved)]])
    out = curved.copy()
    for a, b in zip(starts, ends):
        if not curved[a] and a > 0 and b < len(curved) and s[b] - s[a - 1] < shortest:
            out[a:b] = True
    return out


def _run_divisions(u: np.ndarray, cuts: np.ndarray, curved: np.ndarray, safety: float) -> np.ndarray:
    """Samples that cut every curved stretch between consecutive `cuts` into equal shares of chord
    budget, each at most `safety` of a budget: no short leftover chord at either end."""
    a, b = cuts[:-1], cuts[1:]
    span = u[b] - u[a]
    pieces = np.where(curved[np.minimum(a + 1, len(u) - 1)], np.maximum(np.ceil(span / safety - 1e-9), 1), 1).astype(int)
    owner = np.repeat(np.arange(len(a)), pieces - 1)
    k = np.arange(len(owner)) - np.repeat(np.cumsum(pieces - 1) - (pieces - 1), pieces - 1) + 1
    targets = u[a][owner] + span[owner] * k / pieces[owner]
    return np.searchsorted(u, targets, side="right") - 1


def _lower_bound(u: np.ndarray, boundary: np.ndarray, n: int) -> int:
    """Fewest waypoints any polyline within the tolerance needs: one chord per straight run, and
    over each curved run at least the integral of 1/chord budget (rounded up)."""
    cuts = np.unique(np.concatenate([[0, n - 1], boundary]))
    spans = np.diff(u[cuts])
    return int(np.sum(np.maximum(np.ceil(spans - 1e-9), 1))) + 1


def _pushed(traj: Trajectory, s: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices moved outward (away from the centre of curvature) by the mean of their two chords'
    sagittas, measured on the curve, so that the chords' midpoints lie on the curve. Vertices on
    straights (curvature 0) stay where they are."""
    curve = np.column_stack([traj.x, traj.y])
    sag = polyline_deviation(curve, idx, curve[idx])
    push = 0.5 * (np.concatenate([[0.0], sag]) + np.concatenate([sag, [0.0]]))
    c = traj.curvature[idx]
    push = np.where(np.abs(c) > 1e-12, push, 0.0)
    push[[0, -1]] = 0.0
    h = traj.heading[idx]
    outward = -np.sign(c)[:, None] * np.column_stack([-np.sin(h), np.cos(h)])
    return curve[idx] + push[:, None] * outward, push


def _straying_chords(traj: Trajectory, s: np.ndarray, idx: np.ndarray, tol: float) -> np.ndarray:
    """Indices j of chords idx[j] -> idx[j+1] whose polyline strays more than tol from the curve."""
    xy, push = _pushed(traj, s, idx)
    dev = polyline_deviation(np.column_stack([traj.x, traj.y]), idx, xy)
    return np.flatnonzero((dev > tol) | (np.maximum(push[:-1], push[1:]) > tol))


def polyline_deviation(curve: np.ndarray, idx: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Per chord, the largest distance from the curve samples it spans to the chord's segment."""
    n = len(idx) - 1
    owner = np.searchsorted(idx, np.arange(idx[0], idx[-1] + 1), side="right") - 1
    owner = np.minimum(owner, n - 1)
    pts = curve[idx[0] : idx[-1] + 1]
    a, b = vertices[owner], vertices[owner + 1]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", pts - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18), 0.0, 1.0)
    d = np.hypot(*(pts - (a + t[:, None] * ab)).T)
    dev = np.zeros(n)
    np.maximum.at(dev, owner, d)
    return dev
