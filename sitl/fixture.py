"""pytest fixtures: n autopilots (mocks, or real SITL with MISSIONKIT_SITL=ardupilot) and their fleet file.

Register with `pytest_plugins = ["sitl.fixture"]` in tests/conftest.py.
"""
from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from sitl import launch_sitl
from sitl.fleet import start_mocks, stop_all

VEHICLE = {"wheelbase_m": 1.2, "max_steer_deg": 30, "max_steer_rate_deg_s": 45, "max_speed_m_s": 3.5,
           "working_width_m": 1.0, "max_accel_m_s2": 1.0}
PLAN = {"speed_m_s": 2.0, "max_steer_deg": 12}
_SITL_OPTIONS = {"home"}  # the only option real SITL instances take


def fleet_dict(connections: list[str]) -> dict[str, Any]:
    """A fleet-file mapping with robots r1..rn, sysids 1..n, on the given connections."""
    robots = [{"name": f"r{i}", "sysid": i, "connection": c} for i, c in enumerate(connections, start=1)]
    return {"vehicle": dict(VEHICLE), "plan": dict(PLAN), "robots": robots}


def use_real_sitl() -> bool:
    """MISSIONKIT_SITL=ardupilot and a SITL launcher on PATH."""
    wanted = os.environ.get("MISSIONKIT_SITL", "").lower() == "ardupilot"
    return wanted and any(shutil.which(b) for b in launch_sitl.BINARIES)


@contextlib.contextmanager
def make_mock_fleet(n: int = 2, **options: Any) -> Iterator[tuple[list[Any], dict[str, Any]]]:
    """Start n autopilots, yield (autopilots, fleet_dict), stop them. Mock-only options skip real SITL runs."""
    if use_real_sitl():
        extra = set(options) - _SITL_OPTIONS
        if extra:
            pytest.skip(f"options {sorted(extra)} need the mock autopilot, not real SITL")
        home = options.get("home", launch_sitl.DEFAULT_HOME)
        with launch_sitl.launch(n, home=tuple(home) + (0.0,) * (4 - len(home))) as sitl:
            yield sitl.instances, fleet_dict(sitl.connections)
        return
    mocks = start_mocks(n, **options)
    try:
        yield mocks, fleet_dict([m.gcs_connection for m in mocks])
    finally:
        stop_all(mocks)


@pytest.fixture
def mock_fleet(request: pytest.FixtureRequest) -> Iterator[tuple[list[Any], dict[str, Any]]]:
    """Two autopilots by default; parametrize indirectly with n or {"n": n, **options}."""
    param = getattr(request, "param", 2)
    options = dict(param) if isinstance(param, dict) else {"n": param}
    with make_mock_fleet(options.pop("n", 2), **options) as fleet:
        yield fleet


@pytest.fixture
def mock_fleet_factory() -> Iterator[Callable[..., tuple[list[Any], dict[str, Any]]]]:
    """A function (n, **options) -> (autopilots, fleet_dict); everything it started stops at teardown."""
    with contextlib.ExitStack() as stack:
        yield lambda n=2, **options: stack.enter_context(make_mock_fleet(n, **options))
