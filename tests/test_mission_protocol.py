"""The mission protocol client against a responder playing ArduPilot's side.

The responder (`FakeArduPilot`) is the far end of the client's state machine, as ArduPilot's
MissionItemProtocol behaves: seq 0 is home and counted, downloads return home at seq 0
whatever was uploaded, every item request is answered on its own (several may be
outstanding), a wrong item during an upload gets MISSION_ACK INVALID_SEQUENCE and
the upload carries on, an item once the upload is over gets MAV_MISSION_ERROR, the
autopilot re-requests an item that did not come. It runs over an in-memory link with loss
injection for the state machine tests and over real UDP sockets on loopback for the
end-to-end ones. The last tests use the project's SITL stub (in process, and as its own
process) over UDP and TCP, with MAVSDK's MissionRaw as an independent ground station.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
import random
import struct
from collections.abc import AsyncIterator, Callable
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.plugins.mission_raw import MissionItem as MavsdkItem
from sitl_helpers import stub_config

from guidance.config.scenario import load_scenario
from guidance.link import (
    Link,
    LinkClosedError,
    client_url,
    mavlink_dialect,
    memory_link_pair,
    open_link,
)
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import (
    MissionBusyError,
    MissionError,
    MissionItem,
    MissionWatcher,
    mission_from_items,
    mission_items_from_local,
)
from guidance.protocol.mission_client import (
    DOWNLOAD_WINDOW,
    MissionClient,
    MissionTimeouts,
    download_mission,
    item_from_message,
    message_from_item,
    same_mission,
    standalone_client,
    upload_mission,
)
from sitl import SitlVehicle
from sitl.process import SitlProcess

ORIGIN = GeoPoint(-35.363261, 149.165230, 584.0)
HOME = GeoPoint(-35.363262, 149.165231, 584.2)
POLYLINE_M = [(1.0, 1.0), (3.0, 3.0), (3.0, 5.0), (5.0, 7.0)]
AUTOPILOT = (1, 1)
COMPANION = (1, 191)
FAST = MissionTimeouts(list_timeout_s=0.05, item_timeout_s=0.05)
FAST_UPLOAD = MissionTimeouts(list_timeout_s=0.05)  # a checking download at the spec's item wait
STEADY = MissionTimeouts(item_timeout_s=0.5)  # only a lost item is overdue, on a busy machine too
CANCELLED = 15
DENIED = 14
WINDOWS = [1, DOWNLOAD_WINDOW, 16]


def wire(items: list[MissionItem]) -> list[MissionItem]:
    """The items as they come off the wire (params and z are float32 there)."""
    mav = mavlink_dialect.MAVLink(None, *AUTOPILOT)
    return [
        item_from_message(mav.decode(bytearray(message_from_item(i, 0, 0, 0).pack(mav))))
        for i in items
    ]


def home_item() -> MissionItem:
    return wire(mission_items_from_local([], ORIGIN, home=HOME))[0]


def mission_items(count: int) -> list[MissionItem]:
    points = [(float(i % 7), float(i // 7)) for i in range(1, count)]
    return wire(mission_items_from_local(points, ORIGIN, home=HOME))


class FakeArduPilot:
    """ArduPilot's side of the mission protocol, with faults to switch on."""

    def __init__(self, link: Link, items: list[MissionItem], *, rerequest_s: float = 0.1) -> None:
        self.link = link
        self.items = [home_item(), *items[1:]]
        self.rerequest_s = rerequest_s
        self.received: list[Any] = []
        self.sent_acks: list[int] = []
        self.never_answer: set[int] = set()  # download: item seqs never sent
        self.deaf_once: set[int] = set()  # download: the first request for these is lost
        self.batch = 1  # download: hold requests until this many wait, answer newest first
        self.refuse_items: int | None = None  # download: MISSION_ACK result for every request
        self.stale_item_ack: int | None = None  # download: sent once before the first item
        self.silent = False  # answer nothing at all
        self.refuse_list: int | None = None  # MISSION_ACK result for MISSION_REQUEST_LIST
        self.legacy_items = False  # answer requests with MISSION_ITEM (float lat/lon)
        self.legacy_requests = False  # upload: ask with MISSION_REQUEST
        self.double_requests = False  # upload: ask for every item twice
        self.max_items = 700
        self.clear_result = 0
        self.drop_final_ack = False  # upload: complete it but lose the MISSION_ACK
        self.reject_last_item = False  # upload: MAV_MISSION_ERROR for it, keep the old one
        self.stale_ack: int | None = None  # sent once before the first MISSION_COUNT
        self.before_reply: Callable[[Any], None] = lambda msg: None
        self._upload: list[MissionItem | None] | None = None
        self._upload_from: tuple[int, int] = (0, 0)
        self._held: list[int] = []  # download: requests waiting for their batch

    def kinds(self, kind: str) -> list[Any]:
        return [msg for msg in self.received if msg.get_type() == kind]

    async def run(self) -> None:
        with contextlib.suppress(LinkClosedError):
            await self._serve()

    async def _serve(self) -> None:
        while True:
            try:
                async with asyncio.timeout(self.rerequest_s):
                    msg = await self.link.recv()
            except TimeoutError:
                if self._upload is not None:
                    self._request_next()  # ArduPilot re-requests an item that did not come
                continue
            if msg.get_type().startswith("MISSION"):
                self.received.append(msg)
                if not self.silent:
                    self.before_reply(msg)
                    self._handle(msg)

    def _reply_to(self, msg: Any) -> tuple[int, int]:
        return msg.get_srcSystem(), msg.get_srcComponent()

    def _ack(self, to: tuple[int, int], result: int) -> None:
        self.sent_acks.append(result)
        self.link.send(mavlink_dialect.MAVLink_mission_ack_message(*to, result, 0))

    def _handle(self, msg: Any) -> None:
        kind, to = msg.get_type(), self._reply_to(msg)
        if kind == "MISSION_REQUEST_LIST":
            if self.stale_ack is not None:
                self._ack(to, self.stale_ack)
                self.stale_ack = None
            if self.refuse_list is not None:
                self._ack(to, self.refuse_list)
            else:
                self.link.send(
                    mavlink_dialect.MAVLink_mission_count_message(*to, len(self.items), 0)
                )
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._request_for(to, msg.seq)
        elif kind == "MISSION_COUNT":
            if msg.count > self.max_items:
                self._ack(to, 4)  # MAV_MISSION_NO_SPACE
            elif msg.count == 0:
                self.items = [home_item()]
                self._ack(to, 0)
            else:
                self._upload, self._upload_from = [None] * msg.count, to
                self._request_next()
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if self._upload is None:
                self._ack(to, 1)  # MAV_MISSION_ERROR: ArduPilot is not receiving
            else:
                self._receive_item(to, item_from_message(msg))
        elif kind == "MISSION_CLEAR_ALL":
            if self.clear_result == 0:
                self.items = [home_item()]
            self._ack(to, self.clear_result)

    def _request_for(self, to: tuple[int, int], seq: int) -> None:
        if seq in self.deaf_once:
            self.deaf_once.discard(seq)
            return
        if self.refuse_items is not None:
            self._ack(to, self.refuse_items)
            return
        if self.stale_item_ack is not None:
            self._ack(to, self.stale_item_ack)
            self.stale_item_ack = None
        self._held.append(seq)
        if len(self._held) >= self.batch or len(self.items) - 1 in self._held:
            for held in reversed(self._held):
                self._send_item(to, held)
            self._held.clear()

    def _send_item(self, to: tuple[int, int], seq: int) -> None:
        if seq in self.never_answer:
            return
        if not 0 <= seq < len(self.items):
            self._ack(to, 1)  # MAV_MISSION_ERROR, as ArduPilot's get_item fails
            return
        reply = message_from_item(self.items[seq], *to, 0)
        if self.legacy_items:
            item = self.items[seq]
            reply = mavlink_dialect.MAVLink_mission_item_message(
                *to, seq, item.frame, item.command, item.current, item.autocontinue,
                item.param1, item.param2, item.param3, item.param4,
                item.x / 1e7, item.y / 1e7, item.z, 0,
            )  # fmt: skip
        self.link.send(reply)

    def _request_next(self) -> None:
        assert self._upload is not None
        seq = self._upload.index(None)
        kind = "request" if self.legacy_requests else "request_int"
        request = getattr(mavlink_dialect, f"MAVLink_mission_{kind}_message")
        for _ in range(2 if self.double_requests else 1):
            self.link.send(request(*self._upload_from, seq, 0))

    def _receive_item(self, to: tuple[int, int], item: MissionItem) -> None:
        assert self._upload is not None
        if self.reject_last_item and item.seq == len(self._upload) - 1:
            self._upload = None
            self._ack(to, 1)  # MAV_MISSION_ERROR, the upload abandoned
            return
        if None not in self._upload or item.seq != self._upload.index(None):
            self._ack(to, 13)  # MAV_MISSION_INVALID_SEQUENCE; the upload carries on
            return
        self._upload[item.seq] = item
        if None in self._upload:
            self._request_next()
            return
        uploaded = [item for item in self._upload if item is not None]
        self.items = [home_item(), *uploaded[1:]]  # ArduPilot keeps its own home
        self._upload = None
        if self.drop_final_ack:
            self.drop_final_ack = False
        else:
            self._ack(to, 0)


