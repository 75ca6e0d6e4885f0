"""One fleet clock for driving in formation: every robot is commanded toward where its plan is at T.

The control law, per step, from every robot's progress measured at fleet time T (τᵢ: the plan time
robot i has reached; sᵢ: its arc length), commanding the next dt seconds:

1. Robot i's target speed is its planned speed at T + `response_s` (Rover answers a speed command
   that late) plus `gain_1_s` times its along-track lag `s_i(T) − sᵢ` (metres its plan is ahead of
   it; negative when the robot leads), so a robot behind speeds up and one ahead slows down; a robot
   at its path's end is stopped.
2. The target is held within `max_accel · dt` of the last command, then clamped to [0, max speed].
3. T advances by dt, but not beyond `min τᵢ + max_lead_s`, nor beyond the plan time at which any
   robot would be more than `max_lead_m` metres behind its plan (when given), nor past the plan's
   end, and never backwards: the clock waits for the slowest robot. Counted in metres, the wait
   lets a slow robot (in the inside of a turn) lag a little longer than a fast one. A robot within
   `WAIT_REACH_M` of where its plan holds it at rest (waiting for another in a U-turn) is on time
   (Rover's position controller settles it a few decimetres off where it was told to stop).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from missionkit.drive.progress import PathIndex, Progress, plan_time_at, s_at_time, speed_at_time


WAIT_REACH_M = 1.0  # a robot this close to where its plan waits at rest is on time, however long the wait


@dataclass(frozen=True)
class ClockLimits:
    """Each robot's speed and acceleration limits, the lag gain (m/s per metre of lag, i.e. 1/s) and
    the most the fleet clock may run ahead of the slowest robot (s)."""

    max_speed_m_s: tuple[float, ...]
    max_accel_m_s2: tuple[float, ...]
    gain_1_s: float = 0.5
    max_lead_s: float = 2.0
    max_lead_m: float | None = None
    response_s: float = 0.0

    def __post_init__(self) -> None:
        if len(self.max_speed_m_s) != len(self.max_accel_m_s2):
            raise ValueError(f"limits: {len(self.max_speed_m_s)} max speeds but {len(self.max_accel_m_s2)} accelerations")
        if not all(v > 0 for v in self.max_speed_m_s) or not all(a > 0 for a in self.max_accel_m_s2):
            raise ValueError("limits: every max speed and acceleration must be positive")
        if not self.gain_1_s >= 0 or not self.max_lead_s >= 0 or not self.response_s >= 0:
            raise ValueError(f"limits: gain_1_s ({self.gain_1_s}), max_lead_s ({self.max_lead_s}) and response_s "
                             f"({self.response_s}) must be ≥ 0")
        if self.max_lead_m is not None and not self.max_lead_m > 0:
            raise ValueError(f"limits: max_lead_m must be > 0 or None, got {self.max_lead_m}")


@dataclass(frozen=True)
class ClockState:
    """The fleet clock T (plan time, s) and the speed last commanded to each robot (m/s)."""

    t: float
    commands: tuple[float, ...]


@dataclass(frozen=True)
class Command:
    """What one robot is told in one step: its speed (m/s), and why: its planned speed at T (m/s)
    and its lead over the clock τᵢ − T (s; negative when it lags)."""

    speed_m_s: float
    planned_m_s: float
    lead_s: float


def start(progresses: Sequence[Progress], speeds_m_s: Sequence[float] | None = None) -> ClockState:
    """The clock at the slowest robot's plan time, each robot's last command its current speed (0 if unknown)."""
    speeds = tuple(float(v) for v in speeds_m_s) if speeds_m_s is not None else (0.0,) * len(progresses)
    if len(speeds) != len(progresses):
        raise ValueError(f"start: {len(progresses)} robots but {len(speeds)} speeds")
    return ClockState(t=min(p.t for p in progresses), commands=speeds)


def step(state: ClockState, progresses: Sequence[Progress], dt: float, limits: ClockLimits,
         paths: Sequence[PathIndex]) -> tuple[ClockState, tuple[Command, ...]]:
    """Command every robot's speed for the next dt seconds and advance the fleet clock (see the module's
    control law). `progresses[i]` is robot i's match on `paths[i]` measured at `state.t`, all in the
    same robot order as `limits`; each command's lead is τᵢ − state.t.
    """
    n = len(paths)
    if not (len(progresses) == len(state.commands) == len(limits.max_speed_m_s) == n):
        raise ValueError(f"step: {n} paths, {len(progresses)} progresses, {len(state.commands)} commands, "
                         f"{len(limits.max_speed_m_s)} robot limits: they must match")
    if not dt >= 0:
        raise ValueError(f"step: dt must be zero or positive, got {dt}")
    tau = np.array([p.t for p in progresses])
    s = np.array([p.s for p in progresses])
    end_t = max(p.t[-1] for p in paths)
    t = state.t
    planned = np.array([speed_at_time(p, t + limits.response_s) for p in paths])
    lag_m = np.array([s_at_time(p, t) for p in paths]) - s
    waits = (np.abs(lag_m) < WAIT_REACH_M) & (np.array([speed_at_time(p, t) for p in paths]) == 0.0)
    tau = np.where(waits, np.maximum(tau, t), tau)
    done = np.array([p.s >= path.length_m for p, path in zip(progresses, paths)])
    target = np.where(done, 0.0, planned + limits.gain_1_s * lag_m)
    last = np.asarray(state.commands, dtype=float)
    step_max = np.asarray(limits.max_accel_m_s2) * dt
    speed = np.clip(np.clip(target, last - step_max, last + step_max), 0.0, np.asarray(limits.max_speed_m_s))

    commands = tuple(Command(float(v), float(vp), float(tau_i - t)) for v, vp, tau_i in zip(speed, planned, tau))
    cap = float(tau.min()) + limits.max_lead_s
    if limits.max_lead_m is not None:
        cap = min(cap, min((plan_time_at(p, pr.s + limits.max_lead_m)
                            for p, pr, w in zip(paths, progresses, waits) if not w), default=math.inf))
    t_next = max(t, min(t + dt, cap, end_t))
    return ClockState(t=t_next, commands=tuple(float(v) for v in speed)), commands
