"""Telemetry of the real guidance service, seen from other processes: a SITL flight
(`guidance demo`: the stub, a MAVSDK ground station and the service) recorded by `guidance
record`, its recording plotted and compared with the stub's own track log; the liveliness
token of a `guidance run` process that is killed; and a flight whose zenoh cannot start."""

from __future__ import annotations

import bisect
import json
import random
import signal
import socket
import tomllib
from pathlib import Path

import pytest
from e2e_support import toml_text
from telemetry_support import endpoint, finish, guidance, reaped, wait_for

from guidance.config.locations import DEFAULT_CONFIG
from guidance.telemetry.recording import Recording, read_recording
from guidance.telemetry.schema import setpoints_in
from guidance.telemetry.subscriber import ALIVE, GONE
from guidance.tools.ports import free_tcp_port

POLYLINE_M = [(1.0, 1.0), (3.0, 3.0), (3.0, 5.0), (5.0, 7.0)]
FLIGHT_TIMEOUT_S = 180.0


def service_config(tmp_path: Path, **telemetry: object) -> Path:
    """The shipped service configuration with [telemetry] changed, written to tmp_path."""
    data = tomllib.loads(DEFAULT_CONFIG.read_text(encoding="utf-8"))
    data["telemetry"].update(telemetry)
    path = tmp_path / "guidance.toml"
    path.write_text(toml_text(data), encoding="utf-8")
    return path


