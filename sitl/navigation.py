"""Rover's AUTO and GUIDED navigation, as ArduPilot Rover 4.7 does it, in vehicle time.

A Python transcription of the parts that shape how Rover drives a mission: SCurve (straight legs,
libraries/AP_Math/SCurve.cpp), AR_WPNav (legs two waypoints ahead, fast waypoints, speed updates at
most every 500 ms), AR_PosControl (position P with a sqrt controller, velocity P, body-frame speed
and turn rate) and the mission executor of Rover/mode_auto.cpp and AP_Mission (DO items between
NAV k-1 and NAV k run when NAV k-1 completes). Positions are metres north/east of the home.
"""
from __future__ import annotations

import hashlib
import math
import random
from bisect import bisect_right
from dataclasses import dataclass
from typing import Callable, Sequence

from sitl.rover_model import Demand, RoverModel, RoverState, step

GRAVITY = 9.80665
SNAP_MAX = 15.0            # AR_WPNAV_SNAP_MAX
ACCEL_NO_LIMIT = 20.0      # AR_WPNAV_ACCEL_MAX
SPEED_MIN = 0.05           # AR_WPNAV_SPEED_MIN
SPEED_UPDATE_MIN_S = 0.5   # AR_WPNAV_SPEED_UPDATE_MIN_MS
STEER_SPEED_MIN = 1.0      # AR_ATTCONTROL_STEER_SPEED_MIN
VEL_P = 1.0                # AR_POSCON_VEL_P
VEL_FILT_HZ = 5.0          # AR_POSCON_VEL_FILT
GUIDED_TIMEOUT_S = 3.0     # Rover/mode_guided.cpp: "target not received last 3secs, stopping"

_INIT, _ACCEL_MAX, _ACCEL_END, _SPEED_CHANGE_END, _CONST, _DECEL_END = 0, 4, 7, 14, 15, 22
_NSEG = 23
_CONST_JERK, _POS_JERK, _NEG_JERK = 0, 1, 2


def _safe_sqrt(v: float) -> float:
    return math.sqrt(v) if v > 0.0 else 0.0


def calculate_path(Sm: float, Jm: float, V0: float, Am: float, Vm: float, L: float
                   ) -> tuple[float, float, float, float, float]:
    """SCurve::calculate_path: (Jm, tj, t2, t4, t6) of a raised-cosine-jerk speed change V0 -> Vm in L."""
    if not (Sm > 0 and Jm > 0 and Am > 0 and Vm > 0 and L > 0) or V0 >= Vm:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    tj = Jm * math.pi / (2.0 * Sm)
    At = min(Am, (Vm - V0) / (2.0 * tj), (L - 4.0 * V0 * tj) / (4.0 * tj * tj))
    if not At > 0:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    t2 = t4 = t6 = 0.0

    def t4_const(Am: float, Jm: float) -> float:
        root = _safe_sqrt(Am ** 4 / 4 + Jm * Jm * V0 * V0 + Am * Am * Jm * Jm * tj * tj / 4 + Am * Jm * Jm * L * 2
                          - Am * Am * Jm * V0 + Am ** 3 * Jm * tj / 2 - Am * Jm * Jm * V0 * tj)
        base = -Am * Am * 1.5 - Jm * V0 - Am * Jm * tj * 1.5
        return max(min(-(V0 - Vm + Am * tj + Am * Am / Jm) / Am,
                       max((base + root) / (Am * Jm), (base - root) / (Am * Jm))), 0.0)

    if abs(At) < Jm * tj:
        if V0 == 0.0:
            tj = min(tj, (L * math.pi / (8.0 * Sm)) ** 0.25, (Vm * math.pi / (4.0 * Sm)) ** (1 / 3),
                     _safe_sqrt(Am * math.pi / (2.0 * Sm)))
            Jm = 2.0 * Sm * tj / math.pi
            Am = Jm * tj
        else:
            Am = At
            Jm = Am / tj
        if not ((Vm <= V0 + 2.0 * Am * tj) or (L <= 4.0 * V0 * tj + 4.0 * Am * tj * tj)):
            t4 = t4_const(Am, Jm)
    else:
        if (Vm < V0 + Am * tj + Am * Am / Jm) or (
                L < 1.0 / (Jm * Jm) * (Am ** 3 + Am * Jm * (V0 * 2.0 + Am * tj * 2.0)) + V0 * tj * 2.0 + Am * tj * tj):
            q = Jm * Jm * tj * tj / 9.0 - Jm * V0 * 2.0 / 3.0
            r = Jm * Jm * L / 2.0 - Jm ** 3 * tj ** 3 * 8.0 / 27.0 + Jm * tj * (Jm * Jm * tj * tj + Jm * V0 * 2.0) / 3.0 \
                - Jm * Jm * V0 * tj
            s = _safe_sqrt(r * r - q ** 3)
            cube = (s + r) ** (1 / 3) if s + r > 0 else 0.0
            cand = -Jm * tj * 2.0 / 3.0 + (q / cube if cube else 0.0) + cube
            k = _safe_sqrt((-4.0 * V0 + 4.0 * Vm + Jm * tj * tj) / Jm)
            Am = min(Am, max(Jm * (tj + k) * -0.5, Jm * (tj - k) * -0.5), cand)
            t2 = t6 = Am / Jm - tj
        else:
            t2 = t6 = Am / Jm - tj
            t4 = t4_const(Am, Jm)
    if not all(math.isfinite(v) and v >= 0 for v in (Jm, tj, t2, t4, t6)):
        return 0.0, 0.0, 0.0, 0.0, 0.0
    return Jm, tj, t2, t4, t6


