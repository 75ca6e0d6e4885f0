"""Bench: the GUIDED velocity-target response of real ArduRover SITL and of the mock, side by side.

One real SITL instance and one in-process MockRover are driven through the same scripted sequences of
SET_POSITION_TARGET_GLOBAL_INT, velocity only (type_mask 0xDC7), at 10 Hz of vehicle time:
  speed     0 -> 1 -> 2.5 -> 0.5 -> 0 m/s on a fixed heading
  heading   steps of +30, -90, +180 deg at 1 and at 2.5 m/s
  sweep     the velocity direction rotating at 10, 20, 30, 45 deg/s at 1.5 m/s (circles)
  hold      2.5 m/s, then HOLD (stop distance), then GUIDED again
  timeout   2.5 m/s, then no more targets (Rover stops 3 s after the last one)
Headings of each sequence are relative to the vehicle's heading when it starts. Truth (SIMSTATE, stamped
with the latest ATTITUDE time_boot_ms) is recorded and reduced to: speed rise time and acceleration per
step, heading 63 % time and peak turn rate per step, steady circle radius per sweep rate, stop distances.
Both get the same parameters: SITL's defaults files (rover.parm beside the binary) plus --params.

Run: python bench/guided_fidelity.py [--binary PATH | env ARDUROVER] [--instance 30] [--speedup 3]
     [--params missions/params/rover-tracking.parm] [--only real|mock] [--save FILE | --load FILE]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from missionkit.link.upload import load_params  # noqa: E402
from sitl import launch_sitl  # noqa: E402
from sitl.mock import MockRover  # noqa: E402

VEL_ONLY = 0x0DC7
GUIDED, HOLD = 15, 4
RATE_HZ = 10.0
QUICK = dict(init_seconds=0.2, gps_fix_s=0.3, prearm_s=0.3, ekf_ready_s=0.4, home_delay_s=0.1)


@dataclass(frozen=True)
class Phase:
    """A stretch of the script: `speed` m/s toward `heading_deg` relative to the sequence's base heading,
    rotating at `rate_deg_s`; `send` False sends nothing; `mode` is set when the phase starts."""

    name: str
    seconds: float
    speed: float = 0.0
    heading_deg: float = 0.0
    rate_deg_s: float = 0.0
    send: bool = True
    mode: int | None = None
    new_base: bool = False


def script() -> list[Phase]:
    """The whole sequence; a phase with new_base takes the vehicle's heading then as the base."""
    out = [Phase("speed_1", 10, 1.0, new_base=True), Phase("speed_2.5", 10, 2.5), Phase("speed_0.5", 8, 0.5),
           Phase("speed_0", 6, 0.0)]
    for v in (1.0, 2.5):
        out += [Phase(f"straight_{v}", 6, v, new_base=True), Phase(f"hdg30_{v}", 8, v, 30.0),
                Phase(f"hdg-90_{v}", 10, v, -90.0), Phase(f"hdg180_{v}", 14, v, 180.0)]
    sweep = [(10.0, 45.0), (20.0, 22.5), (30.0, 15.0), (45.0, 10.0)]
    out.append(Phase("sweep_lead", 4, 1.5, new_base=True))
    for rate, secs in sweep:
        out.append(Phase(f"sweep_{rate:g}", secs, 1.5, rate_deg_s=rate))
    out += [Phase("hold_run", 10, 2.5, new_base=True), Phase("hold", 8, mode=HOLD, send=False),
            Phase("guided_again", 1, 0.0, mode=GUIDED),
            Phase("timeout_run", 10, 2.5, new_base=True), Phase("timeout", 9, send=False)]
    return out


