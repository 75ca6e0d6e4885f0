"""The MAVLink mission protocol for one vehicle, as state machines fed by messages and clock ticks
(so one receive loop can drive many vehicles): upload, download and clear."""
from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from missionkit.mission.item import MissionItem  # noqa: E402

HANDSHAKE_TIMEOUT_S = 1.5
ITEM_TIMEOUT_S = 0.25
RETRIES = 5
ITEM_PATIENCE_S = 10.0
MIN_ITEM_TIMEOUT_S = 0.05
LOCKSTEP_PROBES = 2
LOCKSTEP_PATIENCE_S = 3.0

RESULT_TEXT = {
    mav.MAV_MISSION_ACCEPTED: "accepted",
    mav.MAV_MISSION_ERROR: "the vehicle reported a generic mission error",
    mav.MAV_MISSION_UNSUPPORTED_FRAME: "the vehicle does not support an item's coordinate frame",
    mav.MAV_MISSION_UNSUPPORTED: "the vehicle does not support a command or the mission type",
    mav.MAV_MISSION_NO_SPACE: "the vehicle has no space for this mission",
    mav.MAV_MISSION_INVALID: "an item has an invalid parameter",
    mav.MAV_MISSION_INVALID_PARAM1: "an item's param1 is invalid",
    mav.MAV_MISSION_INVALID_PARAM2: "an item's param2 is invalid",
    mav.MAV_MISSION_INVALID_PARAM3: "an item's param3 is invalid",
    mav.MAV_MISSION_INVALID_PARAM4: "an item's param4 is invalid",
    mav.MAV_MISSION_INVALID_PARAM5_X: "an item's latitude (param5/x) is invalid",
    mav.MAV_MISSION_INVALID_PARAM6_Y: "an item's longitude (param6/y) is invalid",
    mav.MAV_MISSION_INVALID_PARAM7: "an item's altitude (param7) is invalid",
    mav.MAV_MISSION_INVALID_SEQUENCE: "an item arrived out of sequence",
    mav.MAV_MISSION_DENIED: "the vehicle denied the transfer (another ground station is transferring a mission)",
    mav.MAV_MISSION_OPERATION_CANCELLED: "the vehicle cancelled the transfer (it timed out waiting for items)",
}


def result_message(code: int, count: int | None = None, capacity: int | None = None) -> str:
    """A clear sentence for a MAV_MISSION_RESULT; NO_SPACE says how many items fit."""
    text = RESULT_TEXT.get(code, f"unknown MAV_MISSION_RESULT {code}")
    if code == mav.MAV_MISSION_NO_SPACE:
        room = f"it takes at most {capacity} items" if capacity else "it takes fewer items (or is still initialising)"
        sent = f" for {count} items" if count is not None else ""
        text = f"the vehicle has no space{sent}: {room}; split the mission with --max-items"
    return text


@dataclass(frozen=True)
class Outcome:
    """How a transfer ended: `ok`, the MAV_MISSION_RESULT code when the vehicle gave one, a sentence,
    and for downloads the items read back."""

    ok: bool
    code: int | None
    message: str
    items: tuple[MissionItem, ...] = ()


def item_message(item: MissionItem, target_system: int, target_component: int, mission_type: int = 0):
    """MISSION_ITEM_INT for one item (never the lossy float MISSION_ITEM)."""
    return mav.MAVLink_mission_item_int_message(
        target_system, target_component, item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, mission_type)


