"""Telemetry across processes: liveliness when a publisher dies, a stalled subscriber that
must not stall the publisher, and the tools (`watch`, `record`, `plot`) run as commands."""

from __future__ import annotations

import json
import logging
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from telemetry_support import (
    endpoint,
    finish,
    guidance,
    read_line,
    reaped,
    start_publisher,
    wait_for,
)

from guidance.telemetry.config import TelemetryConfig
from guidance.telemetry.publisher import Telemetry
from guidance.telemetry.recording import read_recording
from guidance.telemetry.subscriber import ALIVE, GONE
from guidance.tools.ports import free_tcp_port

LOG = logging.getLogger("test.telemetry.processes")


def lines_until(
    process: subprocess.Popen[str], predicate: Callable[[str], bool], limit: int = 2000
) -> list[str]:
    """Stdout lines of `process` up to and including the first one `predicate` accepts."""
    seen: list[str] = []
    while len(seen) < limit:
        seen.append(read_line(process))
        if predicate(seen[-1]):
            return seen
    raise AssertionError(f"no matching line in {limit} lines: {seen[-5:]}")


def text_of(path: Path) -> str:
    return path.read_text(encoding="utf-8") if path.exists() else ""


def test_the_liveliness_token_vanishes_when_the_publisher_process_is_killed(
    tmp_path: Path,
) -> None:
    port = free_tcp_port()
    recording = tmp_path / "live.jsonl"
    with reaped(guidance("record", str(recording), "--connect", endpoint(port))) as recorder:
        with reaped(start_publisher("--listen", endpoint(port), "--vehicle", "doomed")) as pub:
            wait_for(lambda: ALIVE in text_of(recording), what="the token to appear")
            pub.send_signal(signal.SIGKILL)
            pub.wait()
        wait_for(lambda: GONE in text_of(recording), what="the token to vanish")
        assert finish(recorder, signal.SIGINT)
        assert recorder.returncode == 0
    kinds = [
        (s.vehicle, s.kind) for s in read_recording(recording).samples if s.kind in (ALIVE, GONE)
    ]
    assert kinds == [("doomed", ALIVE), ("doomed", GONE)]


def test_publishing_never_blocks_on_a_stalled_subscriber() -> None:
    # A stopped subscriber process reads nothing: its small TCP receive buffer and zenoh's
    # queue fill up. With CongestionControl.BLOCK the third 100 kB put then waits 5 s (and
    # zenoh drops the link); the publisher uses DROP, so every put returns at once and the
    # surplus is lost instead.
    port = free_tcp_port()
    config = TelemetryConfig(listen=(endpoint(port),))
    small_buffer = endpoint(port) + "#so_rcvbuf=65536"
    watcher = guidance("watch", "--connect", small_buffer, "--interval", "60")
    with reaped(watcher), Telemetry.open(config, LOG) as telemetry:
        wait_for(lambda: telemetry.has_subscribers("event"), what="the watcher to subscribe")
        watcher.send_signal(signal.SIGSTOP)
        worst_s = 0.0
        try:
            for _ in range(600):  # 60 MB
                started = time.perf_counter()
                telemetry.event("bulk", "x" * 100_000)
                worst_s = max(worst_s, time.perf_counter() - started)
        finally:
            watcher.send_signal(signal.SIGCONT)
        assert telemetry.stats.published == {"event": 600}
        assert telemetry.stats.failed == 0
        assert worst_s < 1.0, f"a put blocked for {worst_s:.2f} s"
        finish(watcher, signal.SIGINT)
    assert watcher.returncode == 0


def test_watch_shows_several_vehicles_and_exits_cleanly_on_ctrl_c() -> None:
    ports = [free_tcp_port(), free_tcp_port()]
    publishers = [
        start_publisher("--listen", endpoint(port), "--vehicle", name, "--speedup", "1")
        for port, name in zip(ports, ("alpha", "bravo"), strict=True)
    ]
    connect = [arg for port in ports for arg in ("--connect", endpoint(port))]
    with reaped(publishers[0]), reaped(publishers[1]):
        with reaped(guidance("watch", *connect, "--interval", "0.2")) as watcher:
            rows: dict[str, str] = {}

            def both_tracking(line: str) -> bool:
                words = line.split()
                if words and words[0] in ("alpha", "bravo") and "tracking" in words:
                    rows[words[0]] = line
                return len(rows) == 2

            lines_until(watcher, both_tracking)
            err = finish(watcher, signal.SIGINT)
            assert watcher.returncode == 0, err
            assert "Traceback" not in err
        for publisher in publishers:
            finish(publisher, signal.SIGTERM)
    for name, row in rows.items():
        words = row.split()
        assert words[:5] == [name, "yes", "tracking", "test", words[4]]
        assert all(_is_number(w) for w in words[4:9])  # x, y, yaw, cross-track, error


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def test_a_recording_plots_and_its_track_matches_the_publishers_own_log(tmp_path: Path) -> None:
    port = free_tcp_port()
    recording, image, truth = (
        tmp_path / "flight.jsonl",
        tmp_path / "flight.png",
        tmp_path / "truth.jsonl",
    )
    with reaped(guidance("record", str(recording), "--connect", endpoint(port))) as recorder:
        flight = ("--duration", "3", "--speedup", "8", "--wait-for-subscriber")
        publisher = start_publisher("--listen", endpoint(port), "--track-log", str(truth), *flight)
        with reaped(publisher):
            assert publisher.wait(timeout=60) == 0
        wait_for(lambda: "tracking -> done" in text_of(recording), what="the end of the flight")
        finish(recorder, signal.SIGINT)
        assert recorder.returncode == 0
    truth_by_t = {}
    for line in truth.read_text().splitlines():
        pose = json.loads(line)
        truth_by_t[round(pose["t_s"], 6)] = (pose["x_m"], pose["y_m"])
    states = [s.message for s in read_recording(recording).samples if s.kind == "state" and s.valid]
    assert len(states) >= 100  # 4 s at 8x, state at 10 Hz of simulated time: about 300
    for message in states:
        assert message is not None
        expected = truth_by_t[round(float(message["t_s"]), 6)]  # type: ignore[arg-type]
        assert (message["x_m"], message["y_m"]) == pytest.approx(expected, abs=1e-9)

    plotter = guidance("plot", str(recording), "--out", str(image))
    err = finish(plotter)
    assert plotter.returncode == 0, err
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"({len(states)} track points)" in err


def test_record_refuses_to_replace_a_file_and_keeps_it(tmp_path: Path) -> None:
    existing = tmp_path / "keep.jsonl"
    existing.write_text("precious\n")
    recorder = guidance("record", str(existing), "--connect", endpoint(free_tcp_port()))
    err = finish(recorder)
    assert recorder.returncode == 2
    assert "file exists (use --force to replace it)" in err
    assert existing.read_text() == "precious\n"


@pytest.mark.parametrize("command", ["watch", "record"])
def test_the_tools_report_an_endpoint_zenoh_cannot_use(command: str, tmp_path: Path) -> None:
    args = [command, *([str(tmp_path / "r.jsonl")] if command == "record" else [])]
    tool = guidance(*args, "--connect", "tcp/not-an-address")
    err = finish(tool)
    assert tool.returncode == 2
    assert (
        f"guidance {command}: connect endpoint 'tcp/not-an-address': expected tcp/HOST:PORT" in err
    )
    assert "Traceback" not in err