class SCurve:
    """One straight leg's jerk-limited speed profile (23 segments), SCurve.cpp for straight tracks."""

    __slots__ = ("t", "typ", "jerk", "acc", "vel", "pos", "n", "time", "snap_max", "jerk_max", "accel_max",
                 "vel_max", "length", "ux", "uy", "dx", "dy")

    def __init__(self) -> None:
        self.init()

    def init(self) -> None:
        self.t = [0.0] * _NSEG
        self.typ = [_CONST_JERK] * _NSEG
        self.jerk = [0.0] * _NSEG
        self.acc = [0.0] * _NSEG
        self.vel = [0.0] * _NSEG
        self.pos = [0.0] * _NSEG
        self.n = 1
        self.time = 0.0
        self.snap_max = self.jerk_max = self.accel_max = self.vel_max = 0.0
        self.length = 0.0
        self.ux = self.uy = self.dx = self.dy = 0.0

    def copy(self) -> SCurve:
        c = SCurve.__new__(SCurve)
        for name in SCurve.__slots__:
            v = getattr(self, name)
            setattr(c, name, list(v) if isinstance(v, list) else v)
        return c

    # --- construction -----------------------------------------------------------------------------

    def calculate_track(self, dx: float, dy: float, speed: float, accel: float, snap: float, jerk: float) -> None:
        """A rest-to-rest profile along (dx, dy) within speed, accel and jerk."""
        self.init()
        length = math.hypot(dx, dy)
        if length <= 0.0:
            return
        self.dx, self.dy, self.length = dx, dy, length
        self.ux, self.uy = dx / length, dy / length
        self.snap_max, self.jerk_max, self.vel_max, self.accel_max = snap, jerk, abs(speed), abs(accel)
        if not (snap > 0 and jerk > 0 and self.accel_max > 0 and self.vel_max > 0):
            self.init()
            return
        self._add_segments(length)

    def _set(self, i: int, end_time: float, typ: int, jerk: float, acc: float, vel: float, pos: float) -> None:
        self.t[i], self.typ[i], self.jerk[i], self.acc[i], self.vel[i], self.pos[i] = end_time, typ, jerk, acc, vel, pos

    def _const_jerk(self, i: int, tj: float, J0: float) -> int:
        p = i - 1
        if not tj > 0:
            self._set(i, self.t[p], _CONST_JERK, J0, self.acc[p], self.vel[p], self.pos[p])
            return i + 1
        self._set(i, self.t[p] + tj, _CONST_JERK, J0, self.acc[p] + J0 * tj,
                  self.vel[p] + self.acc[p] * tj + 0.5 * J0 * tj * tj,
                  self.pos[p] + self.vel[p] * tj + 0.5 * self.acc[p] * tj * tj + J0 * tj ** 3 / 6.0)
        return i + 1

    def _incr_jerk(self, i: int, tj: float, Jm: float) -> int:
        p = i - 1
        if not tj > 0:
            self._set(i, self.t[p], _CONST_JERK, 0.0, self.acc[p], self.vel[p], self.pos[p])
            return i + 1
        beta, alpha = math.pi / tj, Jm * 0.5
        AT = alpha * tj
        VT = alpha * (tj * tj * 0.5 - 2.0 / (beta * beta))
        PT = alpha * (-tj / (beta * beta) + tj ** 3 / 6.0)
        self._set(i, self.t[p] + tj, _POS_JERK, Jm, self.acc[p] + AT, self.vel[p] + self.acc[p] * tj + VT,
                  self.pos[p] + self.vel[p] * tj + 0.5 * self.acc[p] * tj * tj + PT)
        return i + 1

    def _decr_jerk(self, i: int, tj: float, Jm: float) -> int:
        p = i - 1
        if not tj > 0:
            self._set(i, self.t[p], _CONST_JERK, 0.0, self.acc[p], self.vel[p], self.pos[p])
            return i + 1
        beta, alpha = math.pi / tj, Jm * 0.5
        AT = alpha * tj
        VT = alpha * (tj * tj * 0.5 - 2.0 / (beta * beta))
        PT = alpha * (-tj / (beta * beta) + tj ** 3 / 6.0)
        A2T, V2T = Jm * tj, Jm * tj * tj
        P2T = alpha * (-2.0 * tj / (beta * beta) + 4.0 / 3.0 * tj ** 3)
        self._set(i, self.t[p] + tj, _NEG_JERK, Jm, (self.acc[p] - AT) + A2T,
                  (self.vel[p] - VT) + (self.acc[p] - AT) * tj + V2T,
                  (self.pos[p] - PT) + (self.vel[p] - VT) * tj + 0.5 * (self.acc[p] - AT) * tj * tj + P2T)
        return i + 1

    def _jerks(self, i: int, tj: float, Jm: float, Tcj: float) -> int:
        i = self._incr_jerk(i, tj, Jm)
        i = self._const_jerk(i, Tcj, Jm)
        return self._decr_jerk(i, tj, Jm)

    def _fill(self, first: int, last: int, src: int) -> None:
        for i in range(first, last + 1):
            self._set(i, self.t[src], _CONST_JERK, 0.0, 0.0, self.vel[src], self.pos[src])

    def _extend_const_vel_to(self, target: float) -> None:
        dP = max(0.0, target - self.pos[_DECEL_END])
        t15 = dP / self.vel[_CONST] if self.vel[_CONST] > 0 else 0.0
        for i in range(_CONST, _DECEL_END + 1):
            self.t[i] += t15
            self.pos[i] += dP

    def _add_segments(self, L: float) -> None:
        Jm, tj, t2, t4, t6 = calculate_path(self.snap_max, self.jerk_max, 0.0, self.accel_max, self.vel_max, L * 0.5)
        self._set(0, 0.0, _CONST_JERK, 0.0, 0.0, 0.0, 0.0)
        i = self._jerks(1, tj, Jm, t2)
        i = self._const_jerk(i, t4, 0.0)
        i = self._jerks(i, tj, -Jm, t6)
        self.acc[_ACCEL_END] = 0.0
        for _ in range(_ACCEL_END + 1, _SPEED_CHANGE_END + 1):
            i = self._const_jerk(i, 0.0, 0.0)
        v = self.vel[_SPEED_CHANGE_END]
        t15 = max(0.0, (L - 2.0 * self.pos[_SPEED_CHANGE_END]) / v) if v > 0 else 0.0
        i = self._const_jerk(i, t15, 0.0)
        i = self._jerks(i, tj, -Jm, t6)
        i = self._const_jerk(i, t4, 0.0)
        i = self._jerks(i, tj, Jm, t2)
        self.acc[_DECEL_END] = 0.0
        self.vel[_DECEL_END] = 0.0
        self.n = _NSEG
        if not self._valid():
            self.init()

    def _valid(self) -> bool:
        for i in range(_NSEG):
            vals = (self.jerk[i], self.t[i], self.acc[i], self.vel[i], self.pos[i])
            if not all(math.isfinite(v) for v in vals) or self.vel[i] < -1e-6:
                return False
            if i and (self.t[i] < self.t[i - 1] - 1e-6 or self.pos[i] < self.pos[i - 1] - 1e-6):
                return False
        return True

    def set_speed_max(self, speed: float) -> None:
        """SCurve::set_speed_max: re-plan the rest of the leg for a new speed limit."""
        speed = abs(speed)
        if self.n != _NSEG or speed == self.vel_max or speed == 0.0:
            return
        self.vel_max = speed
        if self.time >= self.t[_CONST]:
            return
        Pend = self.pos[_DECEL_END]
        Vend = min(self.vel_max, self.vel[_DECEL_END])
        if self.time == 0.0:
            self._add_segments(Pend)
            return
        time = self.time
        if self.t[_ACCEL_END] <= time <= self.t[_SPEED_CHANGE_END]:
            self._set(_INIT, self.t[_ACCEL_END], _CONST_JERK, 0.0, self.acc[_ACCEL_END], self.vel[_ACCEL_END],
                      self.pos[_ACCEL_END])
            for i in range(_INIT + 1, _ACCEL_END + 1):
                j = i + 7
                self._set(i, self.t[j], self.typ[j], self.jerk[j], self.acc[j], self.vel[j], self.pos[j])
            self._fill(_ACCEL_END + 1, _SPEED_CHANGE_END, _ACCEL_END)
        elif self.t[_SPEED_CHANGE_END] < time <= self.t[_CONST]:
            self._set(_INIT, self.t[_SPEED_CHANGE_END], _CONST_JERK, 0.0, 0.0, self.vel[_SPEED_CHANGE_END],
                      self.pos[_SPEED_CHANGE_END])
            _, _, vt, pt = self.javp(time)
            for i in range(_INIT + 1, _SPEED_CHANGE_END + 1):
                self._set(i, time, _CONST_JERK, 0.0, 0.0, vt, pt)
        if (time <= self.t[_ACCEL_MAX] and self.t[_ACCEL_MAX] - self.t[_ACCEL_MAX - 1] > 0
                and self.vel_max < self.vel[_ACCEL_END] and self.acc[_ACCEL_MAX] > 0):
            Vstart = self.vel[_INIT]
            Vmin = self.vel[_ACCEL_END] - self.acc[_ACCEL_MAX] * (self.t[_ACCEL_MAX] - max(time, self.t[_ACCEL_MAX - 1]))
            Jm, tj, t2, t4, t6 = calculate_path(self.snap_max, self.jerk_max, Vstart, self.accel_max,
                                                max(Vmin, self.vel_max), Pend * 0.5)
            i = self._jerks(_INIT + 1, tj, Jm, t2)
            i = self._const_jerk(i, t4, 0.0)
            self._jerks(i, tj, -Jm, t6)
            self.acc[_ACCEL_END] = 0.0
            self._fill(_ACCEL_END + 1, _CONST, _ACCEL_END)
            Jm, tj, t2, t4, t6 = calculate_path(self.snap_max, self.jerk_max, 0.0, self.accel_max,
                                                max(Vmin, self.vel_max), Pend * 0.5)
            i = self._jerks(_CONST + 1, tj, -Jm, t6)
            i = self._const_jerk(i, t4, 0.0)
            self._jerks(i, tj, Jm, t2)
            self.acc[_DECEL_END] = 0.0
            self.vel[_DECEL_END] = max(0.0, self.vel[_DECEL_END])
            self._extend_const_vel_to(Pend)
        self._fill(_ACCEL_END + 1, _SPEED_CHANGE_END, _ACCEL_END)
        v_acc = self.vel[_ACCEL_END]
        if self.vel_max != v_acc:
            L = self.pos[_CONST] - self.pos[_ACCEL_END]
            Jm = tj = t2 = t4 = t6 = 0.0
            jerk_time = min((abs(self.vel_max - v_acc) * math.pi / (4.0 * self.snap_max)) ** (1 / 3),
                            self.jerk_max * math.pi / (2.0 * self.snap_max))
            if self.vel_max < v_acc and v_acc > 0 and jerk_time * 12.0 < L / v_acc:
                Jm, tj, t6, t4, t2 = calculate_path(self.snap_max, self.jerk_max, self.vel_max, self.accel_max,
                                                    v_acc, L * 0.5)
                Jm = -Jm
            elif self.vel_max > v_acc and L / (jerk_time * 12.0) > v_acc:
                Vm = min(self.vel_max, L / (jerk_time * 12.0))
                Jm, tj, t2, t4, t6 = calculate_path(self.snap_max, self.jerk_max, v_acc, self.accel_max, Vm, L * 0.5)
            if Jm != 0.0 and t2 >= 0 and t4 >= 0 and t6 >= 0:
                i = self._jerks(_ACCEL_END + 1, tj, Jm, t2)
                i = self._const_jerk(i, t4, 0.0)
                self._jerks(i, tj, -Jm, t6)
                self.acc[_SPEED_CHANGE_END] = 0.0
        Vend = min(Vend, self.vel[_SPEED_CHANGE_END])
        i = self._const_jerk(_CONST, 0.0, 0.0)
        if Vend < self.vel[_SPEED_CHANGE_END]:
            Jm, tj, t2, t4, t6 = calculate_path(self.snap_max, self.jerk_max, Vend, self.accel_max, self.vel[_CONST],
                                                Pend - self.pos[_CONST])
            i = self._jerks(i, tj, -Jm, t6)
            i = self._const_jerk(i, t4, 0.0)
            self._jerks(i, tj, Jm, t2)
        else:
            self._fill(_CONST + 1, _DECEL_END, _CONST)
        self.acc[_DECEL_END] = 0.0
        self.vel[_DECEL_END] = max(0.0, self.vel[_DECEL_END])
        self._extend_const_vel_to(Pend)
        if not self._valid():
            self.init()

    # --- evaluation -------------------------------------------------------------------------------

    def javp(self, t: float) -> tuple[float, float, float, float]:
        """Jerk, acceleration, speed and distance along the leg at time t."""
        if self.n != _NSEG:
            return 0.0, 0.0, 0.0, 0.0
        k = bisect_right(self.t, t)
        if k >= _NSEG:
            return 0.0, self.acc[-1], self.vel[-1], self.pos[-1]
        if k == 0:
            return 0.0, self.acc[0], self.vel[0], self.pos[0]
        T0, A0, V0, P0 = self.t[k - 1], self.acc[k - 1], self.vel[k - 1], self.pos[k - 1]
        tj, Jm, typ, dt = self.t[k] - T0, self.jerk[k], self.typ[k], t - T0
        if typ == _CONST_JERK:
            return Jm, A0 + Jm * dt, V0 + A0 * dt + 0.5 * Jm * dt * dt, max(0.0, P0 + V0 * dt + 0.5 * A0 * dt * dt
                                                                         + Jm * dt ** 3 / 6.0)
        if not tj > 0:
            return 0.0, A0, V0, P0
        alpha, beta = Jm * 0.5, math.pi / tj
        b2 = beta * beta
        if typ == _POS_JERK:
            c, s = math.cos(beta * dt), math.sin(beta * dt)
            return (alpha * (1 - c), A0 + alpha * dt - alpha / beta * s,
                    V0 + A0 * dt + alpha * 0.5 * dt * dt + alpha / b2 * c - alpha / b2,
                    max(0.0, P0 + V0 * dt + 0.5 * A0 * dt * dt - alpha / b2 * dt + alpha * dt ** 3 / 6.0
                        + alpha / (b2 * beta) * s))
        AT = alpha * tj
        VT = alpha * (tj * tj * 0.5 - 2.0 / b2)
        PT = alpha * (-tj / b2 + tj ** 3 / 6.0)
        u = dt + tj
        c, s = math.cos(beta * u), math.sin(beta * u)
        return (alpha * (1 - c), (A0 - AT) + alpha * u - alpha / beta * s,
                (V0 - VT) + (A0 - AT) * dt + 0.5 * alpha * u * u + alpha / b2 * c - alpha / b2,
                max(0.0, (P0 - PT) + (V0 - VT) * dt + 0.5 * (A0 - AT) * dt * dt - alpha / b2 * u
                    + alpha / 6.0 * u ** 3 + alpha / (b2 * beta) * s))

    def state_at(self, t: float) -> tuple[float, float, float, float, float, float]:
        """(pos_n, pos_e, vel_n, vel_e, acc_n, acc_e) relative to the leg's origin at time t."""
        _, a, v, p = self.javp(t)
        return p * self.ux, p * self.uy, v * self.ux, v * self.uy, a * self.ux, a * self.uy

    def advance(self, dt: float) -> None:
        self.time = min(self.time + dt, self.time_end)

    @property
    def time_end(self) -> float:
        return self.t[_DECEL_END] if self.n == _NSEG else 0.0

    @property
    def time_remaining(self) -> float:
        return self.t[_DECEL_END] - self.time if self.n == _NSEG else 0.0

    @property
    def time_accel_end(self) -> float:
        return self.t[_ACCEL_END] if self.n == _NSEG else 0.0

    @property
    def time_decel_start(self) -> float:
        return self.t[_CONST] if self.n == _NSEG else 0.0

    @property
    def finished(self) -> bool:
        return self.time >= self.time_end


