"""MAVProxy (a real client nobody here wrote) between the stub and the service, and as the
pilot's ground station, with its defaults: its HEARTBEAT as system 255, its parameter fetch,
REQUEST_DATA_STREAM for all streams at 4 Hz every 15 s, every message forwarded to every out.

- As router (autopilot -> MAVProxy -> service and a listener, the service's port given
  twice so that every message reaches it twice): the poly-line is flown to done, the
  service's SET_MESSAGE_INTERVAL is re-asserted after each of MAVProxy's stream resets
  (poses back at >= 90 % of the asked rate within 1 s, seen by the listener), it says so
  once, and logs nothing else above INFO.
- As ground station: MAVProxy loads a WPL 110 `.waypoints` file (`wp load`), selects GUIDED
  and arms (`mode GUIDED`, `arm throttle`); the service downloads that mission and flies it
  to done; `wp list` afterwards shows it unchanged. `wp clear` then drops the mission in the
  service: engaged, it commands zero and says why; engaged again, nothing is flown.
- The same with a QGroundControl `.plan` uploaded by `guidance mission upload`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import sys
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from e2e_support import ServiceProcess, StubPilot
from recorder_support import Recorder, telemetry_toml
from telemetry_support import endpoint

from guidance.config.scenario import load_scenario
from guidance.protocol.geodesy import GeoPoint
from guidance.protocol.mission import mission_items_from_local
from guidance.protocol.mission_files import MissionFile, format_mission
from guidance.tools.mavproxy import MavProxy, PoseTap, RateRecovery, rate_recoveries
from guidance.tools.ports import free_tcp_port, free_udp_port
from guidance.tools.rig import service_config
from sitl.process import SitlProcess

SPEEDUP = 2.0
"""Simulated seconds per wall second: the poly-line (36 s at 0.5 m/s) lasts past MAVProxy's
first 15 s stream reset."""
POSE_RATE_HZ = 50.0
EXPECTED_HZ = POSE_RATE_HZ * SPEEDUP
"""The service asks for 50 Hz of simulated time: 100 poses per wall second."""
DEFAULT = '[controller]\nname = "extended"\n[controller.extended]\nfully_actuated = true\n'
DONE = "mission done (within tolerance)"
JUDGED_BEFORE_S = 2.0
"""Gaps in the poses that began this close to the listener's end are not judged: the
service has not had the time to undo them."""


@dataclass
class Rig:
    stub: SitlProcess
    service: ServiceProcess
    recorder: Recorder
    workdir: Path
    origin: GeoPoint


@contextlib.asynccontextmanager
async def stub_and_service(
    workdir: Path, service_link: str, stub_links: list[str], scenario: str | None
) -> AsyncIterator[Rig]:
    """The stub (no mission unless `scenario`), the shipped default controller on
    `service_link`, its telemetry recorded."""
    args = ["--speedup", str(SPEEDUP)]
    for url in stub_links:
        args += ["--link", url]
    if scenario is not None:
        args += ["--scenario", scenario]
    port = free_tcp_port()
    async with SitlProcess(args, log_path=workdir / "sitl.log") as stub:
        config = service_config(workdir, 0, DEFAULT + telemetry_toml(port))
        service = await ServiceProcess.start(config, "--link", service_link)
        recorder = Recorder(workdir / "flight.jsonl", endpoint(port))
        origin = load_scenario("polyline").origin
        try:
            yield Rig(stub, service, recorder, workdir, origin)
        finally:
            recorder.kill()
            await service.stop()


async def _until_a_reset_is_undone(tap: PoseTap, timeout_s: float = 25.0) -> None:
    """Until the listener has seen one of MAVProxy's stream resets (every 15 s) end, and
    `JUDGED_BEFORE_S` more (the gaps of the last moments are not judged)."""
    async with asyncio.timeout(timeout_s):
        while not [
            r for r in rate_recoveries(tap.arrivals_s, EXPECTED_HZ) if r.recovered_after_s < 5
        ]:
            await asyncio.sleep(0.2)
    await asyncio.sleep(JUDGED_BEFORE_S + 0.5)


async def _logged_after(service: ServiceProcess, since: int, text: str) -> None:
    """Until the service logs `text` in a line after its first `since` lines."""
    async with asyncio.timeout(15.0):
        while not [line for _, line in service.lines[since:] if text in line]:
            await asyncio.sleep(0.05)


def _seconds(recoveries: list[RateRecovery]) -> list[float]:
    return [round(r.recovered_after_s, 2) for r in recoveries]


def warnings_of(service: ServiceProcess) -> list[str]:
    return [line for _, line in service.lines if " WARNING " in line or " ERROR " in line]


async def test_through_mavproxy_the_polyline_is_flown_and_stream_resets_are_undone(
    tmp_path: Path,
) -> None:
    companion, gcs, to_service, to_tap, to_pilot = (free_udp_port() for _ in range(5))
    links = [f"udpin:127.0.0.1:{companion}", f"udpin:127.0.0.1:{gcs}"]
    async with stub_and_service(
        tmp_path, f"udpin:127.0.0.1:{to_service}", links, "polyline"
    ) as rig:
        tap = PoseTap(to_tap)
        # The service's port twice: every message of the autopilot reaches it twice, as when
        # a router's outputs overlap.
        outs = [f"udp:127.0.0.1:{p}" for p in (to_service, to_service, to_tap, to_pilot)]
        with MavProxy(tmp_path, f"udpout:127.0.0.1:{companion}", outs) as proxy:
            try:
                await asyncio.to_thread(proxy.wait_output, "online system 1", 30.0)
                pilot = await StubPilot.open(gcs)
                try:
                    await rig.service.wait_log("-> ready", 30.0)
                    await pilot.engage()
                    await rig.service.wait_log("ready -> tracking")
                    await rig.service.wait_log(DONE, timeout_s=90.0)
                    await _until_a_reset_is_undone(tap)
                finally:
                    await pilot.close()
            finally:
                heard_until_s = time.monotonic()
                tap.close()
        code, _ = await rig.service.stop()
    assert code == 0
    # A reset in the last moments has not had the time to be undone before the listener went.
    recoveries = rate_recoveries(
        tap.arrivals_s, EXPECTED_HZ, until_s=heard_until_s - JUDGED_BEFORE_S
    )
    print(f"\nbehind MAVProxy, back at the asked rate after {_seconds(recoveries)} s")
    assert recoveries, "MAVProxy never reset the streams during the flight"
    assert all(r.recovered_after_s <= 1.0 for r in recoveries), recoveries
    said = [line for line in warnings_of(rig.service) if "poses arrive at" in line]
    assert len(said) == 1, warnings_of(rig.service)
    assert warnings_of(rig.service) == said  # nothing else above INFO
    final = next(line for _, line in rig.service.lines if "guidance stopped" in line)
    counters = json.loads(final.split(" counters ", 1)[1])
    assert counters["stream_rate_resets"] >= 1  # a gap of the link alone needs no request
    assert counters["foreign_messages"] == 0


def _polyline_waypoints_file(path: Path, origin: GeoPoint) -> MissionFile:
    waypoints = [tuple(p) for p in load_scenario("polyline").waypoints_m]
    items = mission_items_from_local(waypoints, origin, leg_speeds_m_s=[0.5] * (len(waypoints) - 1))
    mission = MissionFile(origin, tuple(items[1:]))
    path.write_text(format_mission(mission, str(path)))
    return mission


def _listed_items(lines: list[str]) -> list[tuple[int, int, float, float, float]]:
    """`wp list`'s printed items: command, frame, lat, lon, alt (seq 0 first)."""
    listed = []
    for line in lines:
        parts = line.split()
        if len(parts) >= 5 and parts[-1].startswith("auto=") and parts[0].isdigit():
            command, frame, lat, lon, alt = parts[:5]
            listed.append((int(command), int(frame), float(lat), float(lon), float(alt)))
    return listed


