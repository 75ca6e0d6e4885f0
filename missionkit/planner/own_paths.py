"""Each robot's whole trajectory when the robots take the U-turns on paths of their own (Fig. 6b, 6c):
in formation on the passes and in the headland rounds (parallel curves, eq. 10, 13), and at every
U-turn at rest at its pass end, off at its scheduled start, along its own path, at rest at its next
pass start until the fleet sets off again together."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from missionkit.errors import InputError
from missionkit.planner.path_planning.maneuvers import OwnTurns, canonical_gap, canonical_paths, placed
from missionkit.planner.sampling import Leg, rest_to_rest
from missionkit.planner.timing import schedule
from missionkit.planner.formation import offset_trajectories
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory

TURN = SEGMENT_KINDS.index("turn")
HALF_PI = math.pi / 2


@dataclass(frozen=True)
class TurnTiming:
    """One U-turn: when the fleet stopped at the pass ends (plan time, s), how long until it sets off
    again (s), and per robot its wait before it starts its own path (s)."""

    t_s: float
    duration_s: float
    delays_s: tuple[float, ...]


def _turn_runs(virtual: Trajectory) -> list[tuple[int, int]]:
    """(first, last) sample of every run of U-turn samples."""
    turn = virtual.segment == TURN
    edges = np.diff(np.concatenate([[0], turn.astype(int), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops)]


def _slice(tr: Trajectory, a: int, b: int, shift: float) -> dict[str, np.ndarray]:
    return {"x": tr.x[a:b], "y": tr.y[a:b], "heading": tr.heading[a:b], "curvature": tr.curvature[a:b],
            "speed": tr.speed[a:b], "t": tr.t[a:b] + shift, "segment": tr.segment[a:b],
            "reverse": tr.backwards[a:b]}


def _hold(tr: Trajectory, k: int, t: float) -> dict[str, np.ndarray]:
    """One sample at rest where `tr`'s sample k is, at time t."""
    return {"x": tr.x[k:k + 1], "y": tr.y[k:k + 1], "heading": tr.heading[k:k + 1], "curvature": np.zeros(1),
            "speed": np.zeros(1), "t": np.array([t]), "segment": np.array([TURN], np.uint8),
            "reverse": np.zeros(1, bool)}


def _joined(name: str, parts: list[dict[str, np.ndarray]]) -> Trajectory:
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    rev = cat.pop("reverse").astype(bool)
    return Trajectory(name=name, reverse=rev if rev.any() else None, **cat)


def _placed(tr: Trajectory, end: tuple[float, float, float]) -> Trajectory:
    """A trajectory planned from the canonical pass end (origin, heading +y) moved to pose `end`."""
    x, y = placed(tr.x, tr.y, end)
    return dataclasses.replace(tr, x=x, y=y, heading=tr.heading + end[2] - HALF_PI)


def _canonical_trajectories(own: OwnTurns, keys: list[tuple[float, float]], robots: tuple[float, ...],
                            turn_speed: float, cruise: float, accel: float) -> dict[tuple[float, float], list[Trajectory]]:
    """Every robot's own path through the canonical U-turn of every gap in `keys`, sampled from rest
    to rest; all in one pass."""
    paths = [canonical_paths(own, key, robots) for key in keys]
    legs = [Leg("turn", pose, pieces) for each in paths for pose, pieces, _, _ in each]
    done = rest_to_rest(legs, turn_speed, cruise, accel, [chained for each in paths for _, _, chained, _ in each])
    n = len(robots)
    return {key: done[k * n:(k + 1) * n] for k, key in enumerate(keys)}


def own_path_trajectories(virtual: Trajectory, names: tuple[str, ...], offsets: np.ndarray, own: OwnTurns,
                          turn_speed: float, cruise: float, accel: float, safety_m: float,
                          offset: tuple[Trajectory, ...] | None = None
                          ) -> tuple[Trajectory, tuple[Trajectory, ...], tuple[TurnTiming, ...]]:
    """The virtual trajectory (halted at every U-turn's ends) re-timed, and every robot's trajectory:
    its parallel curve outside the U-turns, its own path (`own`) through each, started at the time
    `schedule` gives so that no two robots come closer than `safety_m`. The virtual robot's own turn
    is stretched to the fleet's turn time (a reference only). Raises InputError when no start times
    keep the robots apart in some turn. `offset`: the robots' parallel curves along `virtual`
    (`offset_trajectories`), where the caller has them already."""
    offset = offset_trajectories(virtual, names, offsets) if offset is None else offset
    vparts: list[dict] = []
    timings = []
    shift, nxt = 0.0, 0
    solved: dict[tuple[float, float], tuple[list[Trajectory], object]] = {}
    robots = tuple(float(o) for o in offsets)
    runs = []
    for a, b in _turn_runs(virtual):
        end = (float(virtual.x[a]), float(virtual.y[a]), float(virtual.heading[a]))
        runs.append((a, b, end, canonical_gap(end, (float(virtual.x[b]), float(virtual.y[b])))))
    sampled = _canonical_trajectories(own, list(dict.fromkeys(key for *_, key in runs)), robots,
                                      turn_speed, cruise, accel)
    turns = []
    for a, b, end, key in runs:
        if key not in solved:
            here = sampled[key]
            hints = tuple(reversed([timed for _, timed in solved.values() if timed is not None]))
            solved[key] = (here, schedule(here, safety_m, hints))
        canonical, plan = solved[key]
        if plan is None:
            raise InputError(f"{own.name}: in the U-turn at ({end[0]:.1f}, {end[1]:.1f}) a robot's path runs "
                             "through where another waits: no start times keep them apart")
        t0 = float(virtual.t[a]) + shift
        turns.append(_Turn(a, b, end, canonical, plan, t0, shift))
        formation_s = float(virtual.t[b] - virtual.t[a])
        stretch = plan.duration_s / formation_s if formation_s > 0 else 1.0
        vpart = _slice(virtual, nxt, b, shift)
        inside = np.arange(nxt, b) >= a
        vpart["t"] = np.where(inside, t0 + (virtual.t[nxt:b] - virtual.t[a]) * stretch, vpart["t"])
        vpart["speed"] = np.where(inside, virtual.speed[nxt:b] / stretch, vpart["speed"])
        vparts.append(vpart)
        timings.append(TurnTiming(t0, plan.duration_s, plan.delays_s))
        shift += plan.duration_s - formation_s
        nxt = b
    vparts.append(_slice(virtual, nxt, len(virtual.t), shift))
    moved = tuple(_robot_trajectory(names[k], k, tr, turns, shift) for k, tr in enumerate(offset))
    return _joined(virtual.name, vparts), moved, tuple(timings)


