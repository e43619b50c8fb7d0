"""The MAVLink mission protocol, client side: download, upload and clear (docs/vehicle.md).

Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT(seq) ->
MISSION_ITEM_INT -> ... -> MISSION_ACK. Upload: MISSION_COUNT -> the autopilot asks for
every item with MISSION_REQUEST_INT (or the legacy MISSION_REQUEST, answered with
MISSION_ITEM_INT as the spec says) -> MISSION_ACK. Clear: MISSION_CLEAR_ALL -> MISSION_ACK.

Timeouts and retries are a `MissionTimeouts`, by default the spec's: 1500 ms for the list (and
for every step of an upload or clear), 250 ms per item, 5 retries after the first attempt. An
item that never comes ends the download with a `MissionError` naming the seq, after the
client has sent MISSION_ACK MAV_MISSION_OPERATION_CANCELLED (the spec's cancellation;
ArduPilot simply forgets an unfinished download).

A download keeps up to `window` item requests outstanding (`DOWNLOAD_WINDOW` by default; 1 is
the spec's one request at a time). ArduPilot answers every MISSION_REQUEST_INT on its own: it
keeps no state for a download (MissionItemProtocol::handle_mission_request_int), so the
requests of a window are answered in the order they came, and a reply its full send buffer
could not take is dropped (comm_send_lock), to be asked for again after the item timeout like
a lost one. Each item is taken once, in whatever order it comes, for a seq asked for and not
yet received; duplicates, strays and items not asked for are dropped. A request is sent again
when its item has not come within the item timeout, each seq with its own retries; the items
are returned in seq order. The spec (mavlink.io/en/services/mission.html) describes the
download one request at a time and neither asks for nor forbids more; a window above 1 departs
from it in that an item out of order, if asked for, is kept rather than dropped and asked for
again. PX4 keeps a download cursor and aborts on a request out of order: use a window of 1
with it.

A MISSION_ACK with an error from the autopilot ends the operation (the spec: errors are not
recoverable), with two allowances for ArduPilot. During an upload, MAV_MISSION_INVALID_SEQUENCE
is its answer to a duplicate item, and it carries on (the spec lists this among ArduPilot's
implementation differences). During a download, a refusal counts when the autopilot repeats
it for the request sent again: a single one may be the late answer to a duplicate item of
an upload that has just completed (ArduPilot answers MAV_MISSION_ERROR to an item once it
is no longer receiving). A refusal among item requests answers the oldest one outstanding
(ArduPilot answers in order), which is asked for again at once. For the same reason
MAV_MISSION_ERROR after the last item of an upload (its MISSION_ACK lost, the item sent
again) is settled by downloading the mission back and comparing it with what was sent
(`same_mission`).

The service has one reader task that owns `Link.recv()`, so a `MissionClient` never reads
the link: the reader hands every message to `MissionClient.handle`, which keeps the
mission-protocol messages from the target system and component that are addressed to us,
while an operation runs. During a download's items `handle` does the work itself (takes the
item, sends the next request) and wakes the waiting download only at the end or for a timeout;
the other steps are queued for the operation's task. `standalone_client` runs such a reader
for tools and tests that own the link; `download_mission` and `upload_mission` are one-call
shortcuts over it.

The design behind it: docs/design.md section 4.13.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass

from guidance.link import Link, LinkClosedError, MavMessage, mavlink_dialect
from guidance.protocol.mission import (
    DEG_E7,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    INT32_MAX,
    LOCAL_E4,
    MAV_CMD_NAV_LAST,
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_TYPE_MISSION,
    MissionBusyError,
    MissionError,
    MissionItem,
)

log = logging.getLogger(__name__)

MAV_MISSION_ERROR: int = mavlink_dialect.MAV_MISSION_ERROR
MAV_MISSION_INVALID_SEQUENCE: int = mavlink_dialect.MAV_MISSION_INVALID_SEQUENCE
MAV_MISSION_OPERATION_CANCELLED: int = mavlink_dialect.MAV_MISSION_OPERATION_CANCELLED


@dataclass(frozen=True, slots=True)
class MissionTimeouts:
    """How long the client waits for each answer of the mission protocol, and how often it
    asks again. The defaults are the MAVLink mission protocol's recommended values
    (mavlink.io/en/services/mission.html, "Timeouts and Retries"): 1500 ms by default (for
    MISSION_COUNT and every step of an upload or a clear), 250 ms for each mission item, 5
    retries after the first attempt."""

    list_timeout_s: float = 1.5
    """The wait for MISSION_COUNT, and for each request or MISSION_ACK of an upload or clear."""
    item_timeout_s: float = 0.25
    """The wait for each MISSION_ITEM_INT of a download."""
    retries: int = 5
    """Requests sent again after the first before the operation fails."""

    def __post_init__(self) -> None:
        if not (self.list_timeout_s > 0.0 and self.item_timeout_s > 0.0 and self.retries >= 0):
            raise ValueError("timeouts must be positive and retries not negative")


SPEC_TIMEOUTS = MissionTimeouts()
"""The MAVLink mission protocol's timeouts and retries."""

