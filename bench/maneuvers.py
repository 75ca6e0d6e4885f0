"""Benchmark: the U-turn strategies side by side on F1-F6 with the paper's fleets: headland depth the
turns need (deepest and median turn), time per U-turn and in all, field coverage and double-worked
share, headland traffic (robot-metres driven outside the mainland per hectare: the paper's soil
compaction proxy), closest approach of two robots, and planning time.

Run: python bench/maneuvers.py [--fields F1,F3] [--runs N]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import shapely

import missionkit
from missionkit.planner.coverage import coverage

PAPER = {"F1": "paper-n4", "F2": "paper-n4", "F3": "paper-n8", "F4": "paper-n8", "F5": "paper-n3", "F6": "paper-n3"}
STRATEGIES = ("formation", "realign-during")


def headland_traffic_m_per_ha(p) -> float:
    """Robot-metres driven outside the mainland, per hectare of field."""
    mainland = p.mainland
    total = 0.0
    for r in p.robots:
        mx, my = (r.x[1:] + r.x[:-1]) / 2, (r.y[1:] + r.y[:-1]) / 2
        step = np.hypot(np.diff(r.x), np.diff(r.y))
        total += float(step[~shapely.contains_xy(mainland, mx, my)].sum())
    return total / p.field.area_ha


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fields", default=",".join(PAPER))
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    print(f"{'field':<5} {'n':>2} {'strategy':<15} {'depth max':>9} {'median':>7} {'s/turn':>7} {'total s':>8} "
          f"{'covered':>8} {'twice':>6} {'hl m/ha':>8} {'min sep':>8} {'plan ms':>8}")
    for f in args.fields.split(","):
        field, fleet = missionkit.load_field(f), missionkit.load_fleet(PAPER[f])
        for m in STRATEGIES:
            fl = fleet.with_plan(maneuver=m)
            times = []
            for _ in range(args.runs):
                t = time.perf_counter()
                p = missionkit.plan(field, fl)
                times.append(time.perf_counter() - t)
            cov = coverage(p.field.polygon, list(p.robots), fl.vehicle.working_width_m)
            turn = p.virtual.segment == 1
            turn_s = float(np.diff(p.virtual.t)[turn[:-1]].sum()) / max(len(p.layout.turns), 1)
            print(f"{f:<5} {fl.n:>2} {m:<15} {p.headland_m:>9.2f} {np.median(p.layout.depths):>7.2f} {turn_s:>7.1f} "
                  f"{p.virtual.duration_s:>8.0f} {cov.field:>8.1%} {cov.overlap:>6.1%} "
                  f"{headland_traffic_m_per_ha(p):>8.0f} {cov.min_separation_m:>8.2f} {statistics.median(times) * 1000:>8.0f}")


if __name__ == "__main__":
    main()