def item_from_message(msg) -> MissionItem:
    """A MissionItem from MISSION_ITEM_INT (or MISSION_ITEM, its float twin, rounded to 1e-7°)."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        x, y = int(round(x * 1e7)), int(round(y * 1e7))
    return MissionItem(msg.seq, msg.command, msg.frame, msg.param1, msg.param2, msg.param3, msg.param4,
                       int(x), int(y), msg.z, msg.current, msg.autocontinue)


class _Machine:
    """Shared timing: resend the last message after `timeout` without progress, `retries` times."""

    def __init__(self, target_system: int, target_component: int, mission_type: int, retries: int):
        self.target_system = target_system
        self.target_component = target_component
        self.mission_type = mission_type
        self.retries = retries
        self.outcome: Outcome | None = None
        self._last = None
        self._deadline = math.inf
        self._timeout = HANDSHAKE_TIMEOUT_S
        self._tries = 0
        self._allowed = retries
        self._srtt: float | None = None
        self._sent_at: float | None = None
        self.progress = 0
        self.max_window = self.window = 1
        self._streak = 0

    def _set_window(self, window: int) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.max_window = self.window = window

    def _grow(self) -> None:
        """One more answer in a row: each `window` of them widen the window by one, up to its maximum."""
        self._streak += 1
        if self._streak >= self.window and self.window < self.max_window:
            self.window, self._streak = self.window + 1, 0

    def _halve(self) -> None:
        self.window, self._streak = max(1, self.window // 2), 0

    def _expired(self, now: float) -> bool:
        """True when the timer ran out with a retry left (the timer restarts and the window halves);
        once the retries are used up the transfer fails instead."""
        if self.done or now < self._deadline:
            return False
        self._tries += 1
        if self._tries > self._allowed:
            self._finish(False, None, self._timeout_message())
            return False
        self._deadline = now + self._timeout
        self._halve()
        return True

    @property
    def done(self) -> bool:
        return self.outcome is not None

    def _item_timeout(self) -> float:
        """The spec's 250 ms per item, shortened to 4 round trips on a link measured to be faster."""
        return ITEM_TIMEOUT_S if self._srtt is None else min(ITEM_TIMEOUT_S, max(MIN_ITEM_TIMEOUT_S, 4 * self._srtt))

    def _patience(self, seconds: float = ITEM_PATIENCE_S) -> int:
        """Timeouts allowed per item: as many as fit in `seconds` (ArduPilot itself gives up after
        8 s), whatever the timeout."""
        return math.ceil(seconds / self._item_timeout())

    def _sample(self, now: float) -> None:
        if self._sent_at is not None and self._tries == 0:
            self._rtt(now - self._sent_at)
        self._sent_at = None

    def _rtt(self, rtt: float) -> None:
        self._srtt = rtt if self._srtt is None else 0.875 * self._srtt + 0.125 * rtt

    def _send(self, msg, now: float, timeout: float, progressed: bool = True, retries: int | None = None) -> list:
        self._last, self._timeout, self._deadline = msg, timeout, now + timeout
        self._sent_at = now if progressed else None
        if progressed:
            self._tries = 0
            self._allowed = self.retries if retries is None else retries
        return [msg]

    def _finish(self, ok: bool, code: int | None, message: str, items: tuple[MissionItem, ...] = ()) -> list:
        self.outcome = Outcome(ok, code, message, items)
        self._deadline = math.inf
        return []

    def _mine(self, msg) -> bool:
        return (msg.get_srcSystem() == self.target_system
                and getattr(msg, "mission_type", 0) == self.mission_type
                and getattr(msg, "target_system", None) in (None, 0, 255, self.gcs_system))

    gcs_system = 255

    def tick(self, now: float) -> list:
        """Resend on timeout; give up after the retries (timeouts are not errors until then)."""
        if self.done or now < self._deadline:
            return []
        self._tries += 1
        if self._tries > self._allowed:
            return self._finish(False, None, self._timeout_message())
        return self._send(self._last, now, self._timeout, progressed=False)

    def _timeout_message(self) -> str:
        return "no answer from the vehicle"