def advance_legs(this: SCurve, prev: SCurve, nxt: SCurve, wp_radius: float, accel_corner: float, fast: bool,
                 dt: float) -> tuple[list[float], bool]:
    """SCurve::advance_target_along_track: the target (pos, vel, accel, relative to this leg's origin)
    summing the previous leg's tail, this leg and the next leg's start; True once past the corner apex."""
    prev.advance(dt)
    pn, pe, vn, ve, an, ae = prev.state_at(prev.time)
    tgt = [pn - prev.dx, pe - prev.dy, vn, ve, an, ae]
    this.advance(dt)
    _add(tgt, this.state_at(this.time))
    finished = this.finished
    remaining = this.time_remaining
    if fast and nxt.time == 0.0 and this.time >= this.time_decel_start and remaining <= nxt.time_accel_end:
        mid = [-this.dx, -this.dy, 0.0, 0.0, 0.0, 0.0]
        _add(mid, this.state_at(this.time + remaining * 0.5))
        _add(mid, nxt.state_at(remaining * 0.5))
        speed_min = min(this.vel_max, nxt.vel_max)
        if (math.hypot(mid[0], mid[1]) < wp_radius and math.hypot(mid[2], mid[3]) < speed_min
                and math.hypot(mid[4], mid[5]) < accel_corner):
            nxt.advance(dt)
            _add(tgt, nxt.state_at(nxt.time))
    elif nxt.time != 0.0:
        nxt.advance(dt)
        _add(tgt, nxt.state_at(nxt.time))
        if nxt.time >= this.time_remaining:
            finished = True
    return tgt, finished


