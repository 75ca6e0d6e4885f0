"""A car-like rover: kinematic bicycle within the fleet file's limits, driven by speed and turn-rate demands.

Pure and deterministic: `step(state, demand, dt, model)` returns the next state. The demands are what
Rover's navigation asks of its speed and steering controllers; `RoverModel` holds the vehicle's limits
(wheelbase, steering angle, steering rate, speed, acceleration) and how those controllers respond
(first-order lags), with a seeded per-robot variation (`varied`) so robots started together drift apart.
"""
from __future__ import annotations

import hashlib
import math
import random
from dataclasses import dataclass, replace
from typing import Any


@dataclass(frozen=True)
class RoverModel:
    """Limits of the vehicle and response of its speed and steering controllers (SI units, radians).

    The response defaults were calibrated against ArduRover 4.7 SITL driving the F5 missions of
    paper-n3 (bench/drive.py): speed lag, steering-rate controller (feed-forward, P, I as Rover's
    ATC_STR_RAT_* through a plant like SITL's rover), a slow yaw disturbance, 0.5 % slow speed control
    and the delay from AUTO to the first motion. With zero throttle (HOLD, disarmed) the speed decays
    as SITL's rover does, v' = -v / coast_tau_s (SIM_Rover: max_speed / max_accel = 20 / 10 s)."""

    wheelbase_m: float = 1.2
    max_steer_rad: float = math.radians(30.0)
    max_steer_rate_rad_s: float = math.radians(45.0)
    max_speed_m_s: float = 3.5
    max_accel_m_s2: float = 1.0
    speed_tau_s: float = 0.25
    steer_tau_s: float = 0.1
    speed_scale: float = 0.995
    start_latency_s: float = 1.0
    yaw_disturbance_rad_s: float = 0.02
    yaw_disturbance_period_s: float = 600.0
    yaw_disturbance_phase: float = 0.0
    steer_ff_per_m_s: float = 0.83
    steer_p: float = 0.2
    steer_i: float = 0.6
    steer_plant_radius_m: float = 0.9
    coast_tau_s: float = 2.0

    @staticmethod
    def from_vehicle(v: Any, **response: float) -> RoverModel:
        """The fleet file's vehicle limits (a missionkit.fleet.Vehicle, or anything with its wheelbase_m,
        max_steer_deg, max_steer_rate_deg_s, max_speed_m_s, max_accel_m_s2), with the controller
        response given (or the calibrated defaults)."""
        return RoverModel(wheelbase_m=v.wheelbase_m, max_steer_rad=math.radians(v.max_steer_deg),
                          max_steer_rate_rad_s=math.radians(v.max_steer_rate_deg_s), max_speed_m_s=v.max_speed_m_s,
                          max_accel_m_s2=v.max_accel_m_s2, **response)

    @property
    def min_turn_radius_m(self) -> float:
        """L / tan(max steer): the tightest steady circle."""
        return self.wheelbase_m / math.tan(self.max_steer_rad)


def varied(model: RoverModel, seed: int | str, sysid: int, *, lag: float = 0.15, speed: float = 0.005,
           latency_s: float = 0.3) -> RoverModel:
    """A per-robot copy: response lags scaled by up to ±`lag`, speed by up to ±`speed`, and a start latency
    of up to `latency_s`, all drawn from (seed, sysid) so every run with the same seed is the same."""
    rng = random.Random(hashlib.sha256(f"{seed}:{sysid}:rover".encode()).digest())
    return replace(model,
                   speed_tau_s=model.speed_tau_s * (1 + rng.uniform(-lag, lag)),
                   steer_tau_s=model.steer_tau_s * (1 + rng.uniform(-lag, lag)),
                   speed_scale=model.speed_scale * (1 + rng.uniform(-speed, speed)),
                   start_latency_s=model.start_latency_s + rng.uniform(0.0, latency_s),
                   yaw_disturbance_phase=rng.uniform(0.0, 2 * math.pi))


@dataclass(frozen=True)
class RoverState:
    """Truth: metres north/east of the origin, yaw (rad, clockwise from north), speed (m/s, forward
    positive), front steering angle (rad, positive to the right) and vehicle time (s)."""

    north: float = 0.0
    east: float = 0.0
    yaw: float = 0.0
    speed: float = 0.0
    steer: float = 0.0
    t: float = 0.0
    disturbance: float = 0.0
    steer_integrator: float = 0.0

    @property
    def vn(self) -> float:
        return self.speed * math.cos(self.yaw)

    @property
    def ve(self) -> float:
        return self.speed * math.sin(self.yaw)

    def yaw_rate(self, model: RoverModel) -> float:
        """Turn rate of the bicycle: v·tan(δ)/L (rad/s, clockwise positive)."""
        return self.speed * math.tan(self.steer) / model.wheelbase_m


@dataclass(frozen=True)
class Demand:
    """What the controllers are asked for: forward speed (m/s) and turn rate (rad/s, clockwise positive);
    `coast`: no throttle and centred steering (Rover's HOLD), the speed left to drag."""

    speed: float = 0.0
    turn_rate: float = 0.0
    coast: bool = False


