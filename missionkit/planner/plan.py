"""plan(field, fleet) -> FleetPlan: the whole planning pipeline as one pure function."""
from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass

import numpy as np
from pyproj import Geod
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient
from shapely.ops import polylabel
from shapely.geometry.base import BaseGeometry

from missionkit.constraints import VirtualRobot, virtual_robot
from missionkit.errors import InputError
from missionkit.field import Field
from missionkit.fleet import Fleet
from missionkit.planner.direction import Direction, search_direction
from missionkit.planner.formation import (RobotCheck, TurnDynamics, check_robot, label_work, offset_trajectories,
                                          own_turn_dynamics, realigned_trajectories, turn_dynamics)
from missionkit.planner.headland_generator import Headland, headland_for, ring_regions, sweeps
from missionkit.planner.headland_generator.rounds import EXTRA_ROUNDS, MAX_ROUNDS, own_copy
from missionkit.planner.headland_generator.paths import round_loops
from missionkit.planner.clothoid import Piece
from missionkit.planner.coverage import Coverage, coverage, same_work
from missionkit.planner.decomposition import cut_at_steps, decompose, monotone_cells
from missionkit.planner.path_planning.maneuvers import OWN_PATH_MANEUVERS, OwnTurns
from missionkit.planner.path_planning.ring import ring_path
from missionkit.planner.own_paths import TurnTiming, own_path_trajectories
from missionkit.planner.route_planning.transit import order_cells, transit
from missionkit.planner.headland import direction_area, headland_estimate
from missionkit.planner.layout import Layout, clearance_violation, plan_layout
from missionkit.planner.passes import Passes
from missionkit.planner.route_planning import mainland_legs, work_marks
from missionkit.planner.clearance import fleet_clearance
from missionkit.planner.route_planning.headland import headland_legs
from missionkit.planner.path_planning.fishtail import with_fishtails
from missionkit.planner.speed import ramp_length
from missionkit.planner.sampling import RAMP_DS_M, Leg, reversed_legs, route_trajectory
from missionkit.planner.trajectory import SEGMENT_KINDS, Trajectory

_GEOD = Geod(ellps="WGS84")
SHARED_REACH = 0.5  # how far (in fleet widths) a cell's passes reach into its neighbours: no gap between them
GOOD_COVER = 0.98  # a way that covers this share of the field (within MAX_TWICE) ends the search
MAX_TWICE = 0.05  # share of the field a way may work twice and still be chosen for what it covers
TRANSIT_TRIES = 1  # transits tried per pair of cells at most, when backtracking
STRIP_REACH = 1.0  # the same for strips along one direction, whose pass grids do not line up
FISHTAIL_AUTO_SHARE = 0.25  # corners: auto makes a fishtail where it works this many fleet widths squared more
FISHTAIL_MIN_GAIN_M2 = 0.5  # corners: fishtail makes one wherever it works this much more
SWEEP_GUESS = 3.0  # pass ends lie up to this many headland estimates deep (0.7-3.1 on F1-F6): sweeps worked out ahead
RING_MARGIN_M = 2e-3  # headland rounds keep this far inside: a ring is checked every 0.25 m and bulges between samples


@dataclass(frozen=True, eq=False)
class CellPlan:
    """One cell of the field: its outline, driving direction, passes and U-turns (None when the cell
    is worked in headland rounds alone), its headland and the legs that work it, in driving order."""

    polygon: Polygon
    direction: Direction
    layout: Layout | None
    headland: Headland
    legs: tuple[Leg, ...]
    notes: tuple[str, ...]

    @property
    def start(self) -> tuple[float, float, float]:
        return self.legs[0].start

    @property
    def end(self) -> tuple[float, float, float]:
        return self.legs[-1].end


