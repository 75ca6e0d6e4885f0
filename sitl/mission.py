"""ArduPilot's mission item protocol (GCS_MAVLink/MissionItemProtocol.cpp) for the mission type only."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from sitl import items as it
from sitl.wire import Message, mavlink2 as m

MISSION = m.MAV_MISSION_TYPE_MISSION


class MissionHost(Protocol):
    """What the protocol needs from the vehicle."""

    def reply(self, peer: Any, msg: Message) -> None: ...
    def send_text(self, peer: Any | None, severity: int, message: str) -> None: ...
    def home(self) -> it.Item: ...
    def capacity_now(self) -> int: ...
    def mission_running(self) -> bool: ...
    def item_written(self, received_in_upload: int) -> bool: ...
    def protocol_ready(self) -> bool: ...
    def total_changed(self, total: int) -> None: ...
    def mission_replaced(self) -> None: ...


@dataclass(frozen=True)
class MissionConfig:
    """Capacity (items, home included), request style and the two upload timers."""

    capacity: int = 655
    request_int: bool = False
    item_resend_s: float = 1.0
    upload_timeout_s: float = 8.0
    answer_legacy_request_with_int: bool = False


@dataclass
class _Upload:
    peer: Any
    sysid: int
    compid: int
    request_i: int
    request_last: int
    last_receive: float
    last_request: float
    received: int = 0


class MissionServer:
    """Upload, download and clear; items are written as they arrive (uploads are not atomic)."""

    def __init__(self, host: MissionHost, config: MissionConfig) -> None:
        self._host = host
        self.config = config
        self.items: list[it.Item] = []
        self.uploads_started = 0
        self._upload: _Upload | None = None
        self._item_warning_sent = False
        self._request_warning_sent = False

    @property
    def receiving(self) -> bool:
        """True while an upload is in progress."""
        return self._upload is not None

    def abort(self) -> None:
        """Forget the upload in progress without a word (the vehicle rebooted); storage stays."""
        self._upload = None

    _HANDLERS = {
        "MISSION_COUNT": "_on_count",
        "MISSION_ITEM_INT": "_on_item",
        "MISSION_ITEM": "_on_item",
        "MISSION_REQUEST_LIST": "_on_request_list",
        "MISSION_REQUEST_INT": "_on_request_int",
        "MISSION_REQUEST": "_on_request",
        "MISSION_CLEAR_ALL": "_on_clear_all",
        "MISSION_ACK": None,
    }

    def handle(self, peer: Any, msg: Message, now: float) -> bool:
        """Process one mission-protocol message; False when it is not one. Until the vehicle has created
        its protocol handlers (the first moments after boot) every request gets MISSION_ACK UNSUPPORTED."""
        kind = msg.get_type()
        if kind not in self._HANDLERS:
            return False
        if not self._host.protocol_ready():
            if self._HANDLERS[kind] is not None:
                self._ack(peer, msg, m.MAV_MISSION_UNSUPPORTED)
            return True
        if getattr(msg, "mission_type", MISSION) != MISSION:
            self._ack(peer, msg, m.MAV_MISSION_UNSUPPORTED)
            return True
        handler = self._HANDLERS[kind]
        if handler is not None:
            getattr(self, handler)(peer, msg, now)
        return True

    def tick(self, now: float) -> None:
        """Re-request a missing item after item_resend_s; cancel after upload_timeout_s without one."""
        up = self._upload
        if up is None:
            return
        if now - up.last_receive > self.config.upload_timeout_s:
            self._upload = None
            self._host.send_text(up.peer, m.MAV_SEVERITY_WARNING, "Mission upload timeout")
            self._host.reply(up.peer, m.MAVLink_mission_ack_message(
                up.sysid, up.compid, m.MAV_MISSION_OPERATION_CANCELLED, MISSION))
        elif now - up.last_request > self.config.item_resend_s:
            self._request_next(now)

    def next_wake(self) -> float | None:
        """The next time `tick` may have something to do."""
        up = self._upload
        if up is None:
            return None
        return min(up.last_receive + self.config.upload_timeout_s, up.last_request + self.config.item_resend_s)

    # --- upload -----------------------------------------------------------------------------------

    def _cancel_upload(self, peer: Any, msg: Message) -> bool:
        """Another GCS's upload in progress: DENIED and False; the same GCS restarting: cancel it."""
        up = self._upload
        if up is not None:
            if (msg.get_srcSystem(), msg.get_srcComponent()) != (up.sysid, up.compid):
                self._ack(peer, msg, m.MAV_MISSION_DENIED)
                return False
            self._upload = None
        return True

    def _on_count(self, peer: Any, msg: Message, now: float) -> None:
        if not self._cancel_upload(peer, msg):
            return
        capacity = self._host.capacity_now()
        if msg.count > capacity:
            self._ack(peer, msg, m.MAV_MISSION_NO_SPACE)
            self._host.send_text(None, m.MAV_SEVERITY_WARNING, f"Only {capacity} items are supported")
            return
        self._truncate(msg.count)
        self.uploads_started += 1
        if msg.count == 0:
            self._complete(peer, msg)
            return
        self._upload = _Upload(peer, msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.count - 1, now, now)
        self._item_warning_sent = self._request_warning_sent = False
        self._request_next(now)

    def _on_item(self, peer: Any, msg: Message, now: float) -> None:
        if msg.get_type() == "MISSION_ITEM":
            result, item = it.from_float_item(msg)
            if item is None:
                self._ack(peer, msg, result)
                return
        else:
            item = it.Item.from_msg(msg)
        if item.current in (2, 3):
            # guided-mode target or altitude change: refused outside GUIDED, never stored
            self._ack(peer, msg, m.MAV_MISSION_ERROR)
            return
        if msg.get_type() == "MISSION_ITEM" and not self._item_warning_sent:
            self._item_warning_sent = True
            self._host.send_text(None, m.MAV_SEVERITY_WARNING, "got MISSION_ITEM; GCS should send MISSION_ITEM_INT")
        up = self._upload
        if up is None:
            self._ack(peer, msg, m.MAV_MISSION_ERROR)
            return
        # as in ArduPilot, these two answers go out on the uploading link, addressed to the sender
        if item.seq != up.request_i:
            self._ack(up.peer, msg, m.MAV_MISSION_INVALID_SEQUENCE)
            return
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (up.sysid, up.compid):
            self._ack(up.peer, msg, m.MAV_MISSION_DENIED)
            return
        result = self._write(item, up)
        if result != m.MAV_MISSION_ACCEPTED:
            self._upload = None
            self._ack(up.peer, msg, result)
            return
        up.last_receive = now
        up.request_i += 1
        up.received += 1
        if self._host.item_written(up.received):
            return  # the vehicle rebooted on this item
        if up.request_i > up.request_last:
            self._upload = None
            self._complete(up.peer, msg)
            return
        self._request_next(now)

    def _write(self, item: it.Item, up: _Upload) -> int:
        result, stored = it.check_and_store(item)
        if stored is None:
            return result
        if stored.command == 177:  # DO_JUMP target must exist or be coming
            target = int(stored.param1)
            if target == 0 or (target >= len(self.items) and target > up.request_last):
                return m.MAV_MISSION_ERROR
        if stored.seq < len(self.items):
            self.items[stored.seq] = stored
        elif stored.seq == len(self.items):
            self.items.append(stored)
            self._host.total_changed(len(self.items))
        else:
            return m.MAV_MISSION_ERROR
        return m.MAV_MISSION_ACCEPTED

    def _request_next(self, now: float) -> None:
        up = self._upload
        assert up is not None
        kind = m.MAVLink_mission_request_int_message if self.config.request_int else m.MAVLink_mission_request_message
        self._host.reply(up.peer, kind(up.sysid, up.compid, up.request_i, MISSION))
        up.last_request = now

    def _complete(self, peer: Any, msg: Message) -> None:
        self._ack(peer, msg, m.MAV_MISSION_ACCEPTED)
        self._host.send_text(peer, m.MAV_SEVERITY_INFO, "Flight plan received")
        self._host.mission_replaced()

    def _truncate(self, count: int) -> None:
        if len(self.items) > count:
            del self.items[count:]
            self._host.total_changed(count)

    # --- download and clear -----------------------------------------------------------------------

    def _on_request_list(self, peer: Any, msg: Message, now: float) -> None:
        if self.receiving:
            self._ack(peer, msg, m.MAV_MISSION_DENIED)
            return
        self._host.reply(peer, m.MAVLink_mission_count_message(
            msg.get_srcSystem(), msg.get_srcComponent(), len(self.items), MISSION))

    def _stored(self, seq: int) -> it.Item | None:
        if seq == 0:
            return self._host.home()._replace(seq=0)
        return self.items[seq] if seq < len(self.items) else None

    def _on_request_int(self, peer: Any, msg: Message, now: float) -> None:
        if self.receiving:
            self._ack(peer, msg, m.MAV_MISSION_DENIED)
            return
        item = self._stored(msg.seq)
        if item is None:
            self._host.reply(peer, m.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), len(self.items), MISSION))
            self._ack(peer, msg, m.MAV_MISSION_INVALID_SEQUENCE)
            return
        self._host.reply(peer, self._item_int(msg, item))

    def _on_request(self, peer: Any, msg: Message, now: float) -> None:
        item = self._stored(msg.seq)
        if item is None:
            self._ack(peer, msg, m.MAV_MISSION_INVALID_SEQUENCE)
            return
        if self.config.answer_legacy_request_with_int:
            self._host.reply(peer, self._item_int(msg, item))
            return
        if not self._request_warning_sent:
            self._request_warning_sent = True
            self._host.send_text(None, m.MAV_SEVERITY_WARNING, "got MISSION_REQUEST; use MISSION_REQUEST_INT!")
        x, y = it.to_float_fields(item)
        self._host.reply(peer, m.MAVLink_mission_item_message(
            msg.get_srcSystem(), msg.get_srcComponent(), item.seq, item.frame, item.command, item.current,
            item.autocontinue, item.param1, item.param2, item.param3, item.param4, x, y, item.z, MISSION))

    @staticmethod
    def _item_int(msg: Message, item: it.Item) -> Message:
        return m.MAVLink_mission_item_int_message(
            msg.get_srcSystem(), msg.get_srcComponent(), item.seq, item.frame, item.command, item.current,
            item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
            MISSION)

    def _on_clear_all(self, peer: Any, msg: Message, now: float) -> None:
        if not self._cancel_upload(peer, msg):
            return
        if self._host.mission_running():
            self._ack(peer, msg, m.MAV_MISSION_ERROR)
            return
        self._truncate(0)
        self._ack(peer, msg, m.MAV_MISSION_ACCEPTED)
        self._host.mission_replaced()

    def _ack(self, peer: Any, msg: Message, result: int) -> None:
        self._host.reply(peer, m.MAVLink_mission_ack_message(
            msg.get_srcSystem(), msg.get_srcComponent(), result, MISSION))