def _add(acc: list[float], v: Sequence[float]) -> None:
    for i in range(6):
        acc[i] += v[i]


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """AP_Math sqrt_controller (scalar): linear near zero, sqrt beyond, never overshooting in one step."""
    if second_ord_lim <= 0:
        out = error * p
    elif p == 0:
        out = math.copysign(_safe_sqrt(2.0 * second_ord_lim * abs(error)), error)
    else:
        linear_dist = second_ord_lim / (p * p)
        if abs(error) > linear_dist:
            out = math.copysign(_safe_sqrt(2.0 * second_ord_lim * (abs(error) - linear_dist * 0.5)), error)
        else:
            out = error * p
    if dt > 0:
        return max(-abs(error) / dt, min(abs(error) / dt, out))
    return out


def inv_sqrt_controller(output: float, p: float, D_max: float) -> float:
    """AP_Math inv_sqrt_controller: the error that sqrt_controller turns into `output`."""
    if D_max > 0 and p == 0:
        return output * output / (2.0 * D_max)
    if D_max <= 0 and p != 0:
        return output / p
    if D_max <= 0 and p == 0:
        return 0.0
    linear_velocity = D_max / p
    if abs(output) < linear_velocity:
        return output / p
    linear_dist = D_max / (p * p)
    stopping_dist = linear_dist * 0.5 + output * output / (2.0 * D_max)
    return stopping_dist if output > 0 else -stopping_dist


@dataclass(frozen=True)
class NavParams:
    """Rover parameters that shape navigation (names as in ArduPilot), read once per update."""

    wp_speed: float = 2.0
    wp_radius: float = 2.0
    wp_accel: float = 0.0
    wp_jerk: float = 0.0
    turn_radius: float = 0.9
    atc_accel_max: float = 1.0
    atc_decel_max: float = 0.0
    atc_turn_max_g: float = 0.6
    atc_str_rat_max: float = 120.0
    psc_pos_p: float = 0.2
    atc_str_ang_p: float = 2.0
    atc_str_acc_max: float = 120.0

    @staticmethod
    def from_params(get: Callable[[str, float], float]) -> NavParams:
        """From a parameter lookup get(name, default)."""
        d = NavParams()
        return NavParams(get("WP_SPEED", d.wp_speed), get("WP_RADIUS", d.wp_radius), get("WP_ACCEL", d.wp_accel),
                         get("WP_JERK", d.wp_jerk), get("TURN_RADIUS", d.turn_radius),
                         get("ATC_ACCEL_MAX", d.atc_accel_max), get("ATC_DECEL_MAX", d.atc_decel_max),
                         get("ATC_TURN_MAX_G", d.atc_turn_max_g), get("ATC_STR_RAT_MAX", d.atc_str_rat_max),
                         get("PSC_POS_P", d.psc_pos_p), get("ATC_STR_ANG_P", d.atc_str_ang_p),
                         get("ATC_STR_ACC_MAX", d.atc_str_acc_max))

    @property
    def accel_max(self) -> float:
        """WP_ACCEL within the attitude controller's lowest of ATC_ACCEL_MAX/ATC_DECEL_MAX."""
        decel = self.atc_decel_max if self.atc_decel_max > 0 else self.atc_accel_max
        atc = min(self.atc_accel_max, decel)
        if not atc > 0:
            atc = ACCEL_NO_LIMIT
        return min(self.wp_accel, atc) if self.wp_accel > 0 else atc

    @property
    def jerk_max(self) -> float:
        return self.wp_jerk if self.wp_jerk > 0 else self.accel_max

    @property
    def lat_accel_max(self) -> float:
        return self.atc_turn_max_g * GRAVITY