DOWNLOAD_WINDOW = 4
"""Item requests a download keeps outstanding unless told otherwise. On a slow link their
replies (49 bytes each) queue in the autopilot's transmit buffer, and ArduPilot drops a reply
that does not fit: it asks 256 bytes for a MAVLink serial port
(AP_SERIALMANAGER_MAVLINK_BUFSIZE_TX; ChibiOS boards give at least 512), so four leave room
for its telemetry (MAVProxy keeps five outstanding). Four download 600 items from ArduSub's
SITL over TCP in under a second, against about 2.7 s for MAVSDK's MissionRaw and 3.5 s one at
a time; the SITL answers a whole window per round trip, so wider windows go faster still there
(16: 0.2 s), and little faster on the stub, where this client's own work per item is the
limit (benchmarks/mission_vs_mavsdk.py)."""

_PROTOCOL_MESSAGES = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ACK",
    }
)
_GLOBAL_FRAMES = frozenset(
    {
        FRAME_GLOBAL,
        FRAME_GLOBAL_INT,
        FRAME_GLOBAL_RELATIVE_ALT,
        FRAME_GLOBAL_RELATIVE_ALT_INT,
        FRAME_GLOBAL_TERRAIN_ALT,
        FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
MAV_MISSION_DENIED = mavlink_dialect.MAV_MISSION_DENIED
_ITEM_MESSAGES = frozenset({"MISSION_ITEM_INT", "MISSION_ITEM"})
_LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 12, 20, 21})
"""Frames whose x, y are metres (MISSION_ITEM_INT encodes them as metres x 1e4)."""


def _of_type(msg: MavMessage, mission_type: int) -> bool:
    """Whether a mission message is about `mission_type` (MAVLink 1 messages: the mission)."""
    return bool(getattr(msg, "mission_type", MAV_MISSION_TYPE_MISSION) == mission_type)


def result_name(result: int) -> str:
    """`MAV_MISSION_DENIED (14)`, or the bare number for an unknown result."""
    entry = mavlink_dialect.enums["MAV_MISSION_RESULT"].get(result)
    return f"{entry.name} ({result})" if entry is not None else f"result {result}"


def _int_coordinate(value: float, frame: int) -> int:
    """A legacy MISSION_ITEM float x/y in MISSION_ITEM_INT's encoding; INT32_MAX if none."""
    scale = DEG_E7 if frame in _GLOBAL_FRAMES else LOCAL_E4 if frame in _LOCAL_FRAMES else 1.0
    scaled = value * scale
    if not (math.isfinite(scaled) and abs(scaled) < INT32_MAX):
        return INT32_MAX
    return round(scaled)


def item_from_message(msg: MavMessage) -> MissionItem:
    """A MISSION_ITEM_INT, or a legacy MISSION_ITEM (float lat/lon), as a `MissionItem`."""
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = int(msg.x), int(msg.y)
    else:
        x, y = _int_coordinate(msg.x, msg.frame), _int_coordinate(msg.y, msg.frame)
    return MissionItem(
        seq=int(msg.seq),
        frame=int(msg.frame),
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x=x,
        y=y,
        z=float(msg.z),
        mission_type=int(getattr(msg, "mission_type", MAV_MISSION_TYPE_MISSION)),
    )


