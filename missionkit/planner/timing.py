"""When each robot drives its own path through a U-turn, and how close the robots come.

Every robot waits at rest at its pass end until its start time, drives its own path (rest to rest,
within its own limits), and waits at its next pass start until the last robot is there; the fleet
then leaves side by side. Start times are chosen robot after robot (earliest first, trying a few
orders) so that every pair stays at least the safety distance apart at every instant: collision-free
by construction, where paths cross a robot waits.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from missionkit.planner.trajectory import Trajectory

GRID_S = 0.1
DELAY_STEPS = 2  # start times are multiples of DELAY_STEPS grid instants
DELAY_BATCH = 16  # candidate starts checked at once, at most (batches grow 1, 2, 4, ...: most turns take an early one)
COARSE_STEPS = 4  # every candidate start is first checked at every 4th instant of the robot's path: a robot nearer than the safety distance there rules it out
COARSE_BATCH = 16  # candidate starts checked coarsely at once, in order, as the exact checks need them (most turns take an early one)
HINT_STEPS = 2  # a turn whose paths' times differ from a timed one's by one amount, to this many grid instants, tries its start times
TOLERANCE_M = 5e-3  # the safety distance is held to 5 mm (side by side robots are exactly d apart)


@dataclass(frozen=True)
class Schedule:
    """Per robot the wait before it sets off (s), and how long the turn takes until the last robot
    is at rest at its next pass start (s)."""

    delays_s: tuple[float, ...]
    duration_s: float
    steps: tuple[int, ...] = ()


def _at(traj: Trajectory, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions at `times` (held at the path's ends)."""
    return np.interp(times, traj.t, traj.x), np.interp(times, traj.t, traj.y)


def _closest_between(rx: np.ndarray, ry: np.ndarray, per_interval: bool = False) -> np.ndarray:
    """Along the last axis, the smallest |r| between consecutive instants, r moving linearly (per
    interval, or the least of them)."""
    x0, y0 = rx[..., :-1], ry[..., :-1]
    dx, dy = rx[..., 1:] - x0, ry[..., 1:] - y0
    dd = dx * dx + dy * dy
    u = -(x0 * dx + y0 * dy)
    np.divide(u, dd, out=u, where=dd > 0)
    np.clip(u, 0.0, 1.0, out=u)
    px, py = x0 + u * dx, y0 + u * dy
    px *= px
    py *= py
    px += py
    return np.sqrt(px if per_interval else px.min(axis=-1))


def _index(i: np.ndarray, last) -> np.ndarray:
    """Grid instants held within 0..last (np.clip with integer bounds checks their type on every
    call, twice as slow on the small arrays of a timing search)."""
    return np.minimum(np.maximum(i, 0), last)


def _gridded(paths: list[Trajectory]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every path's positions every GRID_S from its start until it is at rest at its end (padded with
    the end), and how many instants each takes."""
    steps = np.array([int(np.ceil((p.t[-1] - p.t[0]) / GRID_S - 1e-9)) for p in paths])
    u = np.arange(int(steps.max()) + 1) * GRID_S
    xs = np.array([np.interp(u + p.t[0], p.t, p.x) for p in paths])
    ys = np.array([np.interp(u + p.t[0], p.t, p.y) for p in paths])
    return xs, ys, steps


def _at_rest(xs: np.ndarray, ys: np.ndarray, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For every robot `me` standing at its start (and at its end) and every other robot moving on
    its gridded path, their closest approach in every interval: before the other sets off (index 0),
    between its instants u and u + 1 (index u + 1) and once it is at rest at its end (the last), as
    `_closest_between` gives it on their positions, for all pairs at once."""
    n = len(steps)
    px = np.concatenate([xs[:, :1], xs, xs[:, -1:]], axis=1)
    py = np.concatenate([ys[:, :1], ys, ys[:, -1:]], axis=1)
    ends = np.arange(n)
    out = []
    for k in (np.zeros(n, int), steps):
        rx, ry = px[None, :, :] - xs[ends, k][:, None, None], py[None, :, :] - ys[ends, k][:, None, None]
        out.append(_closest_between(rx, ry, True))
    return out[0], out[1]


