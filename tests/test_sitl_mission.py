"""The stub's mission storage and protocol state machine (pure: messages in, messages out)."""

from __future__ import annotations

from typing import Any

import pytest

from guidance.link import mavlink_dialect as m
from guidance.protocol.geodesy import GeoPoint
from sitl.mission_server import MissionProtocol, Outgoing
from sitl.mission_store import MissionItem, MissionStore, waypoint_items

HOME = GeoPoint(-35.363261, 149.165230, 584.0)
GCS = (255, 190)
OTHER = (254, 1)
LAT, LON = -353632000, 1491652000


def received(msg: Any, source: tuple[int, int] = GCS) -> Any:
    """`msg` as it arrives from `source` (packed and parsed, so the header is real)."""
    sender = m.MAVLink(None, *source)
    parser = m.MAVLink(None, 1, 1)
    return parser.parse_buffer(msg.pack(sender))[0]


def item_int(seq: int, frame: int = 6, command: int = 16, **kw: Any) -> Any:
    values = {"p1": 0.0, "p2": 0.0, "p3": 0.0, "p4": 0.0, "x": LAT + seq, "y": LON, "z": -2.0}
    values.update(kw)
    return m.MAVLink_mission_item_int_message(
        1, 1, seq, frame, command, 0, 1, values["p1"], values["p2"], values["p3"], values["p4"],
        values["x"], values["y"], values["z"], 0,
    )  # fmt: skip


class Harness:
    def __init__(self, **options: Any) -> None:
        self.store = MissionStore(max_count=options.pop("max_count", 10))
        self.now = 100.0
        self.protocol = MissionProtocol(
            self.store,
            home=lambda: HOME,
            mission_current=lambda: m.MAVLink_mission_current_message(
                self.store.current_seq, self.store.count - 1, 0, 0
            ),
            **options,
        )

    def send(self, msg: Any, source: tuple[int, int] = GCS, link: int = 0) -> list[Any]:
        out = self.protocol.handle(received(msg, source), link, self.now)
        assert all(isinstance(o, Outgoing) and o.link == link for o in out)
        return [o.message for o in out]

    def upload(self, items: list[Any]) -> list[Any]:
        replies = self.send(m.MAVLink_mission_count_message(1, 1, len(items), 0))
        for item in items:
            assert replies[-1].get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")
            assert replies[-1].seq == item.seq
            replies = self.send(item)
        return replies

    def download(self, request_int: bool = True) -> list[Any]:
        (count,) = self.send(m.MAVLink_mission_request_list_message(1, 1, 0))
        assert count.get_type() == "MISSION_COUNT"
        request = (
            m.MAVLink_mission_request_int_message
            if request_int
            else m.MAVLink_mission_request_message
        )
        items = []
        for seq in range(count.count):
            (item,) = self.send(request(1, 1, seq, 0))
            items.append(item)
        return items


def ack_type(replies: list[Any]) -> int:
    assert replies[-1].get_type() == "MISSION_ACK"
    assert (replies[-1].target_system, replies[-1].target_component) == GCS
    return int(replies[-1].type)


def test_upload_then_download_with_ardupilot_conventions() -> None:
    h = Harness()
    uploaded = [item_int(0, frame=0, x=1, y=2, z=9.0)] + [item_int(s) for s in (1, 2, 3)]
    uploaded.append(item_int(4, frame=5, p1=7.9, p2=3.0, p4=float("nan")))
    replies = h.upload(uploaded)
    assert ack_type(replies) == m.MAV_MISSION_ACCEPTED
    assert replies[0].get_type() == "MISSION_ACK"
    items = h.download()
    assert len(items) == 5  # home counted
    home = items[0]
    assert (home.seq, home.frame, home.command) == (0, 0, 16)
    assert (home.x, home.y, home.z) == (round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7), 584.0)
    assert [i.frame for i in items[1:]] == [3, 3, 3, 0]  # _INT frames come back as 3 and 0
    assert [i.x for i in items[1:4]] == [LAT + 1, LAT + 2, LAT + 3]
    assert [i.z for i in items[1:]] == [-2.0] * 4
    last = items[4]
    assert (last.param1, last.param2, last.param4) == (7.0, 0.0, 0.0)  # only whole hold time kept
    assert h.store.count == 5