class Upload(_Machine):
    """MISSION_COUNT → answer every MISSION_REQUEST and MISSION_REQUEST_INT with MISSION_ITEM_INT
    (again when requested twice) → MISSION_ACK. INVALID_SEQUENCE is not an error (ArduPilot goes on).

    With `window` > 1 the items after the one requested are sent too, up to `window` ahead of the
    highest request: ArduPilot stores any item whose seq it expects next, requested or not, and
    handles every item that reached it in one scheduler loop, so the upload moves `window` items per
    loop instead of one. A repeated request or a timeout halves the window and resends from the
    highest request (the items after those it was waiting for were refused, so they go again);
    each `window` requests in a row widen it again by one. With `window` 1 every
    request is answered with exactly the item asked for, as the protocol specifies; a timeout then
    resends it and the one after it at most LOCKSTEP_PROBES times, and re-requesting is left to the
    vehicle, as the protocol has it: MAVSDK's server restarts its own re-request timer on every item
    it gets, so items resent without end keep it from asking for the one it misses."""

    def __init__(self, items: list[MissionItem], target_system: int, target_component: int = 1,
                 mission_type: int = 0, retries: int = RETRIES, gcs_system: int = 255, window: int = 1):
        super().__init__(target_system, target_component, mission_type, retries)
        self._set_window(window)
        self.items = list(items)
        self.gcs_system = gcs_system
        self.requested: set[int] = set()
        self._top = -1
        self._sent = -1
        self._sent_once: dict[int, float] = {}

    def start(self, now: float) -> list:
        msg = mav.MAVLink_mission_count_message(self.target_system, self.target_component, len(self.items), self.mission_type)
        return self._send(msg, now, HANDSHAKE_TIMEOUT_S)

    def feed(self, msg, now: float) -> list:
        if self.done or not self._mine(msg):
            return []
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            return self._on_request(msg.seq, now)
        if kind == "MISSION_ACK":
            if msg.type == mav.MAV_MISSION_INVALID_SEQUENCE:
                return []
            if msg.type == mav.MAV_MISSION_ACCEPTED:
                if self._sent < len(self.items) - 1:
                    return []
                self.progress = len(self.items)
                return self._finish(True, msg.type, "accepted")
            if msg.type == mav.MAV_MISSION_ERROR:
                # ArduPilot's answer to an item when no upload is in progress: it finished (and its
                # ACCEPTED was lost) or gave up; only reading the mission back tells which
                return self._finish(False, None, "the vehicle answered MISSION_ERROR before its final ACK")
            return self._finish(False, msg.type, result_message(msg.type, len(self.items)))
        return []

    def _on_request(self, seq: int, now: float) -> list:
        n = len(self.items)
        if not 0 <= seq < n or (seq in self.requested and seq < self._top):
            return []
        again = seq in self.requested
        if seq == 0:
            self._sample(now)
        elif not again and self._sent_once.get(seq - 1) is not None:
            # item seq-1 stored, seq asked for: a round trip (Karn: not when seq-1 went twice)
            self._rtt(now - self._sent_once[seq - 1])
        self.requested.add(seq)
        self._top = max(self._top, seq)
        self.progress = max(self.progress, seq)
        if again:
            self._halve()
            first = seq
        else:
            self._grow()
            first = seq if self.max_window == 1 else max(seq, self._sent + 1)
        last = min(seq + self.window - 1, n - 1)
        self._sent = last if again else max(self._sent, last)
        final = seq == n - 1
        self._timeout = HANDSHAKE_TIMEOUT_S / 3 if final else self._item_timeout()
        self._deadline = now + self._timeout
        self._tries, self._allowed = 0, RETRIES if final else self._patience(self._patience_s())
        return self._items(range(first, last + 1), now)

    def _patience_s(self) -> float:
        """How long to wait for the next request. One item at a time the vehicle drives the
        transfer, asking again on its own timer (MAVSDK every 0.5 s, ArduPilot every 1 s), so 3 s
        without a request means it gave up; windowed (ArduPilot, which cancels after 8 s) 10 s."""
        return LOCKSTEP_PATIENCE_S if self.max_window == 1 else ITEM_PATIENCE_S

    def _items(self, seqs: range, now: float) -> list:
        """MISSION_ITEM_INT for `seqs`, noting when each first went (a second sending voids it)."""
        for s in seqs:
            self._sent_once[s] = None if s in self._sent_once else now
        return [self._item(s) for s in seqs]

    def _item(self, seq: int):
        return item_message(self.items[seq], self.target_system, self.target_component, self.mission_type)

    def tick(self, now: float) -> list:
        """On a timeout in the item phase halve the window and resend from the highest request, at
        least that item and the one after it: whichever message was lost (our item or the vehicle's
        next request), the vehicle gets the item it expects."""
        if not self.requested:
            return super().tick(now)
        if not self._expired(now):
            return []
        if self.max_window == 1 and self._tries > LOCKSTEP_PROBES:
            return []
        last = min(self._top + max(self.window, 2) - 1, len(self.items) - 1)
        self._sent = last  # what followed was refused while the vehicle waited: send it again
        return self._items(range(self._top, last + 1), now)

    def _timeout_message(self) -> str:
        if not self.requested:
            return "the vehicle never requested an item (no answer to MISSION_COUNT)"
        return f"the vehicle stopped requesting items after item {self._top} of {len(self.items)}"