_AS_STORED = {
    FRAME_GLOBAL_INT: FRAME_GLOBAL,
    FRAME_GLOBAL_RELATIVE_ALT_INT: FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT: FRAME_GLOBAL_TERRAIN_ALT,
}
"""ArduPilot reports an uploaded _INT frame under its plain number."""
_ALTITUDE_STORED_M = 0.01
"""ArduPilot stores altitudes in centimetres."""


def same_mission(on_vehicle: Sequence[MissionItem], sent: Sequence[MissionItem]) -> bool:
    """Whether a downloaded mission is `sent` as ArduPilot stores it: the same commands,
    and the same frames and positions for the navigation commands (seq 0, home, is the
    vehicle's own; other parameters ArduPilot may round or drop)."""
    if len(on_vehicle) != len(sent):
        return False
    for got, want in zip(on_vehicle[1:], sent[1:], strict=True):
        if got.command != want.command:
            return False
        if want.command < MAV_CMD_NAV_LAST and (
            _AS_STORED.get(got.frame, got.frame) != _AS_STORED.get(want.frame, want.frame)
            or (got.x, got.y) != (want.x, want.y)
            or not abs(got.z - want.z) <= _ALTITUDE_STORED_M
        ):
            return False
    return True


def message_from_item(
    item: MissionItem, target_system: int, target_component: int, mission_type: int
) -> MavMessage:
    """The MISSION_ITEM_INT that carries `item` to a target."""
    return mavlink_dialect.MAVLink_mission_item_int_message(
        target_system, target_component, item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        item.x, item.y, item.z, mission_type,
    )  # fmt: skip


class _Aborted:
    """Put in the inbox by `MissionClient.abort`: the running operation fails."""

    def __init__(self, reason: str) -> None:
        self.reason = reason


@dataclass(slots=True)
class _Outstanding:
    """An item request without its item yet: how often it has been sent, and when it is
    overdue (loop time)."""

    sends: int
    overdue_s: float


