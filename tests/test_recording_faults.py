"""Nothing lost: a `guidance record` process killed, out of disk or stopped while the
service flies.

- Killed with SIGKILL at any moment, it leaves a file whose every line is complete JSON
  except perhaps the last.
- On a full disk (here a file-size limit, RLIMIT_FSIZE, set in the recorder's process) it
  stops with one error line and exit 1, no traceback; the file keeps every whole line; the
  service flies on.
- Stopped with SIGSTOP, it holds the service back in nothing: the setpoints the stub
  receives keep their cadence, while the recorder loses samples (zenoh drops for it).

The stub, the service and the recorder as processes over real UDP and zenoh on loopback;
the stub's setpoint log is the ground truth for the service's cadence.
"""

from __future__ import annotations

import asyncio
import itertools
import resource
import signal
import time
from pathlib import Path
from typing import Any

from e2e_support import StubFlight, flight
from fault_support import engage_and_track
from recorder_support import (
    Recorder,
    completed_lines,
    fault_reasons,
    lawnmower_scenario,
    live_setpoints,
    telemetry_toml,
    until,
)
from telemetry_support import endpoint

from guidance.telemetry.recording import read_recording
from guidance.tools.ports import free_tcp_port

MAX_GAP_S = 0.5
"""Generous: the service re-sends at least every 50 ms, and the stub at 4x gets a pose-driven
setpoint every 5 ms; a service held back by its telemetry would show gaps of seconds."""
SIZE_LIMIT_BYTES = 100_000
SMALL_BUFFERS = "#so_sndbuf=65536"  # so that a stopped recorder fills them within seconds
# Long enough that the buffers between the service and a stopped recorder overflow in every
# run (6 s overflowed in most: 211 of 1604 setpoint messages missed, none in one CI run).
STOPPED_S = 10.0


def largest_gap_s(records: list[dict[str, Any]], start_s: float, end_s: float) -> float:
    """The longest time without a setpoint at the stub within [start_s, end_s] (wall)."""
    times = [start_s] + [r["wall_s"] for r in records if start_s < r["wall_s"] < end_s] + [end_s]
    return max(b - a for a, b in itertools.pairwise(times))


async def flying(f: StubFlight, recorder: Recorder) -> None:
    await engage_and_track(f)
    await recorder.wait_for('"state":"tracking"')


async def test_a_recorder_killed_at_any_moment_leaves_only_whole_lines(tmp_path: Path) -> None:
    port = free_tcp_port()
    scenario = str(lawnmower_scenario(tmp_path))
    async with flight(tmp_path, scenario, telemetry_toml(port)) as f:
        first = Recorder(tmp_path / "0.jsonl", endpoint(port))
        try:
            await flying(f, first)
        finally:
            first.kill()
        for index, lines in enumerate((30, 120, 300), start=1):  # 20 lines/s
            recorder = Recorder(tmp_path / f"{index}.jsonl", endpoint(port))
            try:
                await until(lambda r=recorder, n=lines: r.lines() >= n, f"{lines} lines")  # type: ignore[misc]
            finally:
                recorder.kill()  # SIGKILL, mid-write or not
            records, cut = completed_lines(recorder.path)  # each whole line is JSON
            assert len(records) >= lines
            recording = read_recording(recorder.path)
            assert len(recording.samples) >= lines - 1
            # Only the line being written when it died may be unreadable.
            assert [number for number, _ in recording.skipped] in ([], [len(records) + 1])
            assert bool(cut) == bool(recording.skipped)
            print(f"killed after {lines}+ lines: {len(records)} whole lines, all JSON; "
                  f"{len(cut)} bytes of a cut last line")  # fmt: skip
        assert fault_reasons(f.service) == []


def _limit_file_size() -> None:
    """In the recorder's process, before it starts: files stop at SIZE_LIMIT_BYTES, and a
    write past it fails with EFBIG instead of killing the process."""
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (SIZE_LIMIT_BYTES, SIZE_LIMIT_BYTES))


