"""Sockets for the mock: a TCP listener or a bound UDP port, one I/O thread, vehicles attached to it."""
from __future__ import annotations

import itertools
import logging
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

from sitl import wire

_POLL_S = 0.02
_log = logging.getLogger(__name__)


class Vehicle(Protocol):
    """What the hub drives: one call per received message, one tick per loop turn."""

    def on_message(self, peer: Peer, msg: wire.Message, now: float) -> None: ...
    def tick(self, now: float) -> None: ...
    def next_wake(self) -> float: ...


@dataclass(eq=False)
class Peer:
    """One ground-station link: a TCP client, or a UDP address we have heard from."""

    ordinal: int
    address: Any
    sock: socket.socket | None = None
    parser: Any = field(default_factory=wire.new_parser)
    closed: bool = False


def parse_serving(connection: str) -> tuple[str, str, int]:
    """Split 'tcp:HOST:PORT', 'tcpin:', 'udp:', 'udpin:' or 'udpout:' into ('tcp', 'udp' or
    'udpout', host, port). 'udpout' calls a listening ground station, as SITL's --out does."""
    scheme, _, rest = connection.partition(":")
    host, _, port = rest.rpartition(":")
    kinds = {"tcp": "tcp", "tcpin": "tcp", "udp": "udp", "udpin": "udp", "udpout": "udpout"}
    if scheme not in kinds or not host or not port.isdigit():
        raise ValueError(f"cannot serve {connection!r}: expected tcp:HOST:PORT, udp:HOST:PORT (udpin: too) "
                         "or udpout:HOST:PORT")
    return kinds[scheme], host.strip("[]"), int(port)


class Hub:
    """Owns the listening socket and the thread; hands every message to every attached vehicle."""

    def __init__(self, connection: str, signing_key: bytes | None = None) -> None:
        self.signing_key = signing_key
        self.kind, self.host, port = parse_serving(connection)
        family, socktype, proto, _, addr = socket.getaddrinfo(
            self.host, port, type=socket.SOCK_STREAM if self.kind == "tcp" else socket.SOCK_DGRAM)[0]
        self._sock = socket.socket(family, socktype, proto)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if self.kind == "udpout":
            self._sock.bind(("::", 0) if family == socket.AF_INET6 else ("0.0.0.0", 0))
            self.port: int = port
        else:
            self._sock.bind(addr)
            self.port = self._sock.getsockname()[1]
        if self.kind == "tcp":
            self._sock.listen(8)
        self._sel = selectors.SelectSelector()  # select() waits to the microsecond; epoll rounds up to 1 ms
        self._sel.register(self._sock, selectors.EVENT_READ, None)
        self._peers: dict[Any, Peer] = {}
        self._ordinals = itertools.count()
        if self.kind == "udpout":
            self._peers[addr] = Peer(next(self._ordinals), addr, parser=wire.new_parser(signing_key))
        self._vehicles: list[Vehicle] = []
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def connection(self) -> str:
        """The serving connection string with the real port."""
        return f"{self.kind}:{self.host}:{self.port}"

    @property
    def gcs_connection(self) -> str:
        """What a pymavlink ground station passes to mavlink_connection to reach this hub (for
        'udpout', the port it must listen on)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        scheme = {"tcp": "tcp", "udp": "udpout", "udpout": "udpin"}[self.kind]
        return f"{scheme}:{host}:{self.port}"

    def attach(self, vehicle: Vehicle) -> None:
        """Start handing messages and ticks to `vehicle`."""
        with self._lock:
            if vehicle not in self._vehicles:
                self._vehicles.append(vehicle)

    def detach(self, vehicle: Vehicle) -> int:
        """Stop serving `vehicle`; returns how many remain."""
        with self._lock:
            if vehicle in self._vehicles:
                self._vehicles.remove(vehicle)
            return len(self._vehicles)

    def peers(self) -> list[Peer]:
        """Open links, oldest first."""
        with self._lock:
            return [p for p in self._peers.values() if not p.closed]

    def start(self) -> None:
        """Run the I/O loop on a daemon thread (idempotent)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"sitl-hub-{self.port}", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the thread and close every socket (idempotent)."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        with self._lock:
            for peer in self._peers.values():
                self._close(peer)
            self._peers.clear()
        try:
            self._sel.close()
        finally:
            self._sock.close()

    def send(self, peer: Peer, data: bytes) -> None:
        """Write one frame to one link; a broken TCP link is dropped."""
        if peer.closed:
            return
        try:
            if peer.sock is not None:
                peer.sock.sendall(data)
            else:
                self._sock.sendto(data, peer.address)
        except OSError:
            if peer.sock is not None:
                with self._lock:
                    self._close(peer)

    def _run(self) -> None:
        """Wait for traffic or for the earliest vehicle timer (at most _POLL_S), handle what came,
        then tick the vehicles whose timers are due (not every vehicle after every message)."""
        wake = 0.0
        while not self._stop.is_set():
            try:
                events = self._sel.select(min(_POLL_S, max(0.0, wake - time.monotonic())))
            except (OSError, ValueError):
                break
            for key, _ in events:
                if self._stop.is_set():
                    break
                if key.data is None:
                    self._on_listen_socket()
                else:
                    self._on_tcp_readable(key.data)
            now = time.monotonic()
            with self._lock:
                vehicles = list(self._vehicles)
            wake = now + _POLL_S
            for vehicle in vehicles:
                due = self._guarded(vehicle.next_wake)
                if due is None or due <= now:
                    self._guarded(vehicle.tick, now)
                    due = self._guarded(vehicle.next_wake)
                wake = min(wake, due if due is not None else now)

    def _on_listen_socket(self) -> None:
        if self.kind == "tcp":
            conn, addr = self._sock.accept()
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            conn.settimeout(1.0)
            peer = Peer(next(self._ordinals), addr, conn, wire.new_parser(self.signing_key))
            with self._lock:
                self._peers[conn] = peer
            self._sel.register(conn, selectors.EVENT_READ, peer)
            return
        try:
            data, addr = self._sock.recvfrom(65535)
        except OSError:
            return
        with self._lock:
            peer = self._peers.get(addr)
            if peer is None:
                peer = self._peers[addr] = Peer(next(self._ordinals), addr, parser=wire.new_parser(self.signing_key))
        self._dispatch(peer, data)

    def _on_tcp_readable(self, peer: Peer) -> None:
        try:
            data = peer.sock.recv(65536) if peer.sock is not None else b""
        except OSError:
            data = b""
        if not data:
            with self._lock:
                self._close(peer)
            return
        self._dispatch(peer, data)

    def _dispatch(self, peer: Peer, data: bytes) -> None:
        now = time.monotonic()
        with self._lock:
            vehicles = list(self._vehicles)
        for msg in wire.parse(peer.parser, data):
            for vehicle in vehicles:
                self._guarded(vehicle.on_message, peer, msg, now)

    @staticmethod
    def _guarded(call: Any, *args: Any) -> Any:
        """A vehicle's bug is logged, not allowed to kill the I/O thread."""
        try:
            return call(*args)
        except Exception:
            _log.exception("mock vehicle failed in %s", getattr(call, "__name__", call))
            return None

    def _close(self, peer: Peer) -> None:
        if peer.closed:
            return
        peer.closed = True
        if peer.sock is not None:
            try:
                self._sel.unregister(peer.sock)
            except (KeyError, ValueError, OSError):
                pass
            peer.sock.close()