@contextlib.asynccontextmanager
async def running(responder: FakeArduPilot) -> AsyncIterator[FakeArduPilot]:
    task = asyncio.create_task(responder.run())
    try:
        yield responder
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task


def memory_pair(loss: float = 0.0, seed: int = 1) -> tuple[Link, Link]:
    client, vehicle = memory_link_pair(COMPANION, AUTOPILOT)
    for index, link in enumerate((client, vehicle)):
        link.transport.loss = loss  # type: ignore[attr-defined]
        link.transport.rng = random.Random(seed + index)  # type: ignore[attr-defined]
    return client, vehicle


async def eventually(condition: Callable[[], bool], timeout_s: float = 10.0) -> None:
    async with asyncio.timeout(timeout_s):
        while not condition():
            await asyncio.sleep(0.005)


def without_home(items: list[MissionItem]) -> list[MissionItem]:
    return items[1:]


# -- download -----------------------------------------------------------------------------


async def test_download_returns_every_item_with_the_vehicles_home_at_seq_0() -> None:
    client_link, vehicle_link = memory_pair()
    stored = mission_items(6)
    async with running(FakeArduPilot(vehicle_link, stored)) as vehicle:
        items = await download_mission(client_link, *AUTOPILOT)
    assert items == vehicle.items
    assert items[0] == home_item()
    assert without_home(items) == without_home(stored)
    assert [msg.seq for msg in vehicle.kinds("MISSION_REQUEST_INT")] == list(range(6))
    (ack,) = vehicle.kinds("MISSION_ACK")
    assert ack.type == 0