@dataclass(frozen=True)
class _Turn:
    """One U-turn of the route as the robots drive it: its first and past-last virtual samples, the
    pass end it starts from, every robot's canonical path and the schedule, when the fleet stopped
    (plan time) and how far the plan's clock had moved on from the virtual robot's by then."""

    a: int
    b: int
    end: tuple[float, float, float]
    canonical: list
    plan: object
    t0: float
    shift: float


def _robot_trajectory(name: str, k: int, tr: Trajectory, turns: list[_Turn], shift_end: float) -> Trajectory:
    """Robot k's whole trajectory: its parallel curve `tr` outside the U-turns (its clock moved on by
    each turn's delay), and in every turn at rest at its pass end until its start, its own path moved
    into place and at rest at its next pass start until the fleet sets off; the path's last sample is
    the next pass's first. Gathered from the sources at once, every field alike."""
    n, count = len(tr.t), len(turns)
    a = np.array([u.a for u in turns], int)
    b = np.array([u.b for u in turns], int)
    tau = np.array([u.plan.delays_s[k] for u in turns])
    dur = np.array([u.plan.duration_s for u in turns])
    t0 = np.array([u.t0 for u in turns])
    paths = [u.canonical[k] for u in turns]
    sizes = np.array([len(p.t) - 1 for p in paths], int)
    owner = np.repeat(np.arange(count), sizes)
    ex, ey, eh = (np.array([u.end[i] for u in turns]) for i in range(3))
    phi = eh - HALF_PI
    c, s = np.cos(phi)[owner], np.sin(phi)[owner]
    px = np.concatenate([p.x[1:] for p in paths]) if count else np.zeros(0)
    py = np.concatenate([p.y[1:] for p in paths]) if count else np.zeros(0)
    path = {"x": ex[owner] + c * px - s * py, "y": ey[owner] + s * px + c * py,
            "heading": np.concatenate([p.heading[1:] for p in paths]) + eh[owner] - HALF_PI if count else np.zeros(0)}
    for f in ("curvature", "speed", "segment"):
        path[f] = np.concatenate([getattr(p, f)[1:] for p in paths]) if count else np.zeros(0)
    path["reverse"] = np.concatenate([p.backwards[1:] for p in paths]) if count else np.zeros(0, bool)
    path["t"] = np.concatenate([p.t[1:] for p in paths]) + (t0 + tau)[owner] if count else np.zeros(0)
    last = np.cumsum(sizes) - 1
    finish = tau + np.array([p.t[-1] for p in paths]) if count else np.zeros(0)
    late = finish < dur - 1e-9
    wait = tau > 0
    hold = {"x": np.concatenate([tr.x[a], path["x"][last]]), "y": np.concatenate([tr.y[a], path["y"][last]]),
            "heading": np.concatenate([tr.heading[a], path["heading"][last]]), "curvature": np.zeros(2 * count),
            "speed": np.zeros(2 * count), "t": np.concatenate([t0 + tau, t0 + dur]),
            "segment": np.full(2 * count, TURN, np.uint8), "reverse": np.zeros(2 * count, bool)}
    starts = np.concatenate([[0], b + 1])
    shift = np.repeat([u.shift for u in turns] + [shift_end], np.diff(np.append(starts, n)))
    base = {"x": tr.x, "y": tr.y, "heading": tr.heading, "curvature": tr.curvature, "speed": tr.speed,
            "t": tr.t + shift, "segment": tr.segment, "reverse": tr.backwards}
    patch = np.where(late, n + len(owner) + count + np.arange(count), n + last)
    src = {f: np.concatenate([base[f], path[f], hold[f]]) for f in base}
    for f in ("x", "y", "heading", "curvature", "segment"):
        src[f][patch] = base[f][b]
    turn = np.arange(count)
    begin = np.column_stack([starts[:-1], n + len(owner) + turn, n + last - sizes + 1, n + len(owner) + count + turn])
    size = np.column_stack([a + 1 - starts[:-1], wait, sizes, late]).astype(int)
    begin, size = np.append(begin.ravel(), starts[-1]), np.append(size.ravel(), n - starts[-1])
    idx = np.repeat(begin - (np.cumsum(size) - size), size) + np.arange(int(size.sum()))
    out = {f: v[idx] for f, v in src.items()}
    rev = out.pop("reverse").astype(bool)
    return Trajectory(name=name, reverse=rev if rev.any() else None, **out)
