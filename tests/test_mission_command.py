"""`guidance mission` end to end: the command as a daemon-only install runs it, against the
stub as a process over loopback UDP and TCP."""

from __future__ import annotations

import asyncio
import sys
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from guidance.cli import DAEMON_ONLY_SCRIPT
from guidance.link import client_url
from guidance.protocol.ardupilot_mission import stored_differences
from guidance.protocol.mission_files import MissionFile, read_mission_file
from guidance.tools.ports import free_udp_port
from sitl.process import SitlProcess

MISSIONS = Path(__file__).parent / "data" / "missions"


async def guidance(*args: str) -> tuple[int, str, str]:
    """The command line with the tools extra unimportable: exit status, stdout, stderr."""
    process = await asyncio.create_subprocess_exec(
        sys.executable, "-c", DAEMON_ONLY_SCRIPT, *args,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE,
    )  # fmt: skip
    out, err = await asyncio.wait_for(process.communicate(), timeout=60.0)
    assert process.returncode is not None
    return process.returncode, out.decode(), err.decode()


@pytest.fixture()
async def stub() -> AsyncIterator[SitlProcess]:
    async with SitlProcess(["--link", "udpin:127.0.0.1:0", "--link", "tcpin:127.0.0.1:0"]) as sitl:
        yield sitl


def differences(a: MissionFile, b: MissionFile) -> list[str]:
    return stored_differences(a.items, b.items)


async def test_upload_a_plan_download_both_formats_compare_and_clear(
    stub: SitlProcess, tmp_path: Path
) -> None:
    udp, tcp = (client_url(link) for link in stub.links)
    plan = MISSIONS / "survey_simple.plan"
    status, out, err = await guidance("mission", "upload", str(plan), "--link", udp)
    assert status == 0, err
    assert "uploaded 21 items" in out and "read back, the same" in out
    sent = read_mission_file(plan)
    for name in ("back.waypoints", "back.plan"):
        status, out, err = await guidance(
            "mission", "download", str(tmp_path / name), "--link", tcp
        )
        assert status == 0, err
        back = read_mission_file(tmp_path / name)
        assert differences(sent, back) == []
        assert back.home is not None  # the vehicle's own home at seq 0
    status, out, err = await guidance("mission", "clear", "--link", udp)
    assert status == 0, err
    status, out, err = await guidance(
        "mission", "download", str(tmp_path / "empty.plan"), "--link", tcp
    )
    assert status == 0, err
    assert read_mission_file(tmp_path / "empty.plan").items == ()


async def test_every_altitude_mode_goes_up_and_comes_back(
    stub: SitlProcess, tmp_path: Path
) -> None:
    tcp = client_url(stub.links[1])
    plan = MISSIONS / "altitude_modes.plan"
    status, _, err = await guidance("mission", "upload", str(plan), "--link", tcp)
    assert status == 0, err
    assert "geofence is not part of the mission" in err
    status, _, err = await guidance("mission", "download", str(tmp_path / "m.plan"), "--link", tcp)
    assert status == 0, err
    back = read_mission_file(tmp_path / "m.plan")
    assert differences(read_mission_file(plan), back) == []
    assert [item.frame for item in back.items] == [3, 0, 0, 10, 3]  # _INT frames stored plain


async def test_a_bad_file_exits_2_and_sends_nothing(stub: SitlProcess, tmp_path: Path) -> None:
    udp = client_url(stub.links[0])
    status, _, err = await guidance(
        "mission", "upload", str(MISSIONS / "survey_simple.plan"), "--link", udp
    )
    assert status == 0, err
    before = tmp_path / "before.waypoints"
    assert (await guidance("mission", "download", str(before), "--link", udp))[0] == 0
    complex_plan = MISSIONS / "complex_survey.plan"
    status, _, err = await guidance("mission", "upload", str(complex_plan), "--link", udp)
    assert status == 2
    assert f"{complex_plan}: mission.items[1] (item 2): 'survey' is a complex item" in err
    assert "export it as simple items" in err
    after = tmp_path / "after.waypoints"
    assert (await guidance("mission", "download", str(after), "--link", udp))[0] == 0
    assert after.read_text() == before.read_text()  # the vehicle's mission is untouched


async def test_no_vehicle_on_the_link_is_a_clear_timeout(tmp_path: Path) -> None:
    link = f"udpout:127.0.0.1:{free_udp_port()}"
    status, _, err = await guidance(
        "mission", "download", str(tmp_path / "m.plan"), "--link", link, "--timeout", "0.5"
    )
    assert status == 1
    assert f"no HEARTBEAT from system 1 component 1 on {link} within 0.5 s" in err
    assert not (tmp_path / "m.plan").exists()