@dataclass(frozen=True)
class Kinematics:
    """What the navigation controllers read from the estimate: metres north/east, m/s, yaw clockwise from north."""

    north: float
    east: float
    vn: float
    ve: float
    yaw: float
    speed: float


class SpeedLimiter:
    """AR_AttitudeControl::get_desired_speed_accel_limited: the desired speed moves at most ATC_ACCEL_MAX/s
    (ATC_DECEL_MAX when slowing)."""

    def __init__(self) -> None:
        self.speed = 0.0

    def limit(self, target: float, dt: float, p: NavParams) -> float:
        accel = p.atc_accel_max
        decel = p.atc_decel_max if p.atc_decel_max > 0 else accel
        slowing = abs(target) < abs(self.speed)
        limit = (decel if slowing else accel) * dt
        if limit > 0:
            target = max(self.speed - limit, min(self.speed + limit, target))
        self.speed = target
        return target


def turn_rate_from_lat_accel(lat_accel: float, speed: float, p: NavParams) -> float:
    """AR_AttitudeControl: turn rate = lateral acceleration / max(speed, 1 m/s), within ATC_STR_RAT_MAX and
    the lateral acceleration limit."""
    s = speed if abs(speed) >= STEER_SPEED_MIN else math.copysign(STEER_SPEED_MIN, speed if speed else 1.0)
    rate = lat_accel / s
    limit = math.radians(p.atc_str_rat_max) if p.atc_str_rat_max > 0 else math.inf
    limit = min(limit, p.lat_accel_max / max(abs(speed), STEER_SPEED_MIN))
    return max(-limit, min(limit, rate))


def turn_rate_from_heading(heading: float, yaw: float, p: NavParams) -> float:
    """AR_AttitudeControl::get_turn_rate_from_heading: ATC_STR_ANG_P times the heading error, no faster
    than can be slowed to zero at ATC_STR_ACC_MAX by the time the heading is reached."""
    err = (heading - yaw + math.pi) % (2 * math.pi) - math.pi
    rate = p.atc_str_ang_p * err
    if p.atc_str_acc_max > 0:
        limit = _safe_sqrt(2.0 * abs(err) * math.radians(p.atc_str_acc_max))
        rate = max(-limit, min(limit, rate))
    return rate


def shape_turn_rate(rate: float, previous: float, speed: float, dt: float, p: NavParams) -> float:
    """AR_AttitudeControl::get_steering_out_rate's target: the turn rate changes at most ATC_STR_ACC_MAX,
    within ATC_STR_RAT_MAX and the lateral acceleration ATC_TURN_MAX_G allows at `speed` (not below 1 deg/s)."""
    if p.atc_str_acc_max > 0:
        change = math.radians(p.atc_str_acc_max) * dt
        rate = max(previous - change, min(previous + change, rate))
    if p.atc_str_rat_max > 0:
        limit = math.radians(p.atc_str_rat_max)
        rate = max(-limit, min(limit, rate))
    limit = max(p.lat_accel_max / max(abs(speed), STEER_SPEED_MIN), math.radians(1.0))
    return max(-limit, min(limit, rate))


class PosControl:
    """AR_PosControl: target position/velocity/acceleration -> desired speed and turn rate."""

    def __init__(self) -> None:
        self.speed_max = 0.0
        self.accel_max = 0.0
        self.lat_accel_max = 0.0
        self.jerk_max = 0.0
        self.target = [0.0] * 6
        self.vel_err_f = [0.0, 0.0]
        self.limiter = SpeedLimiter()
        self.active = False
        self.reversed = False

    def set_limits(self, speed: float, accel: float, lat_accel: float, jerk: float) -> None:
        self.speed_max, self.accel_max, self.lat_accel_max, self.jerk_max = (max(v, 0.0) for v in
                                                                              (speed, accel, lat_accel, jerk))

    def init(self, k: Kinematics) -> None:
        self.target = [k.north, k.east, k.vn, k.ve, 0.0, 0.0]
        self.vel_err_f = [0.0, 0.0]
        self.active = True
        self.reversed = False

    def pos_error(self, k: Kinematics) -> tuple[float, float]:
        return self.target[0] - k.north, self.target[1] - k.east

    def update(self, k: Kinematics, dt: float, p: NavParams) -> tuple[float, float]:
        """(desired speed m/s, negative backwards, desired turn rate rad/s, positive clockwise); reversed
        (DO_SET_REVERSE), the speed is the backward component of the desired velocity."""
        kp = p.psc_pos_p
        d1 = min(self.accel_max, self.lat_accel_max)
        en, ee = self.pos_error(k)
        err = math.hypot(en, ee)
        err_max = inv_sqrt_controller(self.speed_max, kp, d1)
        if err_max > 0 and err > err_max:
            en, ee, err = en * err_max / err, ee * err_max / err, err_max
        if err > 0:
            mag = sqrt_controller(err, kp, d1, dt)
            dvn, dve = en / err * mag, ee / err * mag
        else:
            dvn = dve = 0.0
        dvn += self.target[2]
        dve += self.target[3]
        sp = math.hypot(dvn, dve)
        if sp > self.speed_max > 0:
            dvn, dve, sp = dvn * self.speed_max / sp, dve * self.speed_max / sp, self.speed_max
        alpha = dt / (dt + 1.0 / (2 * math.pi * VEL_FILT_HZ)) if dt > 0 else 1.0
        for i, e in enumerate((dvn - k.vn, dve - k.ve)):
            self.vel_err_f[i] += alpha * (e - self.vel_err_f[i])
        an = VEL_P * self.vel_err_f[0] + self.target[4]
        ae = VEL_P * self.vel_err_f[1] + self.target[5]
        c, s = math.cos(k.yaw), math.sin(k.yaw)
        fwd_vel = dvn * c + dve * s
        lat_acc = -an * s + ae * c
        turn_speed_min = _safe_sqrt(p.lat_accel_max * 0.5 * p.turn_radius)
        if self.reversed:
            des_speed = min(-min(sp, turn_speed_min), fwd_vel)
        else:
            des_speed = max(min(sp, turn_speed_min), fwd_vel)
        speed = self.limiter.limit(des_speed, dt, p)
        return speed, turn_rate_from_lat_accel(lat_acc, speed, p)


