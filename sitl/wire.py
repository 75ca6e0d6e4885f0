"""MAVLink 2 framing for the mock: pymavlink's ardupilotmega dialect, one packer or parser per link."""
from __future__ import annotations

import os
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

Message = mavlink2.MAVLink_message


def signing_timestamp() -> int:
    """MAVLink 2 signing time: 10 µs units since 2015-01-01 UTC."""
    return int((time.time() - 1420070400) * 1e5)


class Packer:
    """Packs messages from one (sysid, compid) onto one link, numbering them like the real stack does;
    signed when a 32-byte signing key is given."""

    def __init__(self, sysid: int, compid: int = 1, key: bytes | None = None) -> None:
        self._frames: list[bytes] = []
        self._mav = mavlink2.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self._mav.robust_parsing = True
        if key is not None:
            self._mav.signing.secret_key = key
            self._mav.signing.sign_outgoing = True
            self._mav.signing.timestamp = signing_timestamp()

    def write(self, frame: bytes) -> None:
        """Called by pymavlink's MAVLink.send with each packed frame."""
        self._frames.append(bytes(frame))

    def pack(self, msg: Message) -> tuple[int, bytes]:
        """Return (sequence number, frame bytes) and advance the link's sequence number."""
        seq = self._mav.seq
        self._mav.send(msg)
        return seq, self._frames.pop()

    def reset(self, sysid: int) -> None:
        """Restart numbering at 0 (a reboot) and take a possibly new system id."""
        self._mav.seq = 0
        self._mav.srcSystem = sysid


def new_parser(key: bytes | None = None) -> mavlink2.MAVLink:
    """A robust parser for one incoming byte stream (one TCP client or one UDP peer); with a signing
    key, unsigned or badly signed messages are dropped, as ArduPilot does once signing is set up."""
    mav = mavlink2.MAVLink(None, srcSystem=0, srcComponent=0)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.timestamp = signing_timestamp() - 60 * 100000
    return mav


def parse(parser: mavlink2.MAVLink, data: bytes) -> list[Message]:
    """Every complete, valid message in `data` (garbage and bad CRCs are skipped)."""
    msgs = parser.parse_buffer(data) or []
    return [m for m in msgs if m.get_type() != "BAD_DATA"]


def text(value: str) -> bytes:
    """Encode a str for a MAVLink char[] field (pymavlink constructors take bytes)."""
    return value.encode("ascii", errors="replace")
