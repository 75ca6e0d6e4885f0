"""U-turns of the virtual robot between two passes: loop, flat and shifted (paper §II-D, Fig. 5).

Every turn is solved in a canonical frame: the pass ends at the origin heading +y, the next pass
lies J metres to the right (+x), starts Y metres further along +y and runs -y. Right turns have
negative curvature. The solution is a list of Pieces, mirrored when the next pass is on the left.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from missionkit.planner.clothoid import Piece, cc_displacement, cc_turn, chain, line

HALF_PI = math.pi / 2
MAX_OBLIQUITY = math.radians(60)


@dataclass(frozen=True)
class Turn:
    """A U-turn from one pass's end to the next pass's start, ready to chain from `start` (x, y, heading).

    The turn is placed level with the shorter of the two passes: `cut_before` metres come off the
    end of the pass before it, `cut_after` off the start of the pass after it (one of them is 0).
    `end` is where its pieces end: the next pass's start, less `cut_after`.
    """

    kind: str
    jump: int
    start: tuple[float, float, float]
    pieces: tuple[Piece, ...]
    cut_before: float = 0.0
    cut_after: float = 0.0
    end: tuple[float, float, float] | None = None

    @property
    def length(self) -> float:
        return sum(p.length for p in self.pieces)


class TurnInfeasible(ValueError):
    """No turn of the requested kind joins the two passes; `drop` names passes whose removal may
    help (too short for their turns, or whose turns leave the field sideways)."""

    def __init__(self, message: str, drop: tuple[int, ...] = ()):
        super().__init__(message)
        self.drop = drop


def _end(pieces: list[Piece]) -> np.ndarray:
    return chain(pieces, 0.0, 0.0, HALF_PI)[-1]


@lru_cache(maxsize=256)
def u_turn_width(kappa: float, sigma: float) -> float:
    """Lateral width of the tightest continuous-curvature half turn (clothoid, arc, clothoid)."""
    return float(_end(cc_turn(-math.pi, kappa, sigma))[0])


def _loop_pieces(alpha: float, kappa: float, sigma: float) -> list[Piece]:
    return cc_turn(alpha, kappa, sigma) + cc_turn(-(math.pi + 2 * alpha), kappa, sigma) + cc_turn(alpha, kappa, sigma)


@lru_cache(maxsize=1024)
def loop_core(J: float, kappa: float, sigma: float) -> tuple[tuple[Piece, ...], float]:
    """Loop turn (Fig. 5a) to a pass J to the right, J at most the half-turn width: turn away by α,
    turn back by π + 2α, turn away by α; α solved so the lateral shift is J. Ends level with its start."""
    width = lambda a: _end(_loop_pieces(a, kappa, sigma))[0] - J  # noqa: E731
    if width(0.0) < -1e-9:
        raise TurnInfeasible(f"passes {J:.2f} m apart are too far apart for a loop turn")
    hi = HALF_PI
    while width(hi) > 0:
        hi = min(hi * 1.5, math.pi)
        if hi >= math.pi:
            raise TurnInfeasible(f"no loop turn reaches a pass {J:.2f} m away")
    alpha = 0.0 if abs(width(0.0)) < 1e-12 else brentq(width, 0.0, hi, xtol=1e-13)
    pieces = _loop_pieces(alpha, kappa, sigma)
    return tuple(pieces), float(_end(pieces)[1])


@lru_cache(maxsize=1024)
def wide_u_core(J: float, kappa: float, sigma: float) -> tuple[tuple[Piece, ...], float]:
    """A half turn of lowered peak curvature whose width is exactly J (between the tightest half turn
    and the narrowest flat turn)."""
    width = lambda k: _end(cc_turn(-math.pi, k, sigma))[0] - J  # noqa: E731
    lo = kappa
    while width(lo) < 0:
        lo /= 2
    k = brentq(width, lo, kappa, xtol=1e-14) if width(kappa) < 0 else kappa
    pieces = cc_turn(-math.pi, k, sigma)
    return tuple(pieces), float(_end(pieces)[1])


def flat_core(J: float, Y: float, kappa: float, sigma: float) -> tuple[tuple[Piece, ...], float] | None:
    """Flat (Fig. 5b) or shifted (Fig. 5c) turn: right turn onto the line towards the next pass
    start (following the headland boundary), straight, right turn onto the next pass; with how far
    along +y it ends. None when the two turns would overlap (passes too close)."""
    beta = max(-MAX_OBLIQUITY, min(MAX_OBLIQUITY, math.atan2(Y, J)))
    d1 = cc_displacement(-(HALF_PI - beta), kappa, sigma, HALF_PI)
    d2 = cc_displacement(-(HALF_PI + beta), kappa, sigma, beta)
    straight = (J - d1[0] - d2[0]) / math.cos(beta)
    if straight < -1e-9:
        return None
    pieces = cc_turn(-(HALF_PI - beta), kappa, sigma) + line(straight) + cc_turn(-(HALF_PI + beta), kappa, sigma)
    return tuple(pieces), d1[1] + max(straight, 0.0) * math.sin(beta) + d2[1]


def _place(core: tuple[tuple[Piece, ...], float], Y: float) -> tuple[list[Piece], float, float]:
    """Where the core goes: never beyond either pass's end, so one of the two passes is cut short
    by the difference between where the core ends (`rise`) and where the next pass starts (Y)."""
    pieces, rise = core
    return list(pieces), max(0.0, rise - Y), max(0.0, Y - rise)


def canonical_turn(J: float, Y: float, jump: int, kappa: float, sigma: float,
                   mode: str) -> tuple[str, list[Piece], float, float]:
    """Choose and solve the turn in the canonical frame (mode: auto | loop | flat | shifted):
    kind, pieces, and the cuts off the pass before and the pass after."""
    wide = "flat" if abs(jump) == 1 else "shifted"
    if mode != "loop":
        core = flat_core(J, Y, kappa, sigma)
        if core is not None:
            return (wide, *_place(core, Y))
    w_u = u_turn_width(kappa, sigma)
    if J <= w_u + 1e-9:
        if mode in ("flat", "shifted"):
            raise TurnInfeasible(
                f"passes {J:.2f} m apart are closer than the {w_u:.2f} m a {mode} turn needs (use turn: loop or auto)"
            )
        return ("loop", *_place(loop_core(round(J, 9), kappa, sigma), Y))
    if mode == "loop":
        raise TurnInfeasible(f"passes {J:.2f} m apart are wider than a loop turn's {w_u:.2f} m (use turn: flat or auto)")
    return (wide, *_place(wide_u_core(round(J, 9), kappa, sigma), Y))


def plan_turn(
    end: tuple[float, float, float], start: tuple[float, float], jump: int, kappa: float, sigma: float, mode: str
) -> Turn:
    """The U-turn from pose `end` (x, y, heading of the finished pass) to the point `start` of the next
    pass, which runs the opposite way."""
    x, y, h = (float(v) for v in end)
    c, s = math.cos(h), math.sin(h)
    sx, sy = float(start[0]), float(start[1])
    rx, ry = sx - x, sy - y
    J, Y = rx * s - ry * c, rx * c + ry * s
    kind, pieces, cut_before, cut_after = canonical_turn(abs(J), Y, jump, kappa, sigma, mode)
    if J < 0:
        pieces = [Piece(-p.k0, -p.sigma, p.length) for p in pieces]
    return Turn(kind, jump, (x - cut_before * c, y - cut_before * s, h), tuple(pieces), cut_before, cut_after,
                (sx - cut_after * c, sy - cut_after * s, h + math.pi))