def _free(kind: int, port: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_demo_instance() -> int:
    """A SITL instance whose ports (UDP 14550/14551 and TCP 14550, + 10 N) are free now."""
    for instance in random.sample(range(30, 100), 70):
        shift = 10 * instance
        udp = [14550 + shift, 14551 + shift]
        if all(_free(socket.SOCK_DGRAM, p) for p in udp) and _free(
            socket.SOCK_STREAM, 14550 + shift
        ):
            return instance
    raise AssertionError("no free SITL instance")


def fly_demo(tmp_path: Path, config: Path) -> tuple[int, str]:
    """Fly the poly-line with `guidance demo`; its exit code and its output."""
    demo = guidance(
        "demo", "--speedup", "5", "--instance", str(free_demo_instance()),
        "--out", str(tmp_path / "demo"), "--config", str(config),
        stderr=-2,  # subprocess.STDOUT: one stream, in order
    )  # fmt: skip
    with reaped(demo):
        out, _ = demo.communicate(timeout=FLIGHT_TIMEOUT_S)
    return demo.returncode, out


def interpolated(track: list[dict[str, float]], t_s: float) -> tuple[float, float]:
    times = [p["t_s"] for p in track]
    i = max(0, min(bisect.bisect_right(times, t_s) - 1, len(track) - 2))
    a, b = track[i], track[i + 1]
    f = (t_s - a["t_s"]) / (b["t_s"] - a["t_s"])
    return a["x_m"] + f * (b["x_m"] - a["x_m"]), a["y_m"] + f * (b["y_m"] - a["y_m"])


def by_kind(recording: Recording, kind: str) -> list[dict[str, object]]:
    return [s.message for s in recording.samples if s.kind == kind and s.message is not None]


def record_demo_flight(tmp_path: Path) -> Path:
    """`guidance demo` flown with a `guidance record` process listening; its recording once
    the service's liveliness token is gone. The recorder listens and the service connects to
    it as it starts, so the recording holds everything from the first event on (a late
    subscriber gets only the latest)."""
    port = free_tcp_port()
    config = service_config(tmp_path, listen=[], connect=[endpoint(port)])
    recording = tmp_path / "flight.jsonl"
    with reaped(guidance("record", str(recording), "--listen", endpoint(port))) as recorder:
        assert recorder.stderr is not None
        assert "recording to" in recorder.stderr.readline()  # it listens now
        code, out = fly_demo(tmp_path, config)
        assert code == 0, out
        wait_for(lambda: f'"kind":"{GONE}"' in recording.read_text(), what="the service to stop")
        finish(recorder, signal.SIGINT)
        assert recorder.returncode == 0
    return recording


def test_a_sitl_flight_is_recorded_valid_and_plots_to_the_stubs_own_track(
    tmp_path: Path,
) -> None:
    recording, image = record_demo_flight(tmp_path), tmp_path / "flight.png"
    flown = read_recording(recording)
    assert flown.skipped == []
    invalid = [(s.kind, s.problems) for s in flown.samples if not s.valid]
    assert invalid == []
    states, batches = by_kind(flown, "state"), by_kind(flown, "setpoint")
    setpoints = [setpoint for batch in batches for setpoint in setpoints_in(batch)]
    missions, events = by_kind(flown, "mission"), by_kind(flown, "event")
    assert {m["state"] for m in states} >= {"tracking", "done"}  # sampled at 10 Hz
    assert {e["state"] for e in events if e["kind"] == "state"} >= {"ready", "tracking", "done"}
    waypoints = missions[-1]["waypoints_ned_m"]
    assert isinstance(waypoints, list)
    assert [(p[0], p[1]) for p in waypoints] == [pytest.approx(w, abs=0.05) for w in POLYLINE_M]
    stub_setpoints = (tmp_path / "demo" / "setpoints.jsonl").read_text().splitlines()
    assert len(setpoints) >= 0.95 * len(stub_setpoints)
    assert len(batches) < len(setpoints) / 3  # batched
    assert [b["seq"] for b in batches] == list(range(len(batches)))  # none lost
    stamps = [float(s["stamp_unix_s"]) for s in setpoints]  # type: ignore[arg-type]
    assert stamps == sorted(stamps)

    plotter = guidance("plot", str(recording), "--out", str(image))
    err = finish(plotter)
    assert plotter.returncode == 0, err
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The service's state positions are the stub's truth at the sample time (t_s is the
    # autopilot's boot time): interpolate the stub's 20 Hz log there.
    track = [
        json.loads(line) for line in (tmp_path / "demo" / "track.jsonl").read_text().splitlines()
    ]
    posed = [m for m in states if m["x_m"] is not None]
    assert len(posed) >= 30
    for message in posed:
        t_s, x_m, y_m = (float(message[k]) for k in ("t_s", "x_m", "y_m"))  # type: ignore[arg-type]
        assert (x_m, y_m) == pytest.approx(interpolated(track, t_s), abs=0.005)


def test_the_liveliness_token_vanishes_when_the_service_process_is_killed(tmp_path: Path) -> None:
    port = free_tcp_port()
    config = service_config(tmp_path, listen=[endpoint(port)], vehicle="doomed")
    recording = tmp_path / "live.jsonl"
    with reaped(guidance("record", str(recording), "--connect", endpoint(port))) as recorder:
        link = f"udpin:127.0.0.1:{free_tcp_port()}"  # no autopilot: the service waits for one
        with reaped(guidance("run", "--config", str(config), "--link", link)) as service:
            started = '"message":"service started, waiting_for_autopilot"'
            wait_for(lambda: started in _text(recording), what="the service's first event")
            service.send_signal(signal.SIGKILL)
            service.wait()
        wait_for(lambda: f'"kind":"{GONE}"' in _text(recording), what="the token to vanish")
        finish(recorder, signal.SIGINT)
    samples = read_recording(recording).samples
    assert [s.kind for s in samples if s.kind in (ALIVE, GONE)] == [ALIVE, GONE]
    assert all(s.valid for s in samples)
    assert {s.vehicle for s in samples} == {"doomed"}


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8") if path.exists() else ""


def test_with_a_bad_zenoh_endpoint_the_service_flies_on_and_says_why_once(tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        config = service_config(tmp_path, listen=[endpoint(busy.getsockname()[1])])
        code, out = fly_demo(tmp_path, config)
    assert code == 0, out
    assert "mission done" in out
    complaints = [
        line for line in out.splitlines() if "telemetry" in line.lower() and "ERROR" in line
    ]
    assert len(complaints) == 1, out
    assert "zenoh cannot start" in complaints[0] and "Address already in use" in complaints[0]
