"""A Rover-like parameter table: names, defaults and storage types, set the way AP_Param sets them."""
from __future__ import annotations

import math
import struct

# MAV_PARAM_TYPE values ArduPilot reports for AP_Int8, AP_Int16, AP_Int32 and AP_Float.
INT8, INT16, INT32, REAL32 = 2, 4, 6, 9
_INT_RANGE = {INT8: (-128, 127), INT16: (-32768, 32767), INT32: (-(2**31), 2**31 - 1)}

# Defaults from ArduPilot Rover (Rover/Parameters.cpp, AR_WPNav, AR_AttitudeControl, AR_PosControl).
# SYSID_THISMAV is the name before 4.7, MAV_SYSID from 4.7; the mock answers to both.
ROVER_DEFAULTS: tuple[tuple[str, float, int], ...] = (
    ("FORMAT_VERSION", 16, INT16),
    ("SYSID_THISMAV", 1, INT16),
    ("MAV_SYSID", 1, INT16),
    ("SYSID_MYGCS", 255, INT16),
    ("INITIAL_MODE", 0, INT8),
    ("MODE_CH", 8, INT8),
    ("FRAME_CLASS", 1, INT8),
    ("FRAME_TYPE", 0, INT8),
    ("CRUISE_SPEED", 2.0, REAL32),
    ("CRUISE_THROTTLE", 50, INT8),
    ("SPEED_MAX", 0.0, REAL32),
    ("TURN_RADIUS", 0.9, REAL32),
    ("WP_SPEED", 2.0, REAL32),
    ("WP_RADIUS", 2.0, REAL32),
    ("WP_ACCEL", 0.0, REAL32),
    ("WP_JERK", 0.0, REAL32),
    ("WP_PIVOT_ANGLE", 60, INT16),
    ("WP_PIVOT_RATE", 90, INT16),
    ("WP_PIVOT_DELAY", 0.0, REAL32),
    ("ATC_ACCEL_MAX", 1.0, REAL32),
    ("ATC_DECEL_MAX", 0.0, REAL32),
    ("ATC_TURN_MAX_G", 0.6, REAL32),
    ("ATC_STR_RAT_MAX", 120.0, REAL32),
    ("ATC_STR_ANG_P", 2.0, REAL32),
    ("ATC_STR_ACC_MAX", 120.0, REAL32),
    ("ATC_STR_RAT_P", 0.2, REAL32),
    ("ATC_STR_RAT_I", 0.2, REAL32),
    ("ATC_STR_RAT_FF", 0.2, REAL32),
    ("ATC_SPEED_P", 0.2, REAL32),
    ("ATC_SPEED_I", 0.2, REAL32),
    ("PSC_POS_P", 0.2, REAL32),
    ("LOIT_RADIUS", 2.0, REAL32),
    ("RTL_SPEED", 0.0, REAL32),
    ("MIS_TOTAL", 0, INT16),
    ("MIS_RESTART", 0, INT8),
    ("MIS_OPTIONS", 0, INT16),
    ("BRD_SD_MISSION", 0, INT16),
    ("ARMING_CHECK", 1, INT32),
    ("ARMING_REQUIRE", 1, INT8),
    ("FS_ACTION", 2, INT8),
    ("FS_TIMEOUT", 1.5, REAL32),
)

READ_ONLY = frozenset({"MIS_TOTAL"})
SYSID_NAMES = ("SYSID_THISMAV", "MAV_SYSID")


def float32(value: float) -> float:
    """The value as it travels in a MAVLink float field."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


class ParamTable:
    """Ordered parameters with their MAVLink types; values are kept as float32 or integers."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._types = {name: kind for name, _, kind in ROVER_DEFAULTS}
        self._values: dict[str, float] = {}
        for name, value, kind in ROVER_DEFAULTS:
            self._values[name] = self._coerce(value, kind)
        for name, value in (overrides or {}).items():
            if name not in self._types:
                self._types[name] = REAL32
            self._values[name] = self._coerce(value, self._types[name])

    @property
    def names(self) -> list[str]:
        """Parameter names in index order."""
        return list(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def get(self, name: str) -> float:
        """The current value of a parameter."""
        return self._values[name]

    def kind(self, name: str) -> int:
        """The MAV_PARAM_TYPE of a parameter."""
        return self._types[name]

    def index(self, name: str) -> int:
        """The position of a parameter in PARAM_REQUEST_LIST order."""
        return self.names.index(name)

    def by_index(self, index: int) -> str | None:
        """The name at `index`, or None when out of range."""
        names = self.names
        return names[index] if 0 <= index < len(names) else None

    def set(self, name: str, value: float) -> float:
        """Store a value like AP_Param::set_float (ints: +-0.01 then truncate, clamped); returns it."""
        self._values[name] = self._coerce(value, self._types[name])
        return self._values[name]

    def as_dict(self) -> dict[str, float]:
        """A copy of every value by name."""
        return dict(self._values)

    @staticmethod
    def _coerce(value: float, kind: int) -> float:
        if kind == REAL32:
            return float32(float(value))
        lo, hi = _INT_RANGE[kind]
        value = float(value)
        value += 0.01 if value >= 0 else -0.01
        return float(max(lo, min(hi, math.trunc(value))))
