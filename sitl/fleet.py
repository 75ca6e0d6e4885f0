"""Several mock rovers at once: one port each (sysids 1..n), or all of them behind one UDP port."""
from __future__ import annotations

from typing import Any

from sitl.mock import MockRover
from sitl.transport import Hub


def start_mocks(n: int, host: str = "127.0.0.1", transport: str = "tcp", **options: Any) -> list[MockRover]:
    """Start n MockRovers with sysids 1..n, each on its own free port (bound to port 0 by the OS)."""
    if transport not in ("tcp", "udp"):
        raise ValueError(f"transport must be 'tcp' or 'udp', got {transport!r}")
    mocks: list[MockRover] = []
    try:
        for sysid in range(1, n + 1):
            mocks.append(MockRover(f"{transport}:{host}:0", sysid=sysid, **options).start())
    except BaseException:
        stop_all(mocks)
        raise
    return mocks


def start_shared_udp(n: int, host: str = "127.0.0.1", port: int = 0, **options: Any) -> list[MockRover]:
    """Start n MockRovers (sysids 1..n) answering on ONE UDP port, each only to what targets it (or 0)."""
    return start_shared(n, f"udp:{host}:{port}", **options)


def start_shared(n: int, connection: str, **options: Any) -> list[MockRover]:
    """Start n MockRovers (sysids 1..n) behind one endpoint: a served port, or with 'udpout:HOST:PORT'
    one socket calling a listening ground station (SITL's --out, mavlink-router)."""
    hub = Hub(connection)
    mocks: list[MockRover] = []
    try:
        for sysid in range(1, n + 1):
            mocks.append(MockRover(sysid=sysid, hub=hub, **options).start())
    except BaseException:
        stop_all(mocks)
        hub.stop()
        raise
    return mocks


def stop_all(mocks: list[MockRover]) -> None:
    """Stop every mock, newest first."""
    for mock in reversed(mocks):
        mock.stop()


class MockFleet:
    """Context manager around start_mocks (or start_shared_udp with shared_udp=True)."""

    def __init__(self, n: int, host: str = "127.0.0.1", transport: str = "tcp", shared_udp: bool = False,
                 **options: Any) -> None:
        self.n, self.host, self.transport, self.shared_udp, self.options = n, host, transport, shared_udp, options
        self.mocks: list[MockRover] = []

    def __enter__(self) -> list[MockRover]:
        if self.shared_udp:
            self.mocks = start_shared_udp(self.n, self.host, **self.options)
        else:
            self.mocks = start_mocks(self.n, self.host, self.transport, **self.options)
        return self.mocks

    def __exit__(self, *exc: object) -> None:
        stop_all(self.mocks)
        self.mocks = []

    @property
    def connections(self) -> list[str]:
        """Ground-station connection strings, one per mock (tcp: or udpout:)."""
        return [mock.gcs_connection for mock in self.mocks]
