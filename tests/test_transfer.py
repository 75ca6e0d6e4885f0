"""The mission-transfer state machines fed by hand-made messages: no sockets, exact sequences."""
from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from missionkit.link.transfer import Download, Upload, item_message  # noqa: E402
from missionkit.mission.item import MissionItem  # noqa: E402

VEHICLE = 7


def from_vehicle(msg):
    """Stamp a message as sent by the vehicle (sysid VEHICLE, compid 1), as the parser would."""
    msg.pack(mav.MAVLink(None, srcSystem=VEHICLE, srcComponent=1))
    msg._header.srcSystem, msg._header.srcComponent = VEHICLE, 1
    return msg


def stored_item(seq: int) -> MissionItem:
    return MissionItem(seq, 16, 3, x=463368000 + seq, y=34304000 - seq)


def answer(seq: int):
    return from_vehicle(item_message(stored_item(seq), 255, 190))


def count(n: int):
    return from_vehicle(mav.MAVLink_mission_count_message(255, 190, n, 0))


def requested(msgs) -> list[int]:
    return [m.seq for m in msgs if m.get_type() == "MISSION_REQUEST_INT"]


def test_windowed_read_back_keeps_the_window_full_and_ends_with_an_ack():
    d = Download(VEHICLE, window=4)
    assert [m.get_type() for m in d.start(0.0)] == ["MISSION_REQUEST_LIST"]
    assert requested(d.feed(count(10), 0.01)) == [0, 1, 2, 3]
    assert requested(d.feed(answer(0), 0.02)) == [4]
    assert requested(d.feed(answer(2), 0.03)) == [5]       # out of order: still one for one
    assert d.feed(answer(2), 0.031) == []                  # a duplicate asks for nothing
    assert d.feed(answer(9), 0.032) == []                  # nor does an item never requested
    out = []
    for seq in (1, 3, 4, 5, 6, 7, 8, 9):
        out = d.feed(answer(seq), 0.04)
    assert [m.get_type() for m in out] == ["MISSION_ACK"] and out[0].type == mav.MAV_MISSION_ACCEPTED
    assert d.outcome.ok and [i.seq for i in d.outcome.items] == list(range(10))
    assert d.outcome.items[9] == stored_item(9)


def test_windowed_read_back_asks_again_for_every_unanswered_request_on_timeout():
    d = Download(VEHICLE, window=3)
    d.start(0.0)
    d.feed(count(5), 0.0)
    d.feed(answer(1), 0.01)                       # 0 and 2 lost; 3 requested in their place
    # one 10 ms round trip measured: the item timeout is 4 RTT, floored at 50 ms
    assert d.tick(0.055) == []
    assert requested(d.tick(0.065)) == [0, 2, 3]
    d.feed(answer(0), 0.28)
    d.feed(answer(2), 0.28)
    d.feed(answer(3), 0.28)
    out = d.feed(answer(4), 0.29)
    assert d.outcome.ok and out[0].get_type() == "MISSION_ACK"


def test_a_timeout_halves_the_window_and_answers_widen_it_again():
    d = Download(VEHICLE, window=4)
    d.start(0.0)
    assert requested(d.feed(count(40), 0.0)) == [0, 1, 2, 3]
    assert requested(d.tick(0.3)) == [0, 1, 2, 3]        # every answer lost: ask again...
    assert d.window == 2                                  # ...and keep fewer in flight
    assert requested(d.feed(answer(0), 0.31)) == []       # 3 still unanswered > window 2
    assert requested(d.feed(answer(1), 0.32)) == [4]      # 2 answers in a row: window 3
    assert d.window == 3
    assert requested(d.feed(answer(2), 0.33)) == [5]
    assert requested(d.feed(answer(3), 0.34)) == [6]
    assert requested(d.feed(answer(4), 0.35)) == [7, 8]   # 3 in a row: window 4, the most asked for
    assert d.window == 4
    for seq in range(5, 40):
        d.feed(answer(seq), 0.36)
    assert d.outcome.ok and d.window == 4


def test_lockstep_read_back_is_the_default():
    d = Download(VEHICLE)
    d.start(0.0)
    assert requested(d.feed(count(3), 0.0)) == [0]
    assert requested(d.feed(answer(0), 0.01)) == [1]


def test_read_back_gives_up_after_its_patience_naming_how_far_it_got():
    d = Download(VEHICLE, window=2)
    d.start(0.0)
    d.feed(count(4), 0.0)
    d.feed(answer(0), 0.0)
    t = 0.0
    while not d.done and t < 60:
        t += 0.05
        d.tick(t)
    assert not d.outcome.ok and "after 1 of 4" in d.outcome.message
    assert 9.5 < t < 11                           # ITEM_PATIENCE_S, not 5 x 250 ms


def test_window_must_be_positive():
    with pytest.raises(ValueError, match="window"):
        Download(VEHICLE, window=0)