STOP = Demand()


def steer_for(turn_rate: float, speed: float, model: RoverModel) -> float:
    """The steering angle that turns at `turn_rate` at `speed` (held when nearly stopped)."""
    if abs(speed) < 1e-3:
        return math.nan
    return math.atan(model.wheelbase_m * turn_rate / speed)


def steering_loop(state: RoverState, demand_rate: float, dt: float, model: RoverModel) -> tuple[float, float]:
    """Rover's steering-rate controller (feed-forward, P, I) through the plant: the turn rate it gets,
    as a turn-rate target for the bicycle, and the new integrator. Feed-forward alone gives
    steer_ff_per_m_s·v of the demand (under-steer below ~1.2 m/s on SITL), the integrator closes the rest."""
    v = abs(state.speed)
    plant = v / model.steer_plant_radius_m
    rate = state.yaw_rate(model)
    err = demand_rate - rate
    integ = state.steer_integrator + model.steer_i * plant * err * dt
    limit = math.tan(model.max_steer_rad) * max(v, 0.1) / model.wheelbase_m
    integ = max(-limit, min(limit, integ))
    return model.steer_ff_per_m_s * v * demand_rate + model.steer_p * plant * err + integ, integ


def step(state: RoverState, demand: Demand, dt: float, model: RoverModel) -> RoverState:
    """Advance the vehicle by dt: speed lags the demand (within max accel and max speed), steering lags
    the angle that gives the demanded turn rate (within max steer and max steer rate), then the bicycle
    moves at the mean speed and heading over the step. A slow sinusoidal yaw-rate disturbance
    (`yaw_disturbance_*`, per unit of speed up to 1 m/s) stands for what makes a real rover hold a small
    offset from its track, which the position controller rejects in proportion to PSC_POS_P."""
    if demand.coast:
        return _coast(state, dt, model)
    vmax = model.max_speed_m_s
    target_v = max(-vmax, min(vmax, demand.speed * model.speed_scale))
    alpha_v = 1.0 - math.exp(-dt / model.speed_tau_s) if model.speed_tau_s > 0 else 1.0
    dv = (target_v - state.speed) * alpha_v
    amax = model.max_accel_m_s2 * dt
    speed = state.speed + max(-amax, min(amax, dv))
    rate_target, integ = demand.turn_rate, state.steer_integrator
    if model.steer_ff_per_m_s > 0:
        rate_target, integ = steering_loop(state, demand.turn_rate, dt, model)
    delta_target = steer_for(rate_target, max(abs(speed), abs(demand.speed)) * (1 if speed >= 0 else -1), model)
    if math.isnan(delta_target):
        delta_target = state.steer
    delta_target = max(-model.max_steer_rad, min(model.max_steer_rad, delta_target))
    alpha_s = 1.0 - math.exp(-dt / model.steer_tau_s) if model.steer_tau_s > 0 else 1.0
    ds = (delta_target - state.steer) * alpha_s
    rmax = model.max_steer_rate_rad_s * dt
    steer = state.steer + max(-rmax, min(rmax, ds))
    v_mid = 0.5 * (state.speed + speed)
    dist = model.yaw_disturbance_rad_s * math.sin(2 * math.pi * state.t / model.yaw_disturbance_period_s
                                                  + model.yaw_disturbance_phase)
    yaw_rate = v_mid * math.tan(0.5 * (state.steer + steer)) / model.wheelbase_m + dist * min(abs(v_mid), 1.0)
    yaw_mid = state.yaw + 0.5 * yaw_rate * dt
    yaw = (state.yaw + yaw_rate * dt + math.pi) % (2 * math.pi) - math.pi
    return RoverState(state.north + v_mid * math.cos(yaw_mid) * dt, state.east + v_mid * math.sin(yaw_mid) * dt,
                      yaw, speed, steer, state.t + dt, dist, integ)


def _coast(state: RoverState, dt: float, model: RoverModel) -> RoverState:
    """Zero throttle, steering centred at the steering-rate limit: speed decays exponentially (drag)."""
    decay = math.exp(-dt / model.coast_tau_s) if model.coast_tau_s > 0 else 0.0
    speed = state.speed * decay
    rmax = model.max_steer_rate_rad_s * dt
    steer = state.steer - max(-rmax, min(rmax, state.steer))
    v_mid = 0.5 * (state.speed + speed)
    yaw_rate = v_mid * math.tan(0.5 * (state.steer + steer)) / model.wheelbase_m
    yaw_mid = state.yaw + 0.5 * yaw_rate * dt
    yaw = (state.yaw + yaw_rate * dt + math.pi) % (2 * math.pi) - math.pi
    return RoverState(state.north + v_mid * math.cos(yaw_mid) * dt, state.east + v_mid * math.sin(yaw_mid) * dt,
                      yaw, speed, steer, state.t + dt, 0.0, 0.0)