@dataclass(frozen=True, eq=False)
class FleetPlan:
    """Everything planned for one field and one fleet: the cells, the virtual robot's trajectory
    through all of them and each robot's. `layout`, `headland` and `direction` are the main cell's
    (the one with most passes)."""

    field: Field
    fleet: Fleet
    robot: VirtualRobot
    dynamics: TurnDynamics
    headland_m: float
    headland_auto: bool
    direction: Direction
    azimuth_deg: float
    cells: tuple[CellPlan, ...]
    transits_m: tuple[float, ...]
    legs: tuple[Leg, ...]
    virtual: Trajectory
    robots: tuple[Trajectory, ...]
    checks: tuple[RobotCheck, ...]
    warnings: tuple[str, ...]
    turn_timings: tuple[TurnTiming, ...] = ()

    @property
    def main_cell(self) -> CellPlan:
        return max(self.cells, key=lambda c: (c.layout.passes.count if c.layout else -1, c.polygon.area))

    @property
    def layout(self) -> Layout | None:
        return self.main_cell.layout

    @property
    def headland(self) -> Headland:
        return self.main_cell.headland

    @property
    def mainland(self) -> BaseGeometry:
        """Where the passes work: every cell's field inside its headland rounds."""
        return shapely.union_all([c.headland.mainland for c in self.cells])

    @property
    def working_area(self) -> BaseGeometry:
        """The area the passes sweep: one strip of the fleet's width along each driven pass."""
        return shapely.union_all([c.layout.working_area for c in self.cells if c.layout is not None])

    @property
    def passes(self) -> Passes | None:
        return self.layout.passes if self.layout is not None else None

    @property
    def pass_count(self) -> int:
        return sum(c.layout.passes.count for c in self.cells if c.layout is not None)

    @property
    def headland_rounds(self) -> int:
        return max(c.headland.rounds for c in self.cells)

    @property
    def turn_counts(self) -> dict[str, int]:
        counts = Counter(t.kind for c in self.cells if c.layout is not None for t in c.layout.turns)
        return {k: counts.get(k, 0) for k in ("loop", "flat", "shifted")}


def true_azimuth(field: Field, direction: Direction) -> float:
    """The driving direction as a geodesic azimuth clockwise from true north, in [0, 180)."""
    a = np.radians(direction.rotation_deg)
    ox, oy = direction.origin
    lon, lat = field.to_wgs84(np.array([ox, ox + 100 * np.sin(a)]), np.array([oy, oy + 100 * np.cos(a)]))
    az, _, _ = _GEOD.inv(lon[0], lat[0], lon[1], lat[1])
    return float(az % 180.0)


PLANNED_MANEUVERS = ("formation", "realign-during", "realign-before", "independent")


def uturn_dynamics(fleet: Fleet, dyn: TurnDynamics) -> tuple[TurnDynamics, bool, OwnTurns | None]:
    """How the fleet takes its U-turns: as one (formation), each robot driving the same turn itself
    within its own limits, shifted (realigned during it, Fig. 6a: `rigid`), or each on a path of its
    `own` (realigned before it, Fig. 6b; independently, Fig. 6c)."""
    if fleet.plan.maneuver == "formation":
        return dyn, False, None
    udyn = own_turn_dynamics(fleet, dyn.turn_speed_m_s)
    if fleet.plan.maneuver in OWN_PATH_MANEUVERS:
        return udyn, False, OwnTurns(fleet.plan.maneuver, udyn.curvature_1_m, udyn.sharpness_1_m2, fleet.plan.turn)
    return udyn, True, None


@contextmanager
def _sweeps_ahead(area: BaseGeometry, spacing: float, dyn: TurnDynamics, first: float,
                  wanted: bool) -> Iterator[Future | None]:
    """The area's headland `sweeps` worked out on a second thread while the passes are planned (they
    do not depend on them; GEOS lets go of Python's lock), on a copy of the area: shapes are not
    shared between threads. Rounds as deep as pass ends usually lie (SWEEP_GUESS headland
    estimates) and then EXTRA_ROUNDS; `headland_for` adds any it needs beyond. None when not `wanted`."""
    if not wanted:
        yield None
        return
    rounds = min(MAX_ROUNDS, math.ceil(SWEEP_GUESS * first / spacing - 1e-9) + EXTRA_ROUNDS)
    with ThreadPoolExecutor(max_workers=1) as pool:
        yield pool.submit(sweeps, own_copy(area), spacing, 1 / dyn.curvature_1_m, rounds)


@contextmanager
def _coverage_ahead(field: BaseGeometry, robots: tuple[Trajectory, ...], width_m: float,
                    wanted: bool) -> Iterator[Future | None]:
    """The robots' `coverage` of the field worked out on a second thread while the main one checks
    their clearance and limits (the coverage is mostly GEOS, which lets go of Python's lock); None
    when not `wanted`."""
    if not wanted:
        yield None
        return
    with ThreadPoolExecutor(max_workers=1) as pool:
        yield pool.submit(coverage, field, list(robots), width_m, apart=False)