async def test_a_full_disk_stops_the_recorder_cleanly_and_the_service_flies_on(
    tmp_path: Path,
) -> None:
    port = free_tcp_port()
    scenario = str(lawnmower_scenario(tmp_path))
    async with flight(tmp_path, scenario, telemetry_toml(port)) as f:
        await engage_and_track(f)
        started_s = time.time()
        recorder = Recorder(tmp_path / "full.jsonl", endpoint(port), preexec_fn=_limit_file_size)
        try:
            code = await recorder.exit_code()
            ended_s = time.time()
            _, err = recorder.process.communicate()
        finally:
            recorder.kill()
        await asyncio.sleep(1.5)  # the service flies on after it
        checked_s = time.time()
        assert f.service.process.returncode is None
        setpoints = live_setpoints(f)
    assert code == 1, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 2, err  # "recording to ..." and the one error
    assert lines[0].startswith("guidance record: recording to")
    assert lines[1].startswith(f"guidance record: {recorder.path}: cannot write: File too large")
    assert "recording stopped after" in lines[1] and "Traceback" not in err
    size = recorder.path.stat().st_size
    assert SIZE_LIMIT_BYTES // 10 < size <= SIZE_LIMIT_BYTES  # short of it by a batch at most
    records, cut = completed_lines(recorder.path)
    assert cut == ""  # cut back to its last whole line
    assert records[0]["format"] == "guidance-telemetry-recording"
    assert len(read_recording(recorder.path).samples) == len(records) - 1
    gap_s = largest_gap_s(setpoints, started_s, checked_s)
    assert gap_s <= MAX_GAP_S
    after = [r for r in setpoints if r["wall_s"] > ended_s + 1.0]
    assert len(after) >= 20
    assert fault_reasons(f.service) == []
    print(
        f"file-size limit {SIZE_LIMIT_BYTES} B: recorder stopped {ended_s - started_s:.1f} s "
        f"after it started, exit {code}, {len(records)} whole lines kept ({size} B); "
        f"{lines[1]!r}; the service flew on: largest setpoint gap {gap_s * 1000:.0f} ms, "
        f"{len(after)} setpoints in the last 0.5 s checked, no fault"
    )


async def test_the_service_never_waits_for_a_stopped_recorder(tmp_path: Path) -> None:
    port = free_tcp_port()
    scenario = str(lawnmower_scenario(tmp_path))
    toml = telemetry_toml(port, listen_options=SMALL_BUFFERS)
    async with flight(tmp_path, scenario, toml) as f:
        recorder = Recorder(tmp_path / "stopped.jsonl", endpoint(port) + "#so_rcvbuf=65536")
        try:
            await flying(f, recorder)
            await recorder.wait_for('"setpoints":')  # its first seq is from before the stop
            recorder.process.send_signal(signal.SIGSTOP)
            stopped_s = time.time()
            await asyncio.sleep(STOPPED_S)
            resumed_s = time.time()
            recorder.process.send_signal(signal.SIGCONT)
            await asyncio.sleep(2.0)
            code, err = await recorder.stop()
        finally:
            recorder.process.send_signal(signal.SIGCONT)
            recorder.kill()
        setpoints = live_setpoints(f)
    assert code == 0, err
    assert largest_gap_s(setpoints, stopped_s, resumed_s) <= MAX_GAP_S
    during = [r for r in setpoints if stopped_s <= r["wall_s"] < resumed_s]
    assert len(during) >= STOPPED_S * 20  # at least the minimum re-send rate, 20 Hz
    assert fault_reasons(f.service) == []
    # The recorder did fall behind: the service's setpoint messages it missed, by their seq.
    seqs = [
        int(s.message["seq"])  # type: ignore[call-overload]
        for s in read_recording(recorder.path).samples
        if s.kind == "setpoint" and s.message is not None
    ]
    missed = (seqs[-1] - seqs[0] + 1) - len(seqs)
    assert missed > 0, "the recorder kept up: the test did not stall anything"
    gap_ms = largest_gap_s(setpoints, stopped_s, resumed_s) * 1000
    print(
        f"recorder stopped {STOPPED_S:g} s: {len(during)} setpoints at the stub meanwhile, "
        f"largest gap {gap_ms:.0f} ms; the recorder missed {missed} of "
        f"{seqs[-1] - seqs[0] + 1} setpoint messages (batches)"
    )