class Session:
    """One vehicle over MAVLink: telemetry recorded against its time_boot_ms, targets paced by it."""

    def __init__(self, connection: str, sysid: int, on_idle: Callable[[], None] | None = None) -> None:
        self.conn = mavutil.mavlink_connection(connection, source_system=255, source_component=190)
        self.sysid = sysid
        self.boot_ms = 0
        self.yaw = 0.0
        self.truth: list[tuple[float, float, float, float]] = []  # vehicle s, lat e7, lon e7, yaw
        self.events: list[tuple[float, str]] = []
        self.mode: int | None = None
        self.on_idle = on_idle

    def pump(self) -> None:
        while (m := self.conn.recv_msg()) is not None:
            if m.get_srcSystem() != self.sysid or m.get_srcComponent() != 1:
                continue
            t = m.get_type()
            if t == "ATTITUDE":
                self.boot_ms = max(self.boot_ms, m.time_boot_ms)
                self.yaw = m.yaw
            elif t == "GLOBAL_POSITION_INT":
                self.boot_ms = max(self.boot_ms, m.time_boot_ms)
            elif t == "SIMSTATE":
                self.truth.append((self.boot_ms / 1000.0, m.lat, m.lng, m.yaw))
            elif t == "STATUSTEXT":
                self.events.append((self.boot_ms / 1000.0, m.text))
            elif t == "HEARTBEAT":
                self.mode = m.custom_mode

    def wait(self, vehicle_s: float, timeout_wall: float = 120.0) -> None:
        end_ms = self.boot_ms + vehicle_s * 1000
        deadline = time.monotonic() + timeout_wall
        while self.boot_ms < end_ms and time.monotonic() < deadline:
            self.pump()
            time.sleep(0.002)

    def command(self, cmd: int, *p: float) -> None:
        p = tuple(p) + (0.0,) * (7 - len(p))
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *p)

    def setup(self) -> None:
        self.conn.wait_heartbeat(timeout=30)
        for msgid, hz in ((mav.MAVLINK_MSG_ID_SIMSTATE, 25), (mav.MAVLINK_MSG_ID_ATTITUDE, 25),
                          (mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10)):
            self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz)
        deadline = time.monotonic() + 60
        while not self.truth and time.monotonic() < deadline:
            self.pump()
            time.sleep(0.01)
        self.wait(1.0)
        self.command(mav.MAV_CMD_DO_SET_MODE, 1, GUIDED)
        self.wait(0.5)
        self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        self.wait(2.0)

    def run(self, phases: list[Phase]) -> list[tuple[str, float, float]]:
        """Drive the script; the (name, start, base heading rad) of every phase in vehicle seconds."""
        marks = []
        base = self.yaw
        last_hb = 0.0
        for ph in phases:
            self.pump()
            start = self.boot_ms / 1000.0
            if ph.new_base:
                base = self.yaw
            if ph.mode is not None:
                self.command(mav.MAV_CMD_DO_SET_MODE, 1, ph.mode)
            marks.append((ph.name, start, base))
            k = 0
            while True:
                t_next = start + k / RATE_HZ
                if t_next >= start + ph.seconds:
                    break
                while self.boot_ms / 1000.0 < t_next:
                    self.pump()
                    time.sleep(0.001)
                if time.monotonic() - last_hb > 1.0:
                    last_hb = time.monotonic()
                    self.conn.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                if ph.send:
                    hdg = base + math.radians(ph.heading_deg + ph.rate_deg_s * k / RATE_HZ)
                    self.conn.mav.set_position_target_global_int_send(
                        0, self.sysid, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, VEL_ONLY, 0, 0, 0.0,
                        ph.speed * math.cos(hdg), ph.speed * math.sin(hdg), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
                k += 1
            if ph.heading_deg or ph.rate_deg_s:
                base += math.radians(ph.heading_deg + ph.rate_deg_s * ph.seconds)
        self.pump()
        marks.append(("end", self.boot_ms / 1000.0, base))
        return marks

    def close(self) -> None:
        self.conn.close()


SHOWN_PARAMS = ("WP_SPEED", "ATC_ACCEL_MAX", "ATC_DECEL_MAX", "ATC_STR_ANG_P", "ATC_STR_ACC_MAX", "ATC_STR_RAT_MAX",
                "ATC_STR_RAT_FF", "ATC_STR_RAT_P", "ATC_STR_RAT_I", "ATC_TURN_MAX_G", "ATC_STOP_SPEED", "PSC_POS_P")


def read_params(session: Session, names: tuple[str, ...] = SHOWN_PARAMS) -> dict[str, float | None]:
    """The values the vehicle answers for `names` (None: no answer)."""
    got: dict[str, float | None] = {}
    for name in names:
        got[name] = None
        for _ in range(3):
            session.conn.mav.param_request_read_send(session.sysid, 1, name.encode(), -1)
            msg = session.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
            if msg is not None and msg.param_id == name:
                got[name] = float(msg.param_value)
                break
    return got


def record(session: Session) -> dict:
    session.setup()
    params = read_params(session)
    marks = session.run(script())
    return {"truth": session.truth, "events": session.events, "marks": marks, "params": params}


def sitl_params(binary: str | None, extra: str | None) -> dict[str, float]:
    """What SITL runs with: its defaults files, then the extra parameter file."""
    found = launch_sitl.find_binary(binary)
    params: dict[str, float] = {}
    for f in found.defaults:
        params.update(load_params(f))
    if extra:
        params.update(load_params(extra))
    return params


def run_real(a) -> dict:
    extra = [Path(a.params).resolve()] if a.params else []
    fleet = launch_sitl.launch(1, binary=a.binary, first_instance=a.instance, speedup=a.speedup, params=extra,
                               until="ready", timeout_s=180)
    s = None
    try:
        s = Session(fleet.connections[0], fleet.instances[0].sysid)
        return record(s)
    finally:
        if s is not None:
            s.close()
        fleet.stop()


def run_mock(a, params: dict[str, float]) -> dict:
    mock = MockRover(params=params, speedup=a.mock_speedup, **QUICK).start()
    s = None
    try:
        s = Session(mock.gcs_connection, mock.sysid)
        return record(s)
    finally:
        if s is not None:
            s.close()
        mock.stop()


# --- analysis -------------------------------------------------------------------------------------

def tracks(log: dict) -> dict[str, np.ndarray]:
    """Truth resampled at 20 Hz: t, north, east (m from the first sample), yaw unwrapped, speed, turn rate."""
    tr = np.asarray(log["truth"], dtype=float)
    _, idx = np.unique(tr[:, 0], return_index=True)
    tr = tr[np.sort(idx)]
    lat0, lon0 = tr[0, 1], tr[0, 2]
    north = (tr[:, 1] - lat0) * 0.011131884502145034
    east = (tr[:, 2] - lon0) * 0.011131884502145034 * math.cos(math.radians(lat0 * 1e-7))
    t = np.arange(tr[0, 0], tr[-1, 0], 0.05)
    n = np.interp(t, tr[:, 0], north)
    e = np.interp(t, tr[:, 0], east)
    yaw = np.interp(t, tr[:, 0], np.unwrap(tr[:, 3]))
    k = 4
    speed = np.zeros_like(t)
    speed[k:-k] = np.hypot(n[2 * k:] - n[:-2 * k], e[2 * k:] - e[:-2 * k]) / (t[2 * k:] - t[:-2 * k])
    rate = np.gradient(yaw, t)
    return {"t": t, "n": n, "e": e, "yaw": yaw, "speed": speed, "rate": rate}


def _phase(log: dict, name: str) -> tuple[float, float, float]:
    marks = log["marks"]
    for i, (nm, start, base) in enumerate(marks):
        if nm == name:
            return start, marks[i + 1][1], base
    raise KeyError(name)


def _cross(t: np.ndarray, y: np.ndarray, level: float, rising: bool) -> float:
    hit = np.nonzero(y >= level if rising else y <= level)[0]
    return float(t[hit[0]]) if hit.size else math.nan


def speed_steps(log: dict, tk: dict) -> dict:
    """Per speed step: 10-90 % rise time, mean acceleration over it, and the settled speed."""
    out = {}
    prev = 0.0
    for name, target in (("speed_1", 1.0), ("speed_2.5", 2.5), ("speed_0.5", 0.5), ("speed_0", 0.0)):
        t0, t1, _ = _phase(log, name)
        m = (tk["t"] >= t0) & (tk["t"] < t1)
        t, v = tk["t"][m] - t0, tk["speed"][m]
        dv = target - prev
        rising = dv > 0
        a10 = _cross(t, v, prev + 0.1 * dv, rising)
        a90 = _cross(t, v, prev + 0.9 * dv, rising)
        settled = float(np.median(v[t > t[-1] - 2.0]))
        rise = a90 - a10
        out[name] = {"t10_s": round(a10, 2), "rise_10_90_s": round(rise, 2),
                     "accel_m_s2": round(0.8 * abs(dv) / rise, 2) if rise > 0 else math.nan,
                     "settled_m_s": round(settled, 3)}
        prev = settled
    return out


def heading_steps(log: dict, tk: dict) -> dict:
    """Per heading step: time to 63 % and 90 % of the step, peak turn rate, overshoot (deg)."""
    out = {}
    for v in (1.0, 2.5):
        for name in (f"hdg30_{v}", f"hdg-90_{v}", f"hdg180_{v}"):
            t0, t1, _ = _phase(log, name)
            m = (tk["t"] >= t0) & (tk["t"] < t1)
            t, yaw = tk["t"][m] - t0, np.degrees(tk["yaw"][m])
            rel = yaw - yaw[0]
            step = rel[-10:].mean()
            frac = rel / step if abs(step) > 1 else rel * 0
            out[name] = {"step_deg": round(float(step), 1),
                         "t63_s": round(_cross(t, frac, 0.632, True), 2),
                         "t90_s": round(_cross(t, frac, 0.9, True), 2),
                         "peak_rate_deg_s": round(float(np.degrees(np.abs(tk["rate"][m]).max())), 1),
                         "overshoot_deg": round(float(max(0.0, (frac.max() - 1.0) * abs(step))), 1)}
    return out


def circle_radius(n: np.ndarray, e: np.ndarray) -> float:
    a = np.column_stack([2 * n, 2 * e, np.ones_like(n)])
    (cn, ce, c), *_ = np.linalg.lstsq(a, n * n + e * e, rcond=None)
    return float(math.sqrt(c + cn * cn + ce * ce))


def sweeps(log: dict, tk: dict) -> dict:
    """Per sweep rate: steady radius (circle fit over the last 60 % of the phase), mean turn rate, speed."""
    out = {}
    for rate in (10, 20, 30, 45):
        t0, t1, _ = _phase(log, f"sweep_{rate}")
        m = (tk["t"] >= t0 + 0.4 * (t1 - t0)) & (tk["t"] < t1)
        out[f"sweep_{rate}"] = {"commanded_radius_m": round(1.5 / math.radians(rate), 2),
                                "radius_m": round(circle_radius(tk["n"][m], tk["e"][m]), 2),
                                "turn_rate_deg_s": round(float(np.degrees(np.abs(tk["rate"][m]).mean())), 1),
                                "speed_m_s": round(float(tk["speed"][m].mean()), 2)}
    return out


def _stop(tk: dict, t_from: float, t_until: float) -> tuple[float, float]:
    """(distance m, time s) from t_from until the speed first drops below 0.1 m/s."""
    m = (tk["t"] >= t_from) & (tk["t"] < t_until)
    t, n, e, v = tk["t"][m], tk["n"][m], tk["e"][m], tk["speed"][m]
    k = np.nonzero(v < 0.1)[0]
    j = int(k[0]) if k.size else len(t) - 1
    return float(math.hypot(n[j] - n[0], e[j] - e[0])), float(t[j] - t[0])


def stops(log: dict, tk: dict) -> dict:
    """Stop distance and time after HOLD and after the last target (and after the 3 s timeout)."""
    out = {}
    t0, t1, _ = _phase(log, "hold")
    v0 = float(np.interp(t0, tk["t"], tk["speed"]))
    d, s = _stop(tk, t0, t1)
    out["hold"] = {"from_m_s": round(v0, 2), "distance_m": round(d, 2), "time_s": round(s, 2)}
    t0, t1, _ = _phase(log, "timeout")
    last = t0 - 1.0 / RATE_HZ
    d_all, s_all = _stop(tk, last, t1)
    d_to, s_to = _stop(tk, last + 3.0, t1)
    texts = [t for t, x in log["events"] if "target not received" in x and t >= last]
    out["timeout"] = {"distance_after_last_m": round(d_all, 2), "stopped_after_last_s": round(s_all, 2),
                      "distance_after_3s_m": round(d_to, 2),
                      "text_after_s": round(texts[0] - last, 2) if texts else None}
    return out


def analyse(log: dict) -> dict:
    tk = tracks(log)
    return {"speed": speed_steps(log, tk), "heading": heading_steps(log, tk), "sweep": sweeps(log, tk),
            "stop": stops(log, tk)}


def side_by_side(results: dict[str, dict]) -> str:
    """One line per figure: real, mock and mock/real."""
    names = list(results)
    first = results[names[0]]
    lines = [f"{'figure':44s}" + "".join(f"{n:>12s}" for n in names) + ("   mock/real" if len(names) == 2 else "")]
    for group, rows in first.items():
        for row, figs in rows.items():
            for fig, val in figs.items():
                vals = [results[n][group][row][fig] for n in names]
                cells = "".join(f"{'-' if v is None else v:>12}" for v in vals)
                ratio = ""
                if len(vals) == 2 and all(isinstance(v, (int, float)) and v is not None for v in vals) and vals[0]:
                    ratio = f"   {vals[1] / vals[0]:.2f}"
                lines.append(f"{group + '.' + row + '.' + fig:44s}{cells}{ratio}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binary", default=None)
    ap.add_argument("--instance", type=int, default=30)
    ap.add_argument("--speedup", type=float, default=3.0)
    ap.add_argument("--mock-speedup", type=float, default=5.0)
    ap.add_argument("--params", default=None, help="extra .parm for both (e.g. missions/params/rover-tracking.parm)")
    ap.add_argument("--only", choices=("real", "mock"), default=None)
    ap.add_argument("--save", default=None)
    ap.add_argument("--load", default=None, help="logs saved before; with --only mock, re-run the mock only")
    a = ap.parse_args(argv)
    logs: dict[str, Any] = json.loads(Path(a.load).read_text()) if a.load else {}
    if a.only != "mock" and "real" not in logs:
        logs["real"] = run_real(a)
    if a.only != "real":
        logs["mock"] = run_mock(a, sitl_params(a.binary, a.params))
    if a.save:
        Path(a.save).write_text(json.dumps(logs))
    for k in ("real", "mock"):
        if k in logs and logs[k].get("params"):
            print(k, "params:", logs[k]["params"])
    results = {k: analyse(v) for k, v in logs.items() if k in ("real", "mock")}
    print(side_by_side(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