class WPNav:
    """AR_WPNav with S-curves: legs planned one waypoint ahead of the destination, fast waypoints."""

    def __init__(self, params: NavParams, speed_max: float | None = None) -> None:
        self.p = params
        self.base_speed = max(SPEED_MIN, speed_max if speed_max and speed_max > 0 else params.wp_speed)
        self.pos = PosControl()
        self.pos.set_limits(self.base_speed, params.accel_max, params.lat_accel_max, params.jerk_max)
        self.prev = SCurve()
        self.this = SCurve()
        self.next = SCurve()
        self.origin: tuple[float, float] | None = None
        self.destination: tuple[float, float] | None = None
        self.fast = False
        self.reached = False
        self.track_scalar = 1.0
        self.last_speed_update = -math.inf
        self.now = 0.0

    def set_speed_max(self, speed: float) -> bool:
        if speed < SPEED_MIN:
            return False
        self.base_speed = speed
        return True

    def set_desired_location(self, k: Kinematics, dest: tuple[float, float],
                             next_dest: tuple[float, float] | None) -> None:
        """A new leg from the current destination (or the stopping point) to `dest`."""
        if self.destination is None or not self.reached:
            self.destination = (k.north, k.east)
            self.prev.init()
            self.this.init()
            self.next.init()
            self.pos.init(k)
        self.prev = self.this
        self.origin, self.destination = self.destination, dest
        self.reached = False
        sp, acc, jerk = self.pos.speed_max, self.pos.accel_max, self.pos.jerk_max
        if self.fast and not self.next.finished and self.next.n == _NSEG:
            self.this = self.next
        else:
            self.this = SCurve()
            self.this.calculate_track(dest[0] - self.origin[0], dest[1] - self.origin[1], sp, acc, SNAP_MAX, jerk)
        self.next = SCurve()
        self.fast = False
        if next_dest is not None:
            self.next.calculate_track(next_dest[0] - dest[0], next_dest[1] - dest[1], sp, acc, SNAP_MAX, jerk)
            self.fast = True

    def update_speed_max(self) -> None:
        p = self.p
        if (self.base_speed == self.pos.speed_max and p.accel_max == self.pos.accel_max
                and p.jerk_max == self.pos.jerk_max and p.lat_accel_max == self.pos.lat_accel_max):
            return
        if self.now - self.last_speed_update < SPEED_UPDATE_MIN_S:
            return
        self.last_speed_update = self.now
        self.pos.set_limits(self.base_speed, p.accel_max, p.lat_accel_max, p.jerk_max)
        self.this.set_speed_max(self.pos.speed_max)
        self.next.set_speed_max(self.pos.speed_max)

    def update(self, k: Kinematics, dt: float, now: float) -> tuple[float, float]:
        """One navigation step: (desired speed, desired turn rate)."""
        self.now = now
        self.update_speed_max()
        if self.origin is None or self.destination is None:
            return self.pos.limiter.limit(0.0, dt, self.p), 0.0
        vt = math.hypot(self.pos.target[2], self.pos.target[3])
        scaler = 1.0
        if vt > 0:
            un, ue = self.pos.target[2] / vt, self.pos.target[3] / vt
            en, ee = self.pos.pos_error(k)
            track_error = en * un + ee * ue
            track_velocity = k.vn * un + k.ve * ue
            scaler = max(0.0, min(1.0, 0.05 + (track_velocity - self.p.psc_pos_p * track_error) / vt))
        tc = self.pos.accel_max / self.pos.jerk_max if self.pos.jerk_max > 0 else 1.0
        self.track_scalar += (scaler - self.track_scalar) * (dt / tc)
        wp_radius = max(self.p.wp_radius, self.p.turn_radius)
        tgt, finished = advance_legs(self.this, self.prev, self.next, wp_radius, self.pos.lat_accel_max, self.fast,
                                     self.track_scalar * dt)
        if not self.pos.active:
            self.pos.init(k)
        on, oe = self.origin
        self.pos.target = [on + tgt[0], oe + tgt[1], tgt[2], tgt[3], tgt[4], tgt[5]]
        if not self.reached and finished:
            if self.fast:
                self.reached = True
            else:
                dn, de = self.destination
                near = math.hypot(k.north - dn, k.east - de) <= self.p.wp_radius
                self.reached = near or _past_finish_line((on, oe), (dn, de), (k.north, k.east))
        return self.pos.update(k, dt, self.p)


def _past_finish_line(origin: tuple[float, float], dest: tuple[float, float], pos: tuple[float, float]) -> bool:
    """Location::past_interval_finish_line: beyond the line through `dest` square to the track."""
    tn, te = dest[0] - origin[0], dest[1] - origin[1]
    return (pos[0] - dest[0]) * tn + (pos[1] - dest[1]) * te >= 0


# --- missions (AP_Mission + Rover/mode_auto.cpp) ----------------------------------------------------

NAV_WAYPOINT, DO_CHANGE_SPEED, DO_SET_REVERSE = 16, 178, 194
LOCATION_SCALING_M = 0.011131884502145034  # metres per 1e-7 degree of latitude (AP_Math)


def offset_ne(lat0_e7: int, lon0_e7: int, lat_e7: int, lon_e7: int) -> tuple[float, float]:
    """Location::get_distance_NE: metres north/east of (lat0, lon0), degrees·1e7 in."""
    scale = max(math.cos(math.radians((lat0_e7 + lat_e7) * 0.5e-7)), 0.01)
    return (lat_e7 - lat0_e7) * LOCATION_SCALING_M, (lon_e7 - lon0_e7) * LOCATION_SCALING_M * scale


def latlon_of(lat0_e7: int, lon0_e7: int, north: float, east: float) -> tuple[float, float]:
    """Location::offset: degrees·1e7 (as floats) north/east metres from (lat0, lon0)."""
    dlat = north / LOCATION_SCALING_M
    scale = max(math.cos(math.radians(lat0_e7 * 1e-7 + dlat * 0.5e-7)), 0.01)
    return lat0_e7 + dlat, lon0_e7 + east / (LOCATION_SCALING_M * scale)