TURN = SEGMENT_KINDS.index("turn")


def _outside_turns(curves: tuple[Trajectory, ...], inner: BaseGeometry) -> float:
    """How far the worst of the robots' samples outside the U-turns lies outside `inner`, as their
    parallel curves drive them."""
    shapely.prepare(inner)
    return max(clearance_violation(inner, t.x[t.segment != TURN], t.y[t.segment != TURN]) for t in curves)


@contextmanager
def _parallel_work(field: BaseGeometry, curves: tuple[Trajectory, ...], mainland: BaseGeometry, inner: BaseGeometry,
                   width_m: float, wanted: bool) -> Iterator[tuple[Future, Future, Future] | None]:
    """For robots that take the U-turns on paths of their own, what they do outside the U-turns, as
    their parallel curves do it, worked out on a second thread (in this order) while their own paths
    are timed on the main one: their work (`label_work` in `mainland`), how far the worst of their
    samples outside the U-turns lies outside `inner`, and that work's coverage of the field. None
    when not `wanted`."""
    if not wanted:
        yield None
        return
    with ThreadPoolExecutor(max_workers=1) as pool:
        worked = pool.submit(lambda: tuple(label_work(t, mainland) for t in curves))
        outside = pool.submit(_outside_turns, curves, inner)
        covered = pool.submit(lambda: coverage(field, list(worked.result()), width_m, apart=False, split=False))
        yield worked, outside, covered


def _rounds_to_fill(cell: BaseGeometry, width: float) -> int:
    """Rounds of `width` that reach the middle of a cell (its inscribed circle's centre)."""
    centre = polylabel(cell, tolerance=0.1)
    return max(1, math.ceil(cell.exterior.distance(centre) / width - 1e-9))


def _round_legs(area: BaseGeometry, headland: Headland, pose, label: str, fleet: Fleet,
                dyn: TurnDynamics, back_room: float = 0.0) -> tuple[list[Leg], list[str]]:
    """The headland rounds of `area` driven from `pose` (the end of its passes; None: from the
    innermost ring), innermost first, with a note when rings are left unworked. Where no transit
    reaches a ring from the pass end (a shallow headland: the robots turned on their own), the fleet
    first backs up along the pass it has just worked, by up to `back_room`, to find the room (and a
    straight to speed up on from rest before the transit's first curve)."""
    if not headland.rounds:
        return [], []
    d = fleet.vehicle.working_width_m
    clear = fleet_clearance(area.buffer(-d / 2 - RING_MARGIN_M), np.asarray(fleet.offsets_m))
    loops, skipped = round_loops(ring_regions(area, headland.width_m, headland.rounds), clear,
                                 dyn.curvature_1_m, dyn.sharpness_1_m2)
    inner = next((r for r in reversed(loops) if r), None)
    if pose is None and inner is None:
        return [], []
    legs, missed = headland_legs(pose if pose is not None else inner[0][0], loops, clear,
                                 dyn.curvature_1_m, dyn.sharpness_1_m2)
    run = ramp_length(min(dyn.turn_speed_m_s, fleet.plan.speed_m_s), 0.0, fleet.vehicle.max_accel_m_s2) + 1e-6
    for back in (2.0 ** k / dyn.curvature_1_m for k in range(4)):
        if not missed or pose is None or back + run > back_room:
            break
        x, y, h = pose
        behind = (x - back * math.cos(h), y - back * math.sin(h), h)
        tried, left = headland_legs(behind, loops, clear, dyn.curvature_1_m, dyn.sharpness_1_m2)
        if len(left) < len(missed):
            reverse = (Piece(0.0, 0.0, back + run, reverse=True), Piece(0.0, 0.0, run))
            legs, missed = [Leg("transit", tuple(pose), reverse)] + tried, left
    if fleet.plan.corners != "curve":
        width = headland.width_m
        gain = FISHTAIL_MIN_GAIN_M2 if fleet.plan.corners == "fishtail" else FISHTAIL_AUTO_SHARE * width * width
        legs = [dataclasses.replace(leg, pieces=with_fishtails(leg.start, leg.pieces, clear, width, gain, run)[0])
                if leg.kind == "headland" else leg for leg in legs]
    notes = []
    if skipped or missed:
        notes.append(f"{label}: {skipped + len(missed)} headland ring(s) left unworked: too small to drive "
                     "round, or no transit reaches them")
    return legs, notes