async def test_some_items_come_with_the_count_in_seq_order_those_past_the_end_left_out() -> None:
    client_link, vehicle_link = memory_pair()
    stored = mission_items(6)
    async with (
        running(FakeArduPilot(vehicle_link, stored)) as vehicle,
        standalone_client(client_link, *AUTOPILOT) as client,
    ):
        count, items = await client.download_some([5, 2, 9])
    assert count == 6
    assert items == [vehicle.items[2], vehicle.items[5]]
    assert [msg.seq for msg in vehicle.kinds("MISSION_REQUEST_INT")] == [5, 2]
    (ack,) = vehicle.kinds("MISSION_ACK")
    assert ack.type == 0


@pytest.mark.parametrize("window", WINDOWS)
async def test_download_survives_heavy_loss_both_ways(window: int) -> None:
    client_link, vehicle_link = memory_pair(loss=0.3, seed=7)
    stored = mission_items(40)
    async with running(FakeArduPilot(vehicle_link, stored)) as vehicle:
        items = await download_mission(
            client_link, *AUTOPILOT, timeouts=dataclasses.replace(FAST, retries=25), window=window
        )
    assert items == vehicle.items
    assert len(vehicle.kinds("MISSION_REQUEST_INT")) > 40  # it took re-requests


async def test_a_window_of_requests_is_outstanding_at_once_and_answered_in_any_order() -> None:
    """The vehicle holds the requests until four wait, then answers the newest first: the
    client must have sent four without waiting, and take the items as they come."""
    client_link, vehicle_link = memory_pair()
    stored = mission_items(10)
    vehicle = FakeArduPilot(vehicle_link, stored)
    vehicle.batch = 4
    async with running(vehicle):
        items = await download_mission(client_link, *AUTOPILOT, timeouts=STEADY, window=4)
    assert items == vehicle.items
    requests = [msg.seq for msg in vehicle.kinds("MISSION_REQUEST_INT")]
    assert sorted(requests) == list(range(10))  # each asked once: none was overdue
    assert requests[:4] == [0, 1, 2, 3]
    (ack,) = vehicle.kinds("MISSION_ACK")
    assert ack.type == 0


@pytest.mark.parametrize(
    ("window", "order"),
    [
        (1, [0, 1, 2, 2, 3, 4, 5, 5, 6, 7, 8, 9]),  # the spec's: wait, ask again, go on
        (4, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 2, 5]),  # the others go on while 2 and 5 wait
    ],
)
async def test_a_lost_request_is_asked_again_after_the_item_timeout(
    window: int, order: list[int]
) -> None:
    client_link, vehicle_link = memory_pair()
    stored = mission_items(10)
    vehicle = FakeArduPilot(vehicle_link, stored)
    vehicle.deaf_once = {2, 5}
    async with running(vehicle):
        items = await download_mission(client_link, *AUTOPILOT, timeouts=STEADY, window=window)
    assert items == vehicle.items
    assert [msg.seq for msg in vehicle.kinds("MISSION_REQUEST_INT")] == order


@pytest.mark.parametrize("lossy_end", ["requests", "items"])
async def test_a_window_recovers_lost_requests_and_lost_items(lossy_end: str) -> None:
    """A third of the requests lost on the way out, or a third of the items on the way back:
    each missing item is asked for again, each seq kept once, in seq order."""
    client_link, vehicle_link = memory_pair(seed=3)
    lossy = client_link if lossy_end == "requests" else vehicle_link
    lossy.transport.loss = 0.33  # type: ignore[attr-defined]
    stored = mission_items(60)
    async with running(FakeArduPilot(vehicle_link, stored)) as vehicle:
        items = await download_mission(
            client_link, *AUTOPILOT, timeouts=dataclasses.replace(FAST, retries=25), window=8
        )
    assert items == vehicle.items
    sent = client_link.stats.tx_messages  # MISSION_REQUEST_LIST, the item requests, the ACK
    assert sent > 1 + 60 + 1  # some were asked for again


async def test_items_answered_twice_are_kept_once() -> None:
    client_link, vehicle_link = memory_pair()
    stored = mission_items(20)
    vehicle = FakeArduPilot(vehicle_link, stored)

    def twice(msg: Any) -> None:
        if msg.get_type() == "MISSION_REQUEST_INT":
            vehicle_link.send(message_from_item(vehicle.items[msg.seq], *COMPANION, 0))

    vehicle.before_reply = twice
    vehicle.batch = 3  # and out of order
    async with running(vehicle):
        items = await download_mission(client_link, *AUTOPILOT, timeouts=STEADY, window=6)
    assert items == vehicle.items
    assert sorted(msg.seq for msg in vehicle.kinds("MISSION_REQUEST_INT")) == list(range(20))