def _first_clear(me: int, fixed: list[tuple[int, int]], xs: np.ndarray, ys: np.ndarray, steps: np.ndarray,
                 safety: float, rest: tuple[np.ndarray, np.ndarray]) -> int | None:
    """The earliest start (grid instants, a multiple of DELAY_STEPS) at which robot `me` keeps `safety`
    from every robot in `fixed` (robot, start instant) at every instant (moving linearly between
    grid instants): while it waits at its start, while it drives and once at rest at its end; None if
    none does (a start once every fixed robot is at rest is as good as any later one). `rest` is
    `_at_rest` of the paths."""
    if not fixed:
        return 0
    who = np.array([k for k, _ in fixed])
    at = np.array([m for _, m in fixed])
    busy = int((at + steps[who]).max())
    last = xs.shape[1] - 1
    span = _index(np.arange(busy + 1)[None, :] - at[:, None] + 1, last + 1)
    need = safety - TOLERANCE_M
    waiting = np.minimum.accumulate(rest[0][me, who[:, None], span].min(axis=0))
    done_at = rest[1][me, who[:, None], span].min(axis=0)
    done = np.minimum.accumulate(done_at[::-1])[::-1]
    starts = np.arange(0, busy + DELAY_STEPS + 1, DELAY_STEPS)
    ok = ((starts == 0) | (waiting[_index(starts - 1, len(waiting) - 1)] >= need)) \
        & (done[_index(starts + steps[me], len(done) - 1)] >= need)
    u = np.arange(steps[me] + 1)
    mx, my = xs[me, u], ys[me, u]
    todo = starts[ok]
    coarse = len(todo) > 1 and need > 0
    uc = u[::COARSE_STEPS]

    def passes_coarse(cand: np.ndarray) -> np.ndarray:
        j = _index(uc[None, None, :] + cand[:, None, None] - at[None, :, None], last)
        dx, dy = xs[who[None, :, None], j] - mx[::COARSE_STEPS], ys[who[None, :, None], j] - my[::COARSE_STEPS]
        dx *= dx
        dy *= dy
        dx += dy
        return cand[~(dx < need * need).any(axis=(1, 2))]

    queue, seen, size = todo[:0], 0, 1
    while seen < len(todo) or len(queue):
        if len(queue) < size and seen < len(todo):
            block = todo[seen:seen + COARSE_BATCH]
            queue = np.concatenate([queue, passes_coarse(block) if coarse else block])
            seen += len(block)
            continue
        cand, queue = queue[:size], queue[size:]
        j = _index(u[None, None, :] + cand[:, None, None] - at[None, :, None], last)
        ox, oy = xs[who[None, :, None], j], ys[who[None, :, None], j]
        clear = (_closest_between(mx - ox, my - oy) >= need).all(axis=1)
        if clear.any():
            return int(cand[int(np.argmax(clear))])
        size = min(2 * size, DELAY_BATCH)
    return None


def clear(xs: np.ndarray, ys: np.ndarray, steps: np.ndarray, starts: np.ndarray, safety: float,
          only: int | None = None) -> bool:
    """Whether robots on gridded paths started at `starts` (grid instants) keep `safety` (less
    TOLERANCE_M) from each other at every instant, moving linearly between grid instants: while
    they wait at their starts, drive, and stand at their ends. `only`: the pairs of that robot alone
    (the others' pairs do not depend on its start)."""
    n = len(steps)
    k = np.arange(int((starts + steps).max()) + 2)
    idx = _index(k[None, :] - starts[:, None], steps[:, None])
    rx, ry = xs[np.arange(n)[:, None], idx], ys[np.arange(n)[:, None], idx]
    if only is None:
        i, j = np.triu_indices(n, 1)
    else:
        j = np.delete(np.arange(n), only)
        i = np.full(len(j), only)
    return bool((_closest_between(rx[i] - rx[j], ry[i] - ry[j]) >= safety - TOLERANCE_M).all())


def _sooner(xs: np.ndarray, ys: np.ndarray, steps: np.ndarray, starts: np.ndarray, safety: float) -> np.ndarray:
    """Clear start times moved earlier, robot by robot (latest first, sweeps until none moves),
    while they stay clear: only the moved robot's pairs need checking again."""
    moved = True
    while moved:
        moved = False
        for r in np.argsort(-starts, kind="stable"):
            while starts[r] >= DELAY_STEPS:
                starts[r] -= DELAY_STEPS
                if not clear(xs, ys, steps, starts, safety, only=int(r)):
                    starts[r] += DELAY_STEPS
                    break
                moved = True
    return starts