class _ItemRequests:
    """The items `seqs` of a mission of `count` items (all of them for a download): up to
    `window` MISSION_REQUEST_INT outstanding, each item taken once in whatever order it comes,
    a request sent again when its item is overdue.

    `offer` takes the autopilot's messages as they are received (from `MissionClient.handle`,
    on the reader's turn) and sends the next request at once; `run` sends the first requests
    and then only wakes for an overdue request or the end.
    """

    def __init__(
        self,
        client: MissionClient,
        count: int,
        seqs: Sequence[int],
        mission_type: int,
        window: int,
    ) -> None:
        self._client = client
        self._count = count
        self._seqs = [seq for seq in seqs if 0 <= seq < count]
        self._mission_type = mission_type
        self._window = window
        self._timeouts = client.timeouts
        self._loop = asyncio.get_running_loop()
        self._items: dict[int, MissionItem] = {}
        self._next = 0  # index into `_seqs` of the next seq to ask for
        self._outstanding: dict[int, _Outstanding] = {}
        self._refused: set[int] = set()
        self._ended: asyncio.Future[None] = self._loop.create_future()
        if not self._seqs:
            self._ended.set_result(None)

    async def run(self) -> list[MissionItem]:
        """The items asked for, in seq order; MissionError when one never comes or is
        refused."""
        self._ask_for_more()
        while not self._ended.done():
            first_overdue_s = min(request.overdue_s for request in self._outstanding.values())
            await asyncio.wait([self._ended], timeout=max(first_overdue_s - self._loop.time(), 0))
            if not self._ended.done():
                self._ask_again_where_overdue()
        self._ended.result()  # raises what ended the download early
        return [self._items[seq] for seq in sorted(self._items)]

    def offer(self, msg: MavMessage) -> None:
        """A mission message from the autopilot, addressed to us."""
        if self._ended.done() or not _of_type(msg, self._mission_type):
            return
        kind = msg.get_type()
        if kind in _ITEM_MESSAGES:
            self._take_item(msg)
        elif kind == "MISSION_ACK" and msg.type != MAV_MISSION_ACCEPTED:
            self._take_refusal(int(msg.type))

    def fail(self, error: MissionError) -> None:
        """End the download with `error` (e.g. the link closed)."""
        if not self._ended.done():
            self._ended.set_exception(error)

    def _take_item(self, msg: MavMessage) -> None:
        seq = int(msg.seq)
        if self._outstanding.pop(seq, None) is None:
            return  # a duplicate, a stray, or a seq not asked for yet
        self._items[seq] = item_from_message(msg)
        if len(self._items) == len(self._seqs):
            self._ended.set_result(None)
        else:
            self._ask_for_more()

    def _take_refusal(self, result: int) -> None:
        if not self._outstanding:
            return
        seq = min(self._outstanding)  # ArduPilot answers requests in the order they came
        if seq in self._refused:
            error = MissionBusyError if result == MAV_MISSION_DENIED else MissionError
            self.fail(error(f"mission download refused at seq {seq}: {result_name(result)}"))
            return
        self._refused.add(seq)
        self._ask_again(seq)

    def _ask_for_more(self) -> None:
        """Request the next seqs until `window` are outstanding."""
        while (
            len(self._outstanding) < self._window
            and self._next < len(self._seqs)
            and not self._ended.done()
        ):
            seq = self._seqs[self._next]
            self._next += 1
            self._outstanding[seq] = _Outstanding(0, 0.0)
            self._ask_again(seq)

    def _ask_again_where_overdue(self) -> None:
        now_s = self._loop.time()
        for seq, request in list(self._outstanding.items()):
            if request.overdue_s <= now_s and not self._ended.done():
                log.debug("no answer to seq %d, asking again (retry %d)", seq, request.sends)
                self._ask_again(seq)

    def _ask_again(self, seq: int) -> None:
        """Send the request for `seq` (again), or give up when its retries are spent."""
        request = self._outstanding[seq]
        if request.sends > self._timeouts.retries:
            self._client._send_quietly(
                self._client._ack(MAV_MISSION_OPERATION_CANCELLED, self._mission_type)
            )
            self.fail(
                MissionError(
                    f"mission download: timed out waiting for MISSION_ITEM_INT seq {seq} of "
                    f"{self._count} after {self._timeouts.retries} retries"
                )
            )
            return
        client = self._client
        message = mavlink_dialect.MAVLink_mission_request_int_message(
            client.target_system, client.target_component, seq, self._mission_type
        )
        try:
            client.link.send(message)
        except LinkClosedError as exc:
            self.fail(MissionError(f"mission download: link closed ({exc})"))
            return
        request.sends += 1
        request.overdue_s = self._loop.time() + self._timeouts.item_timeout_s