@pytest.mark.parametrize("window", WINDOWS)
async def test_a_refusal_of_every_item_request_ends_the_download(window: int) -> None:
    """ArduPilot refuses downloads while another link uploads: MAV_MISSION_DENIED, repeated
    for the request sent again, is believed; the client stops asking."""
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(30))) as vehicle:
        vehicle.refuse_items = DENIED
        with pytest.raises(MissionBusyError, match=r"refused at seq 0: MAV_MISSION_DENIED"):
            await download_mission(client_link, *AUTOPILOT, timeouts=FAST, window=window)
    requests = [msg.seq for msg in vehicle.kinds("MISSION_REQUEST_INT")]
    assert requests.count(0) == 2 and len(requests) <= window + 1
    assert not vehicle.kinds("MISSION_ACK")  # a refusal ends the transfer: nothing to cancel


@pytest.mark.parametrize("window", WINDOWS)
async def test_a_single_stale_refusal_among_the_items_does_not_end_the_download(
    window: int,
) -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(8))) as vehicle:
        vehicle.stale_item_ack = 1  # as if left over from an upload: MAV_MISSION_ERROR
        items = await download_mission(client_link, *AUTOPILOT, window=window)
    assert items == vehicle.items
    requests = [msg.seq for msg in vehicle.kinds("MISSION_REQUEST_INT")]
    assert requests.count(0) == 2 and sorted(set(requests)) == list(range(8))


async def test_a_window_below_one_request_is_refused() -> None:
    client_link, _ = memory_pair()
    with pytest.raises(ValueError, match="at least 1"):
        await download_mission(client_link, *AUTOPILOT, window=0)


@pytest.mark.parametrize("window", WINDOWS)
async def test_download_drops_duplicates_stale_and_unrequested_items(window: int) -> None:
    client_link, vehicle_link = memory_pair()
    stored = mission_items(8)
    vehicle = FakeArduPilot(vehicle_link, stored)

    def chaos(msg: Any) -> None:
        if msg.get_type() == "MISSION_REQUEST_INT":
            to = (msg.get_srcSystem(), msg.get_srcComponent())
            for stray in (msg.seq - 1, msg.seq + 2, msg.seq):  # stale, ahead, duplicate
                if 0 <= stray < len(vehicle.items):
                    vehicle_link.send(message_from_item(vehicle.items[stray], *to, 0))

    vehicle.before_reply = chaos
    async with running(vehicle):
        items = await download_mission(client_link, *AUTOPILOT, window=window)
    assert items == vehicle.items


async def test_download_ignores_other_systems_and_messages_for_others() -> None:
    client_link, vehicle_link = memory_pair()
    # Other senders on the same wire: another vehicle, and a camera of this one.
    impostors = [Link(vehicle_link.transport, 42, 1), Link(vehicle_link.transport, 1, 100)]
    stored = mission_items(4)
    vehicle = FakeArduPilot(vehicle_link, stored)
    others = [(255, COMPANION[1]), (COMPANION[0], 190)]  # a GCS, another component

    def decoys(msg: Any) -> None:
        to = (msg.get_srcSystem(), msg.get_srcComponent())
        if msg.get_type() == "MISSION_REQUEST_LIST":
            vehicle_link.send(mavlink_dialect.MAVLink_mission_count_message(*to, 77, 1))  # fence
            decoy = [mavlink_dialect.MAVLink_mission_count_message(*to, 99, 0)]
            misaddressed = [
                mavlink_dialect.MAVLink_mission_count_message(*o, 50, 0) for o in others
            ]
        elif msg.get_type() == "MISSION_REQUEST_INT":
            wrong = dataclasses.replace(vehicle.items[msg.seq], z=-99.0)
            decoy = [message_from_item(wrong, *to, 0)]
            misaddressed = [message_from_item(wrong, *o, 0) for o in others]
        else:
            return
        for impostor in impostors:
            impostor.send(decoy[0])
        for message in misaddressed:
            vehicle_link.send(message)

    vehicle.before_reply = decoys
    async with running(vehicle):
        items = await download_mission(client_link, *AUTOPILOT)
    assert items == vehicle.items


@pytest.mark.parametrize(
    ("window", "order"),
    [
        (1, [0, 1, 2, 2, 2, 2, 2, 2]),  # one at a time
        (4, [0, 1, 2, 3, 4, 2, 2, 2, 2, 2]),  # the others asked for meanwhile
    ],
)
async def test_an_item_that_never_comes_fails_cleanly_and_cancels(
    window: int, order: list[int]
) -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(5))) as vehicle:
        vehicle.never_answer = {2}
        with pytest.raises(MissionError, match="MISSION_ITEM_INT seq 2 of 5 after 5 retries"):
            await download_mission(client_link, *AUTOPILOT, timeouts=FAST, window=window)
        await eventually(lambda: bool(vehicle.kinds("MISSION_ACK")))
    requests = [msg.seq for msg in vehicle.kinds("MISSION_REQUEST_INT")]
    assert requests == order
    assert [ack.type for ack in vehicle.kinds("MISSION_ACK")] == [CANCELLED]


