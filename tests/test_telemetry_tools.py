"""The subscriber tools' pure parts and their error paths, in process: the watch view, the
recording format (writing, reading back, damaged files) and the plot command's refusals."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from guidance.cli import main as guidance_main
from guidance.commands.watch import VehicleView, render
from guidance.telemetry.recording import (
    RecordingError,
    RecordingWriter,
    read_recording,
    recorded_flight,
)
from guidance.telemetry.schema import FIELDS, SCHEMA_VERSION
from guidance.telemetry.subscriber import ALIVE, GONE, TelemetrySample, parse_sample, split_key

ENVELOPE = {"schema_version": SCHEMA_VERSION, "vehicle": "sub1", "stamp_unix_s": 100.0, "seq": 0}


def state(t_s: float, x_m: object, y_m: object, **changes: object) -> dict[str, object]:
    nullable = [f.name for f in FIELDS["state"] if f.nullable]
    message: dict[str, object] = {
        **ENVELOPE,
        **dict.fromkeys(nullable),
        "t_s": t_s,
        "state": "tracking",
        "controller": "smc",
        "x_m": x_m,
        "y_m": y_m,
        "yaw_rad": 0.0 if x_m is not None else None,
        "surge_m_s": 0.5,
        "yaw_rate_rad_s": 0.1,
    }
    message.update(changes)
    return message


def sample(kind: str, message: dict[str, object], vehicle: str = "sub1") -> TelemetrySample:
    key = f"uuv/{vehicle}/guidance/{kind}"
    parsed = parse_sample("uuv", key, json.dumps({**message, "vehicle": vehicle}).encode(), 200.0)
    assert parsed is not None
    return parsed


ONE_SETPOINT = {
    "stamp_unix_s": 99.9,
    "t_s": 1.0,
    "surge_m_s": 0.25,
    "yaw_rate_rad_s": -0.5,
    "type_mask": 1479,
    "reason": "track",
    "target_x_m": None,
    "target_y_m": None,
}


def setpoints(*changes: dict[str, object]) -> dict[str, object]:
    """A setpoint message: a batch of ONE_SETPOINT with each of `changes`."""
    return {**ENVELOPE, "setpoints": [{**ONE_SETPOINT, **change} for change in changes]}


SETPOINT = setpoints({"surge_m_s": 0.1}, {})
MISSION = {
    **ENVELOPE,
    "waypoints_ned_m": [[0.0, 0.0, 1.0], [4.0, 0.0, 1.0]],
    "waypoints_global": [[47.0, 8.0, -1.0], [47.000036, 8.0, -1.0]],
    "leg_speeds_m_s": [0.5],
    "skipped_items": [],
    "source_count": 3,
    "origin_global": None,
}


def test_keys_outside_the_layout_are_not_telemetry() -> None:
    assert split_key("uuv", "uuv/sub1/guidance/state") == ("sub1", "state")
    assert split_key("uuv", "uuv/sub1/guidance") == ("sub1", "")
    assert split_key("uuv", "uuv/sub1/other/state") is None
    assert split_key("fleet/uuv", "fleet/uuv/a/guidance/event") == ("a", "event")
    assert parse_sample("uuv", "uuv/sub1/guidance/pose", b"{}", 0.0) is None


def test_a_message_whose_vehicle_disagrees_with_its_key_is_flagged() -> None:
    key = "uuv/sub2/guidance/state"
    parsed = parse_sample("uuv", key, json.dumps(state(0.0, 1.0, 1.0)).encode(), 0.0)
    assert parsed is not None
    assert parsed.problems == ("vehicle: 'sub1' disagrees with the key 'uuv/sub2/guidance/state'",)


def test_the_watch_view_shows_each_vehicle_its_liveliness_errors_and_last_event() -> None:
    views = {"sub1": VehicleView("sub1"), "sub2": VehicleView("sub2")}
    views["sub1"].apply(TelemetrySample(0.0, "uuv/sub1/guidance", "sub1", ALIVE, None))
    views["sub1"].apply(sample("state", state(3.0, 1.25, -2.5, cross_track_m=0.125, leg=2)))
    views["sub1"].apply(sample("setpoint", SETPOINT))
    views["sub1"].apply(sample("mission", MISSION))
    views["sub1"].apply(sample("event", {**ENVELOPE, "kind": "state", "message": "a -> b"}))
    views["sub2"].apply(TelemetrySample(0.0, "uuv/sub2/guidance", "sub2", GONE, None))
    views["sub2"].apply(sample("state", {"garbage": True}, vehicle="sub2"))
    text = render(views, now_unix_s=203.5, prefix="uuv")
    lines = text.splitlines()
    assert lines[0].startswith("guidance watch: 2 vehicle(s) under uuv/")
    sub1 = lines[2].split()
    assert sub1[:8] == ["sub1", "yes", "tracking", "smc", "1.25", "-2.50", "0.00", "0.12"]
    assert sub1[-2:] == ["2", "3.5"]  # leg, age of the state sample
    # the last setpoint of the batch, and how long ago it was sent
    assert "  setpoint: surge 0.25 m/s, yaw rate -0.50 rad/s, type_mask 1479 (track), 103.6" in text
    assert "  mission: 2 waypoints" in text
    assert "  event: state: a -> b (3.5 s ago)" in text
    sub2 = next(line for line in lines if line.split()[:1] == ["sub2"]).split()
    assert sub2[1] == "GONE" and sub2[2] == "-"
    assert "  invalid samples: 1 (last: state: schema_version: required field is missing)" in text


def test_the_watch_view_says_when_nothing_was_heard() -> None:
    assert "(no vehicle heard yet)" in render({}, 0.0, "uuv")


def test_a_recording_reads_back_what_was_written_invalid_samples_included(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    written = [
        TelemetrySample(1.0, "uuv/sub1/guidance", "sub1", ALIVE, None),
        sample("mission", MISSION),
        sample("state", state(1.0, 0.0, 0.0)),
        sample("setpoint", SETPOINT),
        parse_sample("uuv", "uuv/sub1/guidance/state", b"\x00garbage", 2.0),
    ]
    with RecordingWriter(path, "uuv") as writer:
        for item in written:
            assert item is not None
            writer.write(item)
    assert writer.count == 5
    recording = read_recording(path)
    assert recording.header["format"] == "guidance-telemetry-recording"
    assert recording.samples == written
    assert recording.vehicles() == ["sub1"]


def test_a_recording_is_never_replaced_unless_asked(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text("keep\n")
    with pytest.raises(RecordingError, match="file exists"):
        RecordingWriter(path, "uuv")
    assert path.read_text() == "keep\n"
    RecordingWriter(path, "uuv", overwrite=True).close()
    assert read_recording(path).samples == []


def test_damaged_lines_are_skipped_and_named_the_rest_is_read(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    with RecordingWriter(path, "uuv") as writer:
        writer.write(sample("state", state(1.0, 0.0, 0.0)))
        writer.write(sample("state", state(2.0, 1.0, 0.0)))
    lines = path.read_text().splitlines()
    lines.insert(2, '{"received_unix_s": "soon"}')
    lines.append(lines[-1][:40])  # a recorder killed mid-line
    path.write_text("\n".join(lines) + "\n")
    recording = read_recording(path)
    assert len(recording.samples) == 2
    assert [line for line, _ in recording.skipped] == [3, 5]
    assert "received_unix_s: expected a number" in recording.skipped[0][1]


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (None, "file not found"),
        ("", "not a telemetry recording"),
        ('{"hello": 1}\n', "not a telemetry recording"),
        ('{"format": "guidance-telemetry-recording", "format_version": 9}\n', "format_version 9"),
    ],
)
def test_what_is_not_a_recording_is_refused(
    tmp_path: Path, content: str | None, problem: str
) -> None:
    path = tmp_path / "r.jsonl"
    if content is not None:
        path.write_text(content)
    with pytest.raises(RecordingError, match=problem):
        read_recording(path)


def test_a_flight_takes_valid_states_the_last_mission_and_prefers_setpoints(
    tmp_path: Path,
) -> None:
    path = tmp_path / "r.jsonl"
    with RecordingWriter(path, "uuv") as writer:
        writer.write(sample("mission", {**MISSION, "waypoints_ned_m": [[9.0, 9.0, 0.0]] * 2}))
        writer.write(sample("mission", MISSION))
        writer.write(sample("state", state(0.5, None, None, state="ready")))  # no pose yet
        writer.write(sample("state", state(1.0, 0.0, 0.0, virtual_x_m=0.1, virtual_y_m=0.0)))
        writer.write(sample("state", state(2.0, "bad", 0.0)))  # invalid: ignored
        writer.write(sample("state", state(3.0, 1.0, 0.5)))
        writer.write(sample("state", state(3.0, 7.0, 7.0), vehicle="other"))
        writer.write(sample("setpoint", setpoints({"t_s": 1.0}, {"t_s": None})))  # None: no time
        writer.write(sample("setpoint", setpoints({"t_s": 1.05, "surge_m_s": 0.3})))
    result = recorded_flight(read_recording(path), "sub1")
    assert (result.t_s, result.x_m, result.y_m) == ([1.0, 3.0], [0.0, 1.0], [0.0, 0.5])
    assert (result.virtual_x_m, result.virtual_y_m) == ([0.1], [0.0])
    assert result.waypoints_m == [(0.0, 0.0), (4.0, 0.0)]
    assert (result.command_t_s, result.surge_m_s) == ([1.0, 1.05], [0.25, 0.3])


def test_without_setpoints_a_flight_takes_the_states_commands(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    with RecordingWriter(path, "uuv") as writer:
        writer.write(sample("state", state(1.0, 0.0, 0.0, surge_m_s=0.2)))
    result = recorded_flight(read_recording(path), "sub1")
    assert (result.command_t_s, result.surge_m_s, result.yaw_rate_rad_s) == ([1.0], [0.2], [0.1])


def _recording(tmp_path: Path, *samples: TelemetrySample) -> Path:
    path = tmp_path / "r.jsonl"
    with RecordingWriter(path, "uuv", overwrite=True) as writer:
        for item in samples:
            writer.write(item)
    return path


def test_plot_refuses_a_file_with_several_vehicles_unless_one_is_chosen(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _recording(
        tmp_path,
        sample("state", state(1.0, 0.0, 0.0), vehicle="a"),
        sample("state", state(1.0, 0.0, 0.0), vehicle="b"),
    )
    out = tmp_path / "p.png"
    assert guidance_main(["plot", str(path), "--out", str(out)]) == 2
    assert "choose --vehicle (vehicles in the file: a, b)" in capsys.readouterr().err
    assert not out.exists()
    assert guidance_main(["plot", str(path), "--out", str(out), "--vehicle", "b"]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    ("samples", "problem"),
    [
        ((), "vehicles in the file: none"),
        ((sample("state", state(1.0, None, None)),), "no valid state sample with a position"),
    ],
)
def test_plot_says_why_there_is_nothing_to_plot(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    samples: tuple[TelemetrySample, ...],
    problem: str,
) -> None:
    path = _recording(tmp_path, *samples)
    assert guidance_main(["plot", str(path), "--out", str(tmp_path / "p.png")]) == 2
    assert problem in capsys.readouterr().err


def test_plot_reports_a_missing_recording_and_an_unwritable_image(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert guidance_main(["plot", str(tmp_path / "none.jsonl"), "--out", "x.png"]) == 2
    assert "none.jsonl: file not found" in capsys.readouterr().err
    path = _recording(tmp_path, sample("state", state(1.0, 0.0, 0.0)))
    unwritable = tmp_path / "no-such-dir" / "p.png"
    assert guidance_main(["plot", str(path), "--out", str(unwritable)]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_the_router_command_reports_an_endpoint_it_cannot_use(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert guidance_main(["router", "--listen", "tcp/127.0.0.1"]) == 2
    assert "listen endpoint 'tcp/127.0.0.1': expected tcp/HOST:PORT" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["--mode", "client", "--listen", "tcp/127.0.0.1:7447"], "--listen needs peer mode"),
        (["--vehicle", "a/b"], "--vehicle must not contain '/'"),
        (["--prefix", "uuv/"], "--prefix must not start or end with '/'"),
        (["--connect", "udp/127.0.0.1:70000"], "expected udp/HOST:PORT"),
        (["--interval", "0"], "--interval must be greater than 0"),
    ],
)
def test_watch_refuses_options_it_cannot_use(
    args: list[str], problem: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert guidance_main(["watch", *args]) == 2
    assert problem in capsys.readouterr().err


def test_a_payload_that_is_not_strict_json_is_recorded_as_its_text(tmp_path: Path) -> None:
    # Python's json reads NaN, which a recording, strict JSON lines, cannot hold.
    sample = parse_sample("uuv", "uuv/sub1/guidance/state", b'{"x_m": NaN}', 100.0)
    assert sample is not None and sample.message is None
    assert sample.raw == '{"x_m": NaN}'
    assert sample.problems == ("not JSON: NaN is not a JSON value",)
    path = tmp_path / "nan.jsonl"
    with RecordingWriter(path, "uuv") as writer:
        writer.write(sample)

    def strict(constant: str) -> object:
        raise AssertionError(f"{constant} in a recording")

    for line in path.read_text().splitlines():
        json.loads(line, parse_constant=strict)
    (recorded,) = read_recording(path).samples
    assert (recorded.raw, recorded.problems) == (sample.raw, sample.problems)
