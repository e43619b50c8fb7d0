"""MAVProxy as a child process: the router and the ground station ArduSub users run between
the autopilot and the companion computer, for end-to-end tests and rehearsals.

MAVProxy (PyPI `mavproxy`) is not a dependency of the project: the test environment installs
it (the Makefile, without its GUI dependencies). It runs with its defaults: its own HEARTBEAT
as system 255, a parameter fetch at start-up, REQUEST_DATA_STREAM for all streams at 4 Hz
every 15 s, every message of the autopilot forwarded to every `--out`. Commands (`wp load
FILE`, `mode GUIDED`, `arm throttle`, `wp list`) go to its standard input as a person types
them; its output is kept line by line.

    with MavProxy(workdir, "tcp:127.0.0.1:5762", ["udp:127.0.0.1:14601"]) as proxy:
        proxy.wait_output("online system 1")
        proxy.command("wp load mission.waypoints")
"""

from __future__ import annotations

import bisect
import contextlib
import math
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Self

from pymavlink import mavutil

from guidance.tools.ardusub_sitl import stop_process

MAVPROXY_VERSION = "1.8.75"
"""The MAVProxy the tests were written against (and its behaviours measured with)."""


def mavproxy_command() -> list[str]:
    """How to start MAVProxy: its script beside this interpreter (the venv's), else on PATH."""
    beside = Path(sys.executable).parent / "mavproxy.py"
    if beside.exists():
        return [sys.executable, str(beside)]
    found = shutil.which("mavproxy.py")
    if found is None:
        raise FileNotFoundError(
            f"MAVProxy is not installed: pip install --no-deps mavproxy=={MAVPROXY_VERSION} "
            "pyserial (the Makefile's test environment has it)"
        )
    return [found]


class MavProxy:
    """MAVProxy with `master` (the autopilot's link) and `outs`, run in `workdir` (its
    telemetry log and state go there)."""

    def __init__(
        self,
        workdir: Path,
        master: str,
        outs: Sequence[str],
        *,
        extra: Sequence[str] = (),
        name: str = "mavproxy",
    ) -> None:
        workdir.mkdir(parents=True, exist_ok=True)
        argv = [*mavproxy_command(), f"--master={master}"]
        argv += [f"--out={out}" for out in outs]
        self.log_path = workdir / f"{name}.log"
        self.process = subprocess.Popen(
            [*argv, *extra],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            cwd=workdir,
            text=True,
            bufsize=1,
        )
        self._lines: list[str] = []
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, name=name, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        with self.log_path.open("w") as log:
            for line in self.process.stdout:
                log.write(line)
                log.flush()
                with self._lock:
                    self._lines.append(line.rstrip("\n"))

    def lines(self) -> list[str]:
        with self._lock:
            return list(self._lines)

    def command(self, line: str) -> int:
        """Type `line` at MAVProxy's prompt; the number of output lines before it (for
        `wait_output(since=...)`)."""
        assert self.process.stdin is not None
        mark = len(self.lines())
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()
        return mark

    def wait_output(self, text: str, timeout_s: float = 30.0, since: int = 0) -> str:
        """The first output line after line `since` that contains `text`; AssertionError
        with the last lines if none comes within `timeout_s` or MAVProxy exits."""
        deadline = time.monotonic() + timeout_s
        while True:
            lines = self.lines()
            found = next((line for line in lines[since:] if text in line), None)
            if found is not None:
                return found
            if self.process.poll() is not None or time.monotonic() > deadline:
                tail = "\n".join(lines[-30:])
                raise AssertionError(f"MAVProxy never printed {text!r}; last lines:\n{tail}")
            time.sleep(0.05)

    def stop(self) -> int:
        if self.process.stdin is not None and self.process.poll() is None:
            with contextlib.suppress(BrokenPipeError):
                self.process.stdin.close()  # end of input: MAVProxy exits
        stop_process(self.process, 10.0)
        self._reader.join(5.0)
        if self.process.stdout is not None:
            self.process.stdout.close()
        return int(self.process.returncode or 0)

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.stop()


RESET_GAP_S = 0.1
"""A gap this long between poses asked at 50 Hz or more may be a stream reset (4 Hz: 0.25 s;
the stub's 4 simulated hertz at speed-up 2: 0.125 s), or a pause of the router: either way
the stream must be back within a second."""
RECOVERED_FRACTION = 0.9
RECOVERY_WINDOW_S = 0.5


@dataclass(frozen=True, slots=True)
class RateRecovery:
    """One stream reset (or pause) seen in pose arrivals: when it began (the last pose before
    the first long gap) and how long until a `RECOVERY_WINDOW_S` window held `RECOVERED_FRACTION` of
    the expected rate again (inf: never)."""

    reset_s: float
    recovered_after_s: float


def rate_recoveries(
    arrivals_s: Sequence[float],
    expected_hz: float,
    since_s: float = -math.inf,
    until_s: float = math.inf,
) -> list[RateRecovery]:
    """The stream resets in `arrivals_s` (sorted times of one message) that began between
    `since_s` and `until_s`, and their recoveries (judged on all the arrivals)."""
    needed = RECOVERED_FRACTION * expected_hz * RECOVERY_WINDOW_S
    recoveries: list[RateRecovery] = []
    i = 1
    while i < len(arrivals_s):
        if arrivals_s[i] - arrivals_s[i - 1] < RESET_GAP_S or arrivals_s[i - 1] < since_s:
            i += 1
            continue
        if arrivals_s[i - 1] > until_s:
            break
        reset_s = arrivals_s[i - 1]
        j = i
        while j < len(arrivals_s):
            end = bisect.bisect_right(arrivals_s, arrivals_s[j] + RECOVERY_WINDOW_S)
            if end - j >= needed:
                break
            j += 1
        if j == len(arrivals_s):
            recoveries.append(RateRecovery(reset_s, float("inf")))
            break
        recoveries.append(RateRecovery(reset_s, arrivals_s[j] - reset_s))
        i = j + 1
    return recoveries


class PoseTap:
    """A listener on one of MAVProxy's `--out`s (UDP `port` of 127.0.0.1): the times
    (`time.monotonic`) at which the autopilot's LOCAL_POSITION_NED reached it, as it reached
    every other out."""

    def __init__(self, port: int, system: int = 1) -> None:
        self.url = f"udp:127.0.0.1:{port}"
        self._connection = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=254, dialect="ardupilotmega"
        )
        self._system = system
        self.arrivals_s: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._listen, name="pose-tap", daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        while not self._stop.is_set():
            msg = self._connection.recv_match(type="LOCAL_POSITION_NED", timeout=0.2)
            if msg is not None and msg.get_srcSystem() == self._system:
                self.arrivals_s.append(time.monotonic())

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self._connection.close()