class MissionClient:
    """Mission transfers with one autopilot, fed by the service's single reader.

    Call `handle(msg)` for every message received; run one of `download`, `upload`,
    `clear` at a time (a second call waits for the first to finish).
    """

    def __init__(
        self,
        link: Link,
        target_system: int,
        target_component: int,
        *,
        timeouts: MissionTimeouts = SPEC_TIMEOUTS,
    ) -> None:
        self.link = link
        self.target_system = target_system
        self.target_component = target_component
        self.timeouts = timeouts
        self._inbox: asyncio.Queue[MavMessage | _Aborted] | None = None
        self._item_requests: _ItemRequests | None = None
        self._aborted: str | None = None
        self._lock = asyncio.Lock()

    # -- feeding -----------------------------------------------------------------------

    def handle(self, msg: MavMessage) -> bool:
        """Offer a received message; True when it was taken for the running operation."""
        if self._inbox is None or msg.get_type() not in _PROTOCOL_MESSAGES:
            return False
        if not self._between_us(msg):
            return False
        if self._item_requests is not None:
            self._item_requests.offer(msg)
        else:
            self._inbox.put_nowait(msg)
        return True

    def _between_us(self, msg: MavMessage) -> bool:
        """Sent by the target, addressed to this link's system and component (or all)."""
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        return bool(
            sender == (self.target_system, self.target_component)
            and msg.target_system in (0, self.link.source_system)
            and msg.target_component in (0, self.link.source_component)
        )

    def abort(self, reason: str) -> None:
        """Make the running operation (if any) fail with `reason`, e.g. the link closed."""
        if self._inbox is not None:
            self._aborted = reason
            self._inbox.put_nowait(_Aborted(reason))
        if self._item_requests is not None:
            self._item_requests.fail(MissionError(reason))

    # -- operations --------------------------------------------------------------------

    async def download(
        self, mission_type: int = MAV_MISSION_TYPE_MISSION, *, window: int = DOWNLOAD_WINDOW
    ) -> list[MissionItem]:
        """Every item of the vehicle's mission, seq 0 (home) first, with up to `window` item
        requests outstanding at a time (1: the spec's one at a time)."""
        _, items = await self._fetch(None, mission_type, window)
        return items

    async def download_some(
        self,
        seqs: Sequence[int],
        mission_type: int = MAV_MISSION_TYPE_MISSION,
        *,
        window: int = DOWNLOAD_WINDOW,
    ) -> tuple[int, list[MissionItem]]:
        """The vehicle's item count (home included) and its items `seqs` that are below it,
        in seq order: what a poll needs to tell, at a cost that does not grow with the
        mission, whether a mission it holds is still the one on the vehicle."""
        return await self._fetch(seqs, mission_type, window)

    async def _fetch(
        self, seqs: Sequence[int] | None, mission_type: int, window: int
    ) -> tuple[int, list[MissionItem]]:
        if window < 1:
            raise ValueError(f"a download window is at least 1 request, got {window}")
        async with self._operation():
            return await self._download(mission_type, window, seqs)

    async def upload(
        self, items: Sequence[MissionItem], mission_type: int = MAV_MISSION_TYPE_MISSION
    ) -> None:
        """Replace the vehicle's mission with `items` (numbered 0..n-1, home at 0)."""
        for index, item in enumerate(items):
            if item.seq != index:
                raise MissionError(f"mission upload: item {index} has seq {item.seq}")
            if item.mission_type != mission_type:
                raise MissionError(
                    f"mission upload: seq {index} has mission_type {item.mission_type}, "
                    f"uploading type {mission_type}"
                )
        async with self._operation():
            if not await self._serve_upload(items, mission_type):
                await self._verify_upload(items, mission_type)
            log.debug("uploaded %d mission items", len(items))

    async def clear(self, mission_type: int = MAV_MISSION_TYPE_MISSION) -> None:
        """Delete the vehicle's mission (ArduPilot refuses while a mission runs in AUTO)."""
        clear_all = mavlink_dialect.MAVLink_mission_clear_all_message(
            self.target_system, self.target_component, mission_type
        )
        async with self._operation():
            for _ in range(self.timeouts.retries + 1):
                self._send("mission clear", clear_all)
                ack = await self._next(self._is_ack(mission_type), self.timeouts.list_timeout_s)
                if ack is not None:
                    if ack.type != MAV_MISSION_ACCEPTED:
                        raise MissionError(f"mission clear refused: {result_name(ack.type)}")
                    return
            raise MissionError(
                "mission clear: timed out waiting for MISSION_ACK "
                f"after {self.timeouts.retries} retries"
            )

    # -- the steps ---------------------------------------------------------------------

    async def _download(
        self, mission_type: int, window: int = DOWNLOAD_WINDOW, seqs: Sequence[int] | None = None
    ) -> tuple[int, list[MissionItem]]:
        """The item count and the items `seqs` (every one without), in seq order."""
        count = await self._request_count(mission_type)
        if self._aborted is not None:
            raise MissionError(self._aborted)
        wanted = range(count) if seqs is None else seqs
        self._item_requests = _ItemRequests(self, count, wanted, mission_type, window)
        try:
            items = await self._item_requests.run()
        except asyncio.CancelledError:
            self._send_quietly(self._ack(MAV_MISSION_OPERATION_CANCELLED, mission_type))
            raise
        finally:
            self._item_requests = None
        self._send("mission download", self._ack(MAV_MISSION_ACCEPTED, mission_type))
        log.debug("downloaded %d of %d mission items", len(items), count)
        return count, items

    async def _request_count(self, mission_type: int) -> int:
        request = mavlink_dialect.MAVLink_mission_request_list_message(
            self.target_system, self.target_component, mission_type
        )

        def accept(msg: MavMessage) -> bool:
            return _of_type(msg, mission_type) and (
                msg.get_type() == "MISSION_COUNT" or self._is_refusal(msg)
            )

        reply = await self._ask(
            request, accept, self.timeouts.list_timeout_s, "MISSION_REQUEST_LIST"
        )
        if reply is None:
            raise MissionError(
                "mission download: timed out waiting for MISSION_COUNT "
                f"after {self.timeouts.retries} retries"
            )
        return int(reply.count)

    async def _ask(
        self,
        request: MavMessage,
        accept: Callable[[MavMessage], bool],
        timeout_s: float,
        what: str,
    ) -> MavMessage:
        """Send `request` until `accept` takes a reply other than a MISSION_ACK (returned),
        or the retries run out (None). A MISSION_ACK with an error ends the download when
        the autopilot repeats it for the request sent again: the first may be a late
        answer to an upload that has just finished (ArduPilot NACKs a duplicate item)."""
        refused = False
        for attempt in range(self.timeouts.retries + 1):
            if attempt:
                log.debug("no answer to %s, asking again (retry %d)", what, attempt)
            self._send("mission download", request)
            reply = await self._next(accept, timeout_s)
            if reply is None:
                continue
            if reply.get_type() != "MISSION_ACK":
                return reply
            if refused:
                error = MissionBusyError if reply.type == MAV_MISSION_DENIED else MissionError
                raise error(f"mission download refused at {what}: {result_name(reply.type)}")
            refused = True
        return None

    async def _serve_upload(self, items: Sequence[MissionItem], mission_type: int) -> bool:
        """Answer the autopilot's requests until it acknowledges the whole mission (True),
        or answers MAV_MISSION_ERROR to the last item (False: see `_verify_upload`)."""
        last_sent: MavMessage = mavlink_dialect.MAVLink_mission_count_message(
            self.target_system, self.target_component, len(items), mission_type
        )
        self._send("mission upload", last_sent)
        highest_sent = -1
        failures = 0

        def accept(msg: MavMessage) -> bool:
            return _of_type(msg, mission_type) and msg.get_type() in (
                "MISSION_REQUEST_INT",
                "MISSION_REQUEST",
                "MISSION_ACK",
            )

        while True:
            msg = await self._next(accept, self.timeouts.list_timeout_s)
            if msg is None:
                failures += 1
                if failures > self.timeouts.retries:
                    waited = "MISSION_ACK" if highest_sent == len(items) - 1 else "MISSION_REQUEST"
                    raise MissionError(
                        f"mission upload: timed out waiting for {waited} "
                        f"after {self.timeouts.retries} retries "
                        f"({highest_sent + 1} of {len(items)} sent)"
                    )
                self._send("mission upload", last_sent)
                continue
            if msg.get_type() == "MISSION_ACK":
                all_sent = highest_sent == len(items) - 1
                if msg.type == MAV_MISSION_ACCEPTED and all_sent:
                    return True
                if msg.type in (MAV_MISSION_ACCEPTED, MAV_MISSION_INVALID_SEQUENCE):
                    continue  # stale, or ArduPilot's NACK for a duplicate item
                if msg.type == MAV_MISSION_ERROR and all_sent:
                    return False
                raise MissionError(f"mission upload refused: {result_name(msg.type)}")
            if not 0 <= msg.seq < len(items):
                failures += 1
                log.debug("request for seq %d of a %d-item upload ignored", msg.seq, len(items))
                continue
            last_sent = message_from_item(
                items[msg.seq], self.target_system, self.target_component, mission_type
            )
            self._send("mission upload", last_sent)
            if msg.seq > highest_sent:
                highest_sent, failures = msg.seq, 0
            else:
                failures += 1

    async def _verify_upload(self, items: Sequence[MissionItem], mission_type: int) -> None:
        """Settle an upload whose last item drew MAV_MISSION_ERROR. ArduPilot answers so to
        an item that comes once it has completed the upload (a second copy of the last item,
        or one sent again because its MISSION_ACK was lost), and to a bad last item: the
        mission downloaded back tells which."""
        log.info("mission upload: MAV_MISSION_ERROR after the last item, downloading to check")
        _, on_vehicle = await self._download(mission_type)
        if not same_mission(on_vehicle, items):
            raise MissionError(
                "mission upload refused: MAV_MISSION_ERROR (1) for the last item, and the "
                "mission on the vehicle is not the one sent"
            )

    # -- helpers -----------------------------------------------------------------------

    @contextlib.asynccontextmanager
    async def _operation(self) -> AsyncIterator[None]:
        async with self._lock:
            self._inbox = asyncio.Queue()
            self._aborted = None
            try:
                yield
            finally:
                self._inbox = None

    async def _next(self, accept: Callable[[MavMessage], bool], timeout_s: float) -> MavMessage:
        """The next inbox message `accept` takes, or None after `timeout_s`."""
        inbox = self._inbox
        assert inbox is not None, "only inside an operation"
        try:
            # asyncio.timeout, not wait_for: wait_for of Python 3.11 can swallow a
            # cancellation that meets a message arriving at the same moment.
            async with asyncio.timeout(timeout_s):
                while True:
                    msg = await inbox.get()
                    if isinstance(msg, _Aborted):
                        raise MissionError(msg.reason)
                    if accept(msg):
                        return msg
        except TimeoutError:
            return None

    def _is_ack(self, mission_type: int) -> Callable[[MavMessage], bool]:
        return lambda msg: msg.get_type() == "MISSION_ACK" and _of_type(msg, mission_type)

    @staticmethod
    def _is_refusal(msg: MavMessage) -> bool:
        return bool(msg.get_type() == "MISSION_ACK" and msg.type != MAV_MISSION_ACCEPTED)

    def _ack(self, result: int, mission_type: int) -> MavMessage:
        return mavlink_dialect.MAVLink_mission_ack_message(
            self.target_system, self.target_component, result, mission_type
        )

    def _send(self, operation: str, msg: MavMessage) -> None:
        try:
            self.link.send(msg)
        except LinkClosedError as exc:
            raise MissionError(f"{operation}: link closed ({exc})") from exc

    def _send_quietly(self, msg: MavMessage) -> None:
        with contextlib.suppress(LinkClosedError):
            self.link.send(msg)