async def test_mavproxy_as_ground_station_loads_waypoints_and_the_service_flies_them(
    tmp_path: Path,
) -> None:
    companion, gcs = free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{companion}", f"udpin:127.0.0.1:{gcs}"]
    file = tmp_path / "polyline.waypoints"
    async with stub_and_service(tmp_path, f"udpout:127.0.0.1:{companion}", links, None) as rig:
        mission = _polyline_waypoints_file(file, rig.origin)
        with MavProxy(tmp_path, f"udpout:127.0.0.1:{gcs}", []) as proxy:
            await asyncio.to_thread(proxy.wait_output, "online system 1", 30.0)
            await rig.service.wait_log("the autopilot holds no mission", 30.0)
            mark = proxy.command(f"wp load {file}")
            await asyncio.to_thread(proxy.wait_output, "Sent all", 20.0, mark)
            await rig.service.wait_log("-> ready", 30.0)
            mark = proxy.command("mode GUIDED")
            await asyncio.to_thread(proxy.wait_output, "DO_SET_MODE: ACCEPTED", 10.0, mark)
            mark = proxy.command("arm throttle")
            await asyncio.to_thread(proxy.wait_output, "ARMED", 10.0, mark)
            await rig.service.wait_log("ready -> tracking")
            await rig.service.wait_log(DONE, timeout_s=90.0)
            mark = proxy.command("wp list")
            await asyncio.to_thread(proxy.wait_output, "Saved", 20.0, mark)
            listed = _listed_items(proxy.lines()[mark:])
            # Cleared while engaged (holding at the end): zero, and the state says why.
            mark = proxy.command("wp clear")
            await asyncio.to_thread(proxy.wait_output, "MISSION_ACK", 10.0, mark)
            await rig.service.wait_log("the mission was cleared on the autopilot", 15.0)
            await rig.service.wait_log("-> fault (the mission was cleared", 15.0)
            since = len(rig.service.lines)
            proxy.command("disarm")
            await _logged_after(rig.service, since, "-> waiting_for_mission")
            proxy.command("arm throttle")
            await asyncio.sleep(3.0)  # engaged again with no mission: nothing to fly
        code, _ = await rig.service.stop()
    assert code == 0
    sent = [  # as ArduSub stores them (DO_CHANGE_SPEED's frame 2 comes back as 0)
        (i.command, i.frame, i.lat_e7 / 1e7, i.lon_e7 / 1e7, i.alt_m)
        for i in mission.stored_items()
    ]
    assert len(listed) == len(sent) + 1  # home, then the items
    for (command, frame, lat, lon, alt), expected in zip(listed[1:], sent, strict=True):
        assert (command, frame) == expected[:2]
        assert lat == pytest.approx(expected[2], abs=1e-7)
        assert lon == pytest.approx(expected[3], abs=1e-7)
        assert alt == pytest.approx(expected[4], abs=1e-3)
    states = [line for _, line in rig.service.lines if "state " in line and " -> " in line]
    after_clear = states[[i for i, s in enumerate(states) if "-> fault" in s][-1] :]
    assert not [s for s in after_clear if "-> tracking" in s], after_clear
    waiting = [s for s in after_clear if "-> waiting_for_mission" in s]
    assert waiting and "cleared" in waiting[-1], after_clear
    assert not [line for line in warnings_of(rig.service) if " ERROR " in line]


