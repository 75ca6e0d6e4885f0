"""Benchmark: the headland worked in formation (the fleet side by side on rounds n·d wide, as
missionkit plans it) against each robot on its own rounds (rounds d wide, robot i on rounds i,
i+n, ..., each within its own limits, all driving at once), on F1-F6 with the paper's fleets:
time to work the headland, its coverage and the area worked twice.

Run: python bench/headland.py
"""
from __future__ import annotations

import dataclasses

import numpy as np
import shapely

import missionkit
from missionkit.constraints import virtual_robot
from missionkit.planner.clearance import fleet_clearance
from missionkit.planner.coverage import coverage
from missionkit.planner.formation import turn_dynamics
from missionkit.planner.headland_generator import ring_regions
from missionkit.planner.headland_generator.paths import round_loops
from missionkit.planner.route_planning.headland import headland_legs
from missionkit.planner.sampling import route_trajectory
from missionkit.planner.trajectory import SEGMENT_KINDS

PAPER = [("F1", "paper-n4"), ("F2", "paper-n4"), ("F3", "paper-n8"), ("F4", "paper-n8"), ("F5", "paper-n3"), ("F6", "paper-n3")]
HEADLAND = SEGMENT_KINDS.index("headland")
IDLE = SEGMENT_KINDS.index("turn")


def headland_only(traj):
    """The trajectory with everything but its headland rounds marked as not worked."""
    seg = np.where(traj.segment == HEADLAND, HEADLAND, IDLE)
    return dataclasses.replace(traj, segment=seg)


def formation(p) -> tuple[float, list]:
    """Time from the first headland sample to the end, and each robot's headland work."""
    v = p.virtual
    first = int(np.argmax(v.segment == HEADLAND))
    return float(v.t[-1] - v.t[first]), [headland_only(r) for r in p.robots]


def separate(p) -> tuple[float, list]:
    """Each robot on its own rounds of width d, at its own limits: the slowest robot's time."""
    fleet = p.fleet
    d = fleet.vehicle.working_width_m
    one = fleet.with_robots(fleet.robots[:1])
    dyn = turn_dynamics(virtual_robot(one), one)
    cruise = virtual_robot(one).cruise_speed_m_s
    total = 0.0
    trajs = []
    for cell in p.cells:
        k = cell.headland.rounds * fleet.n
        if k == 0:
            continue
        clear = fleet_clearance(cell.polygon.buffer(-d / 2 - 1e-3), np.zeros(1))
        loops, _ = round_loops(ring_regions(cell.polygon, d, k), clear, dyn.curvature_1_m, dyn.sharpness_1_m2)
        for i in range(fleet.n):
            mine = [loops[j] for j in range(i, k, fleet.n)]
            inner = next((r for r in reversed(mine) if r), None)
            if inner is None:
                continue
            legs, _ = headland_legs(inner[0][0], mine, clear, dyn.curvature_1_m, dyn.sharpness_1_m2)
            traj = route_trajectory(legs, dyn.turn_speed_m_s, cruise, fleet.vehicle.max_accel_m_s2)
            trajs.append(traj)
            total = max(total, float(traj.t[-1]))
    return total, trajs


def main() -> None:
    print(f"{'field':<5} {'n':>2} {'rounds':>6} | {'formation s':>11} {'covered':>8} {'twice':>7} | "
          f"{'separate s':>10} {'covered':>8} {'twice':>7}")
    for fid, fl in PAPER:
        p = missionkit.plan(missionkit.load_field(fid), missionkit.load_fleet(fl))
        d = p.fleet.vehicle.working_width_m
        strip = p.field.polygon.difference(p.mainland)
        row = [f"{fid:<5} {p.fleet.n:>2} {p.headland_rounds:>6}"]
        for how in (formation, separate):
            t, trajs = how(p)
            cov = coverage(strip, trajs, d)
            row.append(f"{t:>11.0f} {cov.field:>8.1%} {cov.overlap * strip.area / p.field.polygon.area:>7.2%}")
        print(" | ".join(row))
    print("covered: share of the headland strip (field minus mainland) worked by the rounds; "
          "twice: area worked twice by the rounds, as a share of the field")


if __name__ == "__main__":
    main()