def _straight_behind(legs: list[Leg]) -> float:
    """How far the route can back up along its last leg: its length when that is a straight pass."""
    last = legs[-1] if legs else None
    straight = last is not None and last.kind == "pass" and all(p.k0 == 0 and p.sigma == 0 for p in last.pieces)
    return last.length if straight else 0.0


def _plan_cell(cell: Polygon, direction: Direction, label: str, fleet: Fleet, dyn: TurnDynamics, cruise: float,
               requested: float | None, first: float, safety: float) -> CellPlan:
    """Passes and U-turns across one cell (§II-D, II-E), then its headland rounds; a cell too
    small or too narrow for the fleet's U-turns is worked in rounds alone."""
    d = fleet.vehicle.working_width_m
    spacing = fleet.n * d
    offsets = np.asarray(fleet.offsets_m)
    kappa, sigma = dyn.curvature_1_m, dyn.sharpness_1_m2
    notes: list[str] = []
    udyn, rigid, own = uturn_dynamics(fleet, dyn)
    with _sweeps_ahead(cell, spacing, dyn, first, fleet.plan.work_headland) as ahead:
        try:
            layout = plan_layout(cell, label, direction, spacing, udyn, fleet.plan.turn, cruise, offsets, d / 2,
                                 requested, first, safety, rigid=rigid, own=own)
        except InputError as e:
            if requested is not None:
                raise
            layout = None
            notes.append(f"{e}: worked in headland rounds instead")
        known = ahead.result() if ahead is not None and layout is not None else None
    legs: list[Leg] = []
    if layout is not None:
        ends = np.concatenate([layout.endpoints(float(o)).reshape(-1, 2) for o in offsets])
        headland = headland_for(cell, spacing, ends, layout.working_area, 1 / dyn.curvature_1_m, known) \
            if fleet.plan.work_headland else Headland(cell, spacing, 0, cell)
        legs = mainland_legs(layout, work_marks(layout, offsets, headland.mainland))
    else:
        headland = Headland(cell, spacing, _rounds_to_fill(cell, spacing), Polygon())
    round_legs, round_notes = _round_legs(cell, headland, legs[-1].end if legs else None, label, fleet, dyn,
                                          _straight_behind(legs))
    legs += round_legs
    notes += round_notes
    if not legs:
        raise InputError(f"{label}: too small or too narrow for even one robot of the fleet to work")
    return CellPlan(cell, direction, layout, headland, tuple(legs), tuple(notes))