async def test_a_plan_uploaded_by_guidance_mission_is_flown_and_downloads_unchanged(
    tmp_path: Path,
) -> None:
    companion, gcs = free_udp_port(), free_udp_port()
    links = [f"udpin:127.0.0.1:{companion}", f"udpin:127.0.0.1:{gcs}"]
    plan, back = tmp_path / "polyline.plan", tmp_path / "back.plan"
    async with stub_and_service(tmp_path, f"udpout:127.0.0.1:{companion}", links, None) as rig:
        mission = _polyline_waypoints_file(plan, rig.origin)
        await rig.service.wait_log("the autopilot holds no mission", 30.0)
        gcs_url = f"udpout:127.0.0.1:{gcs}"
        upload = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "guidance", "mission", "upload", str(plan), "--link", gcs_url
        )
        assert await upload.wait() == 0
        await rig.service.wait_log("-> ready", 30.0)
        pilot = await StubPilot.open(gcs)
        try:
            await pilot.engage()
            await rig.service.wait_log("ready -> tracking")
            await rig.service.wait_log(DONE, timeout_s=90.0)
        finally:
            await pilot.close()
        download = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "guidance", "mission", "download", str(back), "--link", gcs_url
        )
        assert await download.wait() == 0
    downloaded = json.loads(back.read_text())["mission"]["items"]
    assert len(downloaded) == len(mission.items)
    for item, sent in zip(downloaded, mission.items, strict=True):
        assert item["command"] == sent.command
        assert item["params"][4] == pytest.approx(sent.x / 1e7, abs=1e-7)
        assert item["params"][5] == pytest.approx(sent.y / 1e7, abs=1e-7)
