"""Passes, visiting order and U-turns: the pattern of shortest time, and for every turn the
shallowest headland that keeps every robot inside the field."""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from missionkit.errors import InputError
from missionkit.planner.clothoid import chain, sample_pieces
from missionkit.planner.distance import least_signed_distance
from missionkit.planner.direction import Direction
from missionkit.planner.formation import TurnDynamics
from missionkit.planner.passes import Passes, plan_passes
from missionkit.planner.path_planning.maneuvers import OwnTurns, canonical_gap, canonical_samples
from missionkit.planner.patterns import boustrophedon, racetrack
from missionkit.planner.turns import Turn, TurnInfeasible, plan_turn, u_turn_width

CHECK_DS_M = 0.25


@dataclass(frozen=True, eq=False)
class Layout:
    """What the virtual robot drives: the passes (swath limits), their order, and each turn with the
    headland depth it takes off the two pass ends it joins."""

    passes: Passes
    pattern: str
    order: np.ndarray
    depths: np.ndarray
    turns: tuple[Turn, ...]

    @property
    def headland_m(self) -> float:
        """The deepest headland any turn needs."""
        return float(self.depths.max()) if len(self.depths) else 0.0

    @cached_property
    def driven(self) -> np.ndarray:
        """(V, 2, 2) start and end of each pass as driven, in visiting order: the swath less the
        headland of the turns on either side and what those turns cut off."""
        ends = trimmed_ends(self.passes, self.order, self.depths)
        unit = _units(ends)
        for j, turn in enumerate(self.turns):
            ends[j, 1] -= turn.cut_before * unit[j]
            ends[j + 1, 0] += turn.cut_after * unit[j + 1]
        return ends

    @cached_property
    def working_area(self) -> BaseGeometry:
        """The area worked on the passes: one strip of the fleet's width along each driven pass."""
        return shapely.union_all(strips(self.driven, self.passes.spacing_m))

    def endpoints(self, offset_m: float = 0.0) -> np.ndarray:
        """Driven passes shifted `offset_m` to the left of their driving direction."""
        unit = _units(self.driven)
        left = np.column_stack([-unit[:, 1], unit[:, 0]])
        return self.driven + offset_m * left[:, None, :]


def strips(ends: np.ndarray, width: float) -> np.ndarray:
    """Rectangles `width` wide along each segment of (V, 2, 2) `ends`, as shapely polygons."""
    unit = _units(ends)
    half = 0.5 * width * np.column_stack([-unit[:, 1], unit[:, 0]])
    corners = np.stack([ends[:, 0] + half, ends[:, 0] - half, ends[:, 1] - half, ends[:, 1] + half], axis=1)
    return shapely.polygons(corners)


def _units(ends: np.ndarray) -> np.ndarray:
    d = ends[:, 1] - ends[:, 0]
    return d / np.linalg.norm(d, axis=1)[:, None]


def trimmed_ends(passes: Passes, order: np.ndarray, depths: np.ndarray) -> np.ndarray:
    """Visit endpoints with turn j's depth taken off the end of visit j and the start of visit j+1;
    the fleet's first start and last end keep the whole swath."""
    ends = passes.endpoints(0.0, order).copy()
    unit = _units(ends)
    ends[:-1, 1] -= depths[:, None] * unit[:-1]
    ends[1:, 0] += depths[:, None] * unit[1:]
    return ends


def _turn(ends: np.ndarray, order: np.ndarray, depths: np.ndarray, j: int, dyn: TurnDynamics, mode: str) -> Turn:
    """Turn j from the end of visit j to the start of visit j+1, both trimmed by depths[j]."""
    (a0x, a0y), (a1x, a1y) = ends[j].tolist()
    (b0x, b0y), (b1x, b1y) = ends[j + 1].tolist()
    la, lb = math.hypot(a1x - a0x, a1y - a0y), math.hypot(b1x - b0x, b1y - b0y)
    uax, uay = (a1x - a0x) / la, (a1y - a0y) / la
    dj = float(depths[j])
    end = (a1x - dj * uax, a1y - dj * uay, math.atan2(uay, uax))
    start = (b0x + dj * (b1x - b0x) / lb, b0y + dj * (b1y - b0y) / lb)
    return plan_turn(end, start, int(order[j + 1] - order[j]), dyn.curvature_1_m, dyn.sharpness_1_m2, mode)


