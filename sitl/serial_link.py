"""A pseudo-terminal in front of a mock: the ground station opens a serial device (`/dev/pts/N`)
and its bytes travel to the mock's TCP port and back, as over a telemetry radio's USB serial."""
from __future__ import annotations

import os
import selectors
import socket
import threading
import tty


class SerialLink:
    """Relays bytes between a pty and a TCP endpoint on a daemon thread until `close`."""

    def __init__(self, host: str, port: int) -> None:
        self._master, slave = os.openpty()
        tty.setraw(slave)
        self.device = os.ttyname(slave)
        self._slave = slave
        self._sock = socket.create_connection((host, port))
        self._sock.setblocking(False)
        os.set_blocking(self._master, False)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"serial-link-{self.device}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._master, selectors.EVENT_READ, "pty")
        sel.register(self._sock, selectors.EVENT_READ, "tcp")
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(0.05):
                    try:
                        if key.data == "pty":
                            self._sock.sendall(os.read(self._master, 65536))
                        else:
                            data = self._sock.recv(65536)
                            if not data:
                                return
                            os.write(self._master, data)
                    except (BlockingIOError, InterruptedError):
                        continue
        except OSError:
            return
        finally:
            sel.close()

    def close(self) -> None:
        """Stop relaying and close both ends."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> SerialLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