def test_commands_a_sub_does_not_fly_are_stored_as_ardusub_stores_them() -> None:
    # A real ArduSub accepts NAV_TAKEOFF and NAV_LAND in an uploaded mission (it stores every
    # command AP_Mission knows), and so does the stub; the service then flies only the
    # NAV_WAYPOINTs and says what it does not fly.
    h = Harness()
    takeoff = item_int(2, command=m.MAV_CMD_NAV_TAKEOFF, p1=5.0, p2=3.0, p4=float("nan"))
    land = item_int(3, command=m.MAV_CMD_NAV_LAND, p1=2.0)
    replies = h.upload([item_int(0), item_int(1), takeoff, land])
    assert ack_type(replies) == m.MAV_MISSION_ACCEPTED
    items = h.download()
    assert [i.command for i in items[1:]] == [16, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND]
    assert (items[2].param1, items[2].param2, items[2].x) == (5.0, 0.0, LAT + 2)  # p1 kept


def test_the_vehicle_requests_items_with_mission_request_unless_told_otherwise() -> None:
    legacy = Harness()
    (first,) = legacy.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    assert first.get_type() == "MISSION_REQUEST" and first.seq == 0
    modern = Harness(request_int=True)
    (first,) = modern.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    assert first.get_type() == "MISSION_REQUEST_INT"
    assert (first.target_system, first.target_component) == GCS


def test_legacy_float_items_upload_and_download() -> None:
    h = Harness()
    item = m.MAVLink_mission_item_message(
        1, 1, 1, 3, 16, 0, 1, 2.0, 0, 0, 0, -35.36, 149.16, -1.5, 0
    )
    home = m.MAVLink_mission_item_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, -35.0, 149.0, 0.0, 0)
    assert ack_type(h.upload([home, item])) == m.MAV_MISSION_ACCEPTED
    floats = h.download(request_int=False)
    assert floats[1].get_type() == "MISSION_ITEM"
    assert floats[1].x == pytest.approx(-35.36, abs=1e-6)
    assert floats[1].param1 == 2.0


@pytest.mark.parametrize(
    ("bad", "result"),
    [
        (item_int(2, frame=1), m.MAV_MISSION_UNSUPPORTED_FRAME),  # LOCAL_NED
        (item_int(2, x=910_000_000), m.MAV_MISSION_INVALID_PARAM5_X),
        (item_int(2, y=-1_800_000_001), m.MAV_MISSION_INVALID_PARAM6_Y),
        (item_int(2, z=float("nan")), m.MAV_MISSION_INVALID_PARAM7),
        (item_int(2, p1=float("inf")), m.MAV_MISSION_INVALID_PARAM1),
        (item_int(2, command=530), m.MAV_MISSION_UNSUPPORTED),  # SET_CAMERA_MODE: as ArduSub
        (item_int(2, command=177, p1=9.0), m.MAV_MISSION_ERROR),  # DO_JUMP past the end
    ],
)
def test_a_refused_item_ends_the_upload_and_keeps_the_old_mission(bad: Any, result: int) -> None:
    h = Harness()
    h.store.replace(waypoint_items([(1.0, 1.0)], HOME))
    old = h.store.items
    replies = h.upload([item_int(0), item_int(1), bad])
    assert ack_type(replies) == result
    assert not h.protocol.receiving
    assert h.store.items == old
    assert ack_type(h.send(item_int(3))) == m.MAV_MISSION_ERROR  # no upload in progress


def test_a_wrong_sequence_number_is_refused_and_the_upload_goes_on() -> None:
    h = Harness()
    h.send(m.MAVLink_mission_count_message(1, 1, 2, 0))
    assert ack_type(h.send(item_int(1))) == m.MAV_MISSION_INVALID_SEQUENCE
    assert h.protocol.receiving
    (request,) = h.send(item_int(0))
    assert request.seq == 1
    assert ack_type(h.send(item_int(1))) == m.MAV_MISSION_ACCEPTED


def test_one_upload_at_a_time_and_no_download_during_it() -> None:
    h = Harness()
    h.send(m.MAVLink_mission_count_message(1, 1, 3, 0))
    denied = h.send(m.MAVLink_mission_count_message(1, 1, 2, 0), OTHER)
    assert denied[-1].type == m.MAV_MISSION_DENIED and denied[-1].target_system == OTHER[0]
    assert h.send(item_int(0), OTHER)[-1].type == m.MAV_MISSION_DENIED
    assert h.send(m.MAVLink_mission_request_list_message(1, 1, 0))[-1].type == m.MAV_MISSION_DENIED
    assert h.send(m.MAVLink_mission_request_int_message(1, 1, 0, 0))[-1].type == (
        m.MAV_MISSION_DENIED
    )
    # The uploader may restart with a new count.
    (request,) = h.send(m.MAVLink_mission_count_message(1, 1, 1, 0))
    assert request.seq == 0
    assert ack_type(h.send(item_int(0))) == m.MAV_MISSION_ACCEPTED