def _cell_route(cells: list[CellPlan], field: BaseGeometry, fleet: Fleet, dyn: TurnDynamics,
                name: str) -> tuple[list[CellPlan], list[Leg], list[float]]:
    """The cells in driving order and the transits between them, inside the field: from the end of
    each cell on to the nearest cell left that a transit reaches, driven forwards or backwards,
    backtracking (within TRANSIT_TRIES per cell pair) when that leaves a cell no transit reaches."""
    if len(cells) == 1:
        return [cells[0]], list(cells[0].legs), []
    d = fleet.vehicle.working_width_m
    spacing = fleet.n * d
    clear = fleet_clearance(field.buffer(-d / 2 - 1e-3), np.asarray(fleet.offsets_m))
    kappa, sigma = dyn.curvature_1_m, dyn.sharpness_1_m2
    ways = [(c, dataclasses.replace(c, legs=tuple(reversed_legs(c.legs)))) for c in cells]
    first = order_cells([c.start for c in cells], [c.end for c in cells])[0]
    outline = orient(field.buffer(-spacing / 2 - 1e-3, join_style="mitre", mitre_limit=10.0), sign=1.0)
    part = max(getattr(outline, "geoms", [outline]), key=lambda g: g.area)
    ring = ring_path(np.asarray(part.exterior.coords)[:-1], None, kappa, sigma, clear)
    loop = (ring.start, ring.pieces)
    cache: dict[tuple[int, int, int, int], tuple | None] = {}
    budget = [TRANSIT_TRIES * len(cells) ** 2]

    def hop(i: int, wi: int, j: int, wj: int):
        key = (i, wi, j, wj)
        if key not in cache:
            if budget[0] <= 0:
                return None
            budget[0] -= 1
            here, there = ways[i][wi], ways[j][wj]
            behind = here.legs[-1].pieces if here.legs[-1].kind == "headland" else ()
            cache[key] = transit(here.end, there.start, loop, clear, kappa, sigma, behind)
        return cache[key]

    def extend(route: list[tuple[int, int]], paths: list) -> tuple[list, list] | None:
        left = [k for k in range(len(cells)) if k not in {c for c, _ in route}]
        if not left:
            return route, paths
        i, wi = route[-1]
        ex, ey = ways[i][wi].end[:2]
        options = sorted(((k, w) for k in left for w in (0, 1)),
                         key=lambda kw: math.hypot(ways[kw[0]][kw[1]].start[0] - ex, ways[kw[0]][kw[1]].start[1] - ey))
        for k, w in options:
            path = hop(i, wi, k, w)
            if path is not None:
                done = extend(route + [(k, w)], paths + [path])
                if done is not None:
                    return done
        return None

    found = extend([(first, 0)], []) or extend([(first, 1)], [])
    if found is None:
        raise InputError(f"{name}: no transit keeps the fleet inside the field between its {len(cells)} cells")
    route, paths = found
    legs: list[Leg] = list(ways[route[0][0]][route[0][1]].legs)
    for (i, wi), (j, wj), path in zip(route[:-1], route[1:], paths):
        legs.append(Leg("transit", ways[i][wi].end, path))
        legs += list(ways[j][wj].legs)
    return [ways[k][w] for k, w in route], legs, [float(sum(p.length for p in path)) for path in paths]


def _shared_headland(split, field: Field, fleet: Fleet, dyn: TurnDynamics, cruise: float,
                     requested: float | None, first: float, safety: float, reach: float = SHARED_REACH):
    """Cells that share the field's headland: each cell's passes run to its neighbours (whose room
    the U-turns may cross), one set of rounds goes along the field boundary and around its
    obstacles, driven after the last cell. Raises InputError when a cell's passes do not fit."""
    d = fleet.vehicle.working_width_m
    spacing = fleet.n * d
    offsets = np.asarray(fleet.offsets_m)
    grown = [c.buffer(spacing * reach, join_style="mitre").intersection(field.polygon) for c, _ in split]
    udyn, rigid, own = uturn_dynamics(fleet, dyn)
    with _sweeps_ahead(field.polygon, spacing, dyn, first, fleet.plan.work_headland) as ahead:
        layouts = [plan_layout(r, f"{field.name} cell {k + 1}", direction, spacing, udyn, fleet.plan.turn, cruise,
                               offsets, d / 2, requested, first, safety, room=field.polygon, rigid=rigid, own=own)
                   for k, (r, (_, direction)) in enumerate(zip(grown, split))]
        known = ahead.result() if ahead is not None else None
    if fleet.plan.work_headland:
        ends = np.concatenate([lay.endpoints(float(o)).reshape(-1, 2) for lay in layouts for o in offsets])
        headland = headland_for(field.polygon, spacing, ends, shapely.union_all([lay.working_area for lay in layouts]),
                                1 / dyn.curvature_1_m, known)
    else:
        headland = Headland(field.polygon, spacing, 0, field.polygon)
    cells = []
    for (c, direction), lay in zip(split, layouts):
        legs = mainland_legs(lay, work_marks(lay, offsets, headland.mainland))
        if not legs:
            raise InputError(f"{field.name}: a cell lies wholly in the headland")
        cells.append(CellPlan(c, direction, lay, Headland(c, spacing, headland.rounds, headland.mainland.intersection(c)),
                              tuple(legs), ()))
    cells, legs, transits_m = _cell_route(cells, field.polygon, fleet, dyn, field.name)
    round_legs, notes = _round_legs(field.polygon, headland, legs[-1].end, field.name, fleet, dyn,
                                    _straight_behind(legs))
    if notes:
        cells[-1] = dataclasses.replace(cells[-1], notes=tuple(notes))
    return cells, legs + round_legs, transits_m


