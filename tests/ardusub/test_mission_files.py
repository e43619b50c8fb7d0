"""`guidance mission` against the real ArduSub SITL: a QGroundControl survey (exported as
simple items) and a plan with every altitude mode uploaded, downloaded in both formats and
compared, then cleared. No flying. Also shows ArduSub's seq 0 rule: the home it returns is
its own, not the plan's."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from conftest import record_figures
from harness import REPO

from guidance.cli import DAEMON_ONLY_SCRIPT
from guidance.protocol.ardupilot_mission import stored_differences
from guidance.protocol.mission_files import MissionFile, read_mission_file
from guidance.tools.ardusub_pilot import Pilot
from guidance.tools.ardusub_sitl import ArduSubSitl

MISSIONS = REPO / "tests" / "data" / "missions"


def guidance(*args: str) -> str:
    result = subprocess.run(
        [sys.executable, "-c", DAEMON_ONLY_SCRIPT, *args],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return result.stdout


def differences(a: MissionFile, b: MissionFile) -> list[str]:
    return stored_differences(a.items, b.items)


def test_plans_go_up_come_back_the_same_and_clear(
    sitl: ArduSubSitl, pilot: Pilot, tmp_path: Path
) -> None:
    link = f"tcp:127.0.0.1:{sitl.ports.serial0}"
    started = time.monotonic()
    for name in ("survey_simple.plan", "altitude_modes.plan"):
        sent = read_mission_file(MISSIONS / name)
        assert "read back, the same" in guidance(
            "mission", "upload", str(MISSIONS / name), "--link", link
        )
        for suffix in (".waypoints", ".plan"):
            path = tmp_path / f"{Path(name).stem}{suffix}"
            guidance("mission", "download", str(path), "--link", link)
            back = read_mission_file(path)
            assert differences(sent, back) == []
            # Seq 0: ArduSub returns its own home, not the plan's planned home.
            assert back.home is not None and sent.home is not None
            assert abs(back.home.lat_deg - sent.home.lat_deg) > 1.0
    frames = [item.frame for item in back.items]
    assert frames == [3, 0, 0, 10, 3]  # _INT frames come back plain, terrain kept
    guidance("mission", "clear", "--link", link)
    guidance("mission", "download", str(tmp_path / "empty.plan"), "--link", link)
    assert read_mission_file(tmp_path / "empty.plan").items == ()
    took_s = time.monotonic() - started
    record_figures("mission files upload/download/clear", {"took_s": round(took_s, 1)})
    assert took_s < 20.0
