"""Telemetry recordings: JSON lines, one received sample per line (format in docs/telemetry.md).

The first line is a header (`{"format": "guidance-telemetry-recording", ...}`); every other
line is one sample as `TelemetrySample` holds it: `received_unix_s`, `key`, `vehicle`, `kind`
(a message kind, or `alive` / `gone` for liveliness), `message` (the JSON object as
published, or null), `problems` (empty when the message conforms to the schema) and, for a
payload that was not a JSON object, `raw` (its text). Invalid samples are recorded too, so a
recording loses nothing that arrived.

`read_recording` tolerates a truncated or corrupt line (a recorder killed mid-write) by
skipping it and saying so; `flight` extracts one vehicle's track, mission and commands.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, NoReturn, Self

from guidance.telemetry import schema as telemetry_schema
from guidance.telemetry.subscriber import TelemetrySample

FORMAT = "guidance-telemetry-recording"
FORMAT_VERSION = 1


class RecordingError(ValueError):
    """A recording that cannot be read or written, located by file (and line)."""

    def __init__(self, path: str | Path, problem: str, line: int = 0) -> None:
        where = f"{path}:{line}" if line else str(path)
        super().__init__(f"{where}: {problem}")


def sample_record(sample: TelemetrySample) -> dict[str, object]:
    """The JSON object a sample is recorded as."""
    record: dict[str, object] = {
        "received_unix_s": sample.received_unix_s,
        "key": sample.key,
        "vehicle": sample.vehicle,
        "kind": sample.kind,
        "message": sample.message,
        "problems": list(sample.problems),
    }
    if sample.raw is not None:
        record["raw"] = sample.raw
    return record


class RecordingWriter:
    """Writes a recording in whole lines, each batch with one unbuffered write, so a killed
    recorder leaves every line it wrote complete except perhaps the one being written.

    A write that fails (disk full, file-size limit) cuts the file back to its last whole
    line, closes it and raises one `RecordingError` saying what happened; later writes are
    refused the same way. Refuses to replace an existing file unless `overwrite`."""

    def __init__(self, path: str | Path, prefix: str, *, overwrite: bool = False) -> None:
        self.path = Path(path)
        self.count = 0
        self._size_bytes = 0  # the whole lines written so far
        self._failed: str | None = None
        try:
            # Unbuffered: each write goes to the file as it is made. Held open across writes;
            # closed by close() / the context manager.
            self._file: BinaryIO = open(  # noqa: SIM115
                self.path, "wb" if overwrite else "xb", buffering=0
            )
        except FileExistsError:
            raise RecordingError(path, "file exists (use --force to replace it)") from None
        except OSError as exc:
            raise RecordingError(path, f"cannot write: {exc.strerror}") from None
        header = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "schema_version": telemetry_schema.SCHEMA_VERSION,
            "prefix": prefix,
            "started_unix_s": time.time(),
        }
        self._write_lines([header])

    @staticmethod
    def _line(record: dict[str, object]) -> bytes:
        return (json.dumps(record, allow_nan=False, separators=(",", ":")) + "\n").encode()

    def _write_lines(self, records: list[dict[str, object]]) -> None:
        if self._failed is not None:
            raise RecordingError(self.path, self._failed)
        data = b"".join(self._line(record) for record in records)
        rest = memoryview(data)
        try:
            while rest:
                written = self._file.write(rest)
                if not written:
                    raise OSError(errno.EIO, "the file took no more bytes")
                rest = rest[written:]
        except OSError as exc:
            self._fail(exc)
        self._size_bytes += len(data)

    def _fail(self, exc: OSError) -> NoReturn:
        """Cut the file back to its last whole line, close it and raise the one error."""
        with contextlib.suppress(OSError):
            self._file.truncate(self._size_bytes)
        with contextlib.suppress(OSError):
            self._file.close()
        why = exc.strerror or type(exc).__name__
        self._failed = (
            f"cannot write: {why}; recording stopped after {self.count} samples "
            "(the file keeps every whole line written)"
        )
        raise RecordingError(self.path, self._failed) from None

    def write(self, sample: TelemetrySample) -> None:
        self.write_all([sample])

    def write_all(self, samples: Sequence[TelemetrySample]) -> None:
        """Write `samples` as one batch of lines (RecordingError if the file cannot take it)."""
        self._write_lines([sample_record(sample) for sample in samples])
        self.count += len(samples)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._file.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


@dataclass
class Recording:
    """A recording as read back; `skipped` lists (line number, why) of unreadable lines."""

    path: Path
    header: dict[str, object]
    samples: list[TelemetrySample]
    skipped: list[tuple[int, str]] = field(default_factory=list)

    def vehicles(self) -> list[str]:
        return sorted({sample.vehicle for sample in self.samples})


def _sample_from_record(record: object) -> TelemetrySample:
    """Rebuild a sample from its line; ValueError saying what is wrong. The problems of a
    message are recomputed against the schema, so an edited file is checked again; those of
    a payload that was not a JSON object are kept as recorded."""
    if not isinstance(record, dict):
        raise ValueError("not a JSON object")
    received, key, vehicle, kind = (
        record.get(k) for k in ("received_unix_s", "key", "vehicle", "kind")
    )
    if not isinstance(received, int | float) or isinstance(received, bool):
        raise ValueError("received_unix_s: expected a number")
    if not (isinstance(key, str) and isinstance(vehicle, str) and isinstance(kind, str)):
        raise ValueError("key, vehicle and kind must be strings")
    message = record.get("message")
    raw = record.get("raw")
    if message is not None and not isinstance(message, dict):
        raise ValueError("message: expected an object or null")
    recorded = record.get("problems", [])
    if not isinstance(recorded, list) or not all(isinstance(p, str) for p in recorded):
        raise ValueError("problems: expected an array of strings")
    problems = recorded
    if kind in telemetry_schema.KINDS and message is not None:
        problems = telemetry_schema.validate(kind, message)
    elif kind in telemetry_schema.KINDS and not problems:
        problems = ["no message"]
    return TelemetrySample(
        float(received),
        key,
        vehicle,
        kind,
        message,
        tuple(problems),
        raw if isinstance(raw, str) else None,
    )


def read_recording(path: str | Path) -> Recording:
    """Read a recording; RecordingError if the file is missing or is not a recording."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingError(path, f"cannot read: {exc}") from None
    lines = text.splitlines()
    try:
        header = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        header = None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise RecordingError(path, f"not a telemetry recording (no {FORMAT} header)", 1)
    if header.get("format_version") != FORMAT_VERSION:
        version = header.get("format_version")
        raise RecordingError(path, f"format_version {version!r}, expected {FORMAT_VERSION}", 1)
    recording = Recording(Path(path), header, [])
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            recording.samples.append(_sample_from_record(json.loads(line)))
        except ValueError as exc:  # json.JSONDecodeError is a ValueError
            recording.skipped.append((number, str(exc)))
    return recording