@dataclass(frozen=True, eq=False)
class _Route:
    """One way to work the field, driven: its cells, legs, transits, trajectories and how far the
    worst robot strays outside; `notes` say how it differs from the first way tried."""

    cells: list
    legs: list
    transits_m: list
    notes: tuple[str, ...]
    virtual: Trajectory | None = None
    robots: tuple[Trajectory, ...] = ()
    worst: float = math.inf
    covered: float = -1.0
    twice: float = 0.0
    timings: tuple = ()
    checks: tuple[RobotCheck, ...] = ()


def _ways(split, stepped) -> list[tuple[str, tuple]]:
    """The ways to try, best first: (how, cells). A field one direction crosses is first worked as
    one cell, then cut at its steps; cells share the field's headland before they get their own."""
    if len(split) == 1:
        return [("one", split)] + ([("shared", stepped), ("own", stepped)] if len(stepped) > 1 else [])
    cut = len(stepped) != len(split)
    return ([("shared", split)] + ([("shared", stepped)] if cut else []) + [("strips", ()), ("own", split)]
            + ([("own", stepped)] if cut else []) + [("whole", ())])


def _routes(split, stepped, field: Field, fleet: Fleet, dyn: TurnDynamics, cruise: float,
            requested: float | None, first: float, safety: float, whole: Direction) -> Iterator[_Route]:
    """The ways to work the field (`_ways`), planned as they are asked for: cells sharing the field's
    headland (decomposed and merged, those cut at steps, or the unmerged strips along the whole
    field's direction), cells with their own headland rounds, and the whole field as one cell with
    its passes clipped at obstacles and discontinuities. Each route's notes say how it differs from
    the first way tried and why that one was not taken."""
    ways = _ways(split, stepped)
    out, why = [], []
    for k, (how, parts) in enumerate(ways):
        try:
            if how == "strips":
                parts = tuple((c, whole) for c in monotone_cells(field.polygon, whole.rotation_deg, whole.origin,
                                                                  fleet.n * fleet.vehicle.working_width_m))
                if len(parts) < 2:
                    continue
            if how in ("shared", "strips"):
                reach = STRIP_REACH if how == "strips" else SHARED_REACH
                planned = _shared_headland(parts, field, fleet, dyn, cruise, requested, first, safety, reach)
            else:
                parts = ((field.polygon, whole),) if how == "whole" else parts
                cells = [_plan_cell(c, d, field.name if len(parts) == 1 else f"{field.name} cell {i + 1}",
                                    fleet, dyn, cruise, requested, first, safety) for i, (c, d) in enumerate(parts)]
                planned = _cell_route(cells, field.polygon, fleet, dyn, field.name)
            cut = " cut where its boundary steps along the passes" if parts is stepped and split is not stepped \
                else ""
            note = {"shared": f"in {len(parts)} cells{cut} sharing the field's headland",
                    "strips": f"in {len(parts)} cells along {whole.grid_azimuth_deg:.0f}° (grid)",
                    "own": f"in {len(parts)} cells{cut}, each with its own headland rounds",
                    "whole": f"as one cell along {whole.grid_azimuth_deg:.0f}° (grid), passes clipped at obstacles "
                             "and discontinuities",
                    "one": "as one cell"}[how]
            out.append(_Route(*planned, tuple(why) + ((f"{field.name}: worked {note} instead",) if k else ())))
            yield out[-1]
        except InputError as e:
            why.append(f"{e}")
            if k == len(ways) - 1 and not out:
                raise


