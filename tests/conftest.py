"""Shared helpers: synthetic fields built in a metric CRS, the shipped fleets."""
from __future__ import annotations

import math
import os
import socket

import numpy as np
import pytest
from hypothesis import settings
from hypothesis import strategies as st
from pyproj import Transformer
from shapely.geometry import Polygon
import shapely

from missionkit.field import Field, field_from_lonlat
from missionkit.fleet import Fleet, load_fleet
from missionkit.resources import missions_dir

pytest_plugins = ["sitl.fixture"]

# Property tests draw the same examples on every run, so a red run is a real regression and can be
# replayed anywhere; HYPOTHESIS_PROFILE=explore draws new ones (and more of them) to look for bugs.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
if os.environ.get("HYPOTHESIS_PROFILE", "ci") == "ci":
    # Hypothesis also draws literals found in the project's imported modules; which modules a run has
    # imported by then (and any literal anyone edits) would change the derandomized examples. Keep
    # them a function of the test alone.
    from hypothesis.internal.conjecture import providers as _providers

    _NO_CONSTANTS = _providers.Constants()
    _providers._get_local_constants = lambda: _NO_CONSTANTS

MONTOLDRE_L93 = (733200.0, 6582000.0)


def lonlat_of(poly: Polygon, crs: str = "EPSG:2154") -> Polygon:
    """`poly`, given in `crs`, in WGS84 longitude and latitude."""
    inv = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    return shapely.transform(poly, lambda xy: np.column_stack(inv.transform(xy[:, 0], xy[:, 1])))


def metric_field(poly: Polygon, crs: str = "EPSG:2154", name: str = "synthetic") -> Field:
    """A Field whose metric outline in `crs` is `poly` (up to the projection round trip)."""
    return field_from_lonlat(lonlat_of(poly, crs), name=name, source=f"<{name}>", crs=crs)


def rectangle(length: float, width: float, azimuth_deg: float, centre=MONTOLDRE_L93) -> Polygon:
    """A length x width rectangle whose long side runs along grid azimuth `azimuth_deg`."""
    a = np.radians(azimuth_deg)
    u = np.array([np.sin(a), np.cos(a)]) * length / 2
    v = np.array([np.cos(a), -np.sin(a)]) * width / 2
    c = np.asarray(centre)
    return Polygon([c - u - v, c + u - v, c + u + v, c - u + v])


def shipped_fleet(name: str) -> Fleet:
    return load_fleet(missions_dir() / "fleets" / f"{name}.yaml")


@pytest.fixture
def fleet_n4() -> Fleet:
    return shipped_fleet("paper-n4")


@pytest.fixture
def fleet_n8() -> Fleet:
    return shipped_fleet("paper-n8")


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A loopback port nothing listens on now (TCP by default; socket.SOCK_DGRAM for UDP)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def received(items) -> list[tuple]:
    """(seq, command, frame, x, y, param2) of mission items, for comparing what a vehicle took."""
    return [(i.seq, i.command, i.frame, i.x, i.y, round(i.param2, 4)) for i in items]


@pytest.fixture
def mavsdk_autopilot():
    """MAVSDK's MissionRawServer (an independent C++ MAVLink implementation) as an autopilot listening on
    UDP: (sysid, port, [(result, received items) of every mission it took])."""
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.mission_raw_server import MissionRawServer

    port = free_port(socket.SOCK_DGRAM)
    cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    sdk = Mavsdk(cfg)
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        server = MissionRawServer(sdk.server_component())
        got: list = []
        server.subscribe_incoming_mission(lambda result, plan, _: got.append(
            (int(result), received(plan.mission_items))))
        yield cfg.system_id, port, got
    finally:
        sdk.destroy()


@st.composite
def star_rings(draw):
    """Star-shaped outlines: a smooth lobed shape of radius 25-80 m with kinks of up to 1 m."""
    n = draw(st.integers(6, 40))
    r0 = draw(st.floats(25, 80))
    lobes = draw(st.integers(2, 5))
    bump = draw(st.floats(0, 0.2))
    phase = draw(st.floats(0, 2 * math.pi))
    gaps = np.array(draw(st.lists(st.floats(0.2, 1.0), min_size=n, max_size=n)))
    kinks = np.array(draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n)))
    ang = np.cumsum(gaps) / gaps.sum() * 2 * math.pi
    r = r0 * (1 + bump * np.sin(lobes * ang + phase)) + kinks
    ring = np.column_stack([r * np.cos(ang), r * np.sin(ang)])
    return ring[::-1] if draw(st.booleans()) else ring