async def test_no_count_fails_after_the_retries() -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(3))) as vehicle:
        vehicle.silent = True
        with pytest.raises(MissionError, match="MISSION_COUNT after 5 retries"):
            await download_mission(client_link, *AUTOPILOT, timeouts=FAST)
    assert len(vehicle.kinds("MISSION_REQUEST_LIST")) == 6


async def test_a_refusal_from_the_autopilot_is_reported_by_name() -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(3))) as vehicle:
        vehicle.refuse_list = 14
        with pytest.raises(MissionError, match=r"refused at .*: MAV_MISSION_DENIED \(14\)"):
            await download_mission(client_link, *AUTOPILOT)
    assert len(vehicle.kinds("MISSION_REQUEST_LIST")) == 2  # refused twice: believed


async def test_a_single_stale_refusal_does_not_end_the_download() -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(3))) as vehicle:
        vehicle.stale_ack = 1  # as if left over from an upload: MAV_MISSION_ERROR
        items = await download_mission(client_link, *AUTOPILOT)
    assert items == vehicle.items
    assert len(vehicle.kinds("MISSION_REQUEST_LIST")) == 2  # asked again, then believed


async def test_legacy_mission_items_are_read_as_float_degrees() -> None:
    client_link, vehicle_link = memory_pair()
    stored = mission_items(4)
    async with running(FakeArduPilot(vehicle_link, stored)) as vehicle:
        vehicle.legacy_items = True
        items = await download_mission(client_link, *AUTOPILOT)
    for got, sent in zip(items, vehicle.items, strict=True):
        as_float32 = struct.unpack("<2f", struct.pack("<2f", sent.x / 1e7, sent.y / 1e7))
        assert (got.x, got.y) == tuple(round(v * 1e7) for v in as_float32)
        assert (got.seq, got.frame, got.command, got.z) == (
            sent.seq,
            sent.frame,
            sent.command,
            sent.z,
        )


async def test_a_closed_link_ends_the_download_with_a_reason() -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(3))) as vehicle:
        vehicle.silent = True
        asyncio.get_running_loop().call_later(0.1, client_link.close)
        with pytest.raises(MissionError, match="link closed"):
            await download_mission(client_link, *AUTOPILOT)


@pytest.mark.parametrize("window", WINDOWS)
async def test_a_link_closed_among_the_items_ends_the_download_with_a_reason(window: int) -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(40))) as vehicle:
        vehicle.never_answer = {3}
        patient = MissionTimeouts(item_timeout_s=60.0)  # only the closing can end it soon
        task = asyncio.create_task(
            download_mission(client_link, *AUTOPILOT, timeouts=patient, window=window)
        )
        await eventually(lambda: any(m.seq == 3 for m in vehicle.kinds("MISSION_REQUEST_INT")))
        client_link.close()
        with pytest.raises(MissionError, match="link closed"):  # read or sent, whichever first
            await asyncio.wait_for(task, 30.0)


async def test_a_cancelled_download_tells_the_autopilot() -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(5))) as vehicle:
        vehicle.never_answer = {3}
        task = asyncio.create_task(download_mission(client_link, *AUTOPILOT))
        await eventually(lambda: any(m.seq == 3 for m in vehicle.kinds("MISSION_REQUEST_INT")))
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        await eventually(lambda: bool(vehicle.kinds("MISSION_ACK")))
    assert [ack.type for ack in vehicle.kinds("MISSION_ACK")] == [CANCELLED]


async def test_one_reader_feeds_the_client_among_other_traffic() -> None:
    """The service's shape: one task owns recv() and hands everything to handle()."""
    client_link, vehicle_link = memory_pair()
    client = MissionClient(client_link, *AUTOPILOT)
    handled: list[tuple[str, bool]] = []

    async def reader() -> None:
        while True:
            msg = await client_link.recv()
            handled.append((msg.get_type(), client.handle(msg)))

    async def chatter() -> None:
        while True:
            vehicle_link.send(mavlink_dialect.MAVLink_heartbeat_message(12, 3, 81, 4, 4, 3))
            vehicle_link.send(mavlink_dialect.MAVLink_mission_current_message(1, 4, 2, 0))
            await asyncio.sleep(0.001)

    tasks = [asyncio.create_task(reader()), asyncio.create_task(chatter())]
    stored = mission_items(5)
    try:
        async with running(FakeArduPilot(vehicle_link, stored)):
            first, second = await asyncio.gather(client.download(), client.download())
    finally:
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    assert without_home(first) == without_home(second) == without_home(stored)
    taken = [kind for kind, was_taken in handled if was_taken]
    assert len(taken) >= 2 * (1 + 5)  # two counts and ten items at least
    assert set(taken) == {"MISSION_COUNT", "MISSION_ITEM_INT"}
    assert ("HEARTBEAT", False) in handled and ("MISSION_CURRENT", False) in handled
    assert not client.handle(mavlink_dialect.MAVLink_mission_count_message(1, 191, 5, 0))


# -- upload and clear ---------------------------------------------------------------------