async def _feed(client: MissionClient) -> None:
    """Hand everything the client's link receives to the client, until the link closes."""
    try:
        while True:
            client.handle(await client.link.recv())
    except LinkClosedError as exc:
        client.abort(f"link closed during the mission transfer ({exc})")


@contextlib.asynccontextmanager
async def standalone_client(
    link: Link,
    target_system: int,
    target_component: int,
    *,
    timeouts: MissionTimeouts = SPEC_TIMEOUTS,
) -> AsyncIterator[MissionClient]:
    """A `MissionClient` with its own reader task, for tools and tests that own the link
    (e.g. `async with standalone_client(link, 1, 1) as client: await client.clear()`)."""
    client = MissionClient(link, target_system, target_component, timeouts=timeouts)
    reader = asyncio.create_task(_feed(client))
    try:
        yield client
    finally:
        reader.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await reader


async def download_mission(
    link: Link,
    target_system: int,
    target_component: int,
    *,
    timeouts: MissionTimeouts = SPEC_TIMEOUTS,
    mission_type: int = MAV_MISSION_TYPE_MISSION,
    window: int = DOWNLOAD_WINDOW,
) -> list[MissionItem]:
    """Download a mission over a link this call may read (tools, tests), with up to `window`
    item requests outstanding (`MissionClient.download`)."""
    async with standalone_client(
        link, target_system, target_component, timeouts=timeouts
    ) as client:
        return await client.download(mission_type, window=window)


async def upload_mission(
    link: Link,
    target_system: int,
    target_component: int,
    items: Sequence[MissionItem],
    *,
    timeouts: MissionTimeouts = SPEC_TIMEOUTS,
    mission_type: int = MAV_MISSION_TYPE_MISSION,
) -> None:
    """Upload a mission over a link this call may read (tools, tests)."""
    async with standalone_client(
        link, target_system, target_component, timeouts=timeouts
    ) as client:
        await client.upload(items, mission_type)