def check_lengths(passes: Passes, order: np.ndarray, depths: np.ndarray, turns: tuple[Turn, ...]) -> None:
    """Raise TurnInfeasible naming a pass that its turns' headland and cuts would use up."""
    ends = passes.endpoints(0.0, order)
    lengths = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    used = np.zeros(len(order))
    used[:-1] += depths + np.array([t.cut_before for t in turns])
    used[1:] += depths + np.array([t.cut_after for t in turns])
    short = np.flatnonzero(used > lengths - 0.01)
    if len(short):
        raise TurnInfeasible("a pass is too short for the turns at its ends", tuple(int(order[k]) for k in short))


def turns_for(passes: Passes, order: np.ndarray, depths: np.ndarray, dyn: TurnDynamics, mode: str) -> tuple[Turn, ...]:
    """The U-turn after every pass but the last, in visiting order."""
    ends = passes.endpoints(0.0, order)
    turns = tuple(_turn(ends, order, depths, j, dyn, mode) for j in range(len(order) - 1))
    check_lengths(passes, order, depths, turns)
    return turns


def turn_samples(turns: tuple[Turn, ...], ds: float) -> dict[str, np.ndarray]:
    """All turns sampled at once; `turn` gives each sample's turn index."""
    pieces, poses, owner, last = [], [], [], None
    for j, turn in enumerate(turns):
        tp = list(turn.pieces)
        if tp:
            chained = chain(tp, *turn.start)
            pieces += tp
            poses.append(chained[:-1])
            owner += [j] * len(tp)
            last = chained[-1:]
    if not pieces:
        return {"x": np.zeros(0), "y": np.zeros(0), "heading": np.zeros(0), "turn": np.zeros(0, int)}
    smp = sample_pieces(pieces, np.vstack(poses + [last]), ds)
    owner_arr = np.asarray(owner)
    return {"x": smp["x"], "y": smp["y"], "heading": smp["heading"], "turn": owner_arr[smp["piece"]]}