@pytest.mark.parametrize("legacy_requests", [False, True])
async def test_upload_replaces_the_mission_and_downloads_back_equal(legacy_requests: bool) -> None:
    client_link, vehicle_link = memory_pair()
    new = wire(mission_items_from_local(POLYLINE_M, ORIGIN, leg_speeds_m_s=[0.3, None, 0.8]))
    async with running(FakeArduPilot(vehicle_link, mission_items(9))) as vehicle:
        vehicle.legacy_requests = legacy_requests
        await upload_mission(client_link, *AUTOPILOT, new)
        assert without_home(vehicle.items) == without_home(new)
        assert {msg.get_type() for msg in vehicle.received} >= {"MISSION_COUNT", "MISSION_ITEM_INT"}
        assert not vehicle.kinds("MISSION_ITEM")  # legacy requests answered with _INT items
        back = await download_mission(client_link, *AUTOPILOT)
    mission = mission_from_items(back, ORIGIN, max_range_m=100.0)
    assert mission.leg_speeds_m_s == pytest.approx((0.3, None, 0.8))
    assert len(mission.waypoints_m) == 4


async def test_upload_carries_on_after_invalid_sequence_nacks() -> None:
    client_link, vehicle_link = memory_pair()
    new = mission_items(6)
    async with running(FakeArduPilot(vehicle_link, mission_items(2))) as vehicle:
        vehicle.double_requests = True  # every item goes twice: the second one gets a NACK
        await upload_mission(client_link, *AUTOPILOT, new)
        back = await download_mission(client_link, *AUTOPILOT)  # late NACKs do not spoil it
    assert without_home(vehicle.items) == without_home(new) == without_home(back)
    assert 13 in vehicle.sent_acks  # duplicates were NACKed ...
    assert 1 in vehicle.sent_acks  # ... and the last one's twin drew MAV_MISSION_ERROR


async def test_a_lost_final_ack_is_settled_by_downloading_the_mission_back() -> None:
    client_link, vehicle_link = memory_pair()
    new = mission_items(4)
    async with running(FakeArduPilot(vehicle_link, mission_items(2))) as vehicle:
        vehicle.drop_final_ack = True  # the item sent again draws MAV_MISSION_ERROR
        await upload_mission(client_link, *AUTOPILOT, new, timeouts=FAST_UPLOAD)
    assert without_home(vehicle.items) == without_home(new)
    assert 1 in vehicle.sent_acks
    assert len(vehicle.kinds("MISSION_REQUEST_LIST")) == 1  # it checked


def test_same_mission_compares_what_ardupilot_keeps() -> None:
    sent = wire(mission_items_from_local(POLYLINE_M, ORIGIN, leg_speeds_m_s=[0.5, 0.5, 0.5]))
    stored = [
        dataclasses.replace(item, frame=3 if item.frame == 6 else item.frame)
        if item.command == 16
        else dataclasses.replace(item, frame=0, x=0, y=0, param3=0.0)  # no location: zeros
        for item in sent
    ]
    as_int_frames = [dataclasses.replace(i, frame=6) if i.frame == 3 else i for i in sent]
    assert same_mission(stored, sent) and same_mission(stored, as_int_frames)
    assert [item.command for item in stored] == [16, 16, 178, 16, 16, 16]

    def with_third(**change: Any) -> list[MissionItem]:
        return [*stored[:3], dataclasses.replace(stored[3], **change), *stored[4:]]

    assert not same_mission(with_third(x=stored[3].x + 1), sent)
    assert not same_mission(with_third(z=stored[3].z - 0.02), sent)
    assert not same_mission(with_third(command=17), sent)
    assert not same_mission(stored[:-1], sent)
    assert same_mission(with_third(z=stored[3].z - 0.004, param1=2.0), sent)  # cm, hold


async def test_an_error_for_the_last_item_that_did_not_take_is_a_refusal() -> None:
    client_link, vehicle_link = memory_pair()
    old = mission_items(3)
    async with running(FakeArduPilot(vehicle_link, old)) as vehicle:
        vehicle.reject_last_item = True
        with pytest.raises(MissionError, match="not the one sent"):
            await upload_mission(client_link, *AUTOPILOT, mission_items(5))
    assert without_home(vehicle.items) == without_home(old)


async def test_upload_survives_heavy_loss_both_ways() -> None:
    client_link, vehicle_link = memory_pair(loss=0.3, seed=11)
    new = mission_items(10)
    async with running(FakeArduPilot(vehicle_link, mission_items(3), rerequest_s=0.03)) as vehicle:
        await upload_mission(
            client_link, *AUTOPILOT, new, timeouts=dataclasses.replace(FAST_UPLOAD, retries=25)
        )
        await eventually(lambda: without_home(vehicle.items) == without_home(new))


async def test_upload_refused_for_space_is_an_error_by_name() -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(2))) as vehicle:
        vehicle.max_items = 3
        with pytest.raises(MissionError, match="MAV_MISSION_NO_SPACE"):
            await upload_mission(client_link, *AUTOPILOT, mission_items(5))
    assert without_home(vehicle.items) == without_home(mission_items(2))