@dataclass
class RecordedFlight:
    """One vehicle's flight from a recording, in local NED metres and service time."""

    vehicle: str
    t_s: list[float] = field(default_factory=list)
    x_m: list[float] = field(default_factory=list)
    y_m: list[float] = field(default_factory=list)
    virtual_x_m: list[float] = field(default_factory=list)
    virtual_y_m: list[float] = field(default_factory=list)
    waypoints_m: list[tuple[float, float]] = field(default_factory=list)
    command_t_s: list[float] = field(default_factory=list)
    surge_m_s: list[float] = field(default_factory=list)
    yaw_rate_rad_s: list[float] = field(default_factory=list)


def _number(message: dict[str, object], name: str) -> float | None:
    value = message.get(name)
    if isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None


def recorded_flight(recording: Recording, vehicle: str) -> RecordedFlight:
    """The vehicle's track (valid state samples with a pose), the last valid mission's
    waypoints, and the commands: every setpoint if any was recorded, else the state's."""
    result = RecordedFlight(vehicle)
    setpoints: list[tuple[float, float, float]] = []
    state_commands: list[tuple[float, float, float]] = []
    for sample in recording.samples:
        message = sample.message
        if sample.vehicle != vehicle or message is None or not sample.valid:
            continue
        t_s = _number(message, "t_s")
        if sample.kind == "state" and t_s is not None:
            x_m, y_m = _number(message, "x_m"), _number(message, "y_m")
            if x_m is not None and y_m is not None:
                result.t_s.append(t_s)
                result.x_m.append(x_m)
                result.y_m.append(y_m)
            vx_m, vy_m = _number(message, "virtual_x_m"), _number(message, "virtual_y_m")
            if vx_m is not None and vy_m is not None:
                result.virtual_x_m.append(vx_m)
                result.virtual_y_m.append(vy_m)
        commands = [message] if sample.kind == "state" else telemetry_schema.setpoints_in(message)
        for command in commands:
            command_t_s = _number(command, "t_s")
            surge, yaw_rate = _number(command, "surge_m_s"), _number(command, "yaw_rate_rad_s")
            if command_t_s is not None and surge is not None and yaw_rate is not None:
                kept = state_commands if sample.kind == "state" else setpoints
                kept.append((command_t_s, surge, yaw_rate))
        if sample.kind == "mission":
            waypoints = message["waypoints_ned_m"]
            assert isinstance(waypoints, list)  # the sample is valid
            result.waypoints_m = [(float(p[0]), float(p[1])) for p in waypoints]
    for t_s, surge, yaw_rate in setpoints or state_commands:
        result.command_t_s.append(t_s)
        result.surge_m_s.append(surge)
        result.yaw_rate_rad_s.append(yaw_rate)
    return result
