"""Benchmark: the four U-turn strategies side by side on F1-F6 with the paper's fleets (what
`missionkit compare` prints): headland depth the turns need (deepest and median turn), time per
U-turn and until the last robot is done, field coverage and double-worked share, headland traffic
(robot-metres driven outside the mainland per hectare: the paper's soil compaction proxy), closest
approach of two robots, the longest a robot waits in all, and planning time (median of --runs).

Run: python bench/maneuvers.py [--fields F1,F3] [--runs N] [--markdown]
"""
from __future__ import annotations

import argparse
import statistics
import time

import missionkit
from missionkit.compare import figures
from missionkit.planner.plan import PLANNED_MANEUVERS

PAPER = {"F1": "paper-n4", "F2": "paper-n4", "F3": "paper-n8", "F4": "paper-n8", "F5": "paper-n3", "F6": "paper-n3"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fields", default=",".join(PAPER))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--markdown", action="store_true", help="print the README's table")
    args = ap.parse_args()
    if args.markdown:
        print("| field | n | strategy | depth max / median m | s per turn | total s | covered | headland m/ha "
              "| min sep m | wait s | plan ms |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
    else:
        print(f"{'field':<5} {'n':>2} {'strategy':<15} {'depth max':>9} {'median':>7} {'s/turn':>7} {'total s':>8} "
              f"{'covered':>8} {'twice':>6} {'hl m/ha':>8} {'min sep':>8} {'wait s':>7} {'plan ms':>8}")
    for f in args.fields.split(","):
        field, fleet = missionkit.load_field(f), missionkit.load_fleet(PAPER[f])
        for m in PLANNED_MANEUVERS:
            fl = fleet.with_plan(maneuver=m)
            times = []
            for _ in range(args.runs):
                t = time.perf_counter()
                p = missionkit.plan(field, fl)
                times.append(time.perf_counter() - t)
            g = figures(p, statistics.median(times))
            if args.markdown:
                print(f"| {f} | {fl.n} | {m} | {g.headland_m:.2f} / {g.headland_median_m:.2f} | {g.turn_s_median:.1f} "
                      f"| {g.total_s:.0f} | {g.coverage_field:.1%} | {g.headland_traffic_m_per_ha:.0f} "
                      f"| {g.min_separation_m:.2f} | {g.waiting_s:.0f} | {g.plan_ms:.0f} |".replace("%", " %"))
            else:
                print(f"{f:<5} {fl.n:>2} {m:<15} {g.headland_m:>9.2f} {g.headland_median_m:>7.2f} {g.turn_s_median:>7.1f} "
                      f"{g.total_s:>8.0f} {g.coverage_field:>8.1%} {g.overlap_field:>6.1%} "
                      f"{g.headland_traffic_m_per_ha:>8.0f} {g.min_separation_m:>8.2f} {g.waiting_s:>7.0f} "
                      f"{g.plan_ms:>8.0f}", flush=True)


if __name__ == "__main__":
    main()