@dataclass(frozen=True)
class Step:
    """One mission item as the executor sees it."""

    seq: int
    command: int
    north: float = 0.0
    east: float = 0.0
    param1: float = 0.0
    param2: float = 0.0


class Events:
    """What navigation tells the ground station: texts, items reached, mission current, completion."""

    def __init__(self) -> None:
        self.items: list[tuple] = []

    def text(self, severity: int, message: str) -> None:
        self.items.append(("text", severity, message))

    def reached(self, seq: int) -> None:
        self.items.append(("reached", seq))

    def current(self, seq: int) -> None:
        self.items.append(("current", seq))

    def complete(self) -> None:
        self.items.append(("complete",))


SEV_NOTICE, SEV_INFO, SEV_WARNING = 5, 6, 4


class AutoMission:
    """Rover's AUTO: NAV_WAYPOINTs as S-curve legs (the next NAV item's location known, so waypoints
    complete "fast"), DO_CHANGE_SPEED and DO_SET_REVERSE items between NAV k-1 and NAV k run when NAV k-1 completes,
    "Mission Complete" after the last NAV item. Unknown commands are skipped."""

    def __init__(self, steps: Sequence[Step], start_seq: int, wpnav: WPNav) -> None:
        self.steps = {s.seq: s for s in steps}
        self.last_seq = max(self.steps) if self.steps else 0
        self.nav = wpnav
        self.current: Step | None = None
        self.done = False
        self.start_seq = max(1, start_seq)

    def _next_nav(self, after: int) -> Step | None:
        for seq in range(after + 1, self.last_seq + 1):
            s = self.steps.get(seq)
            if s is not None and s.command == NAV_WAYPOINT:
                return s
        return None

    def _run_do(self, s: Step, ev: Events) -> None:
        if s.command == DO_CHANGE_SPEED:
            ev.text(SEV_INFO, f"Mission: {s.seq} ChangeSpeed")
            if s.param2 >= SPEED_MIN and self.nav.set_speed_max(s.param2):
                ev.text(SEV_INFO, f"speed: {s.param2:.1f} m/s")
        elif s.command == DO_SET_REVERSE:
            ev.text(SEV_INFO, f"Mission: {s.seq} SetReverse")
            self.nav.pos.reversed = s.param1 != 0

    def _advance(self, k: Kinematics, from_seq: int, ev: Events) -> None:
        """Run the DO items after from_seq up to the next NAV item, then start it (or finish)."""
        seq = from_seq + 1
        while seq <= self.last_seq:
            s = self.steps.get(seq)
            if s is not None and s.command == NAV_WAYPOINT:
                break
            if s is not None:
                self._run_do(s, ev)
            seq += 1
        nav = self.steps.get(seq) if seq <= self.last_seq else None
        if nav is None:
            self.current = None
            self.done = True
            ev.reached(self.last_seq)
            ev.text(SEV_NOTICE, "Mission Complete")
            ev.complete()
            return
        ev.text(SEV_INFO, f"Mission: {nav.seq} WP")
        ev.reached(nav.seq - 1)
        ev.current(nav.seq)
        self.current = nav
        following = self._next_nav(nav.seq)
        self.nav.set_desired_location(k, (nav.north, nav.east),
                                      None if following is None or nav.param1 > 0 else (following.north, following.east))

    def start(self, k: Kinematics, ev: Events) -> None:
        self._advance(k, self.start_seq - 1, ev)

    def update(self, k: Kinematics, dt: float, now: float, ev: Events) -> tuple[float, float]:
        if self.done or self.current is None:
            return self.nav.pos.limiter.limit(0.0, dt, self.nav.p), 0.0
        out = self.nav.update(k, dt, now)
        if self.nav.reached:
            done = self.current
            ev.text(SEV_INFO, f"Reached waypoint #{done.seq}")
            self._advance(k, done.seq, ev)
        return out


class GuidedTarget:
    """Rover's GUIDED: a position target is driven to with the position controller's input shaping
    (no timeout); heading-and-speed and turn-rate-and-speed targets are dropped after 3 s without a new
    one ("target not received last 3secs, stopping"), as Rover/mode_guided.cpp does."""

    def __init__(self, wpnav: WPNav) -> None:
        self.nav = wpnav
        self.dest: tuple[float, float] | None = None
        self.heading: float | None = None
        self.turn_rate: float | None = None
        self.speed = 0.0
        self.att_time = 0.0
        self.reached = False
        self.desired_rate = 0.0
        self.shape = [0.0] * 4  # shaped target: north, east, vn, ve

    def set_position(self, k: Kinematics, north: float, east: float, now: float) -> None:
        if self.dest is None:
            self.shape = [k.north, k.east, k.vn, k.ve]
            self.nav.pos.init(k)
        self.dest, self.heading, self.turn_rate, self.reached = (north, east), None, None, False

    def set_heading_and_speed(self, heading: float, speed: float, now: float) -> None:
        """Heading (rad, clockwise from north) and speed (m/s, negative backwards)."""
        self.heading, self.turn_rate, self.speed, self.att_time, self.dest = heading, None, speed, now, None

    def set_turn_rate_and_speed(self, rate: float, speed: float, now: float) -> None:
        """Turn rate (rad/s, clockwise positive) and speed (m/s)."""
        self.turn_rate, self.heading, self.speed, self.att_time, self.dest = rate, None, speed, now, None

    def set_velocity(self, vn: float, ve: float, now: float) -> None:
        """A velocity target as Rover takes it: the heading of (vn, ve) at its length."""
        self.set_heading_and_speed(math.atan2(ve, vn), math.hypot(vn, ve), now)

    def update(self, k: Kinematics, dt: float, now: float, ev: Events) -> tuple[float, float]:
        p = self.nav.p
        pos = self.nav.pos
        if self.heading is not None or self.turn_rate is not None:
            if now - self.att_time > GUIDED_TIMEOUT_S:
                ev.text(SEV_WARNING, "target not received last 3secs, stopping")
                self.heading = self.turn_rate = None
                self.desired_rate = 0.0
            else:
                if self.turn_rate is not None:
                    rate = self.turn_rate
                else:
                    rate = turn_rate_from_heading(self.heading, k.yaw, p)
                self.desired_rate = shape_turn_rate(rate, self.desired_rate, k.speed, dt, p)
                return pos.limiter.limit(self.speed, dt, p), self.desired_rate
        if self.dest is None or self.reached:
            return pos.limiter.limit(0.0, dt, p), 0.0
        # input shaping: the target moves toward the destination within speed and acceleration limits
        dn, de = self.dest[0] - self.shape[0], self.dest[1] - self.shape[1]
        dist = math.hypot(dn, de)
        accel = max(min(pos.accel_max, pos.lat_accel_max), 1e-3)
        want = min(pos.speed_max, math.sqrt(2.0 * accel * dist), dist / dt if dt > 0 else math.inf)
        wn, we = (dn / dist * want, de / dist * want) if dist > 0 else (0.0, 0.0)
        cn, ce = wn - self.shape[2], we - self.shape[3]
        c = math.hypot(cn, ce)
        if c > accel * dt:
            cn, ce = cn * accel * dt / c, ce * accel * dt / c
        an, ae = cn / dt if dt else 0.0, ce / dt if dt else 0.0
        self.shape[2] += cn
        self.shape[3] += ce
        self.shape[0] += self.shape[2] * dt
        self.shape[1] += self.shape[3] * dt
        if math.hypot(self.dest[0] - self.shape[0], self.dest[1] - self.shape[1]) < 0.005:
            self.shape = [self.dest[0], self.dest[1], 0.0, 0.0]
        pos.target = [self.shape[0], self.shape[1], self.shape[2], self.shape[3], an, ae]
        out = pos.update(k, dt, p)
        en, ee = pos.pos_error(k)
        if dist < 0.01 and math.hypot(en, ee) < p.wp_radius:
            self.reached = True
            ev.reached(0)
        return out