def _best(tried: Iterator[_Route], field: Field, fleet: Fleet, dyn: TurnDynamics, cruise: float,
          inner: BaseGeometry, several: bool) -> _Route:
    """The route driven: trajectories for each way tried, until one keeps every robot inside and
    covers GOOD_COVER of the field working at most MAX_TWICE of it twice; else, of those that keep
    every robot inside, the one that covers most within MAX_TWICE (or covers most less what it
    works twice). Coverage is measured only when there are `several` ways."""
    mainland_of = lambda cells: shapely.union_all([c.headland.mainland for c in cells])  # noqa: E731
    done: list[_Route] = []
    failed: list[str] = []
    for r in tried:
        udyn, rigid, own = uturn_dynamics(fleet, dyn)
        turn_speed = min(dyn.turn_speed_m_s, udyn.turn_speed_m_s)
        accel = fleet.vehicle.max_accel_m_s2
        virtual = route_trajectory(r.legs, turn_speed, cruise, accel, halt=("turn",) if own else ())
        mainland = mainland_of(r.cells)
        names = tuple(rb.name for rb in fleet.robots)
        offsets = np.asarray(fleet.offsets_m)
        width = fleet.vehicle.working_width_m
        timings: tuple[TurnTiming, ...] = ()
        with ExitStack() as stack:
            early = None
            if own is not None:
                offset = offset_trajectories(virtual, names, offsets)
                early = stack.enter_context(_parallel_work(field.polygon, offset, own_copy(mainland), own_copy(inner),
                                                           width, several))
                try:
                    virtual, moved, timings = own_path_trajectories(virtual, names, offsets, own, udyn.turn_speed_m_s,
                                                                    cruise, accel, fleet.safety_m, offset)
                except InputError as e:
                    failed.append(f"{field.name}: {e}")
                    continue
            else:
                moved = (realigned_trajectories if rigid else offset_trajectories)(virtual, names, offsets)
            robots = tuple(label_work(t, mainland) for t in moved)
            wheelbase = fleet.vehicle.wheelbase_m
            if early is not None:
                worked, outside, covered = early
                turning = max(clearance_violation(inner, t.x[t.segment == TURN], t.y[t.segment == TURN])
                              for t in robots)
                checks = tuple(check_robot(t, wheelbase) for t in robots) if turning == 0 else ()
                alike = same_work(robots, worked.result())
                worst = max(turning, outside.result())
                cov = covered.result() if alike else coverage(field.polygon, list(robots), width, apart=False)
                checks = checks if worst == 0 else ()
            else:
                with _coverage_ahead(field.polygon, robots, width, several) as late:
                    worst = max(clearance_violation(inner, t.x, t.y) for t in robots)
                    checks = tuple(check_robot(t, wheelbase) for t in robots) if worst == 0 else ()
                    cov = late.result() if late is not None else None
        done.append(dataclasses.replace(r, virtual=virtual, robots=robots, worst=worst, timings=timings, checks=checks,
                                        covered=cov.field if cov else 0.0, twice=cov.overlap if cov else 0.0))
        if worst == 0 and (not several or (done[-1].covered >= GOOD_COVER and done[-1].twice <= MAX_TWICE)):
            return done[-1]
    if not done:
        raise InputError(failed[0])
    inside = [r for r in done if r.worst == 0]
    best = max(inside, key=lambda r: (r.twice <= MAX_TWICE, r.covered if r.twice <= MAX_TWICE else r.covered - r.twice)) \
        if inside else min(done, key=lambda r: r.worst)
    return best


def _no_room(field: Field, d: float) -> str:
    """Why not even one robot fits: the outline itself, or the obstacles in it (the one that takes
    most room named by where it is)."""
    outline = Polygon(field.polygon.exterior)
    if outline.buffer(-d / 2).is_empty or not field.polygon.interiors:
        return f"{field.name}: too small or too narrow for even one robot of the fleet to work"
    holes = [Polygon(r) for r in field.polygon.interiors]
    big = max(holes, key=lambda h: h.area)
    lon, lat = field.to_wgs84(big.centroid.x, big.centroid.y)
    return (f"{field.name}: its obstacles leave no room for even one robot of the fleet "
            f"(the largest, {big.area:.0f} m², is centred at {float(lat):.6f}, {float(lon):.6f})")


def plan_duration_s(p: FleetPlan) -> float:
    """How long the fleet takes, until the last robot is done."""
    return max(float(r.t[-1] - r.t[0]) for r in p.robots)


def _shortest(field: Field, fleet: Fleet, headland_m: float | None) -> FleetPlan:
    """`maneuver: auto`: the field planned with every U-turn strategy, the one that works it soonest."""
    plans, errors = [], []
    for m in PLANNED_MANEUVERS:
        try:
            plans.append(plan(field, fleet.with_plan(maneuver=m), headland_m))
        except InputError as e:
            errors.append(f"{m}: {e}")
    if not plans:
        raise InputError(f"{field.name}: no U-turn strategy plans this field ({'; '.join(errors)})")
    best = min(plans, key=plan_duration_s)
    others = ", ".join(f"{p.fleet.plan.maneuver} {plan_duration_s(p):.0f} s" for p in plans if p is not best)
    note = (f"{field.name}: maneuver auto chose {best.fleet.plan.maneuver}, the soonest done "
            f"({plan_duration_s(best):.0f} s" + (f"; {others}" if others else "") + ")")
    return dataclasses.replace(best, warnings=(note,) + best.warnings)