async def test_upload_to_a_silent_vehicle_times_out_after_the_retries() -> None:
    client_link, vehicle_link = memory_pair()
    async with running(FakeArduPilot(vehicle_link, mission_items(2))) as vehicle:
        vehicle.silent = True
        with pytest.raises(MissionError, match=r"MISSION_REQUEST after 5 retries \(0 of 3 sent\)"):
            await upload_mission(client_link, *AUTOPILOT, mission_items(3), timeouts=FAST_UPLOAD)
    assert len(vehicle.kinds("MISSION_COUNT")) == 6


async def test_upload_refuses_badly_numbered_items_before_sending() -> None:
    client_link, vehicle_link = memory_pair()
    items = mission_items(4)
    async with running(FakeArduPilot(vehicle_link, mission_items(2))) as vehicle:
        with pytest.raises(MissionError, match="item 2 has seq 3"):
            await upload_mission(client_link, *AUTOPILOT, items[:2] + items[3:])
        fence = [dataclasses.replace(item, mission_type=1) for item in items]
        with pytest.raises(MissionError, match="mission_type 1"):
            await upload_mission(client_link, *AUTOPILOT, fence)
    assert vehicle.received == []


async def test_clear_and_empty_upload_leave_only_home() -> None:
    client_link, vehicle_link = memory_pair()
    async with (
        running(FakeArduPilot(vehicle_link, mission_items(5))) as vehicle,
        standalone_client(client_link, *AUTOPILOT) as client,
    ):
        await client.clear()
        assert vehicle.items == [home_item()]
        vehicle.items = mission_items(5)
        await client.upload([])
        assert vehicle.items == [home_item()]
        vehicle.clear_result = 1  # ArduPilot will not clear a mission running in AUTO
        with pytest.raises(MissionError, match=r"clear refused: MAV_MISSION_ERROR \(1\)"):
            await client.clear()


# -- real sockets -------------------------------------------------------------------------


async def test_upload_then_download_over_udp_on_loopback() -> None:
    vehicle_link = await open_link("udpin:127.0.0.1:0", *AUTOPILOT)
    port = vehicle_link.transport.local_address[1]  # type: ignore[attr-defined]
    client_link = await open_link(f"udpout:127.0.0.1:{port}", *COMPANION)
    new = mission_items_from_local(POLYLINE_M, ORIGIN, depths_m=[1.0, 1.5, 2.0, 2.0])
    try:
        async with running(FakeArduPilot(vehicle_link, mission_items(30))):
            await upload_mission(client_link, *AUTOPILOT, new)
            items = await download_mission(client_link, *AUTOPILOT)
    finally:
        client_link.close()
        vehicle_link.close()
    mission = mission_from_items(items, ORIGIN, max_range_m=50.0, min_waypoints=2)
    for (north, east), (want_north, want_east) in zip(mission.waypoints_m, POLYLINE_M, strict=True):
        assert abs(north - want_north) < 0.012 and abs(east - want_east) < 0.012
    assert mission.depths_m == (1.0, 1.5, 2.0, 2.0)


async def test_download_of_300_items_over_udp() -> None:
    vehicle_link = await open_link("udpin:127.0.0.1:0", *AUTOPILOT)
    port = vehicle_link.transport.local_address[1]  # type: ignore[attr-defined]
    client_link = await open_link(f"udpout:127.0.0.1:{port}", *COMPANION)
    stored = mission_items(300)
    try:
        async with running(FakeArduPilot(vehicle_link, stored)):
            items = await download_mission(client_link, *AUTOPILOT)
    finally:
        client_link.close()
        vehicle_link.close()
    assert without_home(items) == without_home(stored)


# -- the SITL stub ------------------------------------------------------------------------


def assert_near(got: tuple[tuple[float, float], ...], want: list[tuple[float, float]]) -> None:
    assert len(got) == len(want)
    for (north, east), (want_north, want_east) in zip(got, want, strict=True):
        assert abs(north - want_north) < 0.012 and abs(east - want_east) < 0.012


async def test_the_stubs_preloaded_polyline_downloads_and_converts() -> None:
    scenario = load_scenario("polyline")
    config = stub_config(scenario="polyline", links=("udpin:127.0.0.1:0",))
    async with SitlVehicle(config) as sim:
        link = await open_link(client_url(sim.bound_addresses[0]), *COMPANION)
        try:
            items = await download_mission(link, *AUTOPILOT)
        finally:
            link.close()
    mission = mission_from_items(items, scenario.origin, max_range_m=100.0, min_waypoints=2)
    # The stub places its preloaded waypoints with ArduPilot's conversion and the service
    # reads them with it: the scenario's points, to the wire's 1e-7 degree (0.6 cm).
    assert len(mission.waypoints_m) == len(scenario.waypoints_m)
    for got, want in zip(mission.waypoints_m, scenario.waypoints_m, strict=True):
        assert math.dist(got, want) < 0.01
    assert mission.item_count == 5 and mission.skipped == ()