class Download(_Machine):
    """MISSION_REQUEST_LIST → MISSION_COUNT → MISSION_REQUEST_INT for each seq → MISSION_ITEM_INT →
    our MISSION_ACK. With `window` > 1 up to that many requests are kept in flight: ArduPilot
    answers each request on its own, so the read-back costs count/window round trips instead of
    count. A timeout halves the window (a vehicle short of transmit space drops answers) and each
    `window` answers in a row without one widen it again by one, up to the `window` asked for.
    Duplicates and stray items are ignored; on a timeout every unanswered request is asked again.
    One request at a time, a second timeout on seq k asks for k-1 first: MAVSDK's server answers
    only a request for the item after the one it last sent (or an earlier one), so once a late
    duplicate request has moved it back it ignores k until asked for k-1."""

    def __init__(self, target_system: int, target_component: int = 1, mission_type: int = 0,
                 retries: int = RETRIES, gcs_system: int = 255, window: int = 1):
        super().__init__(target_system, target_component, mission_type, retries)
        self._set_window(window)
        self.gcs_system = gcs_system
        self.count: int | None = None
        self.received: dict[int, MissionItem] = {}
        self._next = 0
        self._asked: dict[int, float | None] = {}

    def start(self, now: float) -> list:
        msg = mav.MAVLink_mission_request_list_message(self.target_system, self.target_component, self.mission_type)
        return self._send(msg, now, HANDSHAKE_TIMEOUT_S)

    def _request(self, seq: int):
        return mav.MAVLink_mission_request_int_message(self.target_system, self.target_component, seq, self.mission_type)

    def _fill(self, now: float) -> list:
        """Request the next seqs until `window` requests are unanswered; restarts the item timer."""
        out = []
        while self._next < (self.count or 0) and len(self._asked) < self.window:
            self._asked[self._next] = now
            out.append(self._request(self._next))
            self._next += 1
        self._tries, self._allowed = 0, self._patience()
        self._timeout = self._item_timeout()
        self._deadline = now + self._timeout
        return out

    def feed(self, msg, now: float) -> list:
        if self.done or not self._mine(msg):
            return []
        kind = msg.get_type()
        if kind == "MISSION_COUNT" and self.count is None:
            self.count = msg.count
            if self.count == 0:
                return self._finish_ok()
            return self._fill(now)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self.count is not None:
            if msg.seq not in self._asked:
                return []
            sent = self._asked.pop(msg.seq)
            if sent is not None:  # Karn: no RTT sample from an answer to a repeated request
                self._rtt(now - sent)
            self.received[msg.seq] = item_from_message(msg)
            self.progress = len(self.received)
            self._grow()
            if len(self.received) == self.count:
                return self._finish_ok()
            return self._fill(now)
        if kind == "MISSION_ACK" and msg.type in (mav.MAV_MISSION_DENIED, mav.MAV_MISSION_UNSUPPORTED,
                                                  mav.MAV_MISSION_NO_SPACE):
            return self._finish(False, msg.type, result_message(msg.type))
        return []

    def tick(self, now: float) -> list:
        """Before the count: resend MISSION_REQUEST_LIST; after: ask again for every unanswered seq."""
        if self.count is None or self.done:
            return super().tick(now)
        if not self._expired(now):
            return []
        for seq in self._asked:
            self._asked[seq] = None
        out = [self._request(seq) for seq in sorted(self._asked)]
        low = min(self._asked, default=0)
        if self.max_window == 1 and self._tries >= 2 and low > 0:
            out.insert(0, self._request(low - 1))
        return out

    def _finish_ok(self) -> list:
        ack = mav.MAVLink_mission_ack_message(self.target_system, self.target_component, mav.MAV_MISSION_ACCEPTED, self.mission_type)
        items = tuple(self.received[i] for i in range(self.count or 0))
        self._finish(True, mav.MAV_MISSION_ACCEPTED, "read back", items)
        return [ack]

    def _timeout_message(self) -> str:
        if self.count is None:
            return "the vehicle did not answer MISSION_REQUEST_LIST"
        return f"the vehicle stopped sending items after {len(self.received)} of {self.count}"