def plan(field: Field, fleet: Fleet, headland_m: float | None = None) -> FleetPlan:
    """Plan the fleet's coverage of a whole field in formation: cells that one driving direction
    crosses each (§II-E per cell), passes spaced n·d with continuous-curvature U-turns (§II-D) in
    the shallowest headland that keeps every robot inside, then headland rounds along the boundary
    and around obstacles, transits inside the field, and each robot's parallel trajectory at its
    own speed (eq. 10, 13)."""
    if fleet.plan.maneuver == "auto":
        return _shortest(field, fleet, headland_m)
    if fleet.plan.maneuver not in PLANNED_MANEUVERS:
        raise InputError(
            f"{fleet.source}: plan.maneuver: {fleet.plan.maneuver!r} is not a U-turn strategy; use "
            + ", ".join(repr(m) for m in PLANNED_MANEUVERS) + " or 'auto'"
        )
    vr = virtual_robot(fleet)
    dyn = turn_dynamics(vr, fleet)
    d = fleet.vehicle.working_width_m
    requested = headland_m if headland_m is not None else fleet.plan.headland_m
    spacing = fleet.n * d
    cruise = vr.cruise_speed_m_s
    first = headland_estimate(vr) if requested is None else requested

    def search(p: Polygon) -> Direction:
        return search_direction(p, direction_area(Polygon(p.exterior), first), spacing)

    whole = search(field.polygon)
    if field.polygon.buffer(-d / 2).is_empty:
        raise InputError(_no_room(field, d))
    split = decompose(field.polygon, spacing, lambda p: whole if p.equals(field.polygon) else search(p), spacing)
    stepped = cut_at_steps(split, spacing)
    inner = field.polygon.buffer(-d / 2 + 1e-6)
    shapely.prepare(inner)
    safety = 0.02
    for _ in range(4):
        tried = _routes(split, stepped, field, fleet, dyn, cruise, requested, first, safety, whole)
        chosen = _best(tried, field, fleet, dyn, cruise, inner, len(stepped) > 1)
        if chosen.worst == 0 or requested is not None:
            break
        safety += chosen.worst + 0.01
    if chosen.worst > 0:
        raise InputError(
            f"{field.name}: a robot would come {chosen.worst:.3f} m closer to the field boundary than half a working width"
            + ("; use headland_m: auto" if requested is not None else "")
        )
    cells, legs, transits_m, virtual, robots = chosen.cells, chosen.legs, chosen.transits_m, chosen.virtual, chosen.robots
    fallback = list(chosen.notes)
    warnings = fallback + [n for c in cells for n in c.notes]
    if len(cells) > 1 and len(split) == 1:
        warnings.append(f"{field.name}: worked in {len(cells)} cells, cut along the passes where its boundary "
                        "steps, so that neighbouring passes end level")
    elif len(cells) > 1:
        one_way = len({round(c.direction.rotation_deg, 6) for c in cells}) == 1
        how = "along one direction, passes split at obstacles and discontinuities" if one_way \
            else "each with its own driving direction"
        warnings.append(f"{field.name}: no single driving direction crosses the field without a discontinuity: "
                        f"worked in {len(cells)} cells, {how}")
    main = max(cells, key=lambda c: (c.layout.passes.count if c.layout else -1, c.polygon.area))
    depths = [c.layout.headland_m for c in cells if c.layout is not None]
    return FleetPlan(
        field=field,
        fleet=fleet,
        robot=vr,
        dynamics=dyn,
        headland_m=float(max(depths, default=0.0)),
        headland_auto=requested is None,
        direction=main.direction,
        azimuth_deg=true_azimuth(field, main.direction),
        cells=tuple(cells),
        transits_m=tuple(transits_m),
        legs=tuple(legs),
        virtual=virtual,
        robots=robots,
        checks=chosen.checks or tuple(check_robot(r, fleet.vehicle.wheelbase_m) for r in robots),
        warnings=tuple(warnings),
        turn_timings=tuple(chosen.timings),
    )