def test_upload_answers_each_request_once_and_repeats_on_a_second_request():
    mission = [stored_item(i) for i in range(3)]
    u = Upload(mission, VEHICLE, gcs_system=255)
    assert [m.get_type() for m in u.start(0.0)] == ["MISSION_COUNT"]
    req = lambda seq: from_vehicle(mav.MAVLink_mission_request_message(255, 190, seq, 0))  # noqa: E731
    assert [m.seq for m in u.feed(req(0), 0.01)] == [0]
    assert [m.seq for m in u.feed(req(1), 0.02)] == [1]
    assert u.feed(req(0), 0.021) == []            # a stale request for an earlier item
    assert [m.seq for m in u.feed(req(1), 0.03)] == [1]   # requested twice: sent again
    assert [m.seq for m in u.feed(req(2), 0.04)] == [2]
    u.feed(from_vehicle(mav.MAVLink_mission_ack_message(255, 190, mav.MAV_MISSION_INVALID_SEQUENCE, 0)), 0.05)
    assert not u.done                             # ArduPilot goes on after INVALID_SEQUENCE
    u.feed(from_vehicle(mav.MAVLink_mission_ack_message(255, 190, mav.MAV_MISSION_ACCEPTED, 0)), 0.06)
    assert u.outcome.ok


def request(seq: int):
    return from_vehicle(mav.MAVLink_mission_request_message(255, 190, seq, 0))


def ack(result: int):
    return from_vehicle(mav.MAVLink_mission_ack_message(255, 190, result, 0))


def seqs(msgs) -> list[int]:
    assert all(m.get_type() == "MISSION_ITEM_INT" for m in msgs)
    return [m.seq for m in msgs]


def test_windowed_upload_keeps_window_items_ahead_of_the_highest_request():
    u = Upload([stored_item(i) for i in range(10)], VEHICLE, window=4)
    u.start(0.0)
    assert seqs(u.feed(request(0), 0.01)) == [0, 1, 2, 3]
    assert seqs(u.feed(request(1), 0.02)) == [4]           # one new item per request
    assert seqs(u.feed(request(3), 0.03)) == [5, 6]        # request 2 lost: the window still follows
    assert u.feed(request(2), 0.031) == []                 # late, and long since sent
    for seq, new in ((4, [7]), (5, [8]), (6, [9]), (7, []), (8, []), (9, [])):
        assert seqs(u.feed(request(seq), 0.04)) == new     # never past the last item
    assert u.feed(ack(mav.MAV_MISSION_ACCEPTED), 0.05) == [] and u.outcome.ok


def test_windowed_upload_halves_and_resends_from_the_highest_request_when_stuck():
    u = Upload([stored_item(i) for i in range(20)], VEHICLE, window=4)
    u.start(0.0)
    u.feed(request(0), 0.0)
    u.feed(request(1), 0.01)                               # sent 0..4; item 2 is lost
    u.feed(ack(mav.MAV_MISSION_INVALID_SEQUENCE), 0.011)   # ArduPilot refuses 3 and 4, and waits
    assert not u.done
    assert seqs(u.tick(0.2)) == [1, 2]                     # timeout: window 2, from the highest request
    assert u.window == 2
    assert seqs(u.feed(request(2), 0.21)) == [3]           # fresh requests are answered past what was sent
    assert seqs(u.feed(request(2), 0.22)) == [2]           # asked twice: item lost again, window 1
    assert u.window == 1
    assert seqs(u.feed(request(3), 0.23)) == [3, 4]        # each run of `window` requests widens it by one
    assert u.window == 2
    assert seqs(u.feed(request(4), 0.24)) == [5]
    assert seqs(u.feed(request(5), 0.25)) == [6, 7]
    assert u.window == 3


def test_lockstep_upload_answers_a_request_for_an_item_already_sent_ahead():
    u = Upload([stored_item(i) for i in range(5)], VEHICLE)
    u.start(0.0)
    u.feed(request(0), 0.0)
    assert seqs(u.tick(0.3)) == [0, 1]                     # timeout: the item and the one after it
    assert seqs(u.feed(request(1), 0.31)) == [1]           # as the spec says: the item asked for


def test_an_accepted_ack_before_every_item_was_sent_is_not_success():
    u = Upload([stored_item(i) for i in range(6)], VEHICLE, window=2)
    u.start(0.0)
    u.feed(request(0), 0.0)
    assert u.feed(ack(mav.MAV_MISSION_ACCEPTED), 0.01) == [] and not u.done   # a stale ACK
    for seq in range(1, 6):
        u.feed(request(seq), 0.02)
    u.feed(ack(mav.MAV_MISSION_ACCEPTED), 0.03)
    assert u.outcome.ok


def test_upload_window_must_be_positive():
    with pytest.raises(ValueError, match="window"):
        Upload([stored_item(0)], VEHICLE, window=0)


def test_windowed_upload_times_out_after_round_trips_not_after_the_gap_between_requests():
    """Requests come window-many per round trip; the round trip is from an item to the request
    for the next one, so a 40 ms link gets a 160 ms timeout (4 RTT), not one from 0 ms gaps."""
    u = Upload([stored_item(i) for i in range(20)], VEHICLE, window=4)
    u.start(0.0)
    assert seqs(u.feed(request(0), 0.04)) == [0, 1, 2, 3]
    for seq in (1, 2, 3, 4):                               # one loop stored 0..3: four requests at once
        u.feed(request(seq), 0.08)
    assert u.tick(0.08 + 0.15) == []
    assert seqs(u.tick(0.08 + 0.17)) == [4, 5]             # the timeout: window 2 from the highest request