class Driver:
    """The driving vehicle: truth state (rover_model), the active navigation (AUTO mission, GUIDED target
    or stopped), stepped in vehicle time. Parameters are read through `param(name, default)` at every
    (re)start so PARAM_SET takes effect as on Rover."""

    def __init__(self, model: RoverModel, param: Callable[[str, float], float], home_e7: tuple[int, int],
                 heading_deg: float = 0.0, seed: int | str = 0, estimate_sigma_m: float = 0.018,
                 estimate_tau_s: float = 30.0) -> None:
        self.model = model
        self.estimate_sigma_m = estimate_sigma_m
        self.estimate_tau_s = estimate_tau_s
        self.param = param
        self.home_e7 = home_e7
        self.state = RoverState(yaw=math.radians(heading_deg))
        self.active: AutoMission | GuidedTarget | None = None
        self.limiter = SpeedLimiter()
        self.move_after = 0.0
        self.wpnav: WPNav | None = None
        self.rng = random.Random(hashlib.sha256(f"{seed}:drive".encode()).digest())
        self.estimate_error = 0.0
        self.coasting = False

    def kinematics(self) -> Kinematics:
        """The estimate the controllers use: truth shifted sideways by a slowly wandering EKF error."""
        s = self.state
        e = self.estimate_error
        return Kinematics(s.north - e * math.sin(s.yaw), s.east + e * math.cos(s.yaw), s.vn, s.ve, s.yaw, s.speed)

    def estimate_latlon_e7(self) -> tuple[float, float]:
        """The estimated position in degrees·1e7 (what GLOBAL_POSITION_INT reports)."""
        k = self.kinematics()
        return latlon_of(self.home_e7[0], self.home_e7[1], k.north, k.east)

    def latlon_e7(self) -> tuple[float, float]:
        """The truth position in degrees·1e7."""
        return latlon_of(self.home_e7[0], self.home_e7[1], self.state.north, self.state.east)

    def params(self) -> NavParams:
        return NavParams.from_params(self.param)

    def _new_wpnav(self, speed: float | None = None) -> WPNav:
        self.wpnav = WPNav(self.params(), speed)
        self.wpnav.pos.limiter.speed = self.state.speed
        return self.wpnav

    def start_auto(self, items: Sequence[tuple[int, int, int, int, float, float]], seq: int, now: float,
                   ev: Events) -> None:
        """Enter AUTO at `seq`: items are (seq, command, lat_e7, lon_e7, param1, param2); speed from WP_SPEED."""
        steps = []
        for s, cmd, lat, lon, p1, p2 in items:
            n, e = offset_ne(self.home_e7[0], self.home_e7[1], lat, lon) if cmd == NAV_WAYPOINT else (0.0, 0.0)
            steps.append(Step(s, cmd, n, e, p1, p2))
        self.move_after = now + self.model.start_latency_s
        mission = AutoMission(steps, seq, self._new_wpnav())
        self.active = mission
        mission.start(self.kinematics(), ev)

    def start_guided(self) -> GuidedTarget:
        self.active = GuidedTarget(self._new_wpnav())
        return self.active

    def set_speed(self, speed: float) -> bool:
        """MAV_CMD_DO_CHANGE_SPEED: the new limit for the running navigation (applied within 500 ms)."""
        return self.wpnav is not None and self.wpnav.set_speed_max(speed)

    def stop(self) -> None:
        """HOLD, MANUAL without sticks, disarm: zero throttle and centred steering (Rover/mode_hold.cpp),
        so the rover coasts to a stop on its drag."""
        self.brake()
        self.coasting = True

    def brake(self) -> None:
        """Mode::stop_vehicle (end of a mission): the desired speed falls to zero within ATC_DECEL_MAX."""
        if self.wpnav is not None:
            self.limiter.speed = self.wpnav.pos.limiter.speed
        self.active = None
        self.wpnav = None
        self.coasting = False

    def step(self, dt: float, now: float, ev: Events) -> None:
        k = self.kinematics()
        if self.active is not None:
            speed, rate = self.active.update(k, dt, now, ev)
            if isinstance(self.active, AutoMission) and self.active.done:
                self.brake()
            if now < self.move_after:
                speed, rate = 0.0, 0.0
                if self.wpnav is not None:
                    self.wpnav.pos.limiter.speed = 0.0
        elif self.coasting:
            self.state = step(self.state, Demand(coast=True), dt, self.model)
            self.limiter.speed = self.state.speed
            self._wander(dt)
            return
        else:
            speed, rate = self.limiter.limit(0.0, dt, self.params()), 0.0
        self.state = step(self.state, Demand(speed, rate), dt, self.model)
        self._wander(dt)

    def _wander(self, dt: float) -> None:
        if self.estimate_sigma_m > 0:
            tau = self.estimate_tau_s
            self.estimate_error += (-self.estimate_error * dt / tau
                                    + self.estimate_sigma_m * math.sqrt(2 * dt / tau) * self.rng.gauss(0.0, 1.0))