def schedule(paths: list[Trajectory], safety: float, hints: tuple["Schedule", ...] = ()) -> Schedule | None:
    """Start times for robots driving `paths` (rest to rest, each from its own t[0]) that keep every
    pair `safety` apart: robots placed one after another at their earliest clear start, in the order
    (longest path first, or the line's order) that ends soonest; None when neither works (a robot's
    path runs through where another waits). Shortest first and the line's order reversed were tried
    too and never ended a turn on F1-F6 more than 0.1 % of the field's time sooner.

    A turn whose paths take as long as those of one already timed (in `hints`), give or take one
    amount for every robot (to HINT_STEPS), or as long as its mirror image's (the robots in reverse
    order: a turn the other way), keeps that one's start times where they are clear (a mirror
    image's moved earlier while they stay so): a field's turns differ mostly by how far the next
    pass starts ahead."""
    n = len(paths)
    xs, ys, steps = _gridded(paths)
    timed = [(np.asarray(h.steps), np.rint(np.asarray(h.delays_s) / GRID_S).astype(int)) for h in hints
             if len(h.steps) == n]
    for mirror in (False, True):
        for took, starts in timed:
            took, starts = (took[::-1], starts[::-1].copy()) if mirror else (took, starts)
            if np.ptp(steps - took) <= HINT_STEPS and clear(xs, ys, steps, starts, safety):
                return _timed(paths, _sooner(xs, ys, steps, starts, safety) if mirror else starts, steps)
    near = _near(paths, safety - TOLERANCE_M)
    rest = _at_rest(xs, ys, steps)
    orders = [list(np.argsort(-steps, kind="stable")), list(range(n))]
    best: tuple[int, np.ndarray] | None = None
    for order in orders:
        if best is not None and best[0] <= steps.max():
            break
        starts = np.zeros(n, dtype=int)
        fixed: list[tuple[int, int]] = []
        for r in order:
            m = _first_clear(r, [(k, a) for k, a in fixed if near[r, k]], xs, ys, steps, safety, rest)
            if m is None or (best is not None and m + steps[r] >= best[0]):
                break
            starts[r] = m
            fixed.append((r, m))
        else:
            best = (int((starts + steps).max()), starts)
    if best is None:
        return None
    return _timed(paths, best[1], steps)


def _near(paths: list[Trajectory], gap: float) -> np.ndarray:
    """Pairs of paths whose bounding boxes come within `gap`: every pair that can come that close,
    and maybe some that cannot (whose robots then always pass the check): in U-turns nearly all
    pairs do, so measuring the paths' distances would rule out little at a real cost."""
    lo = np.array([[p.x.min(), p.y.min()] for p in paths])
    hi = np.array([[p.x.max(), p.y.max()] for p in paths])
    apart = np.maximum(np.maximum(lo[:, None, :] - hi[None, :, :], lo[None, :, :] - hi[:, None, :]), 0.0)
    near = np.hypot(apart[..., 0], apart[..., 1]) < gap
    np.fill_diagonal(near, False)
    return near


def _timed(paths: list[Trajectory], starts: np.ndarray, steps: np.ndarray) -> Schedule:
    durations = np.array([p.t[-1] - p.t[0] for p in paths])
    delays = starts * GRID_S
    return Schedule(tuple(float(v) for v in delays), float(np.max(delays + durations)),
                    tuple(int(v) for v in steps))


@dataclass(frozen=True)
class Separation:
    """The closest two robots come: distance (m), plan time (s), where (x, y midway) and which pair."""

    min_m: float
    t_s: float
    x: float
    y: float
    pair: tuple[str, str]


def separation(robots: tuple[Trajectory, ...] | list[Trajectory]) -> Separation | None:
    """The smallest distance between any two robots at the same plan time, at every instant: between
    consecutive sample times of any robot each moves linearly (as on the straights, where samples
    are sparse), and the closest approach in each such interval is exact. None for a single robot."""
    if len(robots) < 2:
        return None
    times = np.unique(np.concatenate([r.t for r in robots]))
    xs = np.array([np.interp(times, r.t, r.x) for r in robots])
    ys = np.array([np.interp(times, r.t, r.y) for r in robots])
    best = None
    for i in range(len(robots) - 1):
        rx, ry = xs[i + 1:] - xs[i], ys[i + 1:] - ys[i]
        if len(times) == 1:
            rx, ry = np.repeat(rx, 2, axis=1), np.repeat(ry, 2, axis=1)
        x0, y0, dx, dy = rx[:, :-1], ry[:, :-1], np.diff(rx, axis=1), np.diff(ry, axis=1)
        dd = dx * dx + dy * dy
        u = np.clip(-(x0 * dx + y0 * dy) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        dist = np.hypot(x0 + u * dx, y0 + u * dy)
        j, k = np.unravel_index(int(np.argmin(dist)), dist.shape)
        if best is None or dist[j, k] < best.min_m:
            o, w = i + 1 + int(j), float(u[j, k])
            at = lambda v: float(v[k] + w * (v[min(k + 1, len(v) - 1)] - v[k]))  # noqa: E731
            best = Separation(float(dist[j, k]), at(times), (at(xs[i]) + at(xs[o])) / 2, (at(ys[i]) + at(ys[o])) / 2,
                              (robots[i].name, robots[o].name))
    return best


def waiting_s(traj: Trajectory) -> float:
    """Time a robot spends at rest in place (samples that do not move while the clock runs)."""
    still = (np.hypot(np.diff(traj.x), np.diff(traj.y)) < 1e-9) & (np.diff(traj.t) > 0)
    return float(np.diff(traj.t)[still].sum()) if len(traj.t) > 1 else 0.0
