"""Benchmark: median wall time of missionkit.plan() (the whole field: cells, passes, U-turns,
headland rounds, transits) on F1-F6 with the paper's fleets, on synthetic rectangles of 1, 10 and
100 ha and on an L-shaped field, a U-shaped one (arms along the passes, for 8 robots) and one with
an obstacle, with the coverage of the field, the
double-worked area and the number of trajectory samples.

Run: python bench/plan.py [--runs N] [--strategies]
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import statistics
import time

import numpy as np
import shapely
from pyproj import Transformer
from shapely.geometry import Point, Polygon, box

import missionkit
import missionkit.planner
from missionkit.field import field_from_lonlat
from missionkit.planner.coverage import coverage
from missionkit.planner.plan import PLANNED_MANEUVERS

PAPER = [("F1", "paper-n4"), ("F2", "paper-n4"), ("F3", "paper-n8"), ("F4", "paper-n8"), ("F5", "paper-n3"), ("F6", "paper-n3")]


def rectangle_field(hectares: float, aspect: float = 2.5, azimuth: float = 17.0):
    """A rectangle of the given area near Montoldre, long side along `azimuth`."""
    width = np.sqrt(hectares * 1e4 / aspect)
    length = width * aspect
    a = np.radians(azimuth)
    u = np.array([np.sin(a), np.cos(a)]) * length / 2
    v = np.array([np.cos(a), -np.sin(a)]) * width / 2
    c = np.array([733200.0, 6582000.0])
    inv = Transformer.from_crs("EPSG:2154", "EPSG:4326", always_xy=True)
    pts = [inv.transform(*p) for p in (c - u - v, c + u - v, c + u + v, c - u + v)]
    return field_from_lonlat(Polygon(pts), name=f"rect-{hectares:g}ha", source="<bench>", crs="EPSG:2154")


def shaped_field(name: str, poly: Polygon):
    """A field near Montoldre whose outline in Lambert-93 is `poly`, offsets in metres."""
    inv = Transformer.from_crs("EPSG:2154", "EPSG:4326", always_xy=True)
    moved = shapely.transform(poly, lambda xy: np.column_stack(inv.transform(xy[:, 0] + 733200.0,
                                                                            xy[:, 1] + 6582000.0)))
    return field_from_lonlat(moved, name=name, source="<bench>", crs="EPSG:2154")


def _planner_caches() -> list:
    """The planner's memoised functions (turn shapes, clothoids, own paths): emptied before every
    timed run, so that each is as cold as a fresh `missionkit plan`."""
    found = []
    for info in pkgutil.walk_packages(missionkit.planner.__path__, "missionkit.planner."):
        module = importlib.import_module(info.name)
        found += [v for v in vars(module).values()
                  if hasattr(v, "cache_clear") and getattr(v, "__module__", None) == info.name]
    return found


CACHES = _planner_caches()


def timed_plan(field, fleet) -> tuple[float, object]:
    """Wall time (ms) of one plan with the planner's caches emptied first, and the plan."""
    for cached in CACHES:
        cached.cache_clear()
    t = time.perf_counter()
    result = missionkit.plan(field, fleet)
    return (time.perf_counter() - t) * 1000, result


def measure(field, fleet, runs: int) -> tuple[float, float, object]:
    """Median and fastest wall time (ms) of `runs` cold plans after a warm-up one (imports, pyproj):
    on a shared machine the fastest is the cleaner figure of the code, the median of what a user
    waits."""
    result = missionkit.plan(field, fleet)
    times = []
    for _ in range(runs):
        ms, result = timed_plan(field, fleet)
        times.append(ms)
    return statistics.median(times), min(times), result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--strategies", action="store_true", help="only the table of U-turn strategies")
    args = ap.parse_args()
    cases = [] if args.strategies else [(missionkit.load_field(f), missionkit.load_fleet(fl)) for f, fl in PAPER]
    cases += [] if args.strategies else \
        [(rectangle_field(ha), missionkit.load_fleet(fl)) for ha in (1, 10, 100) for fl in ("paper-n4", "paper-n8")]
    shaped = [shaped_field("L-shape", box(0, 0, 200, 160).difference(box(100, 80, 200, 160))),
              shaped_field("obstacle", box(0, 0, 100, 300).difference(Point(50, 150).buffer(10)))]
    if not args.strategies:
        cases += [(f, missionkit.load_fleet("paper-n4")) for f in shaped]
        cases += [(shaped_field("U-shape", box(0, 0, 200, 240).difference(box(70, 100, 130, 240))),
                   missionkit.load_fleet("paper-n8"))]
    print(f"{'field':<12} {'n':>2} {'area ha':>8} {'cells':>5} {'passes':>6} {'rounds':>6} {'samples':>8} "
          f"{'covered':>8} {'overlap':>8} {'median ms':>10} {'min ms':>8}")
    for field, fleet in cases:
        ms, fastest, p = measure(field, fleet, args.runs)
        cov = coverage(p.field.polygon, list(p.robots), fleet.vehicle.working_width_m)
        print(f"{field.name:<12} {fleet.n:>2} {field.area_ha:>8.2f} {len(p.cells):>5} {p.pass_count:>6} "
              f"{p.headland_rounds:>6} {len(p.virtual.x):>8} {cov.field:>8.1%} {cov.overlap:>8.1%} {ms:>10.1f} {fastest:>8.1f}",
              flush=True)
    print(f"\nplanning time per U-turn strategy, median / fastest ms of {args.runs} cold runs, the strategies "
          "taken in turn in every run (a slow spell of the machine hits them alike), and the fastest as a "
          "multiple of formation's")
    print(f"{'field':<6} {'n':>2} " + " ".join(f"{m:>27}" for m in PLANNED_MANEUVERS))
    for f, fl in PAPER:
        field, fleet = missionkit.load_field(f), missionkit.load_fleet(fl)
        fleets = [fleet.with_plan(maneuver=m) for m in PLANNED_MANEUVERS]
        for each in fleets:
            missionkit.plan(field, each)
        times = [[timed_plan(field, each)[0] for each in fleets] for _ in range(args.runs)]
        by = np.array(times).T
        row = [f"{np.median(t):>8.1f} / {t.min():>7.1f} (x{t.min() / by[0].min():.2f})" for t in by]
        print(f"{f:<6} {fleet.n:>2} " + " ".join(row), flush=True)

if __name__ == "__main__":
    main()