async def test_the_watcher_notices_another_ground_stations_upload_to_the_stub() -> None:
    """The service's shape against the stub: one reader on the companion's UDP link feeds
    the watcher and the client; a ground station on TCP replaces the mission meanwhile."""
    scenario = load_scenario("trapezoid")
    config = stub_config(scenario="polyline", mission_current_hz=20.0)
    async with SitlVehicle(config) as sim:
        udp_url, tcp_url = sim.bound_addresses
        companion = await open_link(client_url(udp_url), *COMPANION)
        ground_station = await open_link(client_url(tcp_url), 255, 190)
        client = MissionClient(companion, *AUTOPILOT)
        watcher = MissionWatcher(*AUTOPILOT)
        changed = asyncio.Event()
        currents: list[Any] = []

        async def reader() -> None:
            while True:
                msg = await companion.recv()
                if watcher.observe(msg):
                    changed.set()
                if msg.get_type() == "MISSION_CURRENT":
                    currents.append(msg)
                client.handle(msg)

        task = asyncio.create_task(reader())
        try:
            before = await client.download()
            watcher.note_downloaded(len(before))
            seen = len(currents)
            await eventually(lambda: len(currents) >= seen + 3)
            assert not changed.is_set()  # the same mission streamed: nothing to do
            new = mission_items_from_local(
                scenario.waypoints_m, scenario.origin, leg_speeds_m_s=[0.4, 0.4, None, 0.6, 0.6]
            )
            await upload_mission(ground_station, *AUTOPILOT, new)
            async with asyncio.timeout(10.0):
                await changed.wait()
            assert currents[-1].total == len(new) - 1  # noticed by MISSION_CURRENT.total
            after = await client.download()
        finally:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
            companion.close()
            ground_station.close()
    assert len(before) == 5
    mission = mission_from_items(after, scenario.origin, max_range_m=100.0, min_waypoints=2)
    assert_near(mission.waypoints_m, list(scenario.waypoints_m))
    assert mission.leg_speeds_m_s == pytest.approx((0.4, 0.4, None, 0.6, 0.6))


async def test_a_windowed_download_from_the_stub_process_over_udp() -> None:
    """The stub as its own process, as ArduPilot serves downloads: every request of a burst
    answered, in the order sent; then windowed downloads of 400 items get them all."""
    stored = mission_items(400)
    async with SitlProcess(["--link", "udpin:127.0.0.1:0"]) as stub:
        link = await open_link(client_url(stub.links[0]), *COMPANION)
        try:
            await upload_mission(link, *AUTOPILOT, stored)
            for seq in range(30):
                link.send(mavlink_dialect.MAVLink_mission_request_int_message(*AUTOPILOT, seq, 0))
            answered: list[int] = []
            async with asyncio.timeout(10.0):
                while len(answered) < 30:
                    msg = await link.recv()
                    if msg.get_type() == "MISSION_ITEM_INT":
                        answered.append(msg.seq)
            downloads = {w: await download_mission(link, *AUTOPILOT, window=w) for w in (8, 1)}
        finally:
            link.close()
    assert answered == list(range(30))
    for items in downloads.values():
        assert [(i.seq, i.command, i.x, i.y) for i in items[1:]] == [
            (i.seq, i.command, i.x, i.y) for i in stored[1:]
        ]
    assert downloads[8] == downloads[1]


def as_mavsdk(item: MissionItem) -> MavsdkItem:
    return MavsdkItem(
        item.seq, item.frame, item.command, item.current, item.autocontinue, item.param1,
        item.param2, item.param3, item.param4, item.x, item.y, item.z, item.mission_type,
    )  # fmt: skip


def wire_fields(item: MissionItem | MavsdkItem) -> tuple[Any, ...]:
    """What ArduPilot keeps of an item: frame numbers as it reports them, the position."""
    return (item.seq, item.command, item.frame, item.x, item.y, item.z, item.param2)


async def test_missions_cross_between_mavsdk_and_this_client_through_the_stub() -> None:
    """MAVSDK's MissionRaw (an independent ground station) uploads, this client downloads
    and converts; this client uploads, MAVSDK downloads the same items."""
    scenario = load_scenario("trapezoid")
    config = stub_config(scenario="polyline")
    mavsdk_config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with SitlVehicle(config) as sim, Mavsdk(mavsdk_config) as mavsdk:
        udp_url, tcp_url = sim.bound_addresses
        await mavsdk.add_any_connection(client_url(udp_url).replace("udpout:", "udpout://"))
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None
        mission_raw = MissionRawAsync(system)
        link = await open_link(client_url(tcp_url), *COMPANION)
        try:
            theirs = mission_items_from_local(
                scenario.waypoints_m, scenario.origin, leg_speeds_m_s=[None, 0.3, 0.3, 0.3, None]
            )
            await asyncio.wait_for(mission_raw.upload_mission([as_mavsdk(i) for i in theirs]), 10)
            mission = mission_from_items(
                await download_mission(link, *AUTOPILOT), scenario.origin, max_range_m=100.0
            )
            assert_near(mission.waypoints_m, list(scenario.waypoints_m))
            assert mission.leg_speeds_m_s == pytest.approx((None, 0.3, 0.3, 0.3, None))

            ours = wire(mission_items_from_local(POLYLINE_M, scenario.origin, depths_m=[1] * 4))
            await upload_mission(link, *AUTOPILOT, ours)
            back = await asyncio.wait_for(mission_raw.download_mission(), 10)
        finally:
            link.close()
    assert [wire_fields(i) for i in back[1:]] == [wire_fields(i) for i in ours[1:]]
