"""When the fleet must stop: formation error, separation, silence, a robot out of its driving mode,
disarmed, or in failsafe. Pure: fed positions and telemetry, it names the robot, the reason and where."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from missionkit.drive.telemetry import Telemetry

FAILSAFE_WORDS = ("failsafe", "fence breach", "crash")
MODE_NAMES = {0: "MANUAL", 1: "ACRO", 3: "STEERING", 4: "HOLD", 5: "LOITER", 6: "FOLLOW", 7: "SIMPLE", 8: "DOCK",
              9: "CIRCLE", 10: "AUTO", 11: "RTL", 12: "SMART_RTL", 15: "GUIDED", 16: "INITIALISING"}


def mode_name(mode: int | None) -> str:
    return "unknown" if mode is None else MODE_NAMES.get(mode, f"mode {mode}")


@dataclass(frozen=True)
class StopLimits:
    """Stop every robot when a formation error exceeds `formation_m`, two robots come closer than
    `separation_m` (either None: never), or a robot is silent for more than `silent_s` vehicle seconds."""

    formation_m: float | None
    separation_m: float | None
    silent_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("formation_m", "separation_m"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"stop limits: {name} must be a positive distance or None, got {v!r}")
        if not (math.isfinite(self.silent_s) and self.silent_s > 0):
            raise ValueError(f"stop limits: silent_s must be positive, got {self.silent_s!r}")


@dataclass(frozen=True)
class Stop:
    """Why the fleet stops: which robot (or robots), the reason, and where (lat, lon; None if unknown)."""

    robot: str
    reason: str
    lat: float | None = None
    lon: float | None = None

    def line(self) -> str:
        where = f" at {self.lat:.7f}, {self.lon:.7f}" if self.lat is not None and self.lon is not None else ""
        return f"{self.robot}: {self.reason}{where}"


def pair_distances(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance between every pair of robots, an n × n matrix (inf on the diagonal)."""
    d = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    np.fill_diagonal(d, np.inf)
    return d


def formation_errors(x: np.ndarray, y: np.ndarray, plan_x: np.ndarray, plan_y: np.ndarray) -> np.ndarray:
    """Each robot's formation error (m): the largest |distance to a neighbour − the plan's distance
    between them at the same fleet time|, over its neighbours in the line (robot i-1 and i+1)."""
    n = len(x)
    if n < 2:
        return np.zeros(n)
    real = np.hypot(np.diff(x), np.diff(y))
    planned = np.hypot(np.diff(plan_x), np.diff(plan_y))
    pair = np.abs(real - planned)
    out = np.zeros(n)
    out[:-1] = pair
    out[1:] = np.maximum(out[1:], pair)
    return out


def stop_reasons(names: Sequence[str], telemetry: Sequence[Telemetry], silent_s: Sequence[float],
                 x: np.ndarray, y: np.ndarray, formation: np.ndarray, lat: Sequence[float | None],
                 lon: Sequence[float | None], driving_mode: int, limits: StopLimits,
                 new_texts: Sequence[Sequence[str]] = ()) -> list[Stop]:
    """Every reason to stop the fleet now (empty: drive on). `silent_s[i]` is how long robot i has
    been silent (vehicle seconds), `formation` the errors of `formation_errors`, `new_texts[i]` the
    STATUSTEXTs robot i sent since the last check."""
    out: list[Stop] = []
    for i, (name, t) in enumerate(zip(names, telemetry)):
        where = dict(lat=lat[i], lon=lon[i])
        if silent_s[i] > limits.silent_s:
            out.append(Stop(name, f"link silent for {silent_s[i]:.1f} s (limit {limits.silent_s:g} s)", **where))
            continue
        if t.mode is not None and t.mode != driving_mode:
            out.append(Stop(name, f"left {mode_name(driving_mode)} (now {mode_name(t.mode)})", **where))
        if t.armed is False:
            out.append(Stop(name, "disarmed", **where))
        for text in (new_texts[i] if i < len(new_texts) else ()):
            if any(w in text.lower() for w in FAILSAFE_WORDS):
                out.append(Stop(name, f"reports \"{text}\"", **where))
        if limits.formation_m is not None and formation[i] > limits.formation_m:
            out.append(Stop(name, f"formation error {formation[i]:.2f} m (limit {limits.formation_m:.2f} m)", **where))
    if limits.separation_m is not None and len(x) > 1:
        d = pair_distances(np.asarray(x, float), np.asarray(y, float))
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        if d[i, j] < limits.separation_m:
            out.append(Stop(f"{names[min(i, j)]} and {names[max(i, j)]}",
                            f"{d[i, j]:.2f} m apart (limit {limits.separation_m:.2f} m)",
                            lat=lat[min(i, j)], lon=lon[min(i, j)]))
    return out
