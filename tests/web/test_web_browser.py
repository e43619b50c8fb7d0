"""The live page in a real browser while a SITL mission flies: the stub, `guidance run` with
its telemetry on a loopback zenoh endpoint, `guidance web` subscribed to it, and headless
Chromium on the page. What a person would see is asserted: the vehicle listed, its state
turning to tracking and then done, its track growing, the mission drawn, the last event's
text, the command plots fed, no script error. The finished flight's page is saved as
docs/web.png."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import re
import sys
import time
import urllib.request
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

from guidance.tools.ports import free_tcp_port
from guidance.tools.rig import flight

REPO = Path(__file__).resolve().parents[2]
SCREENSHOT = REPO / "docs" / "web.png"
WAIT_S = 60.0
FLIGHT_S = 150.0
DEFAULT = '[controller]\nname = "extended"\n[controller.extended]\nfully_actuated = true\n'
"""The shipped default controller (the stub flights otherwise fly the paper's)."""


@contextlib.asynccontextmanager
async def web_page(zenoh_port: int) -> AsyncIterator[str]:
    """`guidance web` on a free loopback port, subscribed to `zenoh_port`; its URL."""
    process = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "guidance", "web",
        "--connect", f"tcp/127.0.0.1:{zenoh_port}", "--listen", "127.0.0.1:0",
        stderr=asyncio.subprocess.PIPE,
    )  # fmt: skip
    assert process.stderr is not None
    try:
        async with asyncio.timeout(WAIT_S):
            line = (await process.stderr.readline()).decode()
        found = re.search(r"serving (http://127\.0\.0\.1:\d+/)", line)
        assert found, line
        yield found.group(1)
    finally:
        if process.returncode is None:
            process.terminate()
        async with asyncio.timeout(WAIT_S):
            await process.wait()
    assert process.returncode == 0


async def until(driver: Any, what: str, check: Callable[[Any], Any], timeout_s: float) -> Any:
    """Poll `check(driver)` (in a thread: selenium blocks) until it is truthy; its value."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = await asyncio.to_thread(check, driver)
        if value:
            return value
        if time.monotonic() > deadline:
            shot = SCREENSHOT.with_name("web-failed.png")
            await asyncio.to_thread(driver.save_screenshot, str(shot))
            raise AssertionError(f"the page never showed {what} (screenshot {shot})")
        await asyncio.sleep(0.2)


def text(driver: Any, css: str) -> str:
    """The text of the first element `css` selects ("" if none), read in one step."""
    script = "const e = document.querySelector(arguments[0]); return e ? e.textContent : '';"
    return str(driver.execute_script(script, css))


def track_points(driver: Any) -> int:
    shown = text(driver, '.vehicle[data-vehicle="sub1"] .track-count')
    return int(shown) if shown.isdigit() else 0


def fleet(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(url + "api/fleet", timeout=10) as answer:
        data: dict[str, Any] = json.load(answer)
    return data


async def test_the_page_follows_a_sitl_mission_as_it_flies(tmp_path: Path, browser: Any) -> None:
    zenoh_port = free_tcp_port()
    telemetry = f'[telemetry]\nenabled = true\nlisten = ["tcp/127.0.0.1:{zenoh_port}"]\n'
    telemetry = DEFAULT + telemetry
    card = '.vehicle[data-vehicle="sub1"]'
    async with flight(tmp_path, "polyline", telemetry) as f, web_page(zenoh_port) as url:
        await asyncio.to_thread(browser.get, url)
        await until(browser, "the vehicle", lambda d: text(d, f"{card} .name") == "sub1", WAIT_S)
        await until(browser, "it alive", lambda d: text(d, f"{card} .alive") == "alive", WAIT_S)
        await f.service.wait_log("-> ready", timeout_s=WAIT_S)
        await until(browser, "state ready", lambda d: text(d, f"{card} .state") == "ready", WAIT_S)
        assert track_points(browser) <= 1  # the vehicle waits at the start

        await f.pilot.engage()
        await until(
            browser, "state tracking", lambda d: text(d, f"{card} .state") == "tracking", WAIT_S
        )
        await until(
            browser,
            "the state change as its last event",
            lambda d: "ready -> tracking" in text(d, f"{card} .last-event"),
            WAIT_S,
        )
        first = await until(browser, "a track", lambda d: track_points(d) >= 5, WAIT_S)
        await until(browser, "the track growing", lambda d: track_points(d) >= first + 20, WAIT_S)

        await f.service.wait_log("mission done", timeout_s=FLIGHT_S)
        await until(browser, "state done", lambda d: text(d, f"{card} .state") == "done", WAIT_S)
        served = await asyncio.to_thread(fleet, url)
        last_event = served["vehicles"]["sub1"]["events"][0]
        await until(
            browser,
            "the last event's text",
            lambda d: (
                f"{last_event['kind']}: {last_event['message']}" in text(d, f"{card} .last-event")
            ),
            WAIT_S,
        )
        shown_points = track_points(browser)
        served = await asyncio.to_thread(fleet, url)  # read after: it may hold a few more
        track = served["vehicles"]["sub1"]["track"]
        assert shown_points >= first + 20
        assert shown_points <= len(track) <= shown_points + 10
        mission = served["vehicles"]["sub1"]["mission"]
        assert len(mission) >= 4  # the poly-line's waypoints, drawn on the map
        # The track is the flight's: it ends at the last waypoint, where the mission is done
        # (its number of points is the state samples of a 4x flight, about 60 when idle).
        assert math.dist(track[-1], mission[-1]) < 0.5
        assert len(served["vehicles"]["sub1"]["commands"]) > 20
        plotted = await asyncio.to_thread(
            browser.execute_script,
            "return document.querySelectorAll('" + card + " .uplot canvas').length",
        )
        assert plotted == 2  # surge and yaw rate
        await asyncio.sleep(0.5)  # the page redraws at 5 Hz
        await asyncio.to_thread(browser.save_screenshot, str(SCREENSHOT))

    errors = [
        entry
        for entry in await asyncio.to_thread(browser.get_log, "browser")
        if entry["level"] == "SEVERE" and "api/stream" not in entry["message"]
    ]
    assert errors == []
    assert SCREENSHOT.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