def test_a_stalled_upload_is_re_requested_then_cancelled_leaving_the_old_mission() -> None:
    h = Harness(upload_timeout_s=8.0, resend_s=1.0)
    h.store.replace(waypoint_items([(1.0, 1.0), (2.0, 2.0)], HOME))
    old = h.store.items
    h.send(m.MAVLink_mission_count_message(1, 1, 3, 0))
    h.send(item_int(0))
    h.now += 0.5
    assert h.protocol.poll(h.now) == []
    h.now += 0.6
    (again,) = h.protocol.poll(h.now)
    assert again.message.get_type() == "MISSION_REQUEST" and again.message.seq == 1
    assert h.protocol.next_deadline_s() is not None
    h.now += 7.0
    (cancel,) = h.protocol.poll(h.now)
    assert cancel.message.get_type() == "MISSION_ACK"
    assert cancel.message.type == m.MAV_MISSION_OPERATION_CANCELLED
    assert cancel.message.target_system == GCS[0]
    assert not h.protocol.receiving and h.store.items == old
    assert h.protocol.next_deadline_s() is None


def test_the_uploader_can_cancel_with_a_mission_ack() -> None:
    h = Harness()
    h.send(m.MAVLink_mission_count_message(1, 1, 3, 0))
    assert h.send(m.MAVLink_mission_ack_message(1, 1, m.MAV_MISSION_OPERATION_CANCELLED, 0)) == []
    assert not h.protocol.receiving


def test_count_zero_and_clear_all_leave_only_home() -> None:
    h = Harness()
    h.store.replace(waypoint_items([(1.0, 1.0)], HOME))
    assert ack_type(h.send(m.MAVLink_mission_count_message(1, 1, 0, 0))) == m.MAV_MISSION_ACCEPTED
    assert h.store.count == 1
    h.store.replace(waypoint_items([(1.0, 1.0)], HOME))
    assert ack_type(h.send(m.MAVLink_mission_clear_all_message(1, 1, 0))) == m.MAV_MISSION_ACCEPTED
    assert [i.seq for i in h.download()] == [0]


def test_too_many_items_is_no_space() -> None:
    h = Harness(max_count=5)
    assert ack_type(h.send(m.MAVLink_mission_count_message(1, 1, 6, 0))) == m.MAV_MISSION_NO_SPACE
    assert not h.protocol.receiving


def test_a_request_past_the_end_gets_the_count_and_an_error() -> None:
    h = Harness()
    h.store.replace(waypoint_items([(1.0, 1.0)], HOME))
    count, ack = h.send(m.MAVLink_mission_request_int_message(1, 1, 5, 0))
    assert count.get_type() == "MISSION_COUNT" and count.count == 2
    assert ack.type == m.MAV_MISSION_ERROR


def test_other_mission_types_are_unsupported() -> None:
    h = Harness()
    replies = h.send(m.MAVLink_mission_request_list_message(1, 1, m.MAV_MISSION_TYPE_FENCE))
    assert ack_type(replies) == m.MAV_MISSION_UNSUPPORTED
    assert replies[-1].mission_type == m.MAV_MISSION_TYPE_FENCE


def test_set_current_answers_mission_current() -> None:
    h = Harness()
    h.store.replace(waypoint_items([(1.0, 1.0), (2.0, 2.0)], HOME))
    (current,) = h.send(m.MAVLink_mission_set_current_message(1, 1, 2))
    assert (current.get_type(), current.seq, current.total) == ("MISSION_CURRENT", 2, 2)
    assert h.send(m.MAVLink_mission_set_current_message(1, 1, 9)) == []


def test_store_refuses_more_than_it_holds() -> None:
    store = MissionStore(max_count=2)
    store.replace([MissionItem(16, 3)])
    with pytest.raises(ValueError, match="stores 1"):
        store.replace([MissionItem(16, 3)] * 2)
    with pytest.raises(IndexError):
        store.item(2, HOME)