class Clear(_Machine):
    """MISSION_CLEAR_ALL → MISSION_ACK."""

    def __init__(self, target_system: int, target_component: int = 1, mission_type: int = 0,
                 retries: int = RETRIES, gcs_system: int = 255):
        super().__init__(target_system, target_component, mission_type, retries)
        self.gcs_system = gcs_system

    def start(self, now: float) -> list:
        msg = mav.MAVLink_mission_clear_all_message(self.target_system, self.target_component, self.mission_type)
        return self._send(msg, now, HANDSHAKE_TIMEOUT_S)

    def feed(self, msg, now: float) -> list:
        if self.done or not self._mine(msg) or msg.get_type() != "MISSION_ACK":
            return []
        return self._finish(msg.type == mav.MAV_MISSION_ACCEPTED, msg.type, result_message(msg.type))


def _f32(v: float) -> float:
    """The value as a MAVLink float field carries it (float32; beyond its range, infinite)."""
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


POSITION_FRAMES = {0, 3, 5, 6, 10, 11}


def _same_params(a: MissionItem, b: MissionItem, n: int) -> bool:
    pa = (a.param1, a.param2, a.param3, a.param4)[:n]
    pb = (b.param1, b.param2, b.param3, b.param4)[:n]
    return all((math.isnan(p) and math.isnan(q)) or _f32(p) == _f32(q) for p, q in zip(pa, pb))


def compare(sent: list[MissionItem], read: tuple[MissionItem, ...]) -> str | None:
    """None when the read-back mission holds what was sent (seq 0 excepted: ArduPilot reads back its
    own home), else the first difference. Compared as ArduPilot stores items: positions exactly,
    altitude to the centimetre, params as float32; NAV_WAYPOINT keeps param1 only, and items
    without a position read back with frame 0 and no coordinates."""
    if len(sent) != len(read):
        return f"the vehicle holds {len(read)} items, {len(sent)} were sent"
    for a, b in zip(sent[1:], read[1:]):
        ok = a.seq == b.seq and a.command == b.command
        if a.frame in POSITION_FRAMES:
            ok = ok and (a.x, a.y, a.frame) == (b.x, b.y, b.frame) and abs(a.z - b.z) < 0.011
            ok = ok and _same_params(a, b, 1 if a.command == 16 else 4)
        else:
            ok = ok and _same_params(a, b, 3)
        if not ok:
            return f"item {a.seq} differs: sent {_show(a)}, read back {_show(b)}"
    return None


def _show(i: MissionItem) -> str:
    return (f"cmd {i.command} frame {i.frame} params {i.param1:g},{i.param2:g},{i.param3:g},{i.param4:g} "
            f"at {i.x},{i.y},{i.z:g}")