def _robot_points(turns: tuple[Turn, ...], offsets: np.ndarray, ds: float, rigid: bool = False,
                  own: OwnTurns | None = None, pick: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the robots at `offsets` (those at `pick`, or all) are on every sample of the turns, and
    which turn each is on: on the parallel curves (formation), `rigid`ly shifted as they were at the
    turn's start (each robot drives the turn itself: realigned during it), or on paths of their
    `own` through each turn (planned for the whole line, as a robot's path may depend on the others)."""
    if own is not None:
        return _own_points(turns, offsets, ds, own, np.arange(len(offsets)) if pick is None else pick)
    offsets = offsets if pick is None else offsets[pick]
    smp = turn_samples(turns, ds)
    h = np.array([t.start[2] for t in turns])[smp["turn"]] if rigid and len(smp["turn"]) else smp["heading"]
    nx, ny = -np.sin(h), np.cos(h)
    px = (smp["x"][None, :] + offsets[:, None] * nx[None, :]).ravel()
    py = (smp["y"][None, :] + offsets[:, None] * ny[None, :]).ravel()
    return px, py, np.tile(smp["turn"], len(offsets))


def _own_points(turns: tuple[Turn, ...], offsets: np.ndarray, ds: float, own: OwnTurns,
                pick: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples of the own paths (`own.paths` between the turn's ends) of the robots at `pick`,
    planned once per turn shape and moved into place; a part all robots drive alike is sampled
    once. Coarser than CHECK_DS_M only the robots asked for are sampled (the fit's first steps
    probe two); at CHECK_DS_M all of them at once, since the fit's last check asks for every robot."""
    used = [j for j, turn in enumerate(turns) if turn.pieces]
    if not used:
        return np.zeros(0), np.zeros(0), np.zeros(0, int)
    gaps = [canonical_gap(turns[j].start, turns[j].end[:2]) for j in used]
    shapes = {gap: i for i, gap in enumerate(dict.fromkeys(gaps))}
    robots = None if ds <= CHECK_DS_M else tuple(int(k) for k in pick)
    want = np.ones(len(pick) + 1, bool)
    if robots is None:
        want = np.zeros(len(offsets) + 1, bool)
        want[pick] = True
        want[-1] = True
    picked = []
    for x, y, owner in canonical_samples(own, tuple(shapes), tuple(float(o) for o in offsets), ds, robots):
        keep = want[owner]
        picked.append((x[keep], y[keep]))
    shape_of = [shapes[gap] for gap in gaps]
    count = np.array([len(picked[i][0]) for i in shape_of])
    cx = np.concatenate([picked[i][0] for i in shape_of])
    cy = np.concatenate([picked[i][1] for i in shape_of])
    ends = [turns[j].start for j in used]
    c = np.repeat([math.cos(e[2] - math.pi / 2) for e in ends], count)
    s = np.repeat([math.sin(e[2] - math.pi / 2) for e in ends], count)
    ex, ey = np.repeat([e[0] for e in ends], count), np.repeat([e[1] for e in ends], count)
    return ex + c * cx - s * cy, ey + s * cx + c * cy, np.repeat(used, count)


def turn_slacks(inner: BaseGeometry, turns: tuple[Turn, ...], offsets: np.ndarray, ds: float = CHECK_DS_M,
                rigid: bool = False, own: OwnTurns | None = None, pick: np.ndarray | None = None) -> np.ndarray:
    """Per turn, the smallest signed distance of the robots at `offsets` (those at `pick`, or all) to
    the boundary of `inner` (negative outside). Turns with no pieces get +inf."""
    px, py, owner = _robot_points(turns, offsets, ds, rigid, own, pick)
    return least_signed_distance(inner, px, py, owner, len(turns))


def turns_outside(inner: BaseGeometry, turns: tuple[Turn, ...], offsets: np.ndarray, ds: float = CHECK_DS_M,
                  rigid: bool = False, own: OwnTurns | None = None) -> np.ndarray:
    """Per turn, whether a robot at `offsets` leaves `inner` on some sample: turn_slacks(...) < 0,
    without measuring the distances (the fit's final check needs only the sign)."""
    px, py, owner = _robot_points(turns, offsets, ds, rigid, own)
    return _outside(inner, px, py, owner, len(turns))


def _outside(inner: BaseGeometry, x: np.ndarray, y: np.ndarray, turn: np.ndarray, count: int) -> np.ndarray:
    """Per turn (0..count-1), whether one of its points lies outside `inner` (on its boundary
    counts as outside). Each run of one turn's points is tested first as the polyline through
    them: where `inner` holds that line properly (its boundary untouched), it holds every point."""
    out = np.zeros(count, bool)
    if len(x) == 0:
        return out
    first = np.flatnonzero(np.concatenate([[True], turn[1:] != turn[:-1]]))
    size = np.diff(np.append(first, len(x)))
    run = np.repeat(np.arange(len(first)), size)
    held = np.zeros(len(first), bool)
    long = size >= 2
    if long.any():
        mine = long[run]
        line_of = np.cumsum(long) - 1
        held[long] = shapely.contains_properly(inner, shapely.linestrings(x[mine], y[mine], indices=line_of[run[mine]]))
    todo = ~held[run]
    out[turn[todo][~shapely.contains_xy(inner, x[todo], y[todo])]] = True
    return out


def pattern_orders(count: int, spacing: float, dyn: TurnDynamics, mode: str) -> dict[str, np.ndarray]:
    """Candidate visiting orders: back and forth, and racetracks whose jumps clear a half turn."""
    if count < 2:
        return {"single pass": boustrophedon(count)}
    orders = {}
    if mode in ("auto", "loop", "flat"):
        orders["back-and-forth"] = boustrophedon(count)
    if mode in ("auto", "shifted"):
        needed = math.ceil(u_turn_width(dyn.curvature_1_m, dyn.sharpness_1_m2) / spacing)
        first = 2 if mode == "auto" else max(2, needed + 1)
        for h in range(first, max(first, needed + 2) + 1):
            if 2 * h <= max(count, 4):
                orders[f"racetrack-{h}"] = racetrack(count, h)
        if not orders:
            orders[f"racetrack-{first}"] = racetrack(count, first)
    return orders


def turn_time(turns: tuple[Turn, ...], dyn: TurnDynamics, cruise: float) -> float:
    """Time in the turns: curved pieces at the turn speed, straight ones at cruise."""
    t = 0.0
    for turn in turns:
        for p in turn.pieces:
            t += p.length / (cruise if p.k0 == 0 and p.sigma == 0 else dyn.turn_speed_m_s)
    return t


def choose_pattern(passes: Passes, depth: float, dyn: TurnDynamics, mode: str, cruise: float,
                   only: str | None = None) -> tuple[str, np.ndarray, tuple[Turn, ...]]:
    """The visiting order whose turns take least time at a uniform headland `depth`, with its turns."""
    candidates = pattern_orders(passes.count, passes.spacing_m, dyn, mode)
    if only is not None and only in candidates:
        candidates = {only: candidates[only]}
    best, reasons = None, []
    for label, order in candidates.items():
        try:
            turns = turns_for(passes, order, np.full(len(order) - 1, depth), dyn, mode)
        except TurnInfeasible as e:
            reasons.append(str(e))
            continue
        t = turn_time(turns, dyn, cruise)
        if best is None or t < best[0]:
            best = (t, label, order, turns)
    if best is None:
        raise TurnInfeasible(reasons[0] if reasons else "no pattern")
    return best[1], best[2], best[3]


def _shorter(passes: Passes, order: np.ndarray, j: int) -> int:
    p, q = int(order[j]), int(order[j + 1])
    return p if passes.y1[p] - passes.y0[p] <= passes.y1[q] - passes.y0[q] else q


def _slacks(inner: BaseGeometry, cloud: tuple[np.ndarray, np.ndarray, np.ndarray], move: np.ndarray,
            active: np.ndarray, count: int, signed: bool = True) -> np.ndarray:
    """turn_slacks (signed) or turns_outside (not `signed`) of the `active` turns from their robot
    points at the reference depths (`cloud`: x, y, turn), each turn's moved by `move` (turn, 2)."""
    px, py, owner = cloud
    keep = np.zeros(count, bool)
    keep[active] = True
    sel = keep[owner]
    who = owner[sel]
    qx, qy = px[sel] + move[who, 0], py[sel] + move[who, 1]
    if not signed:
        return _outside(inner, qx, qy, who, count)[active]
    return least_signed_distance(inner, qx, qy, who, count)[active]


def fit_depths(inner: BaseGeometry, passes: Passes, order: np.ndarray, start: float, dyn: TurnDynamics,
               mode: str, offsets: np.ndarray, tolerance: float = 0.01,
               rigid: bool = False, own: OwnTurns | None = None,
               reference: tuple[Turn, ...] | None = None) -> tuple[np.ndarray, tuple[Turn, ...]]:
    """For every turn the shallowest headland (to `tolerance`) that keeps the robots inside `inner`.

    Each turn is solved on its own (its depth trims only the two pass ends it joins): secant steps
    on slack(depth), safeguarded by bisection between the deepest failing and the shallowest working
    depth, since turn shapes make the slack jump; coarse samples first, then a check at CHECK_DS_M.
    A turn whose slack does not improve with depth (it leaves the field sideways) raises
    TurnInfeasible naming its shorter pass. The steps probe the two outer robots (nearest the
    boundary wherever it is convex, and the inner and outer robot of a turn on paths of their own);
    every stage ends with a check of all of them, and turns where another robot is outside after
    the last are fitted again probing every robot. A turn's depth trims both passes it joins
    alike, so its shape does not change with the depth: it moves along the passes, and its robot
    points are sampled once and moved. `reference`: the turns at depth `start` where the caller has
    them already (`turns_for` at that depth).
    """
    n = len(order) - 1
    outer = np.unique([int(np.argmin(offsets)), int(np.argmax(offsets))])
    ends = passes.endpoints(0.0, order)
    back = -_units(ends)[:-1]
    if reference is None:
        reference = tuple(_turn(ends, order, np.full(n, float(start)), j, dyn, mode) for j in range(n))
    clouds: dict[tuple[float, tuple[int, ...]], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def cloud(ds: float, probe: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        key = (ds, tuple(int(k) for k in probe))
        if key not in clouds:
            clouds[key] = _robot_points(reference, offsets, ds, rigid, own, probe)
        return clouds[key]

    everyone = np.arange(len(offsets))
    d = np.full(n, float(start))
    bad = np.full(n, -np.inf)
    good = np.full(n, np.inf)
    slope = np.ones(n)
    last = np.full(n, np.nan)
    last_d = np.full(n, np.nan)
    active = np.arange(n)
    stages = [(1.0, outer), (CHECK_DS_M, outer)]
    for stage, (ds, probe) in enumerate(stages):
        for _ in range(40):
            if not len(active):
                break
            slack = _slacks(inner, cloud(ds, probe), back * (d - start)[:, None], active, n)
            dj = d[active]
            ok = slack >= -1e-9
            moved = np.abs(dj - last_d[active]) > 1e-6
            est = np.where(moved, (slack - last[active]) / np.where(moved, dj - last_d[active], 1.0), slope[active])
            hopeless = (~ok) & moved & (est < 0.1) & (dj > start + 1.0)
            if hopeless.any():
                drop = tuple({_shorter(passes, order, int(j)) for j in active[hopeless]})
                raise TurnInfeasible("a turn leaves the field sideways", drop)
            slope[active] = np.clip(est, 0.02, 3.0)
            last[active], last_d[active] = slack, dj
            good[active] = np.where(ok & (dj < good[active]), dj, good[active])
            bad[active] = np.where(~ok, np.maximum(bad[active], dj), bad[active])
            done = (ok & ((slack < tolerance) | (dj <= 0))) | (good[active] - bad[active] < tolerance)
            step = dj - slack / slope[active] + np.where(ok, 0.0, 0.002)
            gj, bj = good[active], bad[active]
            outside = ~((bj < step) & (step < gj))
            fallback = np.where(np.isfinite(gj), (bj + gj) / 2, dj + 2 * np.maximum(-slack, 0.05))
            d[active] = np.where(done, np.where(np.isfinite(gj), gj, dj), np.maximum(np.where(outside, fallback, step), 0.0))
            active = active[~done]
        if not np.isfinite(good).all():
            drop = tuple({_shorter(passes, order, int(j)) for j in np.flatnonzero(~np.isfinite(good))})
            raise TurnInfeasible("no headland depth keeps this turn inside the field", drop)
        d = good.copy()
        every = np.arange(n)
        active = every[_slacks(inner, cloud(CHECK_DS_M, everyone), back * (d - start)[:, None], every, n, signed=False)]
        good[active] = np.inf
        last[:] = np.nan
        if len(active) and stage == len(stages) - 1 and len(probe) < len(offsets):
            stages.append((CHECK_DS_M, everyone))
    final = tuple(_turn(ends, order, d, j, dyn, mode) for j in range(n))
    check_lengths(passes, order, d, final)
    return d, final


def side_bulges(passes: Passes, order: np.ndarray, turns: tuple[Turn, ...]) -> tuple[float, float]:
    """How far the turns at the outermost passes reach beyond them, sideways (low-x, high-x)."""
    first, last = 0, passes.count - 1
    pick = [j for j in range(len(turns)) if {int(order[j]), int(order[j + 1])} & {first, last}]
    smp = turn_samples(tuple(turns[j] for j in pick), 0.1)
    if len(smp["x"]) == 0:
        return 0.0, 0.0
    fx = passes.to_frame(np.column_stack([smp["x"], smp["y"]]))[:, 0]
    owner = np.asarray(pick)[smp["turn"]]
    touches_first = ((order[:-1] == first) | (order[1:] == first))[owner]
    touches_last = ((order[:-1] == last) | (order[1:] == last))[owner]
    low = float(np.max(passes.x[first] - fx[touches_first], initial=0.0))
    high = float(np.max(fx[touches_last] - passes.x[last], initial=0.0))
    return max(low, 0.0), max(high, 0.0)


def _side_room(margins: tuple[float, float], bulge: tuple[float, float]) -> tuple[float, float]:
    """Margins grown to the turns' sideways bulge (1 mm to spare), never shrunk."""
    grown = tuple(max(m, b + 1e-3) if b > m + 1e-6 else m for m, b in zip(margins, bulge))
    return grown  # type: ignore[return-value]


def plan_layout(field: BaseGeometry, name: str, direction: Direction, spacing: float, dyn: TurnDynamics,
                mode: str, cruise: float, offsets: np.ndarray, margin: float, depth: float | None,
                start: float, safety: float = 0.02, room: BaseGeometry | None = None, rigid: bool = False,
                own: OwnTurns | None = None) -> Layout:
    """Passes whose swaths lie in the field, the visiting order of shortest turn time, and the turn
    depths: `depth` for every turn, or (None) per turn the shallowest that keeps the robots
    `margin` inside `room` (the field itself unless the field is one cell of a larger one, whose
    neighbours the turns may cross). Room is kept at the sides for turns that bulge beyond the
    outermost passes. Depths are fitted `safety` metres deeper than needed, as the fit samples the
    turns coarsely. `rigid`: the robots drive the turns themselves, shifted (realigned during them),
    not on parallel curves; `own`: each robot drives a path of its own through every turn. Raises InputError when nothing fits."""
    room = field if room is None else room
    inner = room.buffer(-margin - 0.005)
    fit_inner = room.buffer(-margin - safety) if depth is None else inner
    lanes = fit_inner if room is field else field.buffer(-margin - (safety if depth is None else 0.005))
    shapely.prepare(inner)
    shapely.prepare(fit_inner)
    extremes = np.unique(np.array([offsets.min(), 0.0, offsets.max()]))
    margins = (0.0, 0.0)
    guess = start if depth is None else depth
    label = None
    dropped: list[float] = []
    built, error = None, None
    for _ in range(12):
        passes = plan_passes(lanes, direction, spacing, float(np.abs(offsets).max()), 2 * guess + 1.0, margins).without(dropped)
        if passes.count == 0:
            if depth is not None:
                raise InputError(f"{name}: no pass is longer than the room two headlands of {depth:.2f} m need")
            raise InputError(f"{name}: no pass of the fleet's {spacing:g} m width fits in the field")
        try:
            label, order, turns = choose_pattern(passes, guess, dyn, mode, cruise, label)
            wanted = _side_room(margins, side_bulges(passes, order, turns))
            if wanted != margins:
                margins, dropped = wanted, []
                continue
            if passes.count == 1:
                depths, turns = np.zeros(0), ()
            elif depth is None:
                depths, turns = fit_depths(fit_inner, passes, order, guess, dyn, mode,
                                           offsets if own is not None else extremes, rigid=rigid, own=own,
                                           reference=turns)
            else:
                depths = np.full(passes.count - 1, depth)
                turns = turns_for(passes, order, depths, dyn, mode)
        except TurnInfeasible as e:
            drop = list(e.drop)
            if len(drop) >= passes.count:
                drop = [min(drop, key=lambda k: passes.y1[k] - passes.y0[k])]
            if not drop or passes.count <= 1:
                raise InputError(f"{name}: {e}") from None
            dropped += [float(passes.x[k]) for k in drop]
            error = e
            continue
        wanted = _side_room(margins, side_bulges(passes, order, turns))
        if wanted != margins:
            margins, dropped = wanted, []
            continue
        built = Layout(passes, label, order, depths, turns)
        break
    if built is None:
        raise InputError(f"{name}: {error}; dropping {len(dropped)} passes did not help")
    layout = built
    turns = layout.turns
    if depth is not None and len(turns):
        worst = float(turn_slacks(inner, turns, offsets, rigid=rigid, own=own).min())
        if worst < -1e-3:
            raise InputError(
                f"{name}: with a headland of {depth:.2f} m the robots come {-worst:.2f} m closer to the field "
                f"boundary than {margin:g} m (half a working width); use headland_m: auto"
            )
    return layout


def clearance_violation(inner: BaseGeometry, x: np.ndarray, y: np.ndarray) -> float:
    """How far the worst sample lies outside `inner` (0 when all are inside). The polyline through
    the samples is tested first: where `inner` covers it, it covers every sample, and one covers
    test of a line costs a quarter of a point test per sample."""
    if len(x) >= 2 and shapely.covers(inner, shapely.linestrings(x, y)):
        return 0.0
    inside = shapely.contains_xy(inner, x, y)
    if inside.all():
        return 0.0
    return float(shapely.distance(inner, shapely.points(np.column_stack([x[~inside], y[~inside]]))).max())
